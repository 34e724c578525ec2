<!-- An articulated pedestrian: a 1.75 m, 70 kg adult with pelvis, torso, head, arms and
  legs on hinge joints with anatomical limits.

  Frame: the pelvis origin is the midpoint between the hip-joint centres, x forward
  (the facing direction), y left, z up. With every joint at zero the person stands with
  straight legs, arms hanging, the soles on z = 0. Every number is explained in
  README_articulated.md next to this file; names are mirrored in
  saatt_mj/pedestrians/constants.py.

  Joint ranges are in radians; README_articulated.md lists them in degrees.

  Used twice: as the inverse-kinematics model of saatt_mj.pedestrians.PedestrianPoser
  (the free joint "root" is the pelvis pose) and as the body of
  saatt_mj.pedestrians.ArticulatedPedestrian, which swaps the free joint for six
  scalar root joints so it can be attached to an arena like pedestrian.xml. The hinges
  carry a very large armature and every body has gravity compensation, so the posture
  is kinematic (contact cannot bend it) and holds between control steps; the entity's
  horizontal root slides are a 70 kg body with walking drives, as in pedestrian.xml.
-->
<mujoco model="articulated pedestrian">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="articulated">
      <joint type="hinge" armature="100000" damping="0"/>
      <geom density="0"/>
      <site group="4" size="0.02"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3" contype="0" conaffinity="2" condim="3" friction="0.5 0.005 0.0001"
          priority="1" solref="0.06 1" rgba="0.8 0.3 0.3 0.3"/>
        <default class="footprint">
          <geom type="capsule" size="0.3" contype="4" rgba="0.2 0.6 1 0.15"/>
        </default>
        <default class="segment">
          <geom type="capsule"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="coat" rgba="0.2 0.45 0.3 1"/>
    <material name="skin" rgba="0.85 0.68 0.55 1"/>
    <material name="trousers" rgba="0.2 0.2 0.3 1"/>
    <material name="shoes" rgba="0.15 0.1 0.08 1"/>
  </asset>

  <worldbody>
    <body name="pelvis" pos="0 0 0.9275" childclass="articulated" gravcomp="1">
      <freejoint name="root"/>
      <site name="pelvis_centre" pos="0 0 0"/>
      <geom name="footprint" class="footprint" fromto="0 0 -0.6275 0 0 0.5225"/>
      <geom name="pelvis" class="segment" fromto="0 0.08 0.03 0 -0.08 0.03" size="0.09" mass="9.94"/>
      <geom name="pelvis_visual" class="visual" type="capsule" fromto="0 0.08 0.03 0 -0.08 0.03"
        size="0.09" material="trousers"/>

      <body name="torso" pos="0 0 0.1" gravcomp="1">
        <joint name="lumbar_yaw" axis="0 0 1" range="-0.7854 0.7854"/>
        <joint name="lumbar_pitch" axis="0 1 0" range="-0.4363 1.3963"/>
        <joint name="lumbar_roll" axis="1 0 0" range="-0.6109 0.6109"/>
        <site name="chest" pos="0.12 0 0.25"/>
        <geom name="torso" class="segment" fromto="0 0 0.05 0 0 0.31" size="0.15" mass="24.85"/>
        <geom name="torso_visual" class="visual" type="capsule" fromto="0 0 0.05 0 0 0.31"
          size="0.15" material="coat"/>
        <geom name="shoulders_visual" class="visual" type="capsule" fromto="0 0.17 0.39 0 -0.17 0.39"
          size="0.06" material="coat"/>

        <body name="head" pos="0 0 0.4725" gravcomp="1">
          <joint name="neck_yaw" axis="0 0 1" range="-1.0472 1.0472"/>
          <joint name="neck_pitch" axis="0 1 0" range="-0.7854 0.7854"/>
          <site name="gaze" pos="0.09 0 0.138"/>
          <geom name="head" class="segment" type="sphere" pos="0 0 0.14" size="0.11" mass="5.67"/>
          <geom name="head_visual" class="visual" type="sphere" pos="0 0 0.14" size="0.11"
            material="skin"/>
          <geom name="neck_visual" class="visual" type="capsule" fromto="0 0 -0.02 0 0 0.06"
            size="0.05" material="skin"/>
          <geom name="nose_visual" class="visual" type="sphere" pos="0.105 0 0.13" size="0.025"
            material="skin"/>
        </body>

        <body name="left_upper_arm" pos="0 0.187 0.404" gravcomp="1">
          <joint name="left_shoulder_flex" axis="0 -1 0" range="-1.0472 3.1416"/>
          <joint name="left_shoulder_abd" axis="1 0 0" range="-0.5236 3.1416"/>
          <geom name="left_upper_arm" class="segment" fromto="0 0 0 0 0 -0.3255" size="0.045"
            mass="1.96"/>
          <geom name="left_upper_arm_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.3255"
            size="0.045" material="coat"/>
          <body name="left_lower_arm" pos="0 0 -0.3255" gravcomp="1">
            <joint name="left_elbow" axis="0 -1 0" range="0.0000 2.6180"/>
            <geom name="left_lower_arm" class="segment" fromto="0 0 0 0 0 -0.40" size="0.04"
              mass="1.54"/>
            <geom name="left_lower_arm_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.25"
              size="0.04" material="coat"/>
            <geom name="left_hand_visual" class="visual" type="capsule" fromto="0 0 -0.28 0 0 -0.40"
              size="0.04" material="skin"/>
          </body>
        </body>

        <body name="right_upper_arm" pos="0 -0.187 0.404" gravcomp="1">
          <joint name="right_shoulder_flex" axis="0 -1 0" range="-1.0472 3.1416"/>
          <joint name="right_shoulder_abd" axis="-1 0 0" range="-0.5236 3.1416"/>
          <geom name="right_upper_arm" class="segment" fromto="0 0 0 0 0 -0.3255" size="0.045"
            mass="1.96"/>
          <geom name="right_upper_arm_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.3255"
            size="0.045" material="coat"/>
          <body name="right_lower_arm" pos="0 0 -0.3255" gravcomp="1">
            <joint name="right_elbow" axis="0 -1 0" range="0.0000 2.6180"/>
            <geom name="right_lower_arm" class="segment" fromto="0 0 0 0 0 -0.40" size="0.04"
              mass="1.54"/>
            <geom name="right_lower_arm_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.25"
              size="0.04" material="coat"/>
            <geom name="right_hand_visual" class="visual" type="capsule" fromto="0 0 -0.28 0 0 -0.40"
              size="0.04" material="skin"/>
          </body>
        </body>
      </body>

      <body name="left_thigh" pos="0 0.09 0" gravcomp="1">
        <joint name="left_hip_flex" axis="0 -1 0" range="-0.5236 2.0944"/>
        <joint name="left_hip_abd" axis="1 0 0" range="-0.5236 0.7854"/>
        <joint name="left_hip_rot" axis="0 0 -1" range="-0.7854 0.7854"/>
        <geom name="left_thigh" class="segment" fromto="0 0 0 0 0 -0.42875" size="0.07" mass="7.0"/>
        <geom name="left_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.42875"
          size="0.07" material="trousers"/>
        <body name="left_shin" pos="0 0 -0.42875" gravcomp="1">
          <joint name="left_knee" axis="0 1 0" range="0.0000 2.3562"/>
          <geom name="left_shin" class="segment" fromto="0 0 0 0 0 -0.4305" size="0.05" mass="3.255"/>
          <geom name="left_shin_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.4305"
            size="0.05" material="trousers"/>
          <body name="left_foot" pos="0 0 -0.4305" gravcomp="1">
            <joint name="left_ankle" axis="0 -1 0" range="-0.8727 0.3491"/>
            <joint name="left_subtalar" axis="-1 0 0" range="-0.2618 0.6109"/>
            <site name="left_ankle" pos="0 0 0"/>
            <site name="left_sole" pos="0 0 -0.06825"/>
            <geom name="left_foot" class="segment" fromto="-0.025 0 -0.03325 0.165 0 -0.03325"
              size="0.035" mass="1.015"/>
            <geom name="left_foot_visual" class="visual" type="capsule"
              fromto="-0.025 0 -0.03325 0.165 0 -0.03325" size="0.035" material="shoes"/>
          </body>
        </body>
      </body>

      <body name="right_thigh" pos="0 -0.09 0" gravcomp="1">
        <joint name="right_hip_flex" axis="0 -1 0" range="-0.5236 2.0944"/>
        <joint name="right_hip_abd" axis="-1 0 0" range="-0.5236 0.7854"/>
        <joint name="right_hip_rot" axis="0 0 1" range="-0.7854 0.7854"/>
        <geom name="right_thigh" class="segment" fromto="0 0 0 0 0 -0.42875" size="0.07" mass="7.0"/>
        <geom name="right_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.42875"
          size="0.07" material="trousers"/>
        <body name="right_shin" pos="0 0 -0.42875" gravcomp="1">
          <joint name="right_knee" axis="0 1 0" range="0.0000 2.3562"/>
          <geom name="right_shin" class="segment" fromto="0 0 0 0 0 -0.4305" size="0.05" mass="3.255"/>
          <geom name="right_shin_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.4305"
            size="0.05" material="trousers"/>
          <body name="right_foot" pos="0 0 -0.4305" gravcomp="1">
            <joint name="right_ankle" axis="0 -1 0" range="-0.8727 0.3491"/>
            <joint name="right_subtalar" axis="1 0 0" range="-0.2618 0.6109"/>
            <site name="right_ankle" pos="0 0 0"/>
            <site name="right_sole" pos="0 0 -0.06825"/>
            <geom name="right_foot" class="segment" fromto="-0.025 0 -0.03325 0.165 0 -0.03325"
              size="0.035" mass="1.015"/>
            <geom name="right_foot_visual" class="visual" type="capsule"
              fromto="-0.025 0 -0.03325 0.165 0 -0.03325" size="0.035" material="shoes"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <framepos name="position" objtype="site" objname="pelvis_centre"/>
    <framexaxis name="body_axis" objtype="site" objname="chest"/>
    <framexaxis name="gaze_axis" objtype="site" objname="gaze"/>
  </sensor>
</mujoco>
