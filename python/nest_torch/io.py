"""Checkpoints and batch files (twins of ``checkpoint.rs`` and ``nest_data::batch_file``).

Checkpoint format version ``"2"``: one safetensors file, every parameter under its module
path (the ``state_dict`` key), f32 little-endian; string metadata ``format_version = "2"``,
``config`` = the :class:`~nest_torch.config.NestConfig` as compact JSON, plus ``run.*`` keys.
Version ``"1"`` (before issue 29; the shipped checkpoints) is read too, its flat configuration
folded by :meth:`~nest_torch.config.NestConfig.from_v1_json`. Loading accepts f16/bf16/f64
tensors and converts them; it rejects a missing or unknown format version, an invalid configuration, non-finite tensors, and any missing, unexpected or
mis-shaped tensor (all reported together).

Batch files (``nest-batch-1``): tensors ``agents [B, N, t_h, 8]``, ``agent_mask``,
``agent_valid``, ``agent_class`` (i64), optional ``lanes``/``lane_valid``, ``future``,
``future_mask``; metadata ``sample_ids``, ``agent_ids``, ``frames`` (JSON) and ``dt``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Mapping, Optional, Union

import torch
from safetensors import safe_open
from safetensors.torch import save_file

from .batch import TENSOR_NAMES, Batch
from .config import NestConfig
from .model import NestModel

__all__ = [
    "CheckpointError",
    "FORMAT_VERSION",
    "FORMAT_VERSION_1",
    "load",
    "load_batch",
    "read_checkpoint",
    "save",
    "save_batch",
]

#: The checkpoint format version.
FORMAT_VERSION = "2"
#: The earlier format that loading still reads: the configuration in format 1's flat schema
#: (every checkpoint written before issue 29, the shipped ones included).
FORMAT_VERSION_1 = "1"
#: The batch file format.
BATCH_FORMAT = "nest-batch-1"

PathLike = Union[str, "os.PathLike[str]"]


class CheckpointError(ValueError):
    """A corrupt, incompatible or mismatched checkpoint (``ModelError::Checkpoint`` /
    ``CheckpointMismatch``)."""


def read_checkpoint(
    path: PathLike,
) -> tuple[NestConfig, dict[str, torch.Tensor], dict[str, str]]:
    """The configuration, tensors (f32) and metadata of a checkpoint file."""
    name = os.fspath(path)
    try:
        with safe_open(name, framework="pt") as f:
            meta = dict(f.metadata() or {})
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as e:  # noqa: BLE001 - safetensors raises several types
        raise CheckpointError(f"{name}: not a valid safetensors file: {e}") from e
    version = meta.get("format_version")
    if version is None:
        raise CheckpointError(f"{name}: metadata has no format_version")
    if version not in (FORMAT_VERSION, FORMAT_VERSION_1):
        raise CheckpointError(
            f"{name}: format_version {version!r}, this reads {FORMAT_VERSION!r} and "
            f"{FORMAT_VERSION_1!r}"
        )
    if "config" not in meta:
        raise CheckpointError(f"{name}: metadata has no config")
    try:
        if version == FORMAT_VERSION:
            config = NestConfig.from_json(meta["config"])
        else:
            config = NestConfig.from_v1_json(meta["config"])
    except ValueError as e:
        raise CheckpointError(f"{name}: metadata config: {e}") from e
    out: dict[str, torch.Tensor] = {}
    for key, t in tensors.items():
        if t.dtype not in (torch.float32, torch.float64, torch.float16, torch.bfloat16):
            raise CheckpointError(f"{name}: {key}: unsupported dtype {t.dtype}")
        if not torch.isfinite(t).all():
            i = int((~torch.isfinite(t)).reshape(-1).nonzero()[0])
            raise CheckpointError(
                f"{name}: tensor {key} {list(t.shape)}: element {i} is "
                f"{t.reshape(-1)[i].item()} (non-finite weights)"
            )
        out[key] = t
    return config, out, meta


def load(path: PathLike, eval_seed: int = 0) -> NestModel:
    """A :class:`NestModel` from a checkpoint: configuration from the metadata, every tensor
    loaded strictly (``load_state_dict(strict=True)`` after a full name/shape check).
    The model is returned in ``eval()`` mode; its metadata is kept in ``model.metadata``."""
    config, tensors, meta = read_checkpoint(path)
    model = NestModel(config, eval_seed=eval_seed)
    own = model.state_dict()
    missing = sorted(set(own) - set(tensors))
    unexpected = sorted(set(tensors) - set(own))
    mismatched = sorted(
        f"{k}: file {list(tensors[k].shape)} vs model {list(own[k].shape)}"
        for k in set(own) & set(tensors)
        if tuple(tensors[k].shape) != tuple(own[k].shape)
    )
    if missing or unexpected or mismatched:
        raise CheckpointError(
            f"{os.fspath(path)}: {len(missing)} missing {missing[:10]}, "
            f"{len(unexpected)} unexpected {unexpected[:10]}, "
            f"{len(mismatched)} mismatched {mismatched[:10]}"
        )
    model.load_state_dict(
        {k: v.to(own[k].dtype) for k, v in tensors.items()}, strict=True
    )
    model.metadata = meta  # type: ignore[attr-defined]
    return model.eval()


def save(
    model: NestModel,
    path: PathLike,
    run_info: Optional[Mapping[str, object]] = None,
) -> None:
    """Writes ``model`` in the Rust checkpoint format (``cargo xtask eval --checkpoint``).

    ``run_info`` entries become string metadata ``run.<key>`` (keys already starting with
    ``run.`` are kept as they are); ``format_version`` and ``config`` are always the model's
    own. Written to ``<path>.tmp`` and renamed, as ``checkpoint::save``.
    """
    meta: dict[str, str] = {}
    for key, value in (run_info or {}).items():
        k = key if key.startswith("run.") else f"run.{key}"
        meta[k] = value if isinstance(value, str) else json.dumps(value)
    meta["format_version"] = FORMAT_VERSION
    meta["config"] = model.config.to_json()
    tensors = {
        k: v.detach().to("cpu", torch.float32).contiguous()
        for k, v in sorted(model.state_dict().items())
    }
    target = Path(path)
    tmp = target.with_name(target.name + ".tmp")
    try:
        save_file(tensors, os.fspath(tmp), metadata=meta)
        _default_mode(tmp)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def load_batch(path: PathLike, device: Union[str, torch.device] = "cpu") -> Batch:
    """A :class:`Batch` from a batch file (``cargo xtask data batch --out FILE``)."""
    name = os.fspath(path)
    with safe_open(name, framework="pt", device="cpu") as f:
        meta = dict(f.metadata() or {})
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    fmt = meta.get("format")
    if fmt is not None and fmt != BATCH_FORMAT:
        raise ValueError(f"{name}: batch format {fmt!r}, this reads {BATCH_FORMAT!r}")
    for required in ("agents", "agent_mask", "agent_valid", "agent_class", "future", "future_mask"):
        if required not in tensors:
            raise ValueError(f"{name}: no tensor {required}")
    if ("lanes" in tensors) != ("lane_valid" in tensors):
        raise ValueError(f"{name}: lanes and lane_valid must come together")
    if "sample_ids" not in meta or "dt" not in meta:
        raise ValueError(f"{name}: metadata needs sample_ids and dt")
    sample_ids = json.loads(meta["sample_ids"])
    b = tensors["agents"].shape[0]
    if len(sample_ids) != b:
        raise ValueError(f"{name}: {len(sample_ids)} sample ids for {b} samples")
    floats = {k: v.to(torch.float32) for k, v in tensors.items() if k != "agent_class"}
    batch = Batch(
        agents=floats["agents"],
        agent_mask=floats["agent_mask"],
        agent_valid=floats["agent_valid"],
        agent_class=tensors["agent_class"].to(torch.int64),
        future=floats["future"],
        future_mask=floats["future_mask"],
        lanes=floats.get("lanes"),
        lane_valid=floats.get("lane_valid"),
        sample_ids=[str(s) for s in sample_ids],
        dt=float(meta["dt"]),
        agent_ids=json.loads(meta["agent_ids"]) if "agent_ids" in meta else None,
        frames=json.loads(meta["frames"]) if "frames" in meta else None,
        metadata=meta,
    )
    return batch.to(device)


def save_batch(batch: Batch, path: PathLike, extra: Optional[Mapping[str, str]] = None) -> None:
    """Writes ``batch`` as a ``nest-batch-1`` file (``dt`` as Python's shortest repr) that
    ``nest_data::Batch::read_safetensors`` reads; ``extra`` adds string metadata."""
    meta = {k: str(v) for k, v in (extra or {}).items()}
    meta["format"] = BATCH_FORMAT
    meta["sample_ids"] = json.dumps(batch.sample_ids)
    meta["dt"] = repr(float(batch.dt))
    # Rust's reader needs agent_ids and frames: defaults are the row numbers and the origin.
    valid = (batch.agent_valid > 0.5).sum(1).tolist()
    agent_ids = batch.agent_ids or [[str(i) for i in range(int(n))] for n in valid]
    frames = batch.frames or [[0.0, 0.0, 0.0] for _ in batch.sample_ids]
    meta["agent_ids"] = json.dumps(agent_ids)
    meta["frames"] = json.dumps(frames)
    tensors = {
        k: v.detach().cpu().contiguous()
        for k, v in batch.tensors().items()
        if k in TENSOR_NAMES
    }
    save_file(tensors, os.fspath(path), metadata=meta)
    _default_mode(Path(path))


def _default_mode(path: Path) -> None:
    """``0o666 & ~umask`` (safetensors creates its files ``0o600``)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)
