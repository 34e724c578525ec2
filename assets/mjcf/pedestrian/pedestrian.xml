<!-- A scripted pedestrian: a 0.3 m radius, 1.75 m tall, 70 kg body on planar joints
  (x, y, yaw). While nothing touches the person the task sets position and velocity on
  the script every control step (kinematic). In contact the body is a 70 kg mass whose
  walking drive (a force-limited velocity servo per axis) pushes back towards the
  script with at most 250 N. The yaw joint is kinematic (large armature).
  Numbers are explained in README.md next to this file. -->
<mujoco model="pedestrian">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="pedestrian">
      <joint armature="0" damping="0" limited="false"/>
      <velocity kv="700" ctrlrange="-3 3" forcerange="-250 250"/>
      <geom density="0"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3" contype="4" conaffinity="2" condim="3" friction="0.5 0.005 0.0001"
          priority="1" solref="0.06 1"
          rgba="0.2 0.6 1 0.2"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="coat" rgba="0.2 0.45 0.3 1"/>
    <material name="skin" rgba="0.85 0.68 0.55 1"/>
    <material name="trousers" rgba="0.2 0.2 0.3 1"/>
  </asset>

  <worldbody>
    <body name="pedestrian" childclass="pedestrian">
      <joint name="slide_x" type="slide" axis="1 0 0"/>
      <joint name="slide_y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1" armature="100000"/>
      <inertial pos="0 0 0.97" mass="70" diaginertia="11.5 11.0 1.2"/>
      <site name="centre" pos="0 0 0" size="0.02" group="4"/>
      <geom name="body" class="collision" type="capsule" fromto="0 0 0.3 0 0 1.45" size="0.3"/>
      <geom name="legs" class="visual" type="capsule" fromto="0 0 0.1 0 0 0.85" size="0.13" material="trousers"/>
      <geom name="trunk" class="visual" type="capsule" fromto="0 0 0.95 0 0 1.4" size="0.19" material="coat"/>
      <geom name="shoulders" class="visual" type="capsule" fromto="0 0.2 1.42 0 -0.2 1.42" size="0.07" material="coat"/>
      <geom name="head" class="visual" type="sphere" pos="0 0 1.64" size="0.11" material="skin"/>
      <geom name="nose" class="visual" type="sphere" pos="0.1 0 1.65" size="0.025" material="skin"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="walk_x" class="pedestrian" joint="slide_x"/>
    <velocity name="walk_y" class="pedestrian" joint="slide_y"/>
  </actuator>

  <sensor>
    <framepos name="position" objtype="site" objname="centre"/>
  </sensor>
</mujoco>
