import pytest

from agcp_mj import World, WorldCfg


@pytest.fixture(scope="session")
def default_world_100() -> World:
    """The default expressway world after one 20 s episode (100 slots), shared by read-only tests."""
    world = World.build(WorldCfg(seed=0))
    world.history = {"lateral": [], "contacts": [], "up_z": []}
    import mujoco
    import numpy as np

    m = world.model
    planes = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    for _ in range(100):
        world.step_slot()
        d = world.data
        pairs = set()
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if not (planes[g1] or planes[g2]):
                pairs.add(
                    (m.body(m.body_rootid[m.geom_bodyid[g1]]).name, m.body(m.body_rootid[m.geom_bodyid[g2]]).name)
                )
        world.history["contacts"].append(pairs)
        world.history["lateral"].append(world.lateral_errors_m())
        world.history["up_z"].append(d.xmat[world.vehicle_body, 8].copy())
    world.history = {k: (np.array(v) if k != "contacts" else v) for k, v in world.history.items()}
    return world
