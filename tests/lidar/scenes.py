"""Random and small MJCF scenes for the LiDAR tests."""

from __future__ import annotations

import numpy as np

from tests.scene.factory import fmt

# An irregular convex hexahedron (a wedge-like box): explicit faces, so mj_ray and Warp see the same triangles.
MESH_VERTS = np.array(
    [
        [-1.0, -0.7, -0.5],
        [1.2, -0.8, -0.5],
        [1.0, 0.9, -0.5],
        [-0.9, 0.7, -0.5],
        [-0.6, -0.4, 0.6],
        [0.7, -0.5, 0.8],
        [0.6, 0.5, 0.7],
        [-0.5, 0.4, 0.5],
    ]
)
MESH_FACES = np.array(
    [
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 0, 4],
        [3, 4, 7],
    ]
)
TYPES = ("sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh")


def random_scene(rng: np.random.Generator, per_type: int = 6, extent_m: float = 30.0) -> str:
    """A ground plane and ``per_type`` randomly posed, sized and coloured geoms of every supported type,
    plus hidden geoms (group 3 and alpha 0) that sensors must not see."""
    geoms = ['<geom name="ground" type="plane" size="0 0 1" rgba="0.3 0.3 0.3 1"/>']
    k = 0
    for t in TYPES:
        for _ in range(per_type):
            pos = rng.uniform([-extent_m, -extent_m, 0.2], [extent_m, extent_m, 6.0])
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            size = rng.uniform(0.3, 2.5, size=3)
            extra = 'type="mesh" mesh="hexa" ' if t == "mesh" else f'type="{t}" size="{fmt(size)}" '
            if t == "mesh":
                extra = 'type="mesh" mesh="hexa" '
            geoms.append(
                f'<geom name="g{k}" {extra}pos="{fmt(pos)}" quat="{fmt(quat)}" rgba="{fmt(rng.uniform(0, 1, 3))} 1"/>'
            )
            k += 1
    geoms.append('<geom name="hidden_group" type="box" size="3 3 3" pos="0 0 3" group="3"/>')
    geoms.append('<geom name="hidden_alpha" type="sphere" size="2" pos="10 10 3" rgba="1 1 1 0"/>')
    return f"""<mujoco>
  <asset><mesh name="hexa" vertex="{fmt(MESH_VERTS)}" face="{fmt(MESH_FACES)}" scale="1.5 1.5 1.5"/></asset>
  <worldbody>{"".join(geoms)}</worldbody>
</mujoco>"""


def caster_on(xml: str, patterns=("vlp32",)):
    """(model, data, caster) for an inline scene, its kinematics computed and loaded into the caster."""
    import mujoco

    from agcp_mj.lidar import LidarCaster
    from agcp_mj.lidar.config import LidarCfg

    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    caster = LidarCaster(model, LidarCfg(), list(patterns))
    caster.update_from_data([data])
    return model, data, caster
