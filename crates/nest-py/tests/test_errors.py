"""Every damaged input class of the Rust tests, read through nest_rs, is a Python exception
carrying the Rust message (file, line or row, column), never a crash of the interpreter:
ETH/UCY, highD, NGSIM (CSV and .mat), Argoverse 1 (every defect file of the fixtures),
Argoverse 2 (every damaged table), nuScenes, CommonRoad, batch files, checkpoints, and batch
dicts of the wrong dtype or shape."""

import shutil
from pathlib import Path

import numpy as np
import pytest

import nest_rs
from conftest import ROOT

FIX = ROOT / "crates/nest-data/tests/fixtures"
DATA = ROOT / "crates/nest-data/data"


def raises(exc, *needles, call):
    with pytest.raises(exc) as info:
        call()
    message = str(info.value)
    for needle in needles:
        assert str(needle) in message, f"{needle!r} not in {message!r}"
    return message


def test_an_eth_ucy_coordinate_that_is_not_a_number(tmp_path):
    root = tmp_path / "eth_ucy"
    shutil.copytree(DATA / "eth_ucy", root)
    f = root / "crowds_zara01.txt"
    lines = f.read_text().splitlines()
    fields = lines[6].split()
    fields[2] = "x1.5"
    lines[6] = "\t".join(fields)
    f.write_text("\n".join(lines) + "\n")
    raises(nest_rs.DataError, "crowds_zara01.txt", "7", call=lambda: nest_rs.Dataset(
        "eth_ucy", path=root, fold="zara1", split="test"))


def test_an_unknown_fold_split_or_dataset():
    raises(nest_rs.DataError, "unknown fold", call=lambda: nest_rs.Dataset("eth_ucy", fold="x"))
    raises(ValueError, "unknown split", call=lambda: nest_rs.Dataset("eth_ucy", fold="eth", split="dev"))
    raises(nest_rs.DataError, "kitti", call=lambda: nest_rs.Dataset("kitti"))
    raises(nest_rs.DataError, "split all", call=lambda: nest_rs.Dataset("eth_ucy", fold="eth", split="all"))
    raises(nest_rs.DataError, "needs --path", call=lambda: nest_rs.Dataset("highd"))
    raises(ValueError, "unknown sample spec field", call=lambda: nest_rs.Dataset(
        "eth_ucy", fold="eth", spec={"histroy": 8}))


def test_a_damaged_highd_tracks_file(tmp_path):
    nest_rs.generate_highd(tmp_path, recordings=1, seed=0, duration=30.0)
    tracks = tmp_path / "01_tracks.csv"
    lines = tracks.read_text().splitlines()
    cells = lines[5].split(",")
    cells[2] = "abc"
    lines[5] = ",".join(cells)
    tracks.write_text("\n".join(lines) + "\n")
    header = lines[0].split(",")
    raises(nest_rs.DataError, "01_tracks.csv", "6", header[2],
           call=lambda: nest_rs.Dataset("highd", path=tmp_path, split="all"))
    (tmp_path / "01_tracksMeta.csv").unlink()
    raises(nest_rs.DataError, "01_tracksMeta.csv",
           call=lambda: nest_rs.Dataset("highd", path=tmp_path, split="all"))


def test_a_damaged_ngsim_csv_row(tmp_path):
    src = FIX / "ngsim/trajectories-fixture.csv"
    lines = src.read_text().splitlines()
    cells = lines[3].split(",")
    cells[4] = "nan?"
    lines[3] = ",".join(cells)
    f = tmp_path / "trajectories.csv"
    f.write_text("\n".join(lines) + "\n")
    raises(nest_rs.DataError, "trajectories.csv", "4",
           call=lambda: nest_rs.Dataset("ngsim-csv", path=f, split="all"))


