<mujoco model="articulated pedestrian scene">
  <include file="articulated.xml"/>

  <statistic center="0 0 0.9" extent="2.5"/>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 3 0.05" rgba="0.5 0.5 0.5 1" contype="0" conaffinity="1"/>
  </worldbody>

  <!-- home pose: standing upright, every joint at zero (the poser's neutral pose) -->
  <keyframe>
    <key name="home" qpos="0 0 0.9275 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
