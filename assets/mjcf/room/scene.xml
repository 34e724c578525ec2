<mujoco model="room scene">
  <include file="room.xml"/>

  <statistic center="5 5 0.5" extent="7"/>
</mujoco>
