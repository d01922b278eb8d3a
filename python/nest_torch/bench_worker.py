"""A persistent benchmark process: one JSON command per stdin line, one JSON answer per line.

``python -m nest_torch.bench_worker --checkpoint CKPT --threads 2``

Commands:

- ``{"cmd": "load_batch", "name": "scene", "path": "X.safetensors"}`` → ``{"ok": true,
  "samples": B}``
- ``{"cmd": "forward", "name": "scene", "iters": 10}`` → ``{"ms": [...]}``: each iteration one
  evaluation forward under ``torch.inference_mode()`` (wall-clock milliseconds);
- ``{"cmd": "train_step", "name": "train", "iters": 10}`` → ``{"ms": [...]}``: each iteration
  a training forward (``sampling="train"``) + loss + backward + gradient-norm clipping + one
  AdamW step with the defaults of Rust's ``nest_model::train`` (lr 1e-3 = ``TrainOptions::lr``,
  betas (0.9, 0.999), eps 1e-8, weight decay 0.01 on parameters of rank ≥ 2 only, clip 1.0);
- ``{"cmd": "info"}`` → torch version, threads, device, checkpoint;
- ``{"cmd": "quit"}`` → ``{"ok": true}`` and exit.

Errors answer ``{"error": "..."}``. Nothing else is written to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, TextIO

import torch

from .batch import Batch
from .io import load, load_batch
from .loss import NestLoss, model_loss
from .model import NestModel

__all__ = ["ADAMW", "CLIP_NORM", "LEARNING_RATE", "Worker", "make_optimizer", "main", "train_step"]

#: ``TrainOptions::lr`` (peak learning rate; the bench does not schedule).
LEARNING_RATE: float = 1e-3
#: ``TrainOptions::clip_norm``.
CLIP_NORM: float = 1.0
#: ``OptimConfig::default()``.
ADAMW: dict[str, Any] = {"betas": (0.9, 0.999), "eps": 1e-8, "weight_decay": 0.01}


def make_optimizer(model: NestModel, lr: float = LEARNING_RATE) -> torch.optim.AdamW:
    """``torch.optim.AdamW`` as Rust's ``AdamW``: decay only on matrices (rank ≥ 2)."""
    named = sorted(model.named_parameters(), key=lambda kv: kv[0])
    decay = [p for _, p in named if p.ndim >= 2]
    plain = [p for _, p in named if p.ndim < 2]
    return torch.optim.AdamW(
        [
            {"params": decay, "weight_decay": ADAMW["weight_decay"]},
            {"params": plain, "weight_decay": 0.0},
        ],
        lr=lr,
        betas=ADAMW["betas"],
        eps=ADAMW["eps"],
        foreach=False,
    )


def train_step(
    model: NestModel,
    optimizer: torch.optim.Optimizer,
    batch: Batch,
    generator: torch.Generator,
    criterion: NestLoss | None = None,
) -> dict[str, float]:
    """One optimiser step: train forward, loss, backward, clipping at :data:`CLIP_NORM`, AdamW.

    Returns the loss parts and the gradient norm before clipping.
    """
    model.train()
    optimizer.zero_grad(set_to_none=True)
    _, parts = model_loss(model, batch, criterion, sampling="train", generator=generator)
    parts.total.backward()
    norm = torch.nn.utils.clip_grad_norm_(model.parameters(), CLIP_NORM)
    optimizer.step()
    return {
        "loss": float(parts.total.detach()),
        "nll": float(parts.nll.detach()),
        "ce": float(parts.ce.detach()),
        "prior": float(parts.prior.detach()),
        "grad_norm": float(norm),
    }


class Worker:
    """The command loop's state: the model, the named batches, the optimiser."""

    def __init__(self, checkpoint: str, threads: int, seed: int = 0) -> None:
        torch.set_num_threads(threads)
        self.checkpoint = checkpoint
        self.threads = threads
        self.model = load(checkpoint)
        self.batches: dict[str, Batch] = {}
        self.generator = torch.Generator().manual_seed(seed)
        self.optimizer: torch.optim.AdamW | None = None

    def handle(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """Answers one command (see the module docs)."""
        name = cmd.get("cmd")
        handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
            "load_batch": self._load_batch,
            "forward": self._forward,
            "train_step": self._train_step,
            "info": self._info,
        }
        if name not in handlers:
            return {"error": f"unknown command {name!r}"}
        return handlers[name](cmd)

    def _batch(self, cmd: dict[str, Any]) -> Batch:
        key = cmd.get("name")
        if key not in self.batches:
            raise KeyError(f"no batch named {key!r} (load_batch first)")
        return self.batches[key]

    def _load_batch(self, cmd: dict[str, Any]) -> dict[str, Any]:
        batch = load_batch(cmd["path"])
        self.batches[str(cmd["name"])] = batch
        return {"ok": True, "samples": len(batch)}

    def _forward(self, cmd: dict[str, Any]) -> dict[str, Any]:
        batch = self._batch(cmd)
        self.model.eval()
        ms = []
        with torch.inference_mode():
            for _ in range(int(cmd.get("iters", 1))):
                t0 = time.perf_counter()
                self.model(batch, sampling="eval")
                ms.append((time.perf_counter() - t0) * 1e3)
        return {"ms": ms}

    def _train_step(self, cmd: dict[str, Any]) -> dict[str, Any]:
        batch = self._batch(cmd)
        if self.optimizer is None:
            self.optimizer = make_optimizer(self.model)
        ms = []
        for _ in range(int(cmd.get("iters", 1))):
            t0 = time.perf_counter()
            train_step(self.model, self.optimizer, batch, self.generator)
            ms.append((time.perf_counter() - t0) * 1e3)
        self.model.eval()
        return {"ms": ms}

    def _info(self, _cmd: dict[str, Any]) -> dict[str, Any]:
        return {
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
            "interop_threads": torch.get_num_interop_threads(),
            "device": "cpu",
            "checkpoint": self.checkpoint,
            "parameters": sum(p.numel() for p in self.model.parameters()),
        }


def serve(worker: Worker, stdin: TextIO, stdout: TextIO) -> None:
    """Reads commands until ``quit`` or end of input; one flushed JSON line per command."""
    for line in stdin:
        line = line.strip()
        if not line:
            continue
        try:
            cmd = json.loads(line)
            if not isinstance(cmd, dict):
                raise ValueError("a command is a JSON object")
            if cmd.get("cmd") == "quit":
                stdout.write(json.dumps({"ok": True}) + "\n")
                stdout.flush()
                return
            answer = worker.handle(cmd)
        except Exception as e:  # noqa: BLE001 - every failure is answered, never fatal
            answer = {"error": f"{type(e).__name__}: {e}"}
        stdout.write(json.dumps(answer) + "\n")
        stdout.flush()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m nest_torch.bench_worker``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="seed of the training generator")
    args = parser.parse_args(argv)
    out = sys.stdout
    # Anything a library prints must not corrupt the protocol: stdout is ours alone.
    sys.stdout = sys.stderr
    try:
        worker = Worker(args.checkpoint, args.threads, args.seed)
    except Exception as e:  # noqa: BLE001
        out.write(json.dumps({"error": f"{type(e).__name__}: {e}"}) + "\n")
        out.flush()
        return 1
    serve(worker, sys.stdin, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
