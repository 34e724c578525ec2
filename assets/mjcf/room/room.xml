<!-- The paper's 10 m x 10 m room: a floor and four walls, the interior spanning
  x in [0, 10] m and y in [0, 10] m. saatt_mj.physics.Room resizes it for other
  layouts. Numbers are explained in README.md next to this file. -->
<mujoco model="room">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="implicitfast" cone="elliptic"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <default>
    <default class="room">
      <default class="floor">
        <geom type="plane" contype="0" conaffinity="1" condim="3" friction="0.9 0.005 0.0001"/>
      </default>
      <default class="wall">
        <geom type="box" contype="0" conaffinity="6" condim="3" friction="0.5 0.005 0.0001"
          rgba="0.8 0.78 0.72 1"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.52" rgb2="0.45 0.45 0.43"
      width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="10 10" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light name="ceiling" pos="5 5 6" dir="0 0 -1" directional="false" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" class="floor" pos="5 5 0" size="5 5 0.05" material="floor"/>
    <geom name="wall_south" class="wall" pos="5 -0.05 0.5" size="5.1 0.05 0.5"/>
    <geom name="wall_north" class="wall" pos="5 10.05 0.5" size="5.1 0.05 0.5"/>
    <geom name="wall_west" class="wall" pos="-0.05 5 0.5" size="0.05 5.1 0.5"/>
    <geom name="wall_east" class="wall" pos="10.05 5 0.5" size="0.05 5.1 0.5"/>
    <camera name="overview" pos="5 -4 9" xyaxes="1 0 0 0 0.8 0.6"/>
  </worldbody>
</mujoco>
