"""Data-parallel training of the twin (``torchrun``), into a run folder of the Rust trainer's.

::

    torchrun --nproc_per_node 2 -m nest_torch.train --dataset eth_ucy --fold zara1 \\
        --checkpoint weights/eth_ucy-zara1.safetensors --out runs/ddp-zara1 --epochs 2 --batch-size 32
    python -m nest_torch.train ...            # the same, one process

Every rank reads its own shard of each global batch through the native loader
(``nest_rs.Dataset.batches(..., rank=, world_size=)``); the global batch is ``--batch-size ×
WORLD_SIZE`` samples. ``DistributedDataParallel`` runs on gloo (CPU) or NCCL (``--device
cuda``).

The step is Rust's reference step (``nest_model::train``) on the global batch: the loss of
``loss.rs`` with the batch means over the *global* batch's counts (:class:`~nest_torch.loss.
LossNorm` all-reduced: every term, the size prior's two means included, is a sum over
samples divided by a global count; a rank backpropagates ``W ×`` its share, DDP's average
then is the global batch's gradient), the global gradient norm in f64 and the clipping factor
``min(1, c / (‖g‖ + 1e-6))``, ``torch.optim.AdamW`` with Rust's defaults (decay 0.01 on
matrices only), warm-up + cosine schedule of ``TrainOptions::schedule``. The training draws
(``η``, Gumbel noise) are :class:`~nest_torch.draws.KeyedDraws` keyed by run seed, step and
sample id: the same whichever rank or batch a sample is in, so ``W`` processes compute what one
computes on the same global batch (up to rounding).

The run folder (``nest_model::train::RunDir``): ``lock`` (an OS lock, ``flock``, held by rank 0
for the whole run; a second writer is refused naming the holder), ``config.json``,
``options.json`` (the ``TrainOptions`` fields and, under ``"run"``, the data options, the
trainer, the processes), ``log.jsonl``, ``last.safetensors``/``best.safetensors``
(checkpoint format 2, ``nest_torch.save``; ``cargo xtask eval --checkpoint`` reads them) and
``resume.safetensors`` (``model.<param>``, ``optim.exp_avg.<param>``, ``optim.exp_avg_sq.<param>``,
``train_state``; written last, the commit point of an epoch). Only rank 0 writes. A folder that
holds a run is refused without ``--resume``; ``--resume`` refuses any option that differs from
the run's (only ``--epochs`` may grow; options not given are the run's) and a folder of the
Rust trainer.
"""

from __future__ import annotations

import argparse
import datetime
import fcntl
import json
import math
import os
import shlex
import socket
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import torch
import torch.distributed as dist
from safetensors.torch import save_file

from .bench_worker import make_optimizer
from .config import NestConfig
from .data import BatchFileDataset, IndexedBatches, batch_from_dict, open_dataset, shard
from .draws import KeyedDraws
from .io import _default_mode, load, read_checkpoint, save
from .loss import LossNorm, NestLoss, model_loss
from .model import NestModel

__all__ = ["TRAINER", "RunError", "Schedule", "main", "options_of", "train"]

#: ``run.trainer`` of the folders this module writes.
TRAINER = "nest_torch.train"
#: ``TrainOptions::default()`` (``crates/nest-model/src/train/options.rs``); ``step`` is the
#: reference step (one graph per rank), ``shards`` 1 (the ranks are not Rust's shards).
DEFAULTS: dict[str, Any] = {
    "epochs": 20,
    "batch_size": 64,
    "lr": 1e-3,
    "min_lr_ratio": 0.01,
    "warmup_fraction": 0.05,
    "clip_norm": 1.0,
    "optim": {"beta1": 0.9, "beta2": 0.999, "eps": 1e-8, "weight_decay": 0.01},
    "rotation_deg": 0.0,
    "seed": 0,
    "val_batch_size": 128,
    "val_limit": 0,
    "step": "reference",
    "shards": 1,
}
#: Command-line options compared on ``--resume`` (flag → key in the options / ``"run"``).
TRAIN_FLAGS = {
    "seed": "--seed", "lr": "--lr", "min_lr_ratio": "--min-lr-ratio",
    "warmup_fraction": "--warmup-fraction", "clip_norm": "--clip-norm",
    "val_limit": "--val-limit", "val_batch_size": "--val-batch-size",
}
RUN_FLAGS = {
    "dataset": "--dataset", "path": "--path", "fold": "--fold", "stride": "--stride",
    "batch_file": "--batch-file", "val_batch_file": "--val-batch-file",
    "checkpoint": "--checkpoint", "train_limit": "--train-limit",
}


