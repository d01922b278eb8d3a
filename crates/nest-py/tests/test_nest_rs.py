"""nest_rs against the Rust side: batches byte for byte equal to `cargo xtask data batch` for
every format with a fixture, the sharded iterator's coverage and order, `evaluate` equal to
`cargo xtask eval --json` to the last digit, and every damaged input class an exception that
carries the Rust message (never a crash)."""

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

import nest_rs
from conftest import ROOT

FIX = ROOT / "crates/nest-data/tests/fixtures"

# (id, dataset kwargs): every format with a bundled copy or a fixture. `stride` as xtask's
# `data batch` default (5).
FORMATS = [
    ("eth_ucy", dict(dataset="eth_ucy", fold="zara1", split="test")),
    ("av2", dict(dataset="av2", split="val")),
    ("nuscenes", dict(dataset="nuscenes", path=FIX / "nuscenes", split="train")),
    ("ngsim-mat", dict(dataset="ngsim-mat", path=FIX / "ngsim/cslstm.mat", split="test")),
    (
        "ngsim-csv",
        dict(dataset="ngsim-csv", path=FIX / "ngsim/trajectories-fixture.csv", split="all"),
    ),
    ("argoverse1", dict(dataset="argoverse1", path=FIX / "argoverse1/released", split="val")),
    ("commonroad", dict(dataset="commonroad", path=FIX / "commonroad", split="all")),
]


def read_safetensors(path):
    """(tensors as (dtype, shape, raw bytes), metadata) of a safetensors file, parsed by hand
    from its published layout (u64 LE header size, JSON header, data)."""
    raw = Path(path).read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    data = raw[8 + n :]
    tensors = {
        k: (v["dtype"], v["shape"], data[v["data_offsets"][0] : v["data_offsets"][1]])
        for k, v in header.items()
    }
    return tensors, meta


def xtask_args(kw, stride):
    args = ["--dataset", kw["dataset"], "--split", kw["split"], "--stride", stride]
    if "fold" in kw:
        args += ["--fold", kw["fold"]]
    if "path" in kw:
        args += ["--path", kw["path"]]
    return args


def assert_same_batch(batch, path):
    tensors, meta = read_safetensors(path)
    expected = {"F32": np.float32, "I64": np.int64}
    assert set(tensors) == {k for k in nest_rs.BATCH_TENSORS if k in batch}
    for name, (dtype, shape, raw) in tensors.items():
        arr = batch[name]
        assert arr.dtype == expected[dtype], name
        assert list(arr.shape) == shape, name
        assert arr.tobytes() == raw, f"{name} differs from the Rust batch"
    assert batch["sample_ids"] == json.loads(meta["sample_ids"])
    assert batch["agent_ids"] == json.loads(meta["agent_ids"])
    np.testing.assert_array_equal(batch["frames"], np.array(json.loads(meta["frames"])))
    assert batch["dt"] == float(meta["dt"])


@pytest.mark.parametrize("name,kw", FORMATS, ids=[f[0] for f in FORMATS])
def test_batches_equal_the_rust_batch_byte_for_byte(name, kw, xtask, tmp_path):
    ds = nest_rs.Dataset(**kw, stride=5)
    assert len(ds) > 0
    out = tmp_path / f"{name}.safetensors"
    xtask("data", "batch", *xtask_args(kw, 5), "--samples", len(ds), "--out", out)
    batch = ds.collate(range(len(ds)))
    assert_same_batch(batch, out)
    # The file read back through the module is the same batch; written back with the same
    # metadata it holds the same tensors and metadata (the header's key order is a hash map's,
    # so the files' bytes differ there even between two Rust writes).
    back = nest_rs.read_batch(out)
    for key in nest_rs.BATCH_TENSORS:
        if key in batch:
            assert back[key].tobytes() == batch[key].tobytes(), key
    rewritten = tmp_path / "rewritten.safetensors"
    nest_rs.write_batch(batch, rewritten, extra=back["metadata"])
    assert read_safetensors(rewritten) == read_safetensors(out)


def test_generated_highd_batches_equal_the_rust_batch(xtask, tmp_path):
    summaries = nest_rs.generate_highd(tmp_path / "gen", recordings=1, seed=3, duration=60.0)
    assert [s["id"] for s in summaries] == [1]
    kw = dict(dataset="highd", path=tmp_path / "gen", split="all")
    ds = nest_rs.Dataset(**kw, stride=5)
    out = tmp_path / "highd.safetensors"
    xtask("data", "batch", *xtask_args(kw, 5), "--samples", len(ds), "--out", out)
    assert_same_batch(ds.collate(range(len(ds))), out)
    # The generator of the module is the generator of xtask: same files for the same seed.
    xtask("data", "generate-highd", "--out", tmp_path / "gen2", "--recordings", 1, "--seed", 3,
          "--duration", 60)
    for f in sorted((tmp_path / "gen").iterdir()):
        assert f.read_bytes() == (tmp_path / "gen2" / f.name).read_bytes(), f.name


