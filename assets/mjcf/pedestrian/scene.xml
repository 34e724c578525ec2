<mujoco model="pedestrian scene">
  <include file="pedestrian.xml"/>

  <statistic center="0 0 0.9" extent="2.5"/>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 3 0.05" rgba="0.5 0.5 0.5 1" contype="0" conaffinity="1"/>
  </worldbody>

  <!-- home pose: standing at the origin facing +x -->
  <keyframe>
    <key name="home" qpos="0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
