#!/usr/bin/env python3
"""Loader benchmark (issue 31, "Speed"): ``nest_rs.Dataset`` against a pandas + numpy loader.

Two datasets, every sample of each:

- ``univ-test``: ETH/UCY fold univ, split test (the bundled files), the sample spec of
  ``weights/eth_ucy-univ.safetensors``;
- ``highd-gen``: one highD-format recording generated with ``--recordings 1 --seed 0``, split
  ``all`` (the one recording), stride 5, the spec of ``weights/highway.safetensors``.

For each it measures, medians over ``--repeats``:

(a) the reference, ``python/scripts/reference_windowing.py``: reading the raw files with pandas
    and building every sample with numpy, collated in batches of 64 in order (one thread);
(b) ``nest_rs.Dataset(..., checkpoint=...)`` (parsing and building every sample, in parallel)
    plus iterating ``ds.batches(batch_size=64, shuffle=True, seed=0, epoch=1)`` (a training
    epoch's order); also in a child process with
    ``RAYON_NUM_THREADS=1`` (one thread, as the reference);
(c) one training step of the PyTorch twin (``nest_torch.bench_worker.train_step``: train
    forward, loss, backward, clipping, AdamW) at batch 64 with one torch thread, on 64 samples
    of the same data (drawn with seed 0).

Before timing, the arrays of the reference and of ``nest_rs`` are checked equal (sample ids,
agent ids, target frames, every tensor, ``np.array_equal``): every batch of
``ds.batches(64, shuffle=False)`` against the reference's in-order batches, and the first
shuffled batches of (b) against the reference's collation of the same samples. The loader's
share of a training step is ``(a or b seconds) / batches / step seconds``: the construction
amortised over one epoch plus the batch iteration; ``share_iteration`` counts the iteration
only (what every later epoch costs).

Writes JSON (``--out``, default ``docs/bench/loader.json``) with the machine, the versions, the
counts, every timing, the medians, the speedups and the command.

Without ``nest_rs`` (before the module exists) ``--stand-in-xtask BIN`` times ``BIN data batch
--samples <all>`` (process start, checkpoint read, building, collating one batch, writing the
file) in place of (b), checks the reference against that file, and writes to a temporary file
unless ``--out`` is given: a development aid, not the benchmark.

Run from the repository root::

    python python/scripts/bench_loader.py                     # ~3 min on 2 cores
    python python/scripts/bench_loader.py --repeats 1 --steps 3 --out /tmp/loader.json   # quick
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))
_spec = importlib.util.spec_from_file_location("reference_windowing", Path(__file__).with_name("reference_windowing.py"))
rw = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = rw
_spec.loader.exec_module(rw)

BATCH = 64
#: Shuffled batches of nest_rs checked against the reference (every in-order batch is).
SHUFFLED_CHECKED = 20
ETH_ROOT = REPO / "crates" / "nest-data" / "data" / "eth_ucy"
CASES = {
    "univ-test": {
        "dataset": "eth_ucy",
        "checkpoint": "weights/eth_ucy-univ.safetensors",
        "fold": "univ",
        "split": "test",
    },
    "highd-gen": {
        "dataset": "highd",
        "checkpoint": "weights/highway.safetensors",
        "split": "all",
        "stride": 5,
    },
}
ARRAYS = ("agents", "agent_mask", "agent_valid", "agent_class", "future", "future_mask", "lanes", "lane_valid")


def import_nest_rs():
    try:
        import nest_rs  # noqa: PLC0415
    except ImportError:
        return None
    return nest_rs


# ----------------------------------------------------------------------------------------------
# The three loaders
# ----------------------------------------------------------------------------------------------


def reference(name: str, highd: Path) -> "rw._Reference":
    case = CASES[name]
    spec = rw.spec_from_checkpoint(REPO / case["checkpoint"], case["dataset"])
    if case["dataset"] == "eth_ucy":
        return rw.EthUcyReference.load(ETH_ROOT, case["fold"], case["split"], spec)
    return rw.HighdReference.load(highd, spec, stride=case["stride"])


def time_reference(name: str, highd: Path) -> dict:
    """(a): load + every batch of 64, in order."""
    t0 = time.perf_counter()
    ref = reference(name, highd)
    t1 = time.perf_counter()
    batches = sum(1 for _ in ref.batches(BATCH))
    t2 = time.perf_counter()
    return {"load_s": t1 - t0, "build_s": t2 - t1, "total_s": t2 - t0, "samples": len(ref), "batches": batches}


def module_dataset(nest_rs, name: str, highd: Path):
    case = CASES[name]
    ckpt = str(REPO / case["checkpoint"])
    if case["dataset"] == "eth_ucy":
        return nest_rs.Dataset("eth_ucy", fold=case["fold"], split=case["split"], checkpoint=ckpt)
    return nest_rs.Dataset("highd", path=str(highd), split=case["split"], stride=case["stride"], checkpoint=ckpt)


def time_module(nest_rs, name: str, highd: Path) -> dict:
    """(b): ``Dataset(...)`` + every batch of ``ds.batches(64)``."""
    t0 = time.perf_counter()
    ds = module_dataset(nest_rs, name, highd)
    t1 = time.perf_counter()
    batches = sum(1 for _ in ds.batches(batch_size=BATCH, shuffle=True, seed=0, epoch=1))
    t2 = time.perf_counter()
    return {"construct_s": t1 - t0, "iterate_s": t2 - t1, "total_s": t2 - t0, "samples": len(ds), "batches": batches}


def xtask_command(xtask: Path, name: str, highd: Path, out: Path) -> list[str]:
    case = CASES[name]
    cmd = [str(xtask), "data", "batch", "--checkpoint", case["checkpoint"], "--split", case["split"]]
    if case["dataset"] == "highd":
        cmd += ["--path", str(highd), "--stride", str(case["stride"])]
    return cmd + ["--samples", str(10**9), "--out", str(out)]


def time_xtask(xtask: Path, name: str, highd: Path, out: Path) -> dict:
    """The stand-in for (b) before nest_rs exists."""
    t0 = time.perf_counter()
    subprocess.run(xtask_command(xtask, name, highd, out), check=True, capture_output=True, cwd=REPO)
    return {"total_s": time.perf_counter() - t0}


# ----------------------------------------------------------------------------------------------
# Equality
# ----------------------------------------------------------------------------------------------


def compare(ref: dict, other: dict, what: str) -> None:
    """Raises ``AssertionError`` naming the first difference."""
    if ref["sample_ids"] != list(other["sample_ids"]):
        raise AssertionError(f"{what}: sample ids differ")
    if ref["agent_ids"] != [list(a) for a in other["agent_ids"]]:
        raise AssertionError(f"{what}: agent ids differ")
    if not np.array_equal(ref["frames"], np.asarray(other["frames"], dtype=np.float64)):
        raise AssertionError(f"{what}: target frames differ")
    for k in ARRAYS:
        if (k in ref) != (k in other):
            raise AssertionError(f"{what}: {k} in one batch only")
        if k in ref and not (ref[k].shape == np.shape(other[k]) and np.array_equal(ref[k], np.asarray(other[k]))):
            raise AssertionError(f"{what}: {k} differs")


def check_module(nest_rs, name: str, highd: Path) -> dict:
    ref = reference(name, highd)
    ds = module_dataset(nest_rs, name, highd)
    if len(ds) != len(ref):
        raise AssertionError(f"{name}: nest_rs has {len(ds)} samples, the reference {len(ref)}")
    it = ds.batches(batch_size=BATCH, shuffle=False)
    n = 0
    for i, (a, b) in enumerate(zip(ref.batches(BATCH), it)):
        compare(a, b, f"{name} batch {i}")
        n += 1
    if n != len(it) or n != -(-len(ref) // BATCH):
        raise AssertionError(f"{name}: {n} batches compared, nest_rs yields {len(it)}")
    # The shuffled batches that (b) times: the reference collates the same samples.
    shuffled = 0
    position = {sid: i for i, sid in enumerate(ds.sample_ids)}
    for b in ds.batches(batch_size=BATCH, shuffle=True, seed=0, epoch=1):
        compare(ref.collate([position[s] for s in b["sample_ids"]]), b, f"{name} shuffled batch {shuffled}")
        shuffled += 1
        if shuffled == SHUFFLED_CHECKED:
            break
    return {"against": "nest_rs.Dataset.batches(64): every batch of shuffle=False, the first "
            f"{shuffled} of shuffle=True seed=0 epoch=1", "batches": n, "samples": len(ref), "equal": True}


def check_xtask(xtask: Path, name: str, highd: Path, tmp: Path) -> dict:
    from safetensors.numpy import load_file  # noqa: PLC0415

    out = tmp / f"{name}.safetensors"
    subprocess.run(xtask_command(xtask, name, highd, out), check=True, capture_output=True, cwd=REPO)
    with open(out, "rb") as f:
        (k,) = struct.unpack("<Q", f.read(8))
        meta = json.loads(f.read(k))["__metadata__"]
    rust = {**load_file(str(out)), **{m: json.loads(meta[m]) for m in ("sample_ids", "agent_ids", "frames")}}
    ref = reference(name, highd)
    n_pad = rust["agents"].shape[1]
    l_pad = rust["lane_valid"].shape[1] if "lane_valid" in rust else None
    compare(ref.collate(range(len(ref)), n_agents=n_pad, n_lanes=l_pad), rust, name)
    return {"against": "xtask data batch (one batch of every sample)", "samples": len(ref), "equal": True}


# ----------------------------------------------------------------------------------------------
# Training step
# ----------------------------------------------------------------------------------------------


def time_train_step(name: str, highd: Path, steps: int, warmup: int) -> dict:
    import torch  # noqa: PLC0415

    import nest_torch  # noqa: PLC0415
    from nest_torch.bench_worker import make_optimizer, train_step  # noqa: PLC0415

    torch.set_num_threads(1)
    ref = reference(name, highd)
    idx = sorted(np.random.default_rng(0).choice(len(ref), size=min(BATCH, len(ref)), replace=False).tolist())
    b = ref.collate(idx)
    tensors = {k: torch.from_numpy(b[k]) for k in ARRAYS if k in b}
    batch = nest_torch.Batch(sample_ids=b["sample_ids"], dt=b["dt"], **tensors)
    model = nest_torch.load(REPO / CASES[name]["checkpoint"])
    opt = make_optimizer(model)
    gen = torch.Generator().manual_seed(0)
    seconds = []
    for i in range(warmup + steps):
        t0 = time.perf_counter()
        train_step(model, opt, batch, gen)
        if i >= warmup:
            seconds.append(time.perf_counter() - t0)
    return {"batch": len(idx), "agents_padded": int(b["agents"].shape[1]), "torch_threads": 1, "warmup": warmup,
            "seconds": seconds, "median_s": statistics.median(seconds)}


# ----------------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------------


def machine() -> dict:
    cpu = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "cpu": cpu or platform.processor(),
        "logical_cpus": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def versions(nest_rs) -> dict:
    import pandas  # noqa: PLC0415
    import torch  # noqa: PLC0415

    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True, cwd=REPO).stdout.strip())
    except OSError:
        commit, dirty = None, None
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pandas.__version__,
        "torch": torch.__version__,
        "nest_rs": None if nest_rs is None else getattr(nest_rs, "__version__", "unknown"),
        "nest_rs_file": None if nest_rs is None else getattr(nest_rs, "__file__", None),
        "git_commit": commit,
        "git_dirty": dirty,
    }


def med(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def child(name: str, highd: Path, repeats: int) -> int:
    """``--child``: (b) only, printed as JSON (run with ``RAYON_NUM_THREADS=1``)."""
    nest_rs = import_nest_rs()
    runs = [time_module(nest_rs, name, highd) for _ in range(repeats)]
    print(json.dumps(runs))
    return 0


def generate_highd(nest_rs, xtask: Path | None, out: Path) -> None:
    if nest_rs is not None:
        nest_rs.generate_highd(str(out), recordings=1, seed=0)
    elif xtask is not None:
        subprocess.run([str(xtask), "data", "generate-highd", "--out", str(out), "--recordings", "1", "--seed", "0"],
                       check=True, capture_output=True, cwd=REPO)
    else:
        raise SystemExit("no nest_rs and no --stand-in-xtask: cannot generate the highD recording (or pass --highd)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of the reference (a)")
    p.add_argument("--module-repeats", type=int, default=5, help="timed repeats of nest_rs (b)")
    p.add_argument("--steps", type=int, default=10, help="timed training steps (c), after 2 warm-up steps")
    p.add_argument("--highd", type=Path, help="the generated recording's directory (default: generate one)")
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ", ".join(CASES))
    p.add_argument("--out", type=Path, help="JSON output (default docs/bench/loader.json)")
    p.add_argument("--no-single-thread", action="store_true", help="skip (b) with RAYON_NUM_THREADS=1")
    p.add_argument("--stand-in-xtask", type=Path, help="without nest_rs: time this xtask binary instead (development)")
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return child(args.child, args.highd, args.module_repeats)

    os.chdir(REPO)
    nest_rs = import_nest_rs()
    stand_in = nest_rs is None
    if stand_in and args.stand_in_xtask is None:
        raise SystemExit("nest_rs is not importable; pass --stand-in-xtask BIN to time `xtask data batch` instead")
    cases = [c for c in args.cases.split(",") if c]
    tmp = Path(tempfile.mkdtemp(prefix="bench-loader-"))
    highd = args.highd
    if highd is None and "highd-gen" in cases:
        highd = tmp / "highd-gen"
        generate_highd(nest_rs, args.stand_in_xtask, highd)
    out = args.out or (tmp / "loader-standin.json" if stand_in else REPO / "docs" / "bench" / "loader.json")

    report = {
        "what": "issue 31 Speed: every sample of each dataset through nest_rs.Dataset + batches(64) against the "
        "pandas + numpy reference (python/scripts/reference_windowing.py), and the loader's share of one "
        "PyTorch training step at batch 64 (1 torch thread)",
        "command": "python " + " ".join([os.path.relpath(__file__, REPO), *(argv if argv is not None else sys.argv[1:])]),
        "stand_in": stand_in,
        "machine": machine(),
        "versions": versions(nest_rs),
        "batch_size": BATCH,
        "repeats": {"reference": args.repeats, "module": args.module_repeats, "train_steps": args.steps},
        "cases": {},
    }
    if stand_in:
        report["note"] = ("nest_rs absent: (b) is `xtask data batch` as a development stand-in (process start, "
                          "checkpoint read, build, one collate, file write), not the benchmark")
    for name in cases:
        case = dict(CASES[name])
        if case["dataset"] == "highd":
            case["path"] = str(highd)
        print(f"[{name}] checking the reference against {'xtask' if stand_in else 'nest_rs'} ...", flush=True)
        check = (check_xtask(args.stand_in_xtask, name, highd, tmp) if stand_in
                 else check_module(nest_rs, name, highd))
        print(f"[{name}] equal: {check['samples']} samples", flush=True)
        ref_runs = []
        for r in range(args.repeats):
            ref_runs.append(time_reference(name, highd))
            print(f"[{name}] reference run {r + 1}: {ref_runs[-1]['total_s']:.2f} s", flush=True)
        entry = {"config": case, "check": check, "samples": ref_runs[0]["samples"], "batches": ref_runs[0]["batches"],
                 "reference": {"runs": ref_runs, "median_total_s": med(ref_runs, "total_s"),
                               "median_load_s": med(ref_runs, "load_s"), "median_build_s": med(ref_runs, "build_s")}}
        n_batches = entry["batches"]
        if stand_in:
            runs = [time_xtask(args.stand_in_xtask, name, highd, tmp / f"{name}-t.safetensors")
                    for _ in range(args.module_repeats)]
            entry["xtask_stand_in"] = {"runs": runs, "median_total_s": med(runs, "total_s")}
            entry["speedup_vs_stand_in"] = entry["reference"]["median_total_s"] / entry["xtask_stand_in"]["median_total_s"]
        else:
            runs = [time_module(nest_rs, name, highd) for _ in range(args.module_repeats)]
            mod = {"threads": "default (rayon: all cores)", "runs": runs, "median_total_s": med(runs, "total_s"),
                   "median_construct_s": med(runs, "construct_s"), "median_iterate_s": med(runs, "iterate_s")}
            entry["module"] = mod
            entry["speedup"] = entry["reference"]["median_total_s"] / mod["median_total_s"]
            if not args.no_single_thread:
                env = {**os.environ, "RAYON_NUM_THREADS": "1"}
                res = subprocess.run([sys.executable, __file__, "--child", name, "--highd", str(highd or ""),
                                      "--module-repeats", str(args.module_repeats)],
                                     check=True, capture_output=True, text=True, env=env, cwd=REPO)
                runs1 = json.loads(res.stdout.strip().splitlines()[-1])
                entry["module_single_thread"] = {"threads": "RAYON_NUM_THREADS=1", "runs": runs1,
                                                 "median_total_s": med(runs1, "total_s"),
                                                 "median_construct_s": med(runs1, "construct_s"),
                                                 "median_iterate_s": med(runs1, "iterate_s")}
                entry["speedup_single_thread"] = entry["reference"]["median_total_s"] / med(runs1, "total_s")
        print(f"[{name}] training step x {args.steps} ...", flush=True)
        step = time_train_step(name, highd, args.steps, warmup=2)
        entry["train_step"] = step
        s = step["median_s"]
        shares = {"reference": entry["reference"]["median_total_s"] / n_batches / s}
        if stand_in:
            shares["xtask_stand_in"] = entry["xtask_stand_in"]["median_total_s"] / n_batches / s
        else:
            shares["module"] = entry["module"]["median_total_s"] / n_batches / s
            shares["module_iteration"] = entry["module"]["median_iterate_s"] / n_batches / s
            if "module_single_thread" in entry:
                shares["module_single_thread"] = entry["module_single_thread"]["median_total_s"] / n_batches / s
        entry["loader_share_of_step"] = shares
        report["cases"][name] = entry

    if not stand_in and report["cases"]:
        ref_total = sum(c["reference"]["median_total_s"] for c in report["cases"].values())
        mod_total = sum(c["module"]["median_total_s"] for c in report["cases"].values())
        report["overall"] = {"reference_s": ref_total, "module_s": mod_total, "speedup": ref_total / mod_total}
    report["machine"]["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print_summary(report)
    print(f"wrote {os.path.relpath(out, REPO) if out.is_relative_to(REPO) else out}")
    return 0


def print_summary(report: dict) -> None:
    print()
    print("| dataset | samples | batches | reference s | loader s | speedup | train step s | loader share | reference share |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, c in report["cases"].items():
        if report["stand_in"]:
            loader, speed, share = (c["xtask_stand_in"]["median_total_s"], c["speedup_vs_stand_in"],
                                    c["loader_share_of_step"]["xtask_stand_in"])
        else:
            loader, speed, share = c["module"]["median_total_s"], c["speedup"], c["loader_share_of_step"]["module"]
        print(f"| {name} | {c['samples']} | {c['batches']} | {c['reference']['median_total_s']:.2f} | {loader:.3f} | "
              f"{speed:.1f}x | {c['train_step']['median_s']:.3f} | {100 * share:.2f} % | "
              f"{100 * c['loader_share_of_step']['reference']:.1f} % |")
        if "module_single_thread" in c:
            print(f"|   (nest_rs, RAYON_NUM_THREADS=1) | | | | {c['module_single_thread']['median_total_s']:.3f} | "
                  f"{c['speedup_single_thread']:.1f}x | | {100 * c['loader_share_of_step']['module_single_thread']:.2f} % | |")
    if report["stand_in"]:
        print("(stand-in: `xtask data batch` in place of nest_rs; not the benchmark)")


if __name__ == "__main__":
    raise SystemExit(main())
