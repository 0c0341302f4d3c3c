"""agcp-mj: a MuJoCo testbed for air-ground cooperative perception."""

from agcp_mj.config import WorldCfg
from agcp_mj.scene import Agent, SceneError, SimulationError, World, read_scene

__version__ = "0.1.0"
__all__ = ["Agent", "SceneError", "SimulationError", "World", "WorldCfg", "__version__", "read_scene"]
