"""Scenes: MJCF composition, lanes, vehicle and quadrotor controllers, and the stepped ``World``."""

from agcp_mj.scene.scenefile import SceneError, SceneInfo, read_scene
from agcp_mj.scene.world import Agent, SimulationError, World

__all__ = ["Agent", "SceneError", "SceneInfo", "SimulationError", "World", "read_scene"]
