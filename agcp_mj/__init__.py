"""agcp-mj: a MuJoCo testbed for air-ground cooperative perception."""

from agcp_mj.scene import Agent, SceneError, SimulationError, World, read_scene
from agcp_mj.scene.config import WorldCfg

__version__ = "0.1.0"
__all__ = ["Agent", "SceneError", "SimulationError", "World", "WorldCfg", "__version__", "read_scene"]
