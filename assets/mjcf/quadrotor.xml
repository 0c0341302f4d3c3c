<!--
  Quadrotor UAV (X configuration, 0.36 m between rotor hubs diagonally per axis, 1.8 kg).

  A free body. Each rotor is a site-attached motor whose gear (0 0 1 0 0 +-c) applies the thrust along the
  rotor axis and, with it, the yaw reaction torque c * thrust (c = 0.0201 m, sign by spin direction).
  Rotor order: 1 front-left (CCW), 2 back-left (CW), 3 back-right (CCW), 4 front-right (CW).
  The LiDAR site looks down: its z axis points to the ground, x forward.
-->
<mujoco model="quadrotor">
  <asset>
    <material name="uav_frame" rgba="0.15 0.15 0.17 1"/>
    <material name="uav_rotor" rgba="0.8 0.3 0.1 0.6"/>
    <material name="sensor" rgba="0.1 0.1 0.1 1"/>
  </asset>
  <default>
    <default class="quad">
      <geom group="1" contype="2" conaffinity="3" material="uav_frame"/>
      <default class="quad_rotor">
        <geom type="cylinder" size="0.12 0.006" contype="0" conaffinity="0" mass="0.02" material="uav_rotor"/>
        <site type="cylinder" size="0.01 0.01" group="4"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="quadrotor" childclass="quad">
      <freejoint name="root"/>
      <geom name="core" type="box" size="0.09 0.07 0.04" mass="1.2"/>
      <geom name="arm_a" type="box" size="0.24 0.012 0.008" euler="0 0 45" pos="0 0 0.03" mass="0.12"/>
      <geom name="arm_b" type="box" size="0.24 0.012 0.008" euler="0 0 -45" pos="0 0 0.03" mass="0.12"/>
      <geom name="lidar_housing" type="cylinder" size="0.04 0.025" pos="0 0 -0.065" mass="0.25"
            material="sensor"/>
      <geom name="rotor_1" class="quad_rotor" pos="0.17 0.17 0.045"/>
      <geom name="rotor_2" class="quad_rotor" pos="-0.17 0.17 0.045"/>
      <geom name="rotor_3" class="quad_rotor" pos="-0.17 -0.17 0.045"/>
      <geom name="rotor_4" class="quad_rotor" pos="0.17 -0.17 0.045"/>
      <site name="rotor_1" class="quad_rotor" pos="0.17 0.17 0.045"/>
      <site name="rotor_2" class="quad_rotor" pos="-0.17 0.17 0.045"/>
      <site name="rotor_3" class="quad_rotor" pos="-0.17 -0.17 0.045"/>
      <site name="rotor_4" class="quad_rotor" pos="0.17 -0.17 0.045"/>
      <site name="lidar" pos="0 0 -0.095" euler="180 0 0" size="0.02" group="4"/>
      <site name="imu" pos="0 0 0" size="0.01" group="4"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="thrust_1" site="rotor_1" gear="0 0 1 0 0 -0.0201" ctrlrange="0 12"/>
    <motor name="thrust_2" site="rotor_2" gear="0 0 1 0 0 0.0201" ctrlrange="0 12"/>
    <motor name="thrust_3" site="rotor_3" gear="0 0 1 0 0 -0.0201" ctrlrange="0 12"/>
    <motor name="thrust_4" site="rotor_4" gear="0 0 1 0 0 0.0201" ctrlrange="0 12"/>
  </actuator>
</mujoco>
