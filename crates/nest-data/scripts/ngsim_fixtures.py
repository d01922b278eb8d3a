#!/usr/bin/env python3
"""Fixtures for the NGSIM adapters, from one hand-designed scenario, and the values the Rust
tests check, computed here independently of the Rust code.

The scenario (feet, 10 Hz) is two NGSIM "datasets" (CS-LSTM dataset ids):
- dataset 1: six vehicles on a 4-lane section: 1 and 2 in lane 2 (2 ahead of 1), 3 a truck
  changing from lane 3 to lane 2, 4 a short track in lane 1 (a neighbour only), 5 in lane 1 with
  4 unannotated frames (140..143), 6 in lane 4 (the highest id);
- dataset 2 (only in the .mat files): vehicles 1 and 3 (ids shared with dataset 1).
Positions are multiples of 1/4 ft, so float32, float64 and the CSV text hold them exactly.

Written into tests/fixtures/ngsim/ (run from the crate directory:
`python3 scripts/ngsim_fixtures.py`; needs numpy and scipy):
- trajectories-fixture.csv: dataset 1 as a raw NGSIM trajectory file (the 18 public columns,
  header row, comma-separated);
- cslstm.mat / cslstm_z.mat: CS-LSTM's layout (traj single, 47 columns; tracks{ds, veh} =
  [frame; X; Y]), scipy.io.savemat uncompressed / compressed;
- extended_z.mat: the 50-column STDAN / BAT layout in double, tracks with 7 rows
  [frame; X; Y; v; a; lane; class], compressed;
- traj_only_z.mat: the CS-LSTM traj alone (no tracks), compressed;
- expected.json: per .mat file the traj rows, samples, skipped rows and, per sample, the target's
  current and 1-s-ahead world positions (metres, x = 0.3048 Y, y = -0.3048 X), valid history and
  future steps and the grid neighbours; for the CSV the targets per split (CS-LSTM's
  vehicle-id split, MATLAB rounding) and the traffic statistics.

traj follows CS-LSTM's preprocess_data.m (nachiket92/conv-social-pooling): every row with
tracks(1,31) <= t and tracks(1,end) > t+1 is eligible, lateral / longitudinal manoeuvres and the
13 x 3 grid as there; to keep the files small only every 6th eligible row and the last eligible
row of each track are kept, plus two rows that cannot be samples (a vehicle without a track,
a frame inside vehicle 5's gap).
"""
import json
import math
import pathlib

import numpy as np
import scipy.io

FOOT = 0.3048
T_H, T_F, D_S = 30, 50, 2  # CS-LSTM: 3 s history, 5 s future, every 2nd frame
OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "ngsim"


def mround(x):
    """MATLAB round: half away from zero."""
    return math.floor(abs(x) + 0.5) * (1 if x >= 0 else -1)


def scenario():
    """{(ds, veh): dict(frames, x, y, lane, cls, length, width, thw)} in feet."""
    v = {}

    def add(ds, veh, f0, n, x, y, lane, cls=2, length=15.0, width=6.0, thw=0.0, gap=()):
        frames = [f for f in range(f0, f0 + n) if f not in gap]
        xs = [x(f) for f in frames]
        ys = [y(f) for f in frames]
        lanes = [lane(f, xx) for f, xx in zip(frames, xs)]
        v[(ds, veh)] = dict(frames=frames, x=xs, y=ys, lane=lanes, cls=cls, length=length,
                            width=width, thw=thw)

    add(1, 1, 100, 85, lambda f: 18.0, lambda f: 50 + 6.0 * (f - 100), lambda f, x: 2, thw=2.0)
    add(1, 2, 100, 85, lambda f: 18.5, lambda f: 150 + 5.5 * (f - 100), lambda f, x: 2)
    add(1, 3, 110, 85, lambda f: 30.0 if f < 150 else max(18.0, 30.0 - 0.25 * (f - 150)),
        lambda f: 20 + 6.5 * (f - 110), lambda f, x: 3 if x > 24.0 else 2, cls=3, length=40.0,
        width=8.5, thw=1.25)
    add(1, 4, 120, 25, lambda f: 6.0, lambda f: 80 + 6.0 * (f - 120), lambda f, x: 1, cls=1,
        length=7.0, width=2.5, thw=9999.99)
    add(1, 5, 100, 85, lambda f: 6.5, lambda f: 40 + 5.0 * (f - 100), lambda f, x: 1, thw=1.5,
        gap=range(140, 144))
    add(1, 6, 100, 85, lambda f: 42.0, lambda f: 6.0 * (f - 100), lambda f, x: 4)
    add(2, 1, 500, 85, lambda f: 10.0, lambda f: 1000 + 4.0 * (f - 500), lambda f, x: 1)
    add(2, 3, 500, 85, lambda f: 22.0, lambda f: 1030 + 4.0 * (f - 500), lambda f, x: 2)
    return v


