#!/usr/bin/env python3
"""Writes the PyTorch golden files under ``tests/golden/`` (run from anywhere).

1. For every ``(checkpoint, batch file)`` pair, ``tests/golden/<checkpoint stem>.safetensors``:
   the input tensors of the first ``--samples`` samples (the batch file's names: ``agents``,
   ``agent_mask``, ``agent_valid``, ``agent_class``, ``lanes``, ``lane_valid``, ``future``,
   ``future_mask``) and the evaluation outputs of ``nest_torch`` (``fa``, ``clustering``,
   ``alpha``, ``beta``, ``eta``, ``incidence``, ``shortcut``, ``interaction``, ``context``,
   ``loc``, ``scale``, ``logits``, ``probs``; those a model lacks are omitted), with metadata
   ``checkpoint``, ``batch`` (repo-relative paths), ``sample_ids`` (JSON), ``eval_seed``,
   ``torch_version``, ``command``, and the batch-file keys (``format``, ``dt``,
   ``agent_ids``, ``frames``) so that ``nest_data::Batch::read_safetensors`` reads the file
   as a batch.
2. ``tests/golden/torch-step.safetensors``: ``weights/eth_ucy-zara1.safetensors`` after ONE
   PyTorch AdamW step (training sampling, ``torch.Generator().manual_seed(--step-seed)``,
   Rust's optimiser defaults) on the zara1 golden batch, in the nest checkpoint format; and
   ``tests/golden/torch-step-outputs.safetensors``: its evaluation outputs on that batch
   (same layout as 1.).

Usage: ``python python/scripts/make_golden.py`` (defaults reproduce the committed files).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch
from safetensors.torch import save_file

import nest_torch
from nest_torch.bench_worker import make_optimizer, train_step
from nest_torch.batch import Batch
from nest_torch.io import _default_mode

REPO = Path(__file__).resolve().parents[2]

#: (checkpoint, batch file) pairs, repo-relative: one per shipped configuration / ablation.
DEFAULT_PAIRS: tuple[tuple[str, str], ...] = (
    ("weights/eth_ucy-eth.safetensors", "tests/golden/batches/eth_ucy-eth-test.safetensors"),
    ("weights/eth_ucy-zara1.safetensors", "tests/golden/batches/eth_ucy-zara1-test.safetensors"),
    ("weights/highway.safetensors", "tests/golden/batches/highway-test.safetensors"),
    ("weights/highway-ablation-A.safetensors", "tests/golden/batches/highway-test.safetensors"),
    ("weights/highway-ablation-B.safetensors", "tests/golden/batches/highway-test.safetensors"),
    ("weights/highway-ablation-C.safetensors", "tests/golden/batches/highway-test.safetensors"),
)
STEP_CHECKPOINT = "weights/eth_ucy-zara1.safetensors"
STEP_BATCH = "tests/golden/batches/eth_ucy-zara1-test.safetensors"


def golden_tensors(batch: Batch, out: nest_torch.NestOutput) -> dict[str, torch.Tensor]:
    """Inputs and outputs as contiguous CPU tensors (f32; ``agent_class`` i64)."""
    tensors = {k: v.contiguous() for k, v in batch.tensors().items()}
    # Copies: two outputs may be one tensor (`context` is `interaction` without lanes and with
    # the relative readout), which safetensors refuses to write twice.
    tensors.update({k: v.detach().float().clone().contiguous() for k, v in out.tensors().items()})
    return tensors


def golden_metadata(
    batch: Batch, checkpoint: str, batch_path: str, seed: int, command: str
) -> dict[str, str]:
    """The metadata of a golden file (batch-file keys included)."""
    meta = {
        "checkpoint": checkpoint,
        "batch": batch_path,
        "sample_ids": json.dumps(batch.sample_ids),
        "eval_seed": str(seed),
        "torch_version": torch.__version__,
        "command": command,
        "format": "nest-batch-1",
        "dt": batch.metadata.get("dt", repr(batch.dt)),
    }
    if batch.agent_ids is not None:
        meta["agent_ids"] = json.dumps(batch.agent_ids)
    if batch.frames is not None:
        meta["frames"] = json.dumps(batch.frames)
    return meta


def write_golden(
    model: nest_torch.NestModel,
    batch: Batch,
    path: Path,
    checkpoint: str,
    batch_path: str,
    seed: int,
    command: str,
) -> None:
    """Evaluates ``model`` on ``batch`` and writes one golden file."""
    out = model.predict(batch, seed=seed)
    save_file(
        golden_tensors(batch, out),
        str(path),
        metadata=golden_metadata(batch, checkpoint, batch_path, seed, command),
    )
    _default_mode(path)
    print(f"wrote {path.relative_to(REPO)} ({path.stat().st_size} bytes)", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--pair",
        action="append",
        nargs=2,
        metavar=("CHECKPOINT", "BATCH"),
        help="a (checkpoint, batch file) pair, repo-relative (repeatable; default: all shipped)",
    )
    parser.add_argument("--samples", type=int, default=4, help="samples kept from each batch")
    parser.add_argument("--eval-seed", type=int, default=0)
    parser.add_argument("--step-seed", type=int, default=0, help="torch seed of the AdamW step")
    parser.add_argument("--no-step", action="store_true", help="skip the torch-step golden")
    parser.add_argument("--out-dir", default="tests/golden", help="repo-relative output folder")
    args = parser.parse_args(argv)

    command = "python python/scripts/make_golden.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])
    )
    command = command.strip()
    out_dir = REPO / args.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    pairs = [tuple(p) for p in args.pair] if args.pair else list(DEFAULT_PAIRS)

    def batch_of(rel: str) -> Batch:
        full = nest_torch.load_batch(REPO / rel)
        return full.select(list(range(min(args.samples, len(full)))))

    for ckpt, batch_rel in pairs:
        model = nest_torch.load(REPO / ckpt)
        write_golden(
            model,
            batch_of(batch_rel),
            out_dir / (Path(ckpt).name.removesuffix(".safetensors") + ".safetensors"),
            ckpt,
            batch_rel,
            args.eval_seed,
            command,
        )

    if not args.no_step:
        torch.manual_seed(args.step_seed)
        model = nest_torch.load(REPO / STEP_CHECKPOINT)
        batch = batch_of(STEP_BATCH)
        optimizer = make_optimizer(model)
        generator = torch.Generator().manual_seed(args.step_seed)
        info = train_step(model, optimizer, batch, generator)
        print(f"torch step: {info}", file=sys.stderr)
        model.eval()
        step_path = out_dir / "torch-step.safetensors"
        nest_torch.save(
            model,
            step_path,
            run_info={
                "command": command,
                "source": STEP_CHECKPOINT,
                "batch": STEP_BATCH,
                "step_seed": str(args.step_seed),
                "torch_version": torch.__version__,
                "steps": "1",
                "loss": repr(info["loss"]),
                "grad_norm": repr(info["grad_norm"]),
            },
        )
        print(f"wrote {step_path.relative_to(REPO)}", file=sys.stderr)
        reloaded = nest_torch.load(step_path)
        write_golden(
            reloaded,
            batch,
            out_dir / "torch-step-outputs.safetensors",
            str(step_path.relative_to(REPO)),
            STEP_BATCH,
            args.eval_seed,
            command,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
