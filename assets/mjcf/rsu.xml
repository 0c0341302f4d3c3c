<!--
  Roadside unit: a static pole (default 6.5 m; the builder sets 5-8 m from config), a mast arm that
  reaches over the road, a ground cabinet with the edge computer and radio, and a LiDAR site at the arm's
  end. Body frame: origin at the foot of the pole, x along the arm (towards the road), z up.
  Static structure: geom group 0, contype 1 / conaffinity 0 (like buildings).
-->
<mujoco model="rsu">
  <asset>
    <material name="rsu_metal" rgba="0.55 0.57 0.6 1" specular="0.5"/>
    <material name="sensor" rgba="0.1 0.1 0.1 1"/>
  </asset>
  <default>
    <default class="rsu">
      <geom group="0" contype="1" conaffinity="0" material="rsu_metal"/>
    </default>
  </default>
  <worldbody>
    <body name="rsu" childclass="rsu">
      <geom name="pole" type="cylinder" size="0.14 3.25" pos="0 0 3.25"/>
      <geom name="arm" type="box" size="1.0 0.06 0.06" pos="1.0 0 6.35"/>
      <geom name="cabinet" type="box" size="0.35 0.3 0.7" pos="-0.6 0 0.7"/>
      <geom name="lidar_housing" type="cylinder" size="0.09 0.06" pos="1.9 0 6.23" material="sensor"/>
      <site name="lidar" pos="1.9 0 6.15" size="0.05" group="4"/>
    </body>
  </worldbody>
</mujoco>
