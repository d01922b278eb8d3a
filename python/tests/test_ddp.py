"""Data-parallel training (issue 31): ``nest_torch.train`` under ``torchrun`` with 2 gloo
processes equals one process on the same global batch; run-folder refusals; the pieces that
make it so (``LossNorm``, ``KeyedDraws``, the sharded sampler).

Data: ``nest_rs.Dataset("eth_ucy", fold="zara1")`` (80 evenly spaced training samples) when
``nest_rs`` imports, else the golden batch file ``tests/golden/batches/highway-test-48``
(48 highway samples, lanes included) through :class:`nest_torch.data.BatchFileDataset`.
A tiny configuration keeps each run at a few seconds on 2 cores.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from safetensors.torch import load_file  # noqa: E402

import nest_torch  # noqa: E402
from nest_torch import NestConfig, NestModel  # noqa: E402
from nest_torch.data import (  # noqa: E402
    BatchFileDataset,
    NestDataset,
    ShardedBatchSampler,
    have_nest_rs,
    shard,
)
from nest_torch.draws import KeyedDraws  # noqa: E402
from nest_torch.loss import LossNorm, model_loss  # noqa: E402

PYTHON_DIR = Path(__file__).resolve().parents[1]
ROOT = PYTHON_DIR.parent
GOLDEN = ROOT / "tests" / "golden" / "batches"
HIGHWAY_48 = GOLDEN / "highway-test-48.safetensors"
ZARA1 = ROOT / "weights" / "eth_ucy-zara1.safetensors"
NEST_RS = have_nest_rs()

#: Global batch 8 on 80 samples (nest_rs) = 10 steps an epoch; 12 on 48 (batch file) = 4.
STEPS = 20
TOL = 1e-5


def tiny_config(highway: bool) -> dict:
    """A small NestConfig with every module of the full model (t_h/t_f of the data)."""
    cfg = {
        "hidden": 16, "heads": 2, "encoder_layers": 1, "ffn_hidden": 32, "lane_layers": 1,
        "hyperedges": 4, "modes": 3, "pooling_iterations": 2, "max_agents": 16,
        "readout": "target_relative",
        "size_prior": {"weight": 1.0, "target": {"members": 3.0}},
    }
    cfg.update({"t_h": 16, "t_f": 25, "clustering": {"anchored": {"sigma": 10.0}}} if highway
               else {"t_h": 8, "t_f": 12, "clustering": {"anchored": {"sigma": 5.0}}})
    NestConfig.from_dict(cfg).validate()
    return cfg


def data_args() -> tuple[list[str], int, int]:
    """(the data options, global batch, epochs) of a 20-step run."""
    if NEST_RS:
        return ["--dataset", "eth_ucy", "--fold", "zara1", "--train-limit", "80"], 8, 2
    if not HIGHWAY_48.exists():
        pytest.skip(f"nest_rs is not importable and {HIGHWAY_48} is missing")
    return ["--batch-file", str(HIGHWAY_48)], 12, 5


def env(threads: int = 1) -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(PYTHON_DIR), e.get("PYTHONPATH", "")])
    e["OMP_NUM_THREADS"] = str(threads)
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        e.pop(key, None)
    return e


def run_train(args: list[str], procs: int = 1, check: bool = True) -> subprocess.CompletedProcess:
    if procs == 1:
        cmd = [sys.executable, "-m", "nest_torch.train"]
    else:
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               "--nproc_per_node", str(procs), "-m", "nest_torch.train"]
    p = subprocess.run(cmd + args + ["--threads", "1"], env=env(), cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    if check and p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd + args)} failed ({p.returncode}):\n{p.stderr[-4000:]}")
    return p


def key_bias_slice(name: str, t: torch.Tensor) -> slice | None:
    """The key part of an attention ``in_proj_bias``: softmax is invariant to it, so its exact
    gradient is 0 and what it gets is rounding noise, which AdamW normalises to steps of size
    ``lr`` (any two summation orders give other values; Rust's too)."""
    if name.endswith("in_proj_bias"):
        d = t.shape[0] // 3
        return slice(d, 2 * d)
    return None


def compare(a: dict, b: dict) -> dict[str, tuple[float, str]]:
    """Per tensor (key biases left out), the largest ``‖a − b‖ / ‖a‖`` (``"norm"``) and the
    largest ``max |a − b| / max |a|`` (``"max"``), each with its tensor's name."""
    worst = {"norm": (0.0, ""), "max": (0.0, "")}
    assert set(a) == set(b)
    for name in sorted(a):
        x, y = a[name].double().clone(), b[name].double().clone()
        cut = key_bias_slice(name, x)
        if cut is not None:
            x[cut] = 0.0
            y[cut] = 0.0
        if float(x.abs().max()) == 0.0:
            continue
        for kind, r in (("norm", float((x - y).norm() / x.norm())),
                        ("max", float((x - y).abs().max() / x.abs().max()))):
            if r > worst[kind][0]:
                worst[kind] = (r, name)
    return worst


@pytest.fixture(scope="module")
def config_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "tiny.json"
    path.write_text(json.dumps(tiny_config(highway=not NEST_RS)))
    return path


def test_two_gloo_processes_equal_one_process(tmp_path: Path, config_file: Path) -> None:
    data, global_batch, epochs = data_args()
    common = data + ["--config", str(config_file), "--epochs", str(epochs), "--no-val",
                     "--seed", "3"]
    one, two = tmp_path / "one", tmp_path / "two"
    run_train(common + ["--out", str(one), "--batch-size", str(global_batch)], procs=1)
    run_train(common + ["--out", str(two), "--batch-size", str(global_batch // 2)], procs=2)
    log1 = [json.loads(line) for line in (one / "log.jsonl").read_text().splitlines()]
    log2 = [json.loads(line) for line in (two / "log.jsonl").read_text().splitlines()]
    assert log1[-1]["step"] == log2[-1]["step"] == STEPS
    assert log2[-1]["processes"] == 2 and log1[-1]["processes"] == 1
    for r1, r2 in zip(log1, log2):
        assert r1["train_loss"] == pytest.approx(r2["train_loss"], rel=1e-5)
        assert r1["grad_norm"] == pytest.approx(r2["grad_norm"], rel=1e-5)
    a, b = load_file(one / "last.safetensors"), load_file(two / "last.safetensors")
    worst = compare(a, b)
    # 1e-5 relative per tensor; element-wise the key projections of attention (whose gradient
    # is a difference of nearly equal terms, the same shift invariance as the key bias) reach
    # about 1e-5 of their tensor's largest value: 1e-4 for those.
    assert worst["norm"][0] < TOL, f"{worst['norm'][1]}: {worst['norm'][0]:.3g} after {STEPS} steps"
    assert worst["max"][0] < 10 * TOL, f"{worst['max'][1]}: {worst['max'][0]:.3g} after {STEPS} steps"
    print(f"after {STEPS} steps: {worst}")
    # The checkpoint loads in the twin (the Rust format); the options record the global batch.
    nest_torch.load(two / "last.safetensors")
    opts = json.loads((two / "options.json").read_text())
    assert opts["batch_size"] == global_batch and opts["run"]["trainer"] == "nest_torch.train"


def test_resume_on_different_options_is_refused(tmp_path: Path, config_file: Path) -> None:
    data, global_batch, _ = data_args()
    out = tmp_path / "run"
    base = data + ["--config", str(config_file), "--out", str(out), "--no-val",
                   "--batch-size", str(global_batch)]
    run_train(base + ["--epochs", "1"])
    committed = (out / "resume.safetensors").read_bytes()
    # A second run into the folder without --resume.
    p = run_train(base + ["--epochs", "1"], check=False)
    assert p.returncode == 2 and "already holds a run" in p.stderr
    # --resume with other options: every difference listed, nothing written.
    p = run_train(data + ["--out", str(out), "--resume", "--lr", "0.01", "--seed", "7",
                          "--epochs", "2"], check=False)
    assert p.returncode == 2, p.stderr
    assert "--resume would change the run" in p.stderr
    assert "--lr: run has" in p.stderr and "--seed: run has 0, given 7" in p.stderr
    other = dict(tiny_config(highway=not NEST_RS), hidden=24)
    other_cfg = tmp_path / "other.json"
    other_cfg.write_text(json.dumps(other))
    p = run_train(["--out", str(out), "--resume", "--config", str(other_cfg)], check=False)
    assert p.returncode == 2 and "config.hidden: run has 16, given 24" in p.stderr
    p = run_train(["--out", str(out), "--resume", "--epochs", "0"], check=False)
    assert p.returncode == 2 and "--epochs may only grow" in p.stderr
    assert (out / "resume.safetensors").read_bytes() == committed
    # A held lock refuses a second writer, naming the holder.
    with open(out / "lock", "r+") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        f.seek(0)
        f.truncate()
        f.write("pid 1 on test since now (the test)\n")
        f.flush()
        p = run_train(["--out", str(out), "--resume", "--epochs", "2"], check=False)
        assert p.returncode == 2 and "locked by another writer" in p.stderr
        assert "(the test)" in p.stderr
    # The same options (none given) continue the run.
    run_train(["--out", str(out), "--resume", "--epochs", "2"])
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1, 2]


def test_shards_of_the_global_batch() -> None:
    order = list(range(23))
    for w in (1, 2, 3):
        parts = [shard(order, 4, r, w, drop_last=False) for r in range(w)]
        flat = sorted(i for p in parts for b in p for i in b)
        assert flat == order  # every sample once
        dropped = [shard(order, 4, r, w, drop_last=True) for r in range(w)]
        assert all(len(p) == 23 // (4 * w) for p in dropped)
    # global batch 0 of 2 ranks × 4: rank 0 takes 0..4, rank 1 4..8; the rest 7 = 4 + 3.
    assert shard(order, 4, 0, 2, False)[0] == [0, 1, 2, 3]
    assert shard(order, 4, 1, 2, False)[0] == [4, 5, 6, 7]
    assert shard(order, 4, 0, 2, False)[-1] == [16, 17, 18, 19]
    assert shard(order, 4, 1, 2, False)[-1] == [20, 21, 22]


def test_keyed_draws_do_not_depend_on_the_batch() -> None:
    a = KeyedDraws(0, 5, ["s1", "s2", "s3"]).unit("eta", (16, 4))
    b = KeyedDraws(0, 5, ["s3", "s1"]).unit("eta", (9, 4))  # other batch, narrower padding
    assert torch.equal(a[0, :9], b[1]) and torch.equal(a[2, :9], b[0])
    c = KeyedDraws(0, 6, ["s1"]).unit("eta", (16, 4))
    assert not torch.equal(a[0], c[0])  # another step, other draws
    assert float(a.min()) > 0.0 and float(a.max()) <= 1.0


def test_shard_losses_add_up_to_the_batch_loss() -> None:
    if not HIGHWAY_48.exists():
        pytest.skip(f"{HIGHWAY_48} is missing")
    batch = nest_torch.load_batch(HIGHWAY_48).select(list(range(12)))
    torch.manual_seed(0)
    model = NestModel(NestConfig.from_dict(tiny_config(highway=True))).train()
    whole = model_loss(model, batch, sampling="train",
                       generator=KeyedDraws(0, 0, batch.sample_ids))[1]
    halves = [batch.select(list(range(0, 5))), batch.select(list(range(5, 12)))]
    norm = LossNorm.of(halves[0], 4) + LossNorm.of(halves[1], 4)
    assert norm == LossNorm.of(batch, 4)
    parts = [model_loss(model, h, sampling="train", generator=KeyedDraws(0, 0, h.sample_ids),
                        norm=norm)[1] for h in halves]
    assert float(sum(p.total.detach() for p in parts)) == pytest.approx(float(whole.total.detach()), rel=1e-6)
    assert float(sum(p.prior.detach() for p in parts)) == pytest.approx(float(whole.prior.detach()), rel=1e-6)


def test_sampler_batches_are_the_native_loaders() -> None:
    if NEST_RS:
        import nest_rs

        source = nest_rs.Dataset("eth_ucy", fold="zara1", split="val", checkpoint=str(ZARA1))
    else:
        if not HIGHWAY_48.exists():
            pytest.skip(f"nest_rs is not importable and {HIGHWAY_48} is missing")
        source = BatchFileDataset(str(HIGHWAY_48))
    ds = NestDataset(source)
    for rank in range(2):
        sampler = ShardedBatchSampler(ds, 16, seed=4, rank=rank, world_size=2, drop_last=True)
        sampler.set_epoch(2)
        loader = torch.utils.data.DataLoader(ds, batch_sampler=sampler, collate_fn=ds.collate_fn)
        native = source.batches(batch_size=16, shuffle=True, seed=4, epoch=2, drop_last=True,
                                rank=rank, world_size=2)
        got = [b.sample_ids for b in loader]
        want = [list(b["sample_ids"]) for b in native]
        assert got == want and len(got) == len(sampler) > 0
        if NEST_RS:
            break  # one rank is enough on the full split


def test_a_torchrun_checkpoint_evaluates_in_xtask_as_in_the_twin(tmp_path: Path,
                                                                  config_file: Path) -> None:
    """A checkpoint written by a 2-process torchrun run: `cargo xtask eval` (the Rust fast path)
    scores it on zara1's validation split as the twin does on the same batches (its world-frame
    modes scored by nest_rs.metrics), within the twin's parity (2e-6 relative on locations)."""
    if not NEST_RS:
        pytest.skip("nest_rs is not importable")
    xtask = Path(os.environ.get("NEST_XTASK", ROOT / "target" / "release" / "xtask"))
    if not xtask.exists():
        pytest.skip("no xtask binary: run `cargo build --release -p xtask` (or set NEST_XTASK)")
    import numpy as np
    import nest_rs
    from nest_torch.data import batch_from_dict

    data, global_batch, _ = data_args()
    out = tmp_path / "run"
    run_train(data + ["--config", str(config_file), "--epochs", "1", "--no-val", "--seed", "5",
                      "--out", str(out), "--batch-size", str(global_batch // 2)], procs=2)
    ckpt = out / "last.safetensors"
    js = tmp_path / "eval.json"
    subprocess.run([str(xtask), "eval", "--checkpoint", str(ckpt), "--dataset", "eth_ucy",
                    "--fold", "zara1", "--split", "val", "--json", str(js)],
                   cwd=ROOT, check=True, capture_output=True, text=True, timeout=300)
    rust = json.loads(js.read_text())["rows"]["rows"][0]

    model = nest_torch.load(ckpt)
    ds = nest_rs.Dataset("eth_ucy", fold="zara1", split="val", checkpoint=ckpt)
    modes, probs, scales, gt = [], [], [], []
    for d in ds.batches(256):
        o = model.predict(batch_from_dict(d))
        loc = o.loc.double().numpy()                                  # [B, K, T_f, 2]
        ox, oy, h = (d["frames"][:, i][:, None, None] for i in range(3))
        c, s = np.cos(h), np.sin(h)
        world = np.stack([c * loc[..., 0] - s * loc[..., 1] + ox,
                          s * loc[..., 0] + c * loc[..., 1] + oy], -1)
        modes.append(world)
        probs.append(o.probs.double().numpy())
        scales.append(o.scale.double().numpy())
        gt.append(d["future_world"])
    k = model.config.modes
    twin = nest_rs.metrics(np.concatenate(modes), np.concatenate(probs), np.concatenate(gt),
                           scales=np.concatenate(scales), ks=[1, min(5, k), k],
                           dt=1 / ds.spec["rate_hz"], name="nest")
    assert twin["samples"] == rust["samples"] == len(ds)
    for key in [f"minADE_{k}", f"minFDE_{k}", "minADE_1", "minFDE_1", "brier-minFDE"]:
        assert twin[key] == pytest.approx(rust[key], rel=1e-5), key
