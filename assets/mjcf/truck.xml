<!--
  Box truck (about 9.5 x 2.5 x 3.85 m, 8.5 t): a tall occluder for the cars around it.

  Same scheme as car.xml: body origin on the ground under the centre of the footprint, x forward; steered
  front wheels on position servos, four wheels on hinges driven by torque motors, a LiDAR site on the cab.
-->
<mujoco model="truck">
  <compiler angle="radian"/>
  <asset>
    <material name="vehicle_paint" rgba="0.75 0.2 0.15 1" specular="0.5" shininess="0.6"/>
    <material name="truck_cargo" rgba="0.85 0.85 0.82 1"/>
    <material name="vehicle_glass" rgba="0.1 0.12 0.15 1" specular="0.9"/>
    <material name="tire" rgba="0.05 0.05 0.05 1"/>
  </asset>
  <default>
    <default class="truck">
      <geom group="1" contype="2" conaffinity="3" friction="0.6 0.005 0.0001" material="vehicle_paint"/>
      <default class="truck_wheel">
        <geom type="cylinder" size="0.5 0.2" zaxis="0 1 0" contype="0" conaffinity="1" condim="3"
              friction="1.0 0.005 0.0001" material="tire" mass="120"/>
        <joint type="hinge" axis="0 1 0" damping="2" armature="1"/>
      </default>
      <default class="truck_steer">
        <joint type="hinge" axis="0 0 1" range="-0.6 0.6" damping="100" armature="5"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="truck" childclass="truck">
      <freejoint name="root"/>
      <geom name="frame" type="box" size="4.75 1.1 0.25" pos="0 0 0.85" mass="4000"/>
      <geom name="cab" type="box" size="1.05 1.25 1.25" pos="3.7 0 2.1" mass="1500"/>
      <geom name="windshield" type="box" size="0.02 1.1 0.45" pos="4.76 0 2.7" mass="1" material="vehicle_glass"
            contype="0" conaffinity="0"/>
      <geom name="cargo" type="box" size="3.45 1.25 1.5" pos="-1.25 0 2.35" mass="3000" material="truck_cargo"/>
      <site name="lidar" pos="3.9 0 3.45" size="0.05" group="4"/>
      <body name="steer_fl" pos="3.4 1.02 0.5">
        <joint name="steer_fl" class="truck_steer"/>
        <geom type="sphere" size="0.08" mass="40" contype="0" conaffinity="0" group="3"/>
        <body name="wheel_fl">
          <joint name="wheel_fl" class="truck_wheel"/>
          <geom name="wheel_fl" class="truck_wheel"/>
        </body>
      </body>
      <body name="steer_fr" pos="3.4 -1.02 0.5">
        <joint name="steer_fr" class="truck_steer"/>
        <geom type="sphere" size="0.08" mass="40" contype="0" conaffinity="0" group="3"/>
        <body name="wheel_fr">
          <joint name="wheel_fr" class="truck_wheel"/>
          <geom name="wheel_fr" class="truck_wheel"/>
        </body>
      </body>
      <body name="wheel_rl" pos="-3.0 1.02 0.5">
        <joint name="wheel_rl" class="truck_wheel"/>
        <geom name="wheel_rl" class="truck_wheel"/>
      </body>
      <body name="wheel_rr" pos="-3.0 -1.02 0.5">
        <joint name="wheel_rr" class="truck_wheel"/>
        <geom name="wheel_rr" class="truck_wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="steer_fl" joint="steer_fl" kp="40000" kv="2000" ctrlrange="-0.6 0.6"/>
    <position name="steer_fr" joint="steer_fr" kp="40000" kv="2000" ctrlrange="-0.6 0.6"/>
    <motor name="drive_fl" joint="wheel_fl" ctrlrange="-12000 12000"/>
    <motor name="drive_fr" joint="wheel_fr" ctrlrange="-12000 12000"/>
    <motor name="drive_rl" joint="wheel_rl" ctrlrange="-12000 12000"/>
    <motor name="drive_rr" joint="wheel_rr" ctrlrange="-12000 12000"/>
  </actuator>
</mujoco>
