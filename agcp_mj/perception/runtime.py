"""The detector at run time: devices, checkpoints and a loaded detector that carries its operating points.

A perception checkpoint is a ``torch.save`` of plain data (tensors, numbers, strings, lists and dicts): its
configs are stored as ``agcp_mj.plain.to_plain`` dicts, so it loads with ``weights_only=True`` and can run no
code. Its keys: ``kind`` (``CHECKPOINT_KIND``), ``version``, ``model`` (the state dict), ``model_cfg``,
``train_cfg``, ``metrics`` and, for a trained run, ``optimizer``, ``generator``, ``step``, ``train_s``; an
exported model adds ``evaluation`` (the held-out evaluation with its tau for each mask ratio). A checkpoint
of the first format (configs pickled as classes) is read safely too: its classes are rebuilt from their
fields, never imported.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import torch

from agcp_mj import checkpoints
from agcp_mj.checkpoints import CheckpointError
from agcp_mj.perception.config import PerceptionCfg
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.operating_points import OperatingPoints
from agcp_mj.plain import from_plain, to_plain

CHECKPOINT_KIND = "agcp-perception"
CHECKPOINT_VERSION = 2


def resolve_device(device: str | torch.device) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; a CUDA request without CUDA raises."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {str(device)!r}: CUDA is not available on this machine")
    return dev


def device_name(device: torch.device) -> str:
    """The GPU's name for a CUDA device, ``cpu`` otherwise (recorded with metrics and evaluations)."""
    return torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"


def save_checkpoint(path: Path, backup: bool = False, **state: object) -> None:
    """Writes a perception checkpoint atomically (``agcp_mj.checkpoints``; with ``backup`` the file it
    replaces is kept); config dataclasses among ``state`` are stored as plain data."""
    checkpoints.save_checkpoint(path, CHECKPOINT_KIND, CHECKPOINT_VERSION, backup=backup, **state)


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """A perception checkpoint's contents, ``model_cfg`` as a ``PerceptionCfg`` (the rest plain data);
    ``CheckpointError`` naming the file if it is missing, unreadable or not a perception checkpoint."""
    path = Path(path)
    try:
        ckpt = checkpoints.read_checkpoint(path, CHECKPOINT_KIND, (CHECKPOINT_VERSION,), map_location)
    except CheckpointError:
        ckpt = _read_first_format(path, map_location)
        if ckpt is None:
            raise
    if "model" not in ckpt or "model_cfg" not in ckpt:
        raise CheckpointError(f"{path}: not a perception checkpoint (no model and model_cfg)")
    try:
        ckpt["model_cfg"] = from_plain(PerceptionCfg, ckpt["model_cfg"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: its model config does not load ({exc})") from None
    return ckpt


class _Fields:
    """Stand-in for a class pickled in a first-format checkpoint: keeps its constructor arguments and
    fields, runs nothing."""

    def __init__(self, *args: object) -> None:
        self.args = args


_FIRST_FORMAT_CLASSES = (
    "agcp_mj.config.BevGridCfg",
    "agcp_mj.perception.model.PerceptionCfg",
    "agcp_mj.perception.training.PerceptionTrainCfg",
    "pathlib.PosixPath",
    "pathlib.WindowsPath",
)


def _read_first_format(path: Path, map_location: str | torch.device) -> dict | None:
    """A version-1 checkpoint (configs pickled as classes) read with ``weights_only=True``, its configs as
    plain data (None if ``path`` is not one); the model config of one written before
    ``PerceptionCfg.heights`` existed gets ``sensor``."""
    stand_ins = [(type(name.rsplit(".", 1)[1], (_Fields,), {}), name) for name in _FIRST_FORMAT_CLASSES]
    try:
        with torch.serialization.safe_globals(stand_ins):
            ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except checkpoints.READ_ERRORS:
        return None
    if not isinstance(ckpt, dict) or ckpt.get("version") != 1 or "model_cfg" not in ckpt:
        return None
    ckpt = {k: _fields_to_plain(v) for k, v in ckpt.items()}
    ckpt["model_cfg"].setdefault("heights", "sensor")
    if isinstance(ckpt.get("train_cfg"), dict):
        ckpt["train_cfg"]["model"].setdefault("heights", "sensor")
    return {**ckpt, "kind": CHECKPOINT_KIND, "version": CHECKPOINT_VERSION}


def _fields_to_plain(value: object) -> object:
    if isinstance(value, _Fields):
        if type(value).__name__.endswith("Path"):
            return str(Path(*value.args))
        return {k: _fields_to_plain(v) for k, v in vars(value).items() if k != "args"}
    if isinstance(value, dict):
        return {k: _fields_to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_fields_to_plain(v) for v in value)
    return value


@dataclass(frozen=True)
class Detector:
    """A loaded detector: the model (in eval mode), its operating points and where it came from."""

    model: CoopDetector
    points: OperatingPoints
    """Tau per mask ratio, from the checkpoint's evaluation (none for an unevaluated training run)."""
    path: Path
    evaluation: dict | None

    @property
    def cfg(self) -> PerceptionCfg:
        return self.model.cfg


def detector_from_checkpoint(ckpt: dict, path: str | Path, device: str | torch.device = "cpu") -> Detector:
    """``load_detector`` of a checkpoint already read by ``read_checkpoint``."""
    model = CoopDetector(ckpt["model_cfg"])
    try:
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ckpt["model"].items()})
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: its weights do not fit its model config ({exc})") from None
    evaluation = ckpt.get("evaluation")
    return Detector(model.to(device).eval(), OperatingPoints.from_evaluation(evaluation), Path(path), evaluation)


