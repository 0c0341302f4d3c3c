"""The AGCP decision environment (paper Sec. II-D, III-A): the slot model (availability, latency, reward),
live and trace slot sources, the two-level decision core, a gymnasium Env, an rsl-rl VecEnv, traces and
the non-learning policies. See docs/env.md."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.env.config": (
            "POLICIES",
            "EnvCfg",
        ),
        "agcp_mj.env.core": ("DecisionCore",),
        "agcp_mj.env.gym_env": ("AgcpEnv",),
        "agcp_mj.env.policies": ("FixedRulePolicy",),
        "agcp_mj.env.replay": ("TraceSource",),
        "agcp_mj.env.trace": (
            "TRACE_VERSION",
            "TraceError",
            "TraceSet",
            "load_trace",
            "load_trace_set",
            "save_trace",
        ),
        "agcp_mj.env.vec_env": ("AgcpVecEnv",),
    },
)
