"""Episodes in the rerun viewer (``agcp view``): ``record_episode`` writes a live episode to an ``.rrd``."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.viz.config": ("ViewCfg",),
        "agcp_mj.viz.recorder": (
            "EpisodeRecorder",
            "record_episode",
        ),
    },
)
