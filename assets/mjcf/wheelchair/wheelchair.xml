<!-- A mid-wheel-drive power wheelchair with a seated adult occupant.

  Frame: the chassis origin is the midpoint of the drive axle, x forward, y left,
  z up, at wheel-centre height (0.17 m above the floor). Every number is explained in
  README.md next to this file. Names are mirrored in saatt_mj/physics/constants.py.
-->
<mujoco model="wheelchair">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="wheelchair">
      <geom density="0"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="0" condim="3" friction="0.9 0.005 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001"/>
        <default class="bumper">
          <geom type="capsule" contype="2" conaffinity="0" friction="0.5 0.005 0.0001" rgba="1 0.5 0 0.15"/>
        </default>
        <default class="antitip">
          <geom type="sphere" size="0.03" friction="0.1 0.005 0.0001"/>
        </default>
      </default>
      <default class="drive_wheel">
        <joint type="hinge" axis="0 1 0" damping="0.2" armature="0.1"/>
        <general dyntype="filterexact" dynprm="0.1" gaintype="fixed" gainprm="95"
          biastype="affine" biasprm="0 0 -95" ctrlrange="-11 11" forcerange="-60 60"/>
      </default>
      <default class="caster">
        <default class="caster_swivel">
          <joint type="hinge" axis="0 0 1" damping="0.02" armature="0.001"/>
        </default>
        <default class="caster_roll">
          <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.0005"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.15 0.15 0.17 1"/>
    <material name="upholstery" rgba="0.1 0.2 0.45 1"/>
    <material name="tyre" rgba="0.05 0.05 0.05 1"/>
    <material name="rim" rgba="0.6 0.6 0.62 1"/>
    <material name="skin" rgba="0.85 0.68 0.55 1"/>
    <material name="clothes" rgba="0.55 0.25 0.2 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.17" childclass="wheelchair">
      <freejoint name="root"/>
      <!-- frame, motors, gearboxes, controller and two 12 V batteries -->
      <inertial pos="0.15 0 0.08" mass="80" diaginertia="1.93 3.53 4.93"/>
      <site name="chassis_ref" pos="0 0 0" size="0.02" group="4"/>
      <geom name="base" class="visual" type="box" pos="0.05 0 0.06" size="0.36 0.22 0.09" material="frame"/>
      <geom name="footrest" class="visual" type="box" pos="0.37 0 -0.06" size="0.08 0.17 0.015" material="frame"/>
      <geom name="bumper" class="bumper" fromto="0 0 0.28 0 0 0.73" size="0.4"/>
      <geom name="left_antitip" class="antitip" pos="-0.30 0.17 -0.12"/>
      <geom name="right_antitip" class="antitip" pos="-0.30 -0.17 -0.12"/>

      <body name="seat" pos="0 0 0.35">
        <!-- seat pan, backrest, armrests, power-seat actuators -->
        <inertial pos="0 0 0" mass="25" diaginertia="0.61 0.61 0.84"/>
        <site name="seat_imu" pos="0 0 0" size="0.02" group="4"/>
        <geom name="seat_pan" class="visual" type="box" pos="0 0 0" size="0.23 0.23 0.04" material="upholstery"/>
        <geom name="backrest" class="visual" type="box" pos="-0.23 0 0.3" size="0.03 0.23 0.28" material="upholstery"/>
        <geom name="left_armrest" class="visual" type="box" pos="0 0.25 0.2" size="0.2 0.03 0.02" material="frame"/>
        <geom name="right_armrest" class="visual" type="box" pos="0 -0.25 0.2" size="0.2 0.03 0.02" material="frame"/>
        <geom name="joystick" class="visual" type="capsule" fromto="0.18 -0.27 0.22 0.18 -0.27 0.3" size="0.015" material="frame"/>

        <body name="occupant" pos="0 0 0.04">
          <!-- a 75 kg seated adult -->
          <inertial pos="0.08 0 0.23" mass="75" diaginertia="5.0 5.27 2.27"/>
          <geom name="pelvis" class="visual" type="capsule" fromto="-0.08 -0.1 0.1 -0.08 0.1 0.1" size="0.11" material="clothes"/>
          <geom name="torso" class="visual" type="capsule" fromto="-0.1 0 0.15 -0.12 0 0.5" size="0.15" material="clothes"/>
          <geom name="head" class="visual" type="sphere" pos="-0.1 0 0.75" size="0.1" material="skin"/>
          <geom name="left_thigh" class="visual" type="capsule" fromto="-0.05 0.1 0.08 0.3 0.1 0.08" size="0.07" material="clothes"/>
          <geom name="right_thigh" class="visual" type="capsule" fromto="-0.05 -0.1 0.08 0.3 -0.1 0.08" size="0.07" material="clothes"/>
          <geom name="left_shin" class="visual" type="capsule" fromto="0.32 0.1 0.05 0.36 0.1 -0.34" size="0.05" material="clothes"/>
          <geom name="right_shin" class="visual" type="capsule" fromto="0.32 -0.1 0.05 0.36 -0.1 -0.34" size="0.05" material="clothes"/>
        </body>
      </body>

      <body name="left_drive_wheel" pos="0 0.26 0">
        <joint name="left_wheel" class="drive_wheel"/>
        <inertial pos="0 0 0" mass="4.5" diaginertia="0.035 0.065 0.035"/>
        <geom name="left_tyre" class="collision" type="sphere" size="0.17"/>
        <geom name="left_tyre_visual" class="visual" type="cylinder" size="0.17 0.04" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="left_rim_visual" class="visual" type="cylinder" size="0.11 0.042" quat="0.7071068 0.7071068 0 0" material="rim"/>
      </body>
      <body name="right_drive_wheel" pos="0 -0.26 0">
        <joint name="right_wheel" class="drive_wheel"/>
        <inertial pos="0 0 0" mass="4.5" diaginertia="0.035 0.065 0.035"/>
        <geom name="right_tyre" class="collision" type="sphere" size="0.17"/>
        <geom name="right_tyre_visual" class="visual" type="cylinder" size="0.17 0.04" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="right_rim_visual" class="visual" type="cylinder" size="0.11 0.042" quat="0.7071068 0.7071068 0 0" material="rim"/>
      </body>

      <body name="left_caster_fork" pos="0.30 0.20 -0.095">
        <joint name="left_caster_swivel" class="caster_swivel"/>
        <inertial pos="-0.02 0 0.04" mass="0.5" diaginertia="0.0005 0.0005 0.0003"/>
        <geom name="left_fork_visual" class="visual" type="box" pos="-0.02 0 0.05" size="0.03 0.025 0.05" material="frame"/>
        <body name="left_caster_wheel" pos="-0.04 0 0">
          <joint name="left_caster_roll" class="caster_roll"/>
          <inertial pos="0 0 0" mass="0.7" diaginertia="0.0011 0.002 0.0011"/>
          <geom name="left_caster_tyre" class="collision" type="sphere" size="0.075"/>
          <geom name="left_caster_visual" class="visual" type="cylinder" size="0.075 0.02" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        </body>
      </body>
      <body name="right_caster_fork" pos="0.30 -0.20 -0.095">
        <joint name="right_caster_swivel" class="caster_swivel"/>
        <inertial pos="-0.02 0 0.04" mass="0.5" diaginertia="0.0005 0.0005 0.0003"/>
        <geom name="right_fork_visual" class="visual" type="box" pos="-0.02 0 0.05" size="0.03 0.025 0.05" material="frame"/>
        <body name="right_caster_wheel" pos="-0.04 0 0">
          <joint name="right_caster_roll" class="caster_roll"/>
          <inertial pos="0 0 0" mass="0.7" diaginertia="0.0011 0.002 0.0011"/>
          <geom name="right_caster_tyre" class="collision" type="sphere" size="0.075"/>
          <geom name="right_caster_visual" class="visual" type="cylinder" size="0.075 0.02" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_wheel_motor" class="drive_wheel" joint="left_wheel"/>
    <general name="right_wheel_motor" class="drive_wheel" joint="right_wheel"/>
  </actuator>

  <sensor>
    <jointpos name="left_wheel_pos" joint="left_wheel"/>
    <jointpos name="right_wheel_pos" joint="right_wheel"/>
    <jointvel name="left_wheel_vel" joint="left_wheel"/>
    <jointvel name="right_wheel_vel" joint="right_wheel"/>
    <accelerometer name="seat_accel" site="seat_imu"/>
    <gyro name="seat_gyro" site="seat_imu"/>
    <framepos name="chassis_pos" objtype="site" objname="chassis_ref"/>
    <framequat name="chassis_quat" objtype="site" objname="chassis_ref"/>
    <velocimeter name="chassis_vel" site="chassis_ref"/>
  </sensor>
</mujoco>