@pytest.mark.parametrize("cut", [0, 7, 128, 1000])
def test_a_truncated_ngsim_mat_file(tmp_path, cut):
    raw = (FIX / "ngsim/cslstm.mat").read_bytes()
    f = tmp_path / "TestSet.mat"
    f.write_bytes(raw[:cut])
    raises(nest_rs.DataError, "TestSet.mat", call=lambda: nest_rs.Dataset(
        "ngsim-mat", path=f, split="test"))


# (file, line, column, part of the message) of every defect of the Argoverse 1 fixtures, as
# crates/nest-data/tests/argoverse1.rs checks them.
ARGOVERSE1 = [
    ("five_hz.csv", 206, "TIMESTAMP", "not a 10 Hz sequence"),
    ("milliseconds.csv", 206, "TIMESTAMP", "in seconds"),
    ("duplicated_row.csv", 10, "TIMESTAMP", "already on line 8"),
    ("no_agent.csv", 156, "OBJECT_TYPE", "no AGENT"),
    ("two_agents.csv", 4, "OBJECT_TYPE", "is on line 3"),
    ("agent_not_at_current.csv", 3, "TIMESTAMP", "not observed at the last observed step"),
    ("nan.csv", 13, "X", "not finite"),
    ("not_a_number.csv", 14, "Y", "not a number"),
    ("far.csv", 7, "X", ""),
    ("unknown_type.csv", 22, "OBJECT_TYPE", "PEDESTRIAN"),
    ("two_cities.csv", 32, "CITY_NAME", "differs"),
    ("type_changes.csv", 42, "OBJECT_TYPE", "on line"),
    ("missing_column.csv", 1, "CITY_NAME", "missing column"),
    ("short.csv", 202, "TIMESTAMP", "49 distinct time stamps"),
    ("empty.csv", 1, "header", "empty file"),
]


@pytest.mark.parametrize("name,line,column,part", ARGOVERSE1, ids=[a[0] for a in ARGOVERSE1])
def test_every_argoverse1_defect(tmp_path, name, line, column, part):
    released = tmp_path / "released"
    shutil.copytree(FIX / "argoverse1/released", released)
    shutil.copy(FIX / "argoverse1/bad" / name, released / "val/data/7.csv")
    raises(nest_rs.DataError, f"7.csv:{line}: column {column}", part,
           call=lambda: nest_rs.Dataset("argoverse1", path=released, split="val"))


AV2 = [
    ("missing_heading.parquet", "heading", "missing column"),
    ("null_position.parquet", "position_x", "null"),
    ("duplicate_step.parquet", "timestep", "second row at time step 1"),
    ("unknown_type.parquet", "object_type", "spaceship"),
    ("negative_step.parquet", "timestep", "-1"),
    ("focal_mismatch.parquet", "focal_track_id", "category 3"),
    ("fuzz_dictionary_page_panic.parquet", "", ""),
]


@pytest.mark.parametrize("name,column,part", AV2, ids=[a[0] for a in AV2])
def test_every_damaged_argoverse2_table(tmp_path, name, column, part):
    scenario = tmp_path / "val" / "s1"
    scenario.mkdir(parents=True)
    shutil.copy(FIX / "av2" / name, scenario / "scenario_s1.parquet")
    raises(nest_rs.DataError, "scenario_s1.parquet", column, part,
           call=lambda: nest_rs.Dataset("av2", path=tmp_path, split="val"))


def test_a_nuscenes_dataroot_without_a_table(tmp_path):
    root = tmp_path / "nuscenes"
    shutil.copytree(FIX / "nuscenes", root)
    (root / "v1.0-mini/sample_annotation.json").unlink()
    raises(nest_rs.DataError, "sample_annotation.json",
           call=lambda: nest_rs.Dataset("nuscenes", path=root, split="train"))
    shutil.copy(FIX / "nuscenes/v1.0-mini/sample_annotation.json", root / "v1.0-mini")
    (root / "v1.0-mini/instance.json").write_text("[{]")
    raises(nest_rs.DataError, "instance.json",
           call=lambda: nest_rs.Dataset("nuscenes", path=root, split="train"))