def speed(track, i):
    """ft/s by central / one-sided differences of Y (the scenario's speeds are constant)."""
    f, y = track["frames"], track["y"]
    j, k = max(0, i - 1), min(len(f) - 1, i + 1)
    return (y[k] - y[j]) / ((f[k] - f[j]) / 10.0)


def traj_rows(v):
    """CS-LSTM's preprocessing on the scenario: (ds, veh, frame, X, Y, v, a, lane, cls, lat, lon,
    grid[39]) for the kept rows."""
    rows = []
    for (ds, veh), t in sorted(v.items()):
        f = t["frames"]
        eligible = [i for i in range(len(f)) if len(f) > 30 and f[30] <= f[i] and f[-1] > f[i] + 1]
        keep = [i for n, i in enumerate(eligible) if n % 6 == 0 or n == len(eligible) - 1]
        for ind in keep:
            lane = t["lane"][ind]
            # Lateral manoeuvre (1-based indices as in the MATLAB code; 0-based here).
            ub, lb = min(len(f) - 1, ind + 40), max(0, ind - 40)
            ln = t["lane"]
            if ln[ub] > ln[ind] or ln[ind] > ln[lb]:
                lat = 3
            elif ln[ub] < ln[ind] or ln[ind] < ln[lb]:
                lat = 2
            else:
                lat = 1
            ub, lb = min(len(f) - 1, ind + 50), max(0, ind - 30)
            if ub == ind or lb == ind:
                lon = 1
            else:
                v_hist = (t["y"][ind] - t["y"][lb]) / (ind - lb)
                v_fut = (t["y"][ub] - t["y"][ind]) / (ub - ind)
                lon = 2 if v_fut / v_hist < 0.8 else 1
            grid = [0] * 39
            for (ods, oveh), o in sorted(v.items()):
                if ods != ds or f[ind] not in o["frames"]:
                    continue
                j = o["frames"].index(f[ind])
                dy = o["y"][j] - t["y"][ind]
                if abs(dy) >= 90:
                    continue
                cell = mround((dy + 90) / 15)
                if o["lane"][j] == lane - 1:
                    grid[cell] = oveh
                elif o["lane"][j] == lane and dy != 0:
                    grid[13 + cell] = oveh
                elif o["lane"][j] == lane + 1:
                    grid[26 + cell] = oveh
            rows.append([ds, veh, f[ind], t["x"][ind], t["y"][ind], speed(t, ind), 0.0, lane,
                         t["cls"], lat, lon] + grid)
    # Rows that cannot be samples: dataset 2 has no vehicle 5; vehicle 5 has no frame 141.
    bad = [[2, 5, 530, 10.0, 1100.0, 40.0, 0.0, 1, 2, 1, 1] + [0] * 39,
           [1, 5, 141, 6.5, 245.0, 50.0, 0.0, 1, 2, 1, 1] + [0] * 39]
    return rows, bad


def world(x, y):
    return [FOOT * y, -FOOT * x]


def tracks_cell(v, extended, dtype):
    cells = np.empty((2, 6), dtype=object)
    for k in range(2):
        for j in range(6):
            cells[k, j] = np.zeros((0, 0))
    for (ds, veh), t in v.items():
        n = len(t["frames"])
        rows = [t["frames"], t["x"], t["y"]]
        if extended:
            rows += [[speed(t, i) for i in range(n)], [0.0] * n, t["lane"], [t["cls"]] * n]
        cells[ds - 1, veh - 1] = np.array(rows, dtype=dtype)
    return cells


