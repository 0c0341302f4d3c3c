"""Traces: live episodes with the perception outcome of every partner subset precomputed (DESIGN.md, trace
mode). A trace is a cache of live results: radio and compute are evaluated online from its geometry.

Format (version ``TRACE_VERSION``; version 1, without delays and pose errors, is read as delay 0 and exact
poses; versions 1 and 2, without ``merge``, as feature fusion), one compressed ``.npz`` per episode, N slots,
A agents (agent 0 the ego, agents 1..C the candidates, C = A - 1), T operating points of tau, D_g confidence features:

- ``version`` int; ``fusion`` str (``attention`` / ``max``); ``merge`` str (``features`` / ``boxes``: how
  the ego combined the messages, ``EnvCfg.merge``); ``seed`` int (the world's); ``slot_s`` float;
  ``model_sha256`` str (the detector it was made with: ``agcp_mj.perception.runtime.weights_sha256``).
- ``agent_names`` str [A], ``agent_types`` int8 [A] (``agcp_mj.comm.TYPE_*``).
- ``taus`` float64 [T] and ``mask_ratios`` float64 [T]: tau of each operating point and the held-out mask
  ratio it was chosen for.
- ``pos`` float32 [N, A, 3] (LiDAR site = antenna position, world frame), ``yaw_roll`` float32 [N, A, 2]
  (rad), ``speed`` float32 [N, A] (m/s).
- ``cav_state`` int8 [N, C]: CAV-CAV link state to the ego from the scene geometry (LoS 0, NLoSv 1,
  NLoS 2; 0 for non-CAV candidates).
- ``conf_feat`` float32 [N, C, D_g]: summary of each candidate's confidence map (``CONF_FEATURES``);
  ``conf_peak`` float32 [N, C]: max C_k (C6); ``novelty`` float32 [N, C, D_n]: what each candidate detects
  that the ego does not (``agcp_mj.perception.novelty``; NaN in traces of versions 1-3, which lack it).
- ``payload_bits`` float64 [N, T, C]: what each candidate would send at each tau.
- ``delays_s`` float64 [D]: the delivery delays of ``ap`` (ascending, the first 0; ``agcp_mj.env.delivery``).
- ``ap`` float32 [N, T, D, 2^C]: AP@0.5 of the ego's detections fused with subset s (bit i-1 of s set =
  candidate i included) at each tau, against the slot's cooperative ground truth where its vehicles are
  each delay after the scans; ``num_gt`` int32 [N].
- ``pose_error`` float64 [2]: the standard deviations (m, deg) of the partners' pose errors it was recorded
  with (``EnvCfg.pose_error_m``, ``pose_error_deg``).
- ``flops_light`` float64 (ego, no head), ``flops_send`` float64 [A] (encode + head + mask, by agent),
  ``fusion_flops`` float64 [A] (Phi_fusion(k) for k = 1..A inputs).
- ``p_tx_dbm`` float64 [C], ``pool_hz`` float64 [3], ``tflops`` float64 [C], ``ego_tflops`` float64: the
  radio and compute parameters of the live run that recorded it (for an exact replay).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from agcp_mj.paths import episode_files, read_npz
from agcp_mj.perception.novelty import NOVELTY_FEATURES
from agcp_mj.perception.operating_points import OperatingPoints, operating_point

TRACE_VERSION = 4
CONF_FEATURES = ("max", "mean", "std", "frac>0.05", "frac>0.1", "frac>0.2", "frac>0.3", "frac>0.5")
"""The D_g = 8 entries of a candidate's confidence summary g_i."""
CONF_LEVELS = (0.05, 0.1, 0.2, 0.3, 0.5)

# field: (dtype kind, shape in symbols); N slots, A agents, C candidates, T taus, S = 2^C subsets, G = D_g,
# D delivery delays
FIELDS = {
    "version": ("i", ()),
    "fusion": ("U", ()),
    "merge": ("U", ()),
    "seed": ("i", ()),
    "slot_s": ("f", ()),
    "model_sha256": ("U", ()),
    "agent_names": ("U", ("A",)),
    "agent_types": ("i", ("A",)),
    "taus": ("f", ("T",)),
    "mask_ratios": ("f", ("T",)),
    "pos": ("f", ("N", "A", 3)),
    "yaw_roll": ("f", ("N", "A", 2)),
    "speed": ("f", ("N", "A")),
    "cav_state": ("i", ("N", "C")),
    "conf_feat": ("f", ("N", "C", "G")),
    "conf_peak": ("f", ("N", "C")),
    "novelty": ("f", ("N", "C", "Q")),
    "payload_bits": ("f", ("N", "T", "C")),
    "delays_s": ("f", ("D",)),
    "ap": ("f", ("N", "T", "D", "S")),
    "pose_error": ("f", (2,)),
    "num_gt": ("i", ("N",)),
    "flops_light": ("f", ()),
    "flops_send": ("f", ("A",)),
    "fusion_flops": ("f", ("A",)),
    "p_tx_dbm": ("f", ("C",)),
    "pool_hz": ("f", (3,)),
    "tflops": ("f", ("C",)),
    "ego_tflops": ("f", ()),
}


