"""Data-parallel training throughput of ``nest_torch.train``: samples per second with 1 and 2
processes (1 thread each, gloo), the same per-rank batch (weak scaling), and the efficiency
``throughput(2) / (2 × throughput(1))``. JSON to ``docs/bench/ddp.json`` (the command inside).

::

    python python/scripts/bench_ddp.py --checkpoint weights/eth_ucy-zara1.safetensors \\
        --dataset eth_ucy --fold zara1 --train-limit 1024 --batch-size 32 --epochs 4 --rounds 3
    python python/scripts/bench_ddp.py ... --batch-file /tmp/x.safetensors   # without nest_rs

Each round runs a fresh training (``--no-val``) with 1, then 2 processes (alternating, so
that a load change on a shared machine hits both); an epoch's throughput is its
``train_samples / train_seconds`` (``log.jsonl``: data, forward, backward, all-reduce,
optimiser; the checkpoint writes not included). The first epoch of each run is a warm-up;
the reported number is the median of the other epochs over all rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PYTHON_DIR = ROOT / "python"


def run(procs: int, out: Path, train_args: list[str]) -> list[dict]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PYTHON_DIR), env.get("PYTHONPATH", "")])
    env["OMP_NUM_THREADS"] = "1"
    env["RAYON_NUM_THREADS"] = "1"  # nest_rs builds and collates on one thread too
    if procs == 1:
        cmd = [sys.executable, "-m", "nest_torch.train"]
    else:
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               "--nproc_per_node", str(procs), "-m", "nest_torch.train"]
    cmd += train_args + ["--out", str(out), "--threads", "1", "--no-val"]
    p = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{shlex.join(cmd)} failed:\n{p.stderr[-4000:]}")
    return [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="weights/eth_ucy-zara1.safetensors")
    ap.add_argument("--dataset", default="eth_ucy")
    ap.add_argument("--fold", default="zara1")
    ap.add_argument("--batch-file", help="train on a batch file instead of nest_rs")
    ap.add_argument("--train-limit", type=int, default=1024)
    ap.add_argument("--batch-size", type=int, default=32, help="per process")
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", default="docs/bench/ddp.json")
    args = ap.parse_args()

    data = (["--batch-file", args.batch_file] if args.batch_file else
            ["--dataset", args.dataset, "--fold", args.fold, "--train-limit", str(args.train_limit)])
    common = data + ["--checkpoint", args.checkpoint, "--epochs", str(args.epochs),
                     "--batch-size", str(args.batch_size)]
    per_epoch: dict[int, list[float]] = {1: [], 2: []}
    per_cpu: dict[int, list[float]] = {1: [], 2: []}
    runs = []
    load_before = list(os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="bench-ddp-") as tmp:
        for r in range(args.rounds):
            for procs in (1, 2):
                t0 = time.perf_counter()
                log = run(procs, Path(tmp) / f"r{r}-p{procs}", common)
                rates = [e["train_samples"] / e["train_seconds"] for e in log]
                cpu = [e["train_samples"] / e["train_cpu_seconds"] for e in log]
                per_epoch[procs].extend(rates[1:] if len(rates) > 1 else rates)
                per_cpu[procs].extend(cpu[1:] if len(cpu) > 1 else cpu)
                runs.append({"round": r, "processes": procs, "samples_per_s": rates, "samples_per_cpu_s": cpu,
                             "steps": log[-1]["step"], "wall_s": time.perf_counter() - t0})
                print(f"round {r} processes {procs}: {[round(x, 1) for x in rates]} samples/s",
                      file=sys.stderr)
    one = statistics.median(per_epoch[1])
    two = statistics.median(per_epoch[2])
    cpu1, cpu2 = statistics.median(per_cpu[1]), statistics.median(per_cpu[2])
    try:
        import torch

        torch_version = torch.__version__
    except ImportError:  # pragma: no cover
        torch_version = None
    result = {
        "command": shlex.join([sys.executable, "python/scripts/bench_ddp.py"] + sys.argv[1:]),
        "train_command": shlex.join(["torchrun", "--standalone", "--nproc_per_node", "P", "-m",
                                     "nest_torch.train"] + common + ["--threads", "1", "--no-val"]),
        "device": "cpu",
        "backend": "gloo",
        "threads_per_process": 1,
        "env": {"OMP_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"},
        "cpus": os.cpu_count(),
        "load_average": {"before": load_before, "after": list(os.getloadavg())},
        "platform": platform.platform(),
        "torch": torch_version,
        "data": "batch file" if args.batch_file else "nest_rs",
        "per_process_batch": args.batch_size,
        "global_batch": {"1": args.batch_size, "2": 2 * args.batch_size},
        "samples_per_s": {"1": one, "2": two},
        "efficiency": two / (2.0 * one),
        "samples_per_cpu_s": {"1": cpu1, "2": cpu2},
        "cpu_efficiency": cpu2 / cpu1,
        "per_epoch_samples_per_s": {str(k): v for k, v in per_epoch.items()},
        "runs": runs,
        "note": "weak scaling: the same per-process batch; the first epoch of each run is left "
                "out (warm-up); medians over the other epochs of every round. efficiency = "
                "wall-clock samples/s of 2 processes / (2 x 1 process); cpu_efficiency = samples "
                "per CPU-second of all processes, 2 / 1 (the cost of the all-reduces and of the "
                "smaller per-process batch, whatever the machine's load). The machine is shared "
                "with other jobs: see load_average (before and after).",
    }
    out = ROOT / args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("samples_per_s", "efficiency", "samples_per_cpu_s",
                                              "cpu_efficiency")}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