class RunError(RuntimeError):
    """A refused run (locked folder, resume that would change the run, bad options)."""


@dataclass(frozen=True)
class Schedule:
    """``nest_model::train::Schedule``: linear warm-up, cosine decay to ``min_lr``."""

    base_lr: float
    min_lr: float
    warmup: int
    total: int

    @classmethod
    def of(cls, options: dict[str, Any], per_epoch: int) -> "Schedule":
        total = per_epoch * int(options["epochs"])
        lr = float(options["lr"])
        return cls(lr, lr * float(options["min_lr_ratio"]),
                   max(int(_round_half_away(total * float(options["warmup_fraction"]))), 1),
                   total)

    def lr(self, t: int) -> float:
        if t < self.warmup:
            return self.base_lr * (t + 1) / self.warmup
        span = float(max(self.total - self.warmup, 1))
        progress = min((t - self.warmup) / span, 1.0)
        return self.min_lr + 0.5 * (self.base_lr - self.min_lr) * (1.0 + math.cos(math.pi * progress))


def _round_half_away(x: float) -> float:
    """Rust's ``f64::round`` (halves away from zero)."""
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


# --------------------------------------------------------------------------- processes
class Ranks:
    """The process group (or one plain process): rank, world size, collectives."""

    def __init__(self, device: torch.device) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.distributed = self.world > 1 or "TORCHELASTIC_RUN_ID" in os.environ
        self.backend = None
        if self.distributed:
            self.backend = "nccl" if device.type == "cuda" else "gloo"
            dist.init_process_group(self.backend, timeout=datetime.timedelta(minutes=30))

    def sum(self, values: list[float]) -> list[float]:
        """Element-wise sum over the ranks (f64)."""
        if not self.distributed:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64, device=self._dev())
        dist.all_reduce(t)
        return t.cpu().tolist()

    def broadcast(self, obj: Any) -> Any:
        """Rank 0's ``obj`` on every rank."""
        if not self.distributed:
            return obj
        box = [obj]
        dist.broadcast_object_list(box, src=0, device=self._dev())
        return box[0]

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    def close(self) -> None:
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()

    def _dev(self) -> torch.device:
        return torch.device("cuda", torch.cuda.current_device()) if self.backend == "nccl" else torch.device("cpu")


# --------------------------------------------------------------------------- run folder
class RunLock:
    """``nest_model::RunLock``: ``flock`` on ``<run>/lock`` with the holder's line."""

    def __init__(self, run: Path, holder: str) -> None:
        run.mkdir(parents=True, exist_ok=True)
        self.path = run / "lock"
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.read(fd, 4096).decode(errors="replace").strip()
            os.close(fd)
            raise RunError(
                f"run folder {run} is locked by another writer: "
                f"{text or 'a process that has not written its name yet'}"
            ) from None
        now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        line = f"pid {os.getpid()} on {socket.gethostname()} since {now} ({holder})\n"
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, line.encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing releases the flock
            self.fd = None


def write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def read_resume(path: Path) -> tuple[NestConfig, dict[str, torch.Tensor], dict[str, str], dict]:
    """``resume.safetensors``: configuration, tensors, metadata, ``train_state``."""
    config, tensors, meta = read_checkpoint(path)
    if "train_state" not in meta:
        raise RunError(f"{path}: metadata has no train_state")
    return config, tensors, meta, json.loads(meta["train_state"])