class TraceError(ValueError):
    """A trace file that this version cannot replay."""


def confidence_features(conf: torch.Tensor) -> torch.Tensor:
    """g_i [..., D_g] of confidence maps [..., H, W] (``CONF_FEATURES``)."""
    flat = conf.flatten(-2).float()
    levels = [(flat > t).float().mean(-1) for t in CONF_LEVELS]
    return torch.stack([flat.amax(-1), flat.mean(-1), flat.std(-1), *levels], dim=-1)


def validate(data: dict[str, np.ndarray], source: str = "trace") -> None:
    """Raises ``TraceError`` naming the problem: wrong version, missing fields, inconsistent shapes, values
    out of range."""
    if "version" not in data:
        raise TraceError(f"{source}: no 'version' field; not an agcp-mj trace")
    if int(data["version"]) != TRACE_VERSION:
        raise TraceError(f"{source}: trace version {int(data['version'])}, this agcp-mj reads {TRACE_VERSION}")
    missing = [k for k in FIELDS if k not in data]
    if missing:
        raise TraceError(f"{source}: missing fields {missing}")
    A = len(data["agent_names"])
    sizes = {"N": data["pos"].shape[0], "A": A, "C": A - 1, "T": len(data["taus"]), "S": 2 ** (A - 1)}
    sizes["D"] = len(data["delays_s"])
    sizes["G"] = len(CONF_FEATURES)
    sizes["Q"] = len(NOVELTY_FEATURES)
    for name, (kind, shape) in FIELDS.items():
        arr = np.asarray(data[name])
        want = tuple(sizes[s] if isinstance(s, str) else s for s in shape)
        if arr.shape != want:
            raise TraceError(f"{source}: field '{name}' has shape {arr.shape}, expected {want} ({shape})")
        if (kind in "if" and arr.dtype.kind not in "iuf") or (kind == "U" and arr.dtype.kind != "U"):
            raise TraceError(f"{source}: field '{name}' has dtype {arr.dtype}")
    if sizes["N"] < 1:
        raise TraceError(f"{source}: no slots")
    ap = np.asarray(data["ap"])
    if not np.all(np.isfinite(ap)) or ap.min() < 0 or ap.max() > 1:
        raise TraceError(f"{source}: 'ap' values outside [0, 1]")
    delays = np.asarray(data["delays_s"])
    if delays[0] != 0.0 or np.any(np.diff(delays) <= 0):
        raise TraceError(f"{source}: 'delays_s' {delays.tolist()} must ascend from 0")
    if np.asarray(data["payload_bits"]).min() < 0:
        raise TraceError(f"{source}: negative 'payload_bits'")
    if int(data["agent_types"][0]) != 0:
        raise TraceError(f"{source}: agent 0 (the ego) must be a CAV")


