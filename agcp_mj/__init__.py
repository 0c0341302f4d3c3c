"""agcp-mj: a MuJoCo testbed for air-ground cooperative perception."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.scene": (
            "Agent",
            "SceneError",
            "SimulationError",
            "World",
            "read_scene",
        ),
        "agcp_mj.scene.config": ("WorldCfg",),
    },
)

__version__ = "0.1.0"
__all__ += ["__version__"]
