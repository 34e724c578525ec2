<mujoco model="wheelchair scene">
  <include file="wheelchair.xml"/>

  <statistic center="0 0 0.6" extent="2.5"/>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="10 10 0.05" rgba="0.5 0.5 0.5 1" contype="0" conaffinity="1"
      condim="3" friction="0.9 0.005 0.0001"/>
  </worldbody>

  <!-- home pose: settled on its wheels (2 s from the model's initial pose with the motors holding zero speed), at the origin facing +x -->
  <keyframe>
    <key name="home" qpos="0 0 0.169776 0.999999 0 0.00119084 0 1.16064e-06 1.16063e-06 0 8.36473e-05 0 8.36474e-05" ctrl="0 0"/>
  </keyframe>
</mujoco>