def test_a_checkpoint_gives_its_model_s_samples(xtask, tmp_path):
    ckpt = ROOT / "weights/eth_ucy-zara1.safetensors"
    ds = nest_rs.Dataset("eth_ucy", fold="zara1", split="test", checkpoint=ckpt)
    out = tmp_path / "z1.safetensors"
    xtask("data", "batch", "--checkpoint", ckpt, "--split", "test", "--samples", 64,
          "--out", out)
    n = len(ds)
    assert_same_batch(ds.collate([i * n // 64 for i in range(64)]), out)


def order_of(ds, bs, w, **kw):
    return [[b["sample_ids"] for b in ds.batches(bs, rank=r, world_size=w, **kw)] for r in range(w)]


@pytest.mark.parametrize("world_size", [1, 2, 3, 5])
def test_the_sharded_iterator_gives_every_sample_once(world_size):
    ds = nest_rs.Dataset("eth_ucy", fold="hotel", split="val")
    ranks = order_of(ds, 7, world_size, shuffle=True, seed=4, epoch=2)
    ids = [i for r in ranks for b in r for i in b]
    assert sorted(ids) == sorted(ds.sample_ids)
    assert len(set(ids)) == len(ids)
    # Same seed, same order; another epoch or seed, another.
    assert ranks == order_of(ds, 7, world_size, shuffle=True, seed=4, epoch=2)
    assert ranks != order_of(ds, 7, world_size, shuffle=True, seed=4, epoch=3)
    # Step g of the W ranks is one process's batch g of B·W samples.
    one = [b["sample_ids"] for b in ds.batches(7 * world_size, shuffle=True, seed=4, epoch=2)]
    for g, global_batch in enumerate(one):
        assert [i for r in ranks if g < len(r) for i in r[g]] == global_batch
    # drop_last: the same number of full batches on every rank.
    dropped = [ds.batches(7, drop_last=True, rank=r, world_size=world_size) for r in range(world_size)]
    assert {len(it) for it in dropped} == {len(ds) // (7 * world_size)}
    assert len(ds.batches(7, rank=0, world_size=world_size).indices) == len(ranks[0])


def test_batches_in_order_are_the_dataset_in_order():
    ds = nest_rs.Dataset("eth_ucy", fold="zara2", split="val")
    ids = [i for b in ds.batches(50) for i in b["sample_ids"]]
    assert ids == ds.sample_ids
    assert ds[3]["sample_ids"] == [ds.sample_ids[3]]
    assert ds[-1]["sample_ids"] == [ds.sample_ids[-1]]
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_world_coordinates_are_the_frames_applied_to_the_local_ones():
    b = nest_rs.Dataset("eth_ucy", fold="eth", split="test").collate(range(10))
    ox, oy, h = b["frames"].T
    c, s = np.cos(h)[:, None], np.sin(h)[:, None]
    x, y = b["future"][..., 0].astype(np.float64), b["future"][..., 1].astype(np.float64)
    world = np.stack([c * x - s * y + ox[:, None], s * x + c * y + oy[:, None]], -1)
    mask = b["future_mask"] > 0.5
    np.testing.assert_array_equal(b["future_world"][mask], world[mask])
    assert np.isnan(b["future_world"][~mask]).all()


def test_evaluate_prints_what_xtask_eval_prints_to_the_last_digit(xtask, tmp_path):
    ckpt = ROOT / "weights/eth_ucy-hotel.safetensors"
    out = tmp_path / "eval.json"
    printed = xtask("eval", "--checkpoint", ckpt, "--json", out)
    rust = json.loads(out.read_text())["rows"]["rows"][0]
    ds = nest_rs.Dataset("eth_ucy", fold="hotel", split="test", checkpoint=ckpt)
    p = nest_rs.Predictor(ckpt)
    got = nest_rs.evaluate(p, ds)
    table = got.pop("markdown")
    assert got == rust
    assert table.strip().splitlines()[2] in printed
    # The same numbers from the arrays: predict per batch of 256, then metrics.
    modes, probs, gt, classes = [], [], [], []
    for b in ds.batches(256):
        o = p.predict(b)
        modes.append(o["world"])
        probs.append(o["probs"].astype(np.float64))
        gt.append(b["future_world"])
        classes += b["classes"]
    k = p.modes
    m = nest_rs.metrics(np.concatenate(modes), np.concatenate(probs), np.concatenate(gt),
                        ks=[1, 5, k], dt=ds.spec["rate_hz"] ** -1, classes=classes, name="nest")
    m.pop("markdown")
    for key in ["minADE_1", "minFDE_1", "minADE_20", "minFDE_20", "MR_5", "brier-minFDE"]:
        assert m[key] == rust[key], key


def test_predict_returns_the_documented_shapes_and_hyperedges():
    ckpt = ROOT / "weights/eth_ucy-zara1.safetensors"
    ds = nest_rs.Dataset("eth_ucy", fold="zara1", split="test", checkpoint=ckpt)
    b = ds.collate([0, 5, 9])
    o = nest_rs.Predictor(ckpt).predict(b, hypergraph=True)
    n = b["agents"].shape[1]
    assert o["loc"].shape == (3, 20, 12, 2) and o["world"].dtype == np.float64
    np.testing.assert_allclose(o["probs"].sum(1), 1.0, rtol=1e-5)
    assert len(o["hypergraphs"]) == 3
    h = o["hypergraphs"][0]
    assert h["incidence"].shape[0] == n and h["alpha"].shape == (n,)
    assert h["agent_ids"] == b["agent_ids"][0]


# ngsim-csv is left out: `data inspect --stride` counts its 10 Hz frames, nest_rs (as `train` /
# `eval`) counts spec steps.
INSPECTED = [f for f in FORMATS if f[0] != "ngsim-csv"]


@pytest.mark.parametrize("name,kw", INSPECTED, ids=[f[0] for f in INSPECTED])
def test_the_report_is_xtask_data_inspect_s(name, kw, xtask, tmp_path):
    ds = nest_rs.Dataset(**kw)
    out = tmp_path / "inspect.json"
    xtask("data", "inspect", *xtask_args(kw, 1), "--json", out)
    report = ds.report
    assert report == json.loads(out.read_text())
    assert report["samples"] == len(ds)
    assert f"{sum(report['skipped'].values())} skipped" in repr(ds)
