"""The AGCP decision environment (paper Sec. II-D, III-A): the slot model (availability, latency, reward),
live and trace slot sources, the two-level decision core, a gymnasium Env, an rsl-rl VecEnv, traces and
the non-learning policies. See docs/env.md."""

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.core import DecisionCore
from agcp_mj.env.gym_env import AgcpEnv
from agcp_mj.env.policies import POLICIES, FixedRulePolicy
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.trace import TRACE_VERSION, TraceError, TraceSet, load_trace, load_trace_set, save_trace
from agcp_mj.env.vec_env import AgcpVecEnv

__all__ = [
    "POLICIES",
    "TRACE_VERSION",
    "AgcpEnv",
    "AgcpVecEnv",
    "DecisionCore",
    "EnvCfg",
    "FixedRulePolicy",
    "TraceError",
    "TraceSet",
    "TraceSource",
    "load_trace",
    "load_trace_set",
    "save_trace",
]