def expected_samples(v, rows, tracks_of):
    """Per row that is a sample: the values the Rust test checks."""
    out = []
    skipped = {"rows_without_track": 0, "rows_frame_not_in_track": 0}
    for r in rows:
        ds, veh, t = int(r[0]), int(r[1]), int(r[2])
        tr = tracks_of.get((ds, veh))
        if tr is None:
            skipped["rows_without_track"] += 1
            continue
        frames = dict(zip(tr["frames"], zip(tr["x"], tr["y"])))
        if t not in frames:
            skipped["rows_frame_not_in_track"] += 1
            continue
        hist = [t - D_S * k for k in range(T_H // D_S + 1)]
        fut = [t + D_S * k for k in range(1, T_F // D_S + 1)]
        ahead = frames.get(t + 10)
        grid = sorted({int(g) for g in r[-39:] if g != 0 and (ds, int(g)) in tracks_of
                       and t in tracks_of[(ds, int(g))]["frames"]})
        out.append(dict(
            dataset=ds, vehicle=veh, frame=t,
            current=world(*frames[t]),
            one_second=world(*ahead) if ahead is not None else None,
            history_valid=sum(f in frames for f in hist),
            future_valid=sum(f in frames for f in fut),
            grid_neighbours=grid,
        ))
    return out, skipped


def as_stored(v, dtype):
    """The scenario as a file of this dtype stores it (exact for the chosen values)."""
    return {k: dict(t, x=[float(dtype(a)) for a in t["x"]], y=[float(dtype(a)) for a in t["y"]])
            for k, t in v.items()}


def csv_expectations(v):
    ds1 = {veh: t for (ds, veh), t in v.items() if ds == 1}
    m = max(ds1)
    ul1, ul2 = mround(0.7 * m), mround(0.8 * m)
    split_of = lambda veh: "train" if veh <= ul1 else ("val" if veh <= ul2 else "test")
    out = {}
    for split in ["train", "val", "test"]:
        samples, agents, short = 0, 0, 0
        for veh, t in sorted(ds1.items()):
            if split_of(veh) != split:
                continue
            agents += 1
            fs = set(t["frames"])
            n = sum(1 for c in t["frames"]
                    if all(c - D_S * k in fs for k in range(T_H // D_S + 1)) and c + D_S in fs)
            samples += n
            short += n == 0
        out[split] = dict(samples=samples, agents=agents, vehicles_too_short=short)
    rows = sum(len(t["frames"]) for t in ds1.values())
    thw = [t["thw"] for t in ds1.values() for _ in t["frames"] if 0 < t["thw"] < 9999]
    out["traffic"] = dict(
        vehicles=len(ds1), rows=rows,
        mean_speed=sum(FOOT * speed(t, i) for t in ds1.values() for i in range(len(t["frames"])))
        / rows,
        mean_time_headway=sum(thw) / len(thw),
        lane_changes=sum(sum(a != b for a, b in zip(t["lane"], t["lane"][1:]))
                         for t in ds1.values()),
    )
    out["vehicle_id_bounds"] = [ul1, ul2]
    return out


def write_csv(v, path):
    cols = ["Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
            "Global_X", "Global_Y", "v_length", "v_Width", "v_Class", "v_Vel", "v_Acc",
            "Lane_ID", "Preceding", "Following", "Space_Headway", "Time_Headway"]
    lines = [",".join(cols)]
    for (ds, veh), t in sorted(v.items()):
        if ds != 1:
            continue
        for i, f in enumerate(t["frames"]):
            x, y = t["x"][i], t["y"][i]
            lines.append(",".join(str(c) for c in [
                veh, f, len(t["frames"]), 1118846979700 + 100 * f, f"{x:.3f}", f"{y:.3f}",
                f"{6042842.0 + x:.3f}", f"{2133000.0 + y:.3f}", t["length"], t["width"],
                t["cls"], f"{speed(t, i):.2f}", "0.00", t["lane"][i], 0, 0, "0.00",
                f"{t['thw']:.2f}"]))
    path.write_text("\n".join(lines) + "\n")


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    v = scenario()
    rows, bad = traj_rows(v)
    all_rows = rows + bad
    base = [r[:5] + [r[7], r[9], r[10]] + r[11:] for r in all_rows]  # CS-LSTM's 47 columns
    traj47 = np.array(base, dtype=np.float32)
    traj50 = np.array(all_rows, dtype=np.float64)
    assert traj47.shape[1] == 47 and traj50.shape[1] == 50
    for name, compress in [("cslstm.mat", False), ("cslstm_z.mat", True)]:
        scipy.io.savemat(OUT / name, {"traj": traj47, "tracks": tracks_cell(v, False, np.float32)},
                         do_compression=compress, format="5")
    scipy.io.savemat(OUT / "extended_z.mat",
                     {"traj": traj50, "tracks": tracks_cell(v, True, np.float64)},
                     do_compression=True, format="5")
    scipy.io.savemat(OUT / "traj_only_z.mat", {"traj": traj47}, do_compression=True, format="5")
    write_csv(v, OUT / "trajectories-fixture.csv")

    # Read the files back with scipy (CS-LSTM's own loader call) to check what was written.
    back = scipy.io.loadmat(OUT / "cslstm_z.mat")
    assert back["traj"].dtype == np.float32 and back["traj"].shape == traj47.shape
    assert back["tracks"].shape == (2, 6) and back["tracks"][0, 2].shape[0] == 3

    stored = as_stored(v, np.float32)
    samples, skipped = expected_samples(stored, traj47.astype(np.float64).tolist(), stored)
    # Without tracks, the tracks are the traj rows themselves (bad rows included, their
    # positions as written).
    rebuilt = {}
    for r in traj47.astype(np.float64).tolist():
        t = rebuilt.setdefault((int(r[0]), int(r[1])), dict(frames=[], x=[], y=[]))
        t["frames"].append(int(r[2]))
        t["x"].append(r[3])
        t["y"].append(r[4])
    only, only_skipped = expected_samples(rebuilt, traj47.astype(np.float64).tolist(), rebuilt)
    expected = {
        "traj_rows": len(all_rows),
        "agents": len(v),
        "mat": dict(samples=samples, **skipped),
        "traj_only": dict(samples=only, agents=len(rebuilt), **only_skipped),
        "csv": csv_expectations(v),
    }
    (OUT / "expected.json").write_text(json.dumps(expected, separators=(",", ":")) + "\n")
    print(f"{len(all_rows)} traj rows, {len(samples)} samples; wrote {OUT}")


if __name__ == "__main__":
    main()
