"""Scenes: MJCF composition, lanes, vehicle and quadrotor controllers, and the stepped ``World``."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.scene.scenefile": (
            "SceneError",
            "SceneInfo",
            "read_scene",
        ),
        "agcp_mj.scene.world": (
            "Agent",
            "SimulationError",
            "World",
        ),
    },
)
