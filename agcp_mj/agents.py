"""The agent types that cooperate with the ego: one registry, and the per-type settings keyed by it.

Every setting that differs by agent type (transmit power, bandwidth pool, computing capability, scan
pattern, the height band of the detector's encoder) is a ``PerAgent`` field of the config that owns it, with
one value per registered type. A type's *code* is its index in ``AGENT_TYPES``: the order of the paper's
one-hot o_i = (CAV, RSU, UAV), of ``agent_types`` in recorded datasets and traces, and of the per-type draws
of the episode parameters.

Adding an agent type: add its ``AgentType`` here and a field to ``PerAgent`` (the config defaults follow
from the ``AgentType``), then give it a body and a controller in ``agcp_mj/scene`` (docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class AgentType:
    """One kind of cooperating agent and its defaults (the paper's Table I where it gives them)."""

    name: str
    """Short name, as written in scene files (``agent:<type>:<k>``) and on the command line."""
    label: str
    """Name in tables and plots."""
    static: bool
    """Mounted in the scene (``mount:<type>:<k>`` sites) rather than driven or flown."""
    p_tx_dbm: tuple[float, float]
    """Transmit power range [dBm]."""
    bandwidth_mhz: tuple[float, float]
    """Range of the bandwidth pool shared by the transmitting agents of this type [MHz]."""
    tflops: tuple[float, float]
    """Computing capability range [TFLOPS]."""
    lidar_pattern: str
    """Scan pattern of its LiDAR (a preset of ``agcp_mj.lidar.patterns.PATTERNS``)."""
    z_range_m: tuple[float, float]
    """Height band of the detector's encoder for this type, in the agent's level frame (sensor heights)."""
    colour: tuple[int, int, int]
    """Colour in the rerun viewer."""


AGENT_TYPES: tuple[AgentType, ...] = (
    AgentType(
        name="cav",
        label="CAV",
        static=False,
        p_tx_dbm=(18.0, 23.0),
        bandwidth_mhz=(40.0, 100.0),
        tflops=(6.0, 15.0),
        lidar_pattern="vlp32",
        z_range_m=(-3.0, 1.0),  # a roof LiDAR at ~1.6 m; vehicles at most ~4 m tall
        colour=(40, 110, 255),
    ),
    AgentType(
        name="rsu",
        label="RSU",
        static=True,
        p_tx_dbm=(28.0, 33.0),
        bandwidth_mhz=(80.0, 160.0),
        tflops=(30.0, 80.0),
        lidar_pattern="vlp32",
        z_range_m=(-9.0, 1.0),  # a pole at 5-8 m
        colour=(230, 40, 40),
    ),
    AgentType(
        name="uav",
        label="UAV",
        static=False,
        p_tx_dbm=(23.0, 28.0),
        bandwidth_mhz=(40.0, 80.0),
        tflops=(6.0, 12.0),
        lidar_pattern="uav_down32",  # its site's z axis points down
        z_range_m=(-90.0, -20.0),  # 30-80 m above the road
        colour=(255, 150, 0),
    ),
)
"""The registered types; a type's code is its index."""

AGENT_NAMES: tuple[str, ...] = tuple(t.name for t in AGENT_TYPES)
TYPE_CAV, TYPE_RSU, TYPE_UAV = (AGENT_NAMES.index(n) for n in ("cav", "rsu", "uav"))


def agent_type(name: str) -> AgentType:
    """The registered type called ``name``; ``ValueError`` naming the known ones otherwise."""
    for t in AGENT_TYPES:
        if t.name == name:
            return t
    raise ValueError(f"unknown agent type {name!r}; known: {', '.join(AGENT_NAMES)}")


def type_code(name: str) -> int:
    """The code (index in ``AGENT_TYPES``) of the type called ``name``."""
    return AGENT_TYPES.index(agent_type(name))


@dataclass(frozen=True, kw_only=True)
class PerAgent(Generic[T]):
    """One value per agent type, in code order (on the command line ``--<setting>.cav`` etc.)."""

    cav: T
    rsu: T
    uav: T

    def __getitem__(self, name: str) -> T:
        agent_type(name)
        return getattr(self, name)

    def items(self) -> Iterator[tuple[str, T]]:
        """(type name, value) in code order."""
        return ((f.name, getattr(self, f.name)) for f in fields(self))


def per_agent(attribute: str) -> PerAgent:
    """A ``PerAgent`` of every type's default ``attribute`` (for a config field's ``default_factory``)."""
    return PerAgent(**{t.name: getattr(t, attribute) for t in AGENT_TYPES})