def upgrade(data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The fields that make a trace of an earlier version one of this version: version 1 (AP at delay 0
    only, exact poses), 2 (no ``merge``: feature fusion, the only one then) and 3 (no ``novelty``: NaN,
    which ``EnvCfg.observe_novelty`` refuses)."""
    version = int(data["version"])
    shape = np.asarray(data["conf_peak"]).shape
    out: dict[str, np.ndarray] = {
        "version": np.array(TRACE_VERSION),
        "novelty": np.full((*shape, len(NOVELTY_FEATURES)), np.nan, dtype=np.float32),
    }
    if version <= 2:
        out["merge"] = np.array("features")
    if version == 1:
        out |= {"delays_s": np.zeros(1), "ap": np.asarray(data["ap"])[:, :, None, :], "pose_error": np.zeros(2)}
    return out


def save_trace(path: str | Path, data: dict[str, np.ndarray]) -> Path:
    """Validates and writes one episode (atomically: a temporary file renamed when complete)."""
    path = Path(path)
    validate(data, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **{k: np.asarray(data[k]) for k in FIELDS})
    os.replace(tmp, path)
    return path


def load_trace(path: str | Path) -> dict[str, np.ndarray]:
    """One validated episode (a file of an earlier version upgraded: ``upgrade``)."""
    data = read_npz(path, "a trace", TraceError)
    if "version" in data and int(data["version"]) in (1, 2, 3) and "ap" in data:
        data.update(upgrade(data))
    validate(data, str(path))
    return data


def trace_paths(folder: str | Path) -> list[Path]:
    paths = episode_files(folder)
    if not paths:
        raise FileNotFoundError(f"no trace episodes (episode_*.npz) in {folder}")
    return paths


@dataclass
class TraceSet:
    """Episodes stacked as tensors [E, ...] on one device, for the batched replay."""

    fusion: str
    merge: str  # EnvCfg.merge it was recorded with
    agent_types: torch.Tensor  # [A] long
    taus: torch.Tensor  # [T]
    mask_ratios: torch.Tensor  # [T]
    pos: torch.Tensor  # [E, N, A, 3]
    yaw_roll: torch.Tensor  # [E, N, A, 2]
    speed: torch.Tensor  # [E, N, A]
    cav_state: torch.Tensor  # [E, N, C] long
    conf_feat: torch.Tensor  # [E, N, C, G]
    conf_peak: torch.Tensor  # [E, N, C]
    novelty: torch.Tensor  # [E, N, C, Q] (NaN: recorded without it)
    payload_bits: torch.Tensor  # [E, N, T, C]
    delays_s: torch.Tensor  # [D]
    pose_error: tuple[float, float]  # (m, deg) it was recorded with
    ap: torch.Tensor  # [E, N, T, D, S]
    flops_light: torch.Tensor  # [E]
    flops_send: torch.Tensor  # [E, A]
    fusion_flops: torch.Tensor  # [E, A]
    p_tx_dbm: torch.Tensor  # [E, C]
    pool_hz: torch.Tensor  # [E, 3]
    tflops: torch.Tensor  # [E, C]
    ego_tflops: torch.Tensor  # [E]
    seeds: list[int]

    @property
    def num_episodes(self) -> int:
        return self.pos.shape[0]

    @property
    def num_slots(self) -> int:
        return self.pos.shape[1]

    @property
    def num_candidates(self) -> int:
        return self.pos.shape[2] - 1

    def tau_index(self, mask_ratio: float) -> int:
        """The operating point recorded for ``mask_ratio``; ``ValueError`` listing those recorded."""
        return self.points.index(mask_ratio)

    @property
    def points(self) -> OperatingPoints:
        """The operating points the traces were recorded at."""
        return OperatingPoints(tuple(self.mask_ratios.tolist()), tuple(self.taus.tolist()))


def load_trace_set(paths: list[Path] | str | Path, device: str | torch.device = "cpu") -> TraceSet:
    """Loads and stacks episodes (all of one fusion, agent layout, operating points and length)."""
    if isinstance(paths, str | Path):
        paths = trace_paths(paths)
    eps = [load_trace(p) for p in paths]
    first = eps[0]
    for p, e in zip(paths, eps, strict=True):
        for key in ("fusion", "merge", "agent_types", "taus", "mask_ratios", "delays_s", "pose_error"):
            if not np.array_equal(e[key], first[key]):
                raise TraceError(f"{p}: '{key}' differs from {paths[0]}'s; a trace set must share it")
        if e["pos"].shape != first["pos"].shape:
            raise TraceError(f"{p}: {e['pos'].shape[0]} slots of {e['pos'].shape[1]} agents, {paths[0]} has "
                             f"{first['pos'].shape[:2]}")  # fmt: skip

    def stack(key: str, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.stack([e[key] for e in eps]), dtype=dtype, device=device)

    f64, f32 = torch.float64, torch.float32
    return TraceSet(
        fusion=str(first["fusion"]),
        merge=str(first["merge"]),
        agent_types=torch.as_tensor(first["agent_types"], dtype=torch.long, device=device),
        taus=torch.as_tensor(first["taus"], dtype=f64, device=device),
        mask_ratios=torch.as_tensor(first["mask_ratios"], dtype=f64),
        delays_s=torch.as_tensor(first["delays_s"], dtype=f64, device=device),
        pose_error=(float(first["pose_error"][0]), float(first["pose_error"][1])),
        pos=stack("pos", f64),
        yaw_roll=stack("yaw_roll", f32),
        speed=stack("speed", f32),
        cav_state=stack("cav_state", torch.long),
        conf_feat=stack("conf_feat", f32),
        conf_peak=stack("conf_peak", f32),
        novelty=stack("novelty", f32),
        payload_bits=stack("payload_bits", f64),
        ap=stack("ap", f32),
        flops_light=stack("flops_light", f64),
        flops_send=stack("flops_send", f64),
        fusion_flops=stack("fusion_flops", f64),
        p_tx_dbm=stack("p_tx_dbm", f64),
        pool_hz=stack("pool_hz", f64),
        tflops=stack("tflops", f64),
        ego_tflops=stack("ego_tflops", f64),
        seeds=[int(e["seed"]) for e in eps],
    )


PER_TAU = {name: shape.index("T") for name, (_, shape) in FIELDS.items() if "T" in shape}
"""Fields with an operating-point axis: {field: that axis}."""
MODEL_OUTPUTS = ("conf_feat", "conf_peak", "novelty")
"""tau-independent fields computed by the perception model: equal up to the rounding of the device."""


def merge_traces(first: dict[str, np.ndarray], second: dict[str, np.ndarray], conf_atol: float = 1e-3) -> dict:
    """One episode recorded twice at different operating points of tau (the same world seed and slots, the
    same model) as one trace with the union of the operating points, ordered by mask ratio. Every
    tau-independent field must agree (exactly; the confidence summaries within ``conf_atol``, as recordings
    on two devices round differently; the first trace's are kept), else ``TraceError`` names the field."""
    validate(first, "first trace")
    validate(second, "second trace")
    for key in FIELDS:
        if key in PER_TAU:
            continue
        a, b = np.asarray(first[key]), np.asarray(second[key])
        same = a.shape == b.shape and (
            np.allclose(a, b, rtol=0.0, atol=conf_atol, equal_nan=True)
            if key in MODEL_OUTPUTS
            else np.array_equal(a, b)
        )
        if not same:
            raise TraceError(f"'{key}' differs between the traces: not one episode of one model recorded twice")
    overlap = [r for r in second["mask_ratios"].tolist() if operating_point(first["mask_ratios"], r) is not None]
    if overlap:
        raise TraceError(f"both traces record mask ratios {sorted(overlap)}")
    order = np.argsort(np.concatenate([first["mask_ratios"], second["mask_ratios"]]), kind="stable")
    merged = dict(first)
    for key, axis in PER_TAU.items():
        merged[key] = np.take(np.concatenate([first[key], second[key]], axis=axis), order, axis=axis)
    validate(merged, "merged trace")
    return merged


def synthetic_trace(seed: int = 0, slots: int = 12, candidates: int = 3, taus: int = 2) -> dict[str, np.ndarray]:
    """A valid trace with random contents and plausible geometry (candidates spread along a road, UAVs 30 m
    up): for format and replay-mechanics tests and throughput benchmarks, never for results."""
    rng = np.random.default_rng(seed)
    A, N, T, S = candidates + 1, slots, taus, 2**candidates
    types = np.array([0] + [(0, 2, 1)[i % 3] for i in range(candidates)], dtype=np.int8)
    base = np.array(
        [[0.0, 0.0, 2.0]] + [[20.0 * (i + 1), 3.0 * i, 2.0 + 30.0 * (types[i + 1] == 2)] for i in range(candidates)]
    )
    pos = base[None] + np.arange(N)[:, None, None] * np.array([4.0, 0.0, 0.0]) + rng.normal(0, 0.5, (N, A, 3))
    data = {
        "version": np.array(TRACE_VERSION),
        "fusion": np.array("attention"),
        "merge": np.array("features"),
        "seed": np.array(seed),
        "slot_s": np.array(0.2),
        "model_sha256": np.array("synthetic"),
        "agent_names": np.array([f"agent{i}" for i in range(A)]),
        "agent_types": types,
        "taus": np.linspace(0.01, 0.06, T),
        "mask_ratios": np.array([0.78, 0.98][:T] if T <= 2 else np.linspace(0.0, 0.98, T)),
        "pos": pos.astype(np.float32),
        "yaw_roll": rng.uniform(-0.1, 0.1, (N, A, 2)).astype(np.float32),
        "speed": rng.uniform(15, 25, (N, A)).astype(np.float32),
        "cav_state": rng.integers(0, 3, (N, candidates)).astype(np.int8),
        "conf_feat": rng.uniform(0, 1, (N, candidates, len(CONF_FEATURES))).astype(np.float32),
        "conf_peak": rng.uniform(0.05, 0.9, (N, candidates)).astype(np.float32),
        "payload_bits": rng.uniform(1e5, 5e6, (N, T, candidates)),
        "delays_s": np.array([0.0, 0.1, 0.3]),
        "ap": np.sort(rng.uniform(0.2, 1.0, (N, T, 3, S)), axis=2)[:, :, ::-1].astype(np.float32),
        "pose_error": np.zeros(2),
        "num_gt": rng.integers(1, 20, N).astype(np.int32),
        "flops_light": np.array(1e9),
        "flops_send": np.full(A, 3.6e9),
        "fusion_flops": 5e9 + 6e8 * np.arange(A),
        "p_tx_dbm": np.full(candidates, 20.0),
        "pool_hz": np.array([60e6, 100e6, 60e6]),
        "tflops": np.full(candidates, 10.0),
        "ego_tflops": np.array(10.0),
    }
    # drawn last: no other field depends on it; the unmatched confident boxes (/ 10) are often none
    novelty = rng.uniform(0, 1, (N, candidates, len(NOVELTY_FEATURES)))
    novelty[..., 0] = rng.integers(0, 3, (N, candidates)) / 10
    data["novelty"] = novelty.astype(np.float32)
    return data