def write_resume(path: Path, model: NestModel, optim: torch.optim.Optimizer,
                 names: list[str], state: dict, meta: dict[str, str]) -> None:
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    params = dict(model.named_parameters())
    for name in names:
        st = optim.state.get(params[name], {})
        for moment in ("exp_avg", "exp_avg_sq"):  # a parameter never stepped: zero moments
            t = st.get(moment)
            t = torch.zeros_like(params[name], device="cpu") if t is None else t.detach().cpu().clone()
            tensors[f"optim.{moment}.{name}"] = t.contiguous()
    meta = dict(meta)
    meta["config"] = model.config.to_json()
    meta["format_version"] = "2"
    meta["train_state"] = json.dumps(state)
    tmp = path.with_name(path.name + ".tmp")
    save_file(tensors, os.fspath(tmp), metadata=meta)
    _default_mode(tmp)
    os.replace(tmp, path)


def restore_optimizer(optim: torch.optim.Optimizer, model: NestModel,
                      tensors: dict[str, torch.Tensor], step: int) -> None:
    """Loads the moments (``optim.exp_avg.<param>``, ...) and the step count."""
    for name, p in model.named_parameters():
        m, v = tensors.get(f"optim.exp_avg.{name}"), tensors.get(f"optim.exp_avg_sq.{name}")
        if m is None or v is None:
            raise RunError(f"the resume state lacks the optimiser moments of {name}")
        optim.state[p] = {
            "step": torch.tensor(float(step)),
            "exp_avg": m.to(p.device, p.dtype).clone(),
            "exp_avg_sq": v.to(p.device, p.dtype).clone(),
        }


