<mujoco model="wheelchair scene">
  <include file="wheelchair.xml"/>

  <statistic center="0 0 0.6" extent="2.5"/>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="10 10 0.05" rgba="0.5 0.5 0.5 1" contype="0" conaffinity="1"
      condim="3" friction="0.9 0.005 0.0001"/>
  </worldbody>
</mujoco>
