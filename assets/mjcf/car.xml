<!--
  Passenger car (about 4.6 x 1.85 x 1.55 m, 1.5 t).

  Body frame: origin on the ground under the centre of the footprint, x forward, z up.
  Front wheels sit on steering hinges (position servos); all four wheels spin on hinges driven by torque
  motors (all-wheel drive, so that braking uses every tyre). The roof carries the LiDAR site.
  Contact bits: chassis contype 2 / conaffinity 3 (hits other vehicles and static structure);
  wheels contype 0 / conaffinity 1 (touch only the ground and static structure).
  Geom groups: 1 = agent/vehicle bodies.
-->
<mujoco model="car">
  <compiler angle="radian"/>
  <asset>
    <material name="vehicle_paint" rgba="0.7 0.7 0.72 1" specular="0.6" shininess="0.8"/>
    <material name="vehicle_glass" rgba="0.1 0.12 0.15 1" specular="0.9"/>
    <material name="tire" rgba="0.05 0.05 0.05 1"/>
    <material name="sensor" rgba="0.1 0.1 0.1 1"/>
  </asset>
  <default>
    <default class="car">
      <geom group="1" contype="2" conaffinity="3" friction="0.6 0.005 0.0001" material="vehicle_paint"/>
      <default class="car_wheel">
        <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" contype="0" conaffinity="1" condim="3"
              friction="1.0 0.005 0.0001" material="tire" mass="20"/>
        <joint type="hinge" axis="0 1 0" damping="0.5" armature="0.1"/>
      </default>
      <default class="car_steer">
        <joint type="hinge" axis="0 0 1" range="-0.6 0.6" damping="20" armature="0.5"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="car" childclass="car" pos="0 0 0">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="2.3 0.92 0.38" pos="0 0 0.72" mass="1250"/>
      <geom name="cabin" type="box" size="1.25 0.82 0.21" pos="-0.25 0 1.31" mass="150" material="vehicle_glass"/>
      <geom name="lidar_housing" type="cylinder" size="0.09 0.05" pos="0 0 1.57" mass="2" material="sensor"/>
      <site name="lidar" pos="0 0 1.62" size="0.05" group="4"/>
      <body name="steer_fl" pos="1.38 0.80 0.33">
        <joint name="steer_fl" class="car_steer"/>
        <geom type="sphere" size="0.05" mass="8" contype="0" conaffinity="0" group="3"/>
        <body name="wheel_fl">
          <joint name="wheel_fl" class="car_wheel"/>
          <geom name="wheel_fl" class="car_wheel"/>
        </body>
      </body>
      <body name="steer_fr" pos="1.38 -0.80 0.33">
        <joint name="steer_fr" class="car_steer"/>
        <geom type="sphere" size="0.05" mass="8" contype="0" conaffinity="0" group="3"/>
        <body name="wheel_fr">
          <joint name="wheel_fr" class="car_wheel"/>
          <geom name="wheel_fr" class="car_wheel"/>
        </body>
      </body>
      <body name="wheel_rl" pos="-1.38 0.80 0.33">
        <joint name="wheel_rl" class="car_wheel"/>
        <geom name="wheel_rl" class="car_wheel"/>
      </body>
      <body name="wheel_rr" pos="-1.38 -0.80 0.33">
        <joint name="wheel_rr" class="car_wheel"/>
        <geom name="wheel_rr" class="car_wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="steer_fl" joint="steer_fl" kp="4000" kv="200" ctrlrange="-0.6 0.6"/>
    <position name="steer_fr" joint="steer_fr" kp="4000" kv="200" ctrlrange="-0.6 0.6"/>
    <motor name="drive_fl" joint="wheel_fl" ctrlrange="-1500 1500"/>
    <motor name="drive_fr" joint="wheel_fr" ctrlrange="-1500 1500"/>
    <motor name="drive_rl" joint="wheel_rl" ctrlrange="-1500 1500"/>
    <motor name="drive_rr" joint="wheel_rr" ctrlrange="-1500 1500"/>
  </actuator>
</mujoco>