def load_detector(path: str | Path, device: str | torch.device = "cpu") -> Detector:
    """The detector of a checkpoint (``model.pt``, ``last.pt`` or a shipped ``assets/models`` file)."""
    return detector_from_checkpoint(read_checkpoint(path), path, device)


def weights_sha256(path: str | Path) -> str:
    """SHA-256 of a checkpoint's model config and weights (names, dtypes, shapes, bytes): what traces record
    as the detector they were made with; unchanged when only the file's format or other contents change."""
    return checkpoint_sha256(read_checkpoint(path))


UNHASHED_DEFAULTS = {"yaw": "direction"}
"""``PerceptionCfg`` fields added after checkpoints had been fingerprinted, with their defaults: hashed only at
another value, so an older checkpoint keeps the fingerprint its traces recorded."""


def checkpoint_sha256(ckpt: dict) -> str:
    """``weights_sha256`` of a checkpoint already read by ``read_checkpoint``."""
    cfg = to_plain(ckpt["model_cfg"])
    cfg = {k: v for k, v in cfg.items() if UNHASHED_DEFAULTS.get(k, object()) != v}
    h = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode())
    for name in sorted(ckpt["model"]):
        tensor = ckpt["model"][name].contiguous()
        h.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)}".encode())
        h.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def checkpoint_points(path: str | Path) -> OperatingPoints:
    """The operating points of a checkpoint, without building its model."""
    return OperatingPoints.from_evaluation(read_checkpoint(path).get("evaluation"))


def load_model(path: str | Path, device: str | torch.device = "cpu") -> CoopDetector:
    """The model of ``load_detector``."""
    return load_detector(path, device).model


def export_model(src: str | Path, dst: str | Path, **extra: object) -> Path:
    """Writes the weights of checkpoint ``src`` in float16 with its configs and metrics (the shipped form)
    and ``extra`` (e.g. ``evaluation``)."""
    ckpt = read_checkpoint(src)
    small = {k: v.half() if v.is_floating_point() else v for k, v in ckpt["model"].items()}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(
        dst,
        model=small,
        model_cfg=ckpt["model_cfg"],
        train_cfg=ckpt.get("train_cfg"),
        metrics=ckpt.get("metrics"),
        **extra,
    )
    return dst