def test_a_malformed_commonroad_scenario(tmp_path):
    text = (FIX / "commonroad/highway.xml").read_text()
    f = tmp_path / "broken.xml"
    f.write_text(text.replace("</dynamicObstacle>", "", 1))
    raises(nest_rs.DataError, "broken.xml:", "column", call=lambda: nest_rs.Dataset(
        "commonroad", path=f, split="all"))
    raises(nest_rs.DataError, "no train split", call=lambda: nest_rs.Dataset(
        "commonroad", path=FIX / "commonroad", split="train"))


def test_damaged_batch_files_and_checkpoints(tmp_path):
    ds = nest_rs.Dataset("eth_ucy", fold="eth", split="test")
    good = tmp_path / "b.safetensors"
    nest_rs.write_batch(ds.collate(range(4)), good)
    raw = good.read_bytes()
    for cut in [0, 5, 64, len(raw) - 3]:
        bad = tmp_path / f"cut{cut}.safetensors"
        bad.write_bytes(raw[:cut])
        raises(nest_rs.DataError, bad.name, call=lambda: nest_rs.read_batch(bad))
    raises(nest_rs.DataError, "written by the batch itself", call=lambda: nest_rs.write_batch(
        ds.collate([0]), tmp_path / "x.safetensors", extra={"dt": "1"}))
    ckpt = (ROOT / "weights/eth_ucy-eth.safetensors").read_bytes()
    for cut in [0, 100, len(ckpt) // 2]:
        bad = tmp_path / f"ckpt{cut}.safetensors"
        bad.write_bytes(ckpt[:cut])
        raises(nest_rs.ModelError, bad.name, call=lambda: nest_rs.Predictor(bad))
    raises(nest_rs.ModelError, "missing.safetensors",
           call=lambda: nest_rs.Predictor(tmp_path / "missing.safetensors"))


def test_batch_dicts_the_model_cannot_take():
    ckpt = ROOT / "weights/eth_ucy-eth.safetensors"
    p = nest_rs.Predictor(ckpt)
    b = nest_rs.Dataset("eth_ucy", fold="eth", split="test", checkpoint=ckpt).collate(range(3))
    wrong = dict(b, agents=b["agents"].astype(np.float64))
    raises(ValueError, "float32", call=lambda: p.predict(wrong))
    raises(ValueError, "shape", call=lambda: p.predict(dict(b, agent_mask=b["agent_mask"][:, :1])))
    raises(KeyError, "future", call=lambda: p.predict({k: v for k, v in b.items() if k != "future"}))
    raises(ValueError, "agent_class", call=lambda: p.predict(dict(b, agent_class=b["agent_class"] + 9)))
    short = nest_rs.Dataset("eth_ucy", fold="eth", split="test", spec={"future": 6}).collate([0])
    raises(nest_rs.ModelError, "t_f", call=lambda: p.predict(short))
    longer = nest_rs.Dataset("eth_ucy", fold="eth", split="test", spec={"history": 5}).collate([0])
    raises(nest_rs.ModelError, call=lambda: p.predict(longer))


def test_metrics_on_arrays_that_cannot_be_scored():
    modes = np.zeros((2, 3, 4, 2))
    probs = np.full((2, 3), 1 / 3)
    gt = np.zeros((2, 4, 2))
    raises(ValueError, "probs", call=lambda: nest_rs.metrics(modes, probs[:, :2], gt, ks=[1], dt=0.1))
    raises(ValueError, "float64", call=lambda: nest_rs.metrics(modes.astype(np.float32), probs, gt, ks=[1], dt=0.1))
    bad = probs.copy()
    bad[0, 0] = 2.0
    raises(nest_rs.EvalError, call=lambda: nest_rs.metrics(modes, bad, gt, ks=[1], dt=0.1))
    raises(nest_rs.EvalError, call=lambda: nest_rs.metrics(modes, probs, gt, ks=[0], dt=0.1))
