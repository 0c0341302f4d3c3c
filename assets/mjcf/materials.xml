<!-- Materials of the static world (ground, road, markings, buildings). Included by scene files.
     Agent assets (car, truck, quadrotor, rsu) carry their own few materials, so that each attached
     instance gets its own copy (the builder repaints it) without duplicating the world's. -->
<mujoco>
  <asset>
    <texture name="tex_ground" type="2d" builtin="checker" rgb1="0.34 0.38 0.30" rgb2="0.31 0.35 0.27"
             width="256" height="256"/>
    <texture name="tex_asphalt" type="2d" builtin="flat" rgb1="0.18 0.18 0.19" width="16" height="16"
             mark="random" random="0.2" markrgb="0.25 0.25 0.26"/>
    <material name="ground" texture="tex_ground" texrepeat="200 200" reflectance="0"/>
    <material name="asphalt" texture="tex_asphalt" texrepeat="60 4" rgba="0.2 0.2 0.21 1"/>
    <material name="lane_paint" rgba="0.95 0.95 0.9 1" emission="0.2"/>
    <material name="median" rgba="0.62 0.62 0.6 1"/>
    <material name="sidewalk" rgba="0.58 0.57 0.55 1"/>
    <material name="building_concrete" rgba="0.66 0.63 0.58 1"/>
    <material name="building_glass" rgba="0.35 0.45 0.55 1" reflectance="0.3" specular="0.8"/>
    <material name="building_brick" rgba="0.55 0.32 0.25 1"/>
  </asset>
</mujoco>
