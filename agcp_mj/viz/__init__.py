"""Episodes in the rerun viewer (``agcp view``): ``record_episode`` writes a live episode to an ``.rrd``."""

from agcp_mj.viz.recorder import EpisodeRecorder, ViewCfg, record_episode

__all__ = ["EpisodeRecorder", "ViewCfg", "record_episode"]