# --------------------------------------------------------------------------- options
def parse_args(argv: Optional[list[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m nest_torch.train", description=__doc__.splitlines()[0])
    p.add_argument("--dataset", help="eth_ucy, highd, ... (as cargo xtask train)")
    p.add_argument("--fold")
    p.add_argument("--path")
    p.add_argument("--stride", type=int)
    p.add_argument("--config", help="a NestConfig JSON (fresh weights, torch init seeded by --seed)")
    p.add_argument("--checkpoint", help="start from these weights and their configuration")
    p.add_argument("--batch-file", help="train on a batch file (cargo xtask data batch) instead of nest_rs")
    p.add_argument("--val-batch-file", help="validate on a batch file (with --batch-file)")
    p.add_argument("--out", required=True, help="the run folder")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch-size", type=int, help="samples per rank and step (global: × WORLD_SIZE)")
    p.add_argument("--lr", type=float)
    p.add_argument("--min-lr-ratio", type=float)
    p.add_argument("--warmup-fraction", type=float)
    p.add_argument("--clip-norm", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--train-limit", type=int,
                   help="train on at most this many evenly spaced training samples (0: all)")
    p.add_argument("--val-limit", type=int, help="validate on at most this many evenly spaced samples (0: all)")
    p.add_argument("--val-batch-size", type=int)
    p.add_argument("--no-val", action="store_true", help="no validation split (every epoch is the best)")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--device", default="cpu", help="cpu or cuda (rank r on cuda:LOCAL_RANK)")
    p.add_argument("--threads", type=int, help="torch.set_num_threads per process")
    p.add_argument("--static-graph", action="store_true",
                   help="DDP without find_unused_parameters (only when every parameter gets a "
                        "gradient in every step: not with the lane modules on data without lanes)")
    return p.parse_args(argv)


def options_of(args: argparse.Namespace, world: int, stored: Optional[dict] = None) -> dict[str, Any]:
    """The ``TrainOptions`` of this run: the stored run's (``--resume``) or the defaults, with the
    options given; ``batch_size`` is the global batch."""
    o = json.loads(json.dumps(stored if stored is not None else DEFAULTS))
    if stored is None and args.dataset == "eth_ucy":
        o.update(epochs=8, batch_size=64, lr=2e-3, val_limit=2000)  # preset_options (no rotation)
    elif stored is None:
        o.update(epochs=8, batch_size=64, lr=1e-3, val_limit=2000)
    for key in TRAIN_FLAGS:
        v = getattr(args, key)
        if v is not None:
            o[key] = v
    if args.epochs is not None:
        o["epochs"] = args.epochs
    if args.batch_size is not None:
        o["batch_size"] = args.batch_size * world
    return o


def run_options_of(args: argparse.Namespace, stored: Optional[dict] = None) -> dict[str, Any]:
    r = dict(stored) if stored is not None else {
        "dataset": args.dataset, "path": args.path, "fold": args.fold,
        "stride": args.stride if args.stride is not None else 5,
        "train_limit": args.train_limit or 0,
        "target_only": False, "extra_targets": False, "checkpoint": args.checkpoint,
        "batch_file": args.batch_file, "val_batch_file": args.val_batch_file,
        "trainer": TRAINER, "draws": "keyed: run seed, step, sample id",
        "no_val": bool(args.no_val),
    }
    if stored is not None:
        for key in RUN_FLAGS:
            v = getattr(args, key)
            if v is not None:
                r[key] = v
    return r


def differences(stored_opts: dict, stored_run: dict, stored_cfg: NestConfig,
                args: argparse.Namespace, world: int) -> list[str]:
    """What ``--resume`` was given that differs from the run (``--epochs`` may grow)."""
    d = []
    for key, flag in TRAIN_FLAGS.items():
        v = getattr(args, key)
        if v is not None and v != stored_opts.get(key):
            d.append(f"{flag}: run has {stored_opts.get(key)!r}, given {v!r}")
    if args.batch_size is not None and args.batch_size * world != stored_opts["batch_size"]:
        d.append(f"--batch-size: run has a global batch of {stored_opts['batch_size']}, given "
                 f"{args.batch_size} × {world} processes = {args.batch_size * world}")
    if args.epochs is not None and args.epochs < stored_opts["epochs"]:
        d.append(f"--epochs: run has {stored_opts['epochs']}, given {args.epochs} (--epochs may only grow)")
    for key, flag in RUN_FLAGS.items():
        v = getattr(args, key)
        if v is not None and v != stored_run.get(key):
            d.append(f"{flag}: run has {stored_run.get(key)!r}, given {v!r}")
    if args.config is not None:
        given = NestConfig.from_json(Path(args.config).read_text()).to_dict()
        have = stored_cfg.to_dict()
        for k in sorted(set(given) | set(have)):
            if given.get(k) != have.get(k):
                d.append(f"config.{k}: run has {json.dumps(have.get(k))}, given {json.dumps(given.get(k))}")
    return d


def command_line() -> str:
    return "python -m nest_torch.train " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def spaced(n: int, limit: int) -> list[int]:
    if limit == 0 or limit >= n:
        return list(range(n))
    return [i * n // limit for i in range(limit)]


class TrainData:
    """The training samples: the whole source (its own ``batches``, the native loader's order
    and sharding) or, with a ``limit``, its evenly spaced subset, ordered by
    :meth:`~nest_torch.data.BatchFileDataset.order`'s keyed ``torch.randperm`` (not
    ``nest_data::Loader::order``), sharded by :func:`~nest_torch.data.shard`, collated by
    ``source.collate``."""

    def __init__(self, source: Any, limit: int) -> None:
        self.source = source
        self.subset = None if limit == 0 or limit >= len(source) else spaced(len(source), limit)

    def __len__(self) -> int:
        return len(self.source) if self.subset is None else len(self.subset)

    def batches(self, batch_size: int, shuffle: bool, seed: int, epoch: int, drop_last: bool,
                rank: int, world_size: int):
        if self.subset is None:
            return self.source.batches(batch_size=batch_size, shuffle=shuffle, seed=seed,
                                       epoch=epoch, drop_last=drop_last, rank=rank,
                                       world_size=world_size)
        perm = BatchFileDataset.order(self, shuffle, seed, epoch)  # type: ignore[arg-type]
        order = [self.subset[i] for i in perm]
        return IndexedBatches(self.source, shard(order, batch_size, rank, world_size, drop_last))


# --------------------------------------------------------------------------- validation
def validate(model: NestModel, val: Any, limit: int, batch_size: int, ckpt: Path,
             device: torch.device) -> tuple[Optional[float], Optional[float], int]:
    """minADE_K / minFDE_K (``K`` the model's modes) on ``limit`` evenly spaced val samples:
    ``nest_rs.Predictor`` on the epoch's checkpoint + ``nest_rs.metrics`` (world frame, exactly as
    ``cargo xtask eval`` scores) when ``val`` is a ``nest_rs.Dataset``; the twin's evaluation
    forward in the target frame (ADE/FDE at annotated steps) for a batch file."""
    if val is None or len(val) == 0:
        return None, None, 0
    idx = spaced(len(val), limit)
    k = model.modes
    if type(val).__module__.split(".")[0] == "nest_rs":
        import numpy as np
        import nest_rs

        pred = nest_rs.Predictor(os.fspath(ckpt))
        worlds, probs, futures, dt = [], [], [], 1.0
        for i in range(0, len(idx), batch_size):
            b = val.collate(idx[i:i + batch_size])
            out = pred.predict(b)
            worlds.append(out["world"]), probs.append(out["probs"]), futures.append(b["future_world"])
            dt = b["dt"]
        s = nest_rs.metrics(np.concatenate(worlds).astype(np.float64),
                            np.concatenate(probs).astype(np.float64),
                            np.concatenate(futures).astype(np.float64), ks=[k], dt=dt)
        row = _metrics_at(s, k)
        return row.get("min_ade"), row.get("min_fde"), int(s.get("samples", len(idx)))
    ade_sum, fde_sum, n = 0.0, 0.0, 0
    for i in range(0, len(idx), batch_size):
        batch = batch_from_dict(val.collate(idx[i:i + batch_size])).to(device)
        out = model.predict(batch)
        mask = batch.future_mask > 0.5  # [B, T]
        has = mask.any(1)
        dist_ = (out.loc - batch.future.unsqueeze(1)).square().sum(-1).sqrt()  # [B, K, T]
        m = mask.unsqueeze(1).to(dist_.dtype)
        ade = (dist_ * m).sum(2) / m.sum(2).clamp(min=1.0)
        last = (mask.to(torch.int64) * torch.arange(mask.shape[1], device=mask.device)).argmax(1)  # last annotated
        fde = dist_.gather(2, last.view(-1, 1, 1).expand(-1, dist_.shape[1], 1)).squeeze(2)
        ade_sum += float(ade.min(1).values[has].double().sum())
        fde_sum += float(fde.min(1).values[has].double().sum())
        n += int(has.sum())
    if n == 0:
        return None, None, 0
    return ade_sum / n, fde_sum / n, n


def _metrics_at(summary: dict, k: int) -> dict:
    """``minADE_k`` / ``minFDE_k`` of a ``nest_rs.metrics`` row (``xtask eval --json``'s)."""
    return {"min_ade": summary.get(f"minADE_{k}"), "min_fde": summary.get(f"minFDE_{k}")}


# --------------------------------------------------------------------------- the loop
def train(argv: Optional[list[str]] = None) -> dict[str, Any]:
    """Runs (or resumes) a training run; the last epoch's record (see the module docs)."""
    args = parse_args(argv)
    device = torch.device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    if device.type == "cuda":  # rank r on cuda:LOCAL_RANK, set before NCCL starts
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    ranks = Ranks(device)
    try:
        return _train(args, ranks, device)
    finally:
        ranks.close()


def _setup(args: argparse.Namespace, ranks: Ranks) -> dict[str, Any]:
    """Rank 0: the lock, the refusals, the options (broadcast to every rank)."""
    out = Path(args.out)
    lock = RunLock(out, command_line())
    resume = out / "resume.safetensors"
    if not args.resume:
        if resume.exists():
            raise RunError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        if (args.config is None) == (args.checkpoint is None):
            raise RunError("give exactly one of --config and --checkpoint")
        if args.batch_file is None and args.dataset is None:
            raise RunError("--dataset (or --batch-file) is required")
        opts = options_of(args, ranks.world)
        return {"lock": lock, "options": opts, "run": run_options_of(args), "resume": False}
    if not resume.exists():
        raise RunError(f"--resume: {out} holds no run (no resume.safetensors)")
    cfg, _, _, state = read_resume(resume)
    run = state.get("run") or {}
    if run.get("trainer") != TRAINER:
        raise RunError(f"--resume: {out} was written by {run.get('trainer') or 'the Rust trainer'}, "
                       f"not {TRAINER}; train into a new --out")
    diff = differences(state["options"], run, cfg, args, ranks.world)
    if diff:
        raise RunError(
            f"--resume would change the run in {out} ({len(diff)} option{'s' if len(diff) > 1 else ''} "
            f"differ; only --epochs may grow, options not given are taken from the run):\n  "
            + "\n  ".join(diff))
    opts = options_of(args, ranks.world, state["options"])
    return {"lock": lock, "options": opts, "run": run_options_of(args, run), "resume": True}


def _train(args: argparse.Namespace, ranks: Ranks, device: torch.device) -> dict[str, Any]:
    setup: Any = None
    if ranks.rank == 0:
        try:
            setup = _setup(args, ranks)
        except Exception as e:  # noqa: BLE001 - every rank fails with rank 0's message
            setup = RunError(str(e)) if not isinstance(e, RunError) else e
    shared = ranks.broadcast(None if setup is None or isinstance(setup, Exception) else
                             {k: v for k, v in setup.items() if k != "lock"})
    if ranks.rank == 0 and isinstance(setup, Exception):
        raise setup
    if shared is None:
        raise RunError("rank 0 refused the run")
    lock = setup["lock"] if ranks.rank == 0 else None
    try:
        return _loop(args, ranks, device, shared)
    finally:
        if lock is not None:
            lock.release()


def _loop(args: argparse.Namespace, ranks: Ranks, device: torch.device, shared: dict) -> dict[str, Any]:
    out = Path(args.out)
    opts, run = shared["options"], shared["run"]
    run["processes"] = ranks.world
    world, rank = ranks.world, ranks.rank
    if opts["batch_size"] % world:
        raise RunError(f"the global batch {opts['batch_size']} is not divisible by {world} processes")
    if float(opts["rotation_deg"]) != 0.0:
        raise RunError("rotation augmentation is not available in the twin's trainer (rotation_deg 0)")
    per_rank = opts["batch_size"] // world
    seed = int(opts["seed"])

    # The model: the resume state's, a checkpoint's, or a fresh one seeded by the run seed.
    state: dict[str, Any] = {"epochs_done": 0, "step": 0, "best": None, "log": [], "options": opts, "run": run}
    resume_tensors = None
    extra_meta: dict[str, str] = {}
    if shared["resume"]:
        cfg, resume_tensors, meta, stored = read_resume(out / "resume.safetensors")
        state.update(epochs_done=stored["epochs_done"], step=stored["step"], best=stored["best"],
                     log=stored["log"])
        extra_meta = {k: v for k, v in meta.items() if k.startswith("run.")}
        model = NestModel(cfg)
        model.load_state_dict({k[6:]: v for k, v in resume_tensors.items() if k.startswith("model.")})
    elif run.get("checkpoint"):
        model = load(run["checkpoint"]).train()
        cfg = model.config
    else:
        cfg = NestConfig.from_json(Path(args.config).read_text())
        torch.manual_seed(seed)
        model = NestModel(cfg)
    model = model.to(device).train()

    # Data: this rank's shard through the native loader (or a batch file).
    spec_ckpt = run.get("checkpoint")
    tmp_ckpt = None
    if run.get("batch_file") is None and spec_ckpt is None:
        fd, tmp_ckpt = tempfile.mkstemp(suffix=".safetensors", prefix="nest-spec-")
        os.close(fd)
        save(model, tmp_ckpt)  # NestConfig::sample_spec through a checkpoint of this config
        spec_ckpt = tmp_ckpt
    try:
        kw = dict(fold=run.get("fold"), path=run.get("path"), checkpoint=spec_ckpt,
                  stride=run.get("stride") if run.get("dataset") in ("highd", "ngsim-csv", "commonroad") else None)
        data = open_dataset(run.get("dataset"), "train", batch_file=run.get("batch_file"), **kw)
        val = None
        if not (args.no_val or run.get("no_val")) and rank == 0:
            if run.get("batch_file") is not None:
                val = open_dataset("", "val", batch_file=run["val_batch_file"]) if run.get("val_batch_file") else None
            else:
                val = open_dataset(run["dataset"], "val", **kw)
    finally:
        if tmp_ckpt is not None:
            os.unlink(tmp_ckpt)
    data = TrainData(data, int(run.get("train_limit") or 0))
    n = len(data)
    if n < world:
        raise RunError(f"{n} training samples for {world} processes")
    drop_last = n >= opts["batch_size"]
    per_epoch = n // opts["batch_size"] if drop_last else 1
    schedule = Schedule.of(opts, per_epoch)

    ddp = model
    if ranks.distributed:
        ddp = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None,
            find_unused_parameters=not args.static_graph)
    optim = make_optimizer(model, lr=float(opts["lr"]))
    o = opts["optim"]
    for group in optim.param_groups:
        group["betas"], group["eps"] = (o["beta1"], o["beta2"]), o["eps"]
        if group["weight_decay"] > 0:
            group["weight_decay"] = o["weight_decay"]
    names = sorted(n_ for n_, _ in model.named_parameters())
    if resume_tensors is not None:
        restore_optimizer(optim, model, resume_tensors, state["step"])
    criterion = NestLoss.for_config(cfg)
    params = [p for _, p in sorted(model.named_parameters())]

    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / "config.json", cfg.to_json().encode())
        write_atomic(out / "options.json", json.dumps({**opts, "run": run}, indent=2).encode())
        if state["epochs_done"]:
            print(f"resumed after epoch {state['epochs_done']} (step {state['step']})", file=sys.stderr)
    meta = dict(extra_meta)
    meta.setdefault("run.command", command_line())
    if shared["resume"]:
        meta["run.resume_command"] = command_line()
    meta.update({"run.trainer": TRAINER, "run.processes": str(world),
                 "run.train_limit": str(run.get("train_limit") or 0)})
    # `cargo xtask eval`'s default dataset: DatasetArgs::run_name (a batch file's run: the
    # starting checkpoint's, if it records one).
    if run.get("dataset"):
        meta["run.dataset"] = run["dataset"] + (f"-{run['fold']}" if run.get("fold") else "")
    elif run.get("checkpoint") and "run.dataset" in getattr(model, "metadata", {}):
        meta["run.dataset"] = model.metadata["run.dataset"]  # type: ignore[attr-defined]
    else:
        meta.pop("run.dataset", None)

    record: dict[str, Any] = state["log"][-1] if state["log"] else {}
    while state["epochs_done"] < int(opts["epochs"]):
        epoch = state["epochs_done"] + 1
        started = time.perf_counter()
        cpu_started = time.process_time()
        sums = [0.0] * 5  # loss, nll, ce, min_ade, grad_norm
        lr = schedule.lr(state["step"])
        samples = 0
        batches = data.batches(batch_size=per_rank, shuffle=True, seed=seed, epoch=epoch,
                               drop_last=drop_last, rank=rank, world_size=world)
        for bd in batches:
            batch = batch_from_dict(bd).to(device)
            local = LossNorm.of(batch, cfg.hyperedges)
            totals = ranks.sum(local.to_list() + [float(len(batch))])
            norm = LossNorm(*totals[:3])
            draws = KeyedDraws(seed, state["step"], batch.sample_ids)
            optim.zero_grad(set_to_none=True)
            _, parts = model_loss(ddp, batch, criterion, sampling="train", generator=draws, norm=norm)  # type: ignore[arg-type]
            (parts.total * world).backward()
            with torch.no_grad():
                grads = [p.grad for p in params if p.grad is not None]
                gnorm = math.sqrt(sum(float(g.double().square().sum()) for g in grads))
                if not math.isfinite(gnorm):
                    raise RunError(f"non-finite gradient norm at epoch {epoch}, step {state['step']}; "
                                   f"the last complete epoch ({state['epochs_done']}) is kept in {out}")
                scale = min(float(opts["clip_norm"]) / (gnorm + 1e-6), 1.0)
                for g in grads:
                    g.mul_(scale)
            lr = schedule.lr(state["step"])
            for group in optim.param_groups:
                group["lr"] = lr
            optim.step()
            state["step"] += 1
            step_sums = ranks.sum([float(parts.total.detach()), float(parts.nll.detach()),
                                   float(parts.ce.detach()), float(parts.min_ade.detach().double().sum())])
            if not math.isfinite(step_sums[0]):
                raise RunError(f"non-finite loss {step_sums[0]} at epoch {epoch}")
            for i in range(3):
                sums[i] += step_sums[i]
            sums[3] += step_sums[3] / totals[3]
            sums[4] += gnorm
            samples += int(totals[3])
        train_seconds = time.perf_counter() - started
        cpu_seconds = ranks.sum([time.process_time() - cpu_started])[0]  # all ranks' CPU time
        nb = float(max(per_epoch, 1))
        state["epochs_done"] = epoch
        if rank == 0:
            meta["run.seed"] = str(seed)
            meta["run.epochs_done"] = str(epoch)
            save(model, out / "last.safetensors", run_info=meta)
            va, vf, vn = validate(model, val, int(opts["val_limit"]), int(opts["val_batch_size"]),
                                  out / "last.safetensors", device)
            best = state["best"]
            is_best = va is None or best is None or va < best[0]
            if is_best:
                state["best"] = None if va is None else [va, epoch]
                write_atomic(out / "best.safetensors", (out / "last.safetensors").read_bytes())
            record = {
                "epoch": epoch, "step": state["step"],
                "train_loss": sums[0] / nb, "train_nll": sums[1] / nb, "train_ce": sums[2] / nb,
                "train_min_ade": sums[3] / nb, "grad_norm": sums[4] / nb, "lr": lr,
                "val_k": model.modes, "val_min_ade": va, "val_min_fde": vf, "val_samples": vn,
                "best": is_best, "seconds": time.perf_counter() - started,
                "train_samples": samples, "train_seconds": train_seconds,
                "train_cpu_seconds": cpu_seconds, "processes": world,
            }
            state["log"].append(record)
            write_resume(out / "resume.safetensors", model, optim, names, state, meta)
            write_atomic(out / "log.jsonl", "".join(json.dumps(r) + "\n" for r in state["log"]).encode())
            print(json.dumps(record), file=sys.stderr)
        ranks.barrier()
    return record


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``python -m nest_torch.train`` / ``torchrun -m nest_torch.train``."""
    try:
        train(argv)
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
