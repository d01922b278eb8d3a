"""How noisy differenced kinematics are on generated and on real highway tracks (issue 32).

Usage:
    python3 python/scripts/kinematic_noise.py \
        --highd runs/highd-gen/04_tracks.csv runs/highd-gen-noise/04_tracks.csv \
        --commonroad crates/nest-data/data/commonroad/us101

Prints, for each highD-format ``NN_tracks.csv`` and for the CommonRoad scenarios, the standard
deviation of the acceleration differenced from the positions at 0.2 s (the highway protocol's
5 Hz: ``(p[t+1] - 2 p[t] + p[t-1]) / 0.2²``) and at 0.4 s, per coordinate. For the CommonRoad
scenarios it also prints the RMSE at 1 s of constant velocity started from four velocity
estimates at the current step (every 5th step with 3 s of history and 1 s of future): the last
0.2 s and 0.1 s differences, the causal least-squares quadratic through the last 1 s of
positions (``nest_data::Kinematics::Smoothed``) and the recorded velocity along the recorded
orientation. Standard library only; an independent reading of the files (``xml.etree``,
``csv``), not the Rust readers.
"""

import argparse
import csv
import math
import statistics
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path


def second_differences(points, lag, dt):
    """``(p[t+lag] - 2 p[t] + p[t-lag]) / (lag dt)²`` over every third sample of a lag grid."""
    out = []
    grid = points[::lag]
    h = (lag * dt) ** 2
    for a, b, c in zip(grid, grid[1:], grid[2:]):
        out.append(((c[0] - 2 * b[0] + a[0]) / h, (c[1] - 2 * b[1] + a[1]) / h))
    return out


def sd_pair(values):
    return (statistics.pstdev(v[0] for v in values), statistics.pstdev(v[1] for v in values))


def highd_tracks(path):
    tracks = defaultdict(list)
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            tracks[row["id"]].append((int(row["frame"]), float(row["x"]), float(row["y"])))
    return [[(x, y) for _, x, y in sorted(t)] for t in tracks.values()]


def commonroad_tracks(folder):
    """Per obstacle: [(x, y, v, orientation)] at consecutive time steps, and the step (s)."""
    out, dt = [], None
    for f in sorted(Path(folder).glob("*.xml")):
        root = ET.parse(f).getroot()
        dt = float(root.get("timeStepSize"))
        for ob in root.iter("dynamicObstacle"):
            states = [ob.find("initialState")] + list(ob.find("trajectory") or [])
            rows = []
            for st in states:
                p = st.find("position/point")
                rows.append((int(float(st.find("time/exact").text)), float(p.find("x").text),
                             float(p.find("y").text), float(st.find("velocity/exact").text),
                             float(st.find("orientation/exact").text)))
            rows.sort()
            if all(b[0] - a[0] == 1 for a, b in zip(rows, rows[1:])):
                out.append([r[1:] for r in rows])
    return out, dt


def quadratic_slope(ts, xs):
    """Slope at t = 0 of the least-squares quadratic through (ts, xs) (normal equations)."""
    s = [sum(t ** k for t in ts) for k in range(5)]
    b = [sum(x * t ** k for t, x in zip(ts, xs)) for k in range(3)]
    m = [[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]]

    def det(a):
        return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))

    a1 = [[m[r][0], b[r], m[r][2]] for r in range(3)]
    return det(a1) / det(m)


def cv_rmse_at_1s(tracks, dt):
    steps_1s = round(1.0 / dt)
    hist = round(3.0 / dt)
    errs = defaultdict(list)
    for t in tracks:
        for c in range(hist, len(t) - steps_1s, 5):
            p, fut = t[c], t[c + steps_1s]

            def err(v):
                return math.hypot(p[0] + v[0] - fut[0], p[1] + v[1] - fut[1])

            for name, lag in (("difference over 0.2 s", 2), ("difference over 0.1 s", 1)):
                q = t[c - lag]
                errs[name].append(err(((p[0] - q[0]) / (lag * dt), (p[1] - q[1]) / (lag * dt))))
            m = round(1.0 / dt)
            ts = [(j - c) * dt for j in range(c - m, c + 1)]
            v = (quadratic_slope(ts, [t[j][0] for j in range(c - m, c + 1)]),
                 quadratic_slope(ts, [t[j][1] for j in range(c - m, c + 1)]))
            errs["causal quadratic over 1 s"].append(err(v))
            errs["recorded velocity"].append(err((p[2] * math.cos(p[3]), p[2] * math.sin(p[3]))))
    return {k: (math.sqrt(statistics.fmean(e * e for e in v)), len(v)) for k, v in errs.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--highd", nargs="*", default=[], help="highD-format NN_tracks.csv files")
    ap.add_argument("--commonroad", help="folder of CommonRoad scenario XML files")
    args = ap.parse_args()
    for path in args.highd:
        tracks = highd_tracks(path)
        for lag in (5, 10):  # 25 Hz frames: 0.2 s and 0.4 s
            acc = [a for t in tracks for a in second_differences(t, lag, 0.04)]
            sx, sy = sd_pair(acc)
            print(f"{path}: differenced acceleration at {lag * 0.04:.1f} s, sd x {sx:.2f} "
                  f"y {sy:.2f} m/s² ({len(acc)} values)")
    if args.commonroad:
        tracks, dt = commonroad_tracks(args.commonroad)
        for lag in (round(0.2 / dt), round(0.4 / dt)):
            acc = [a for t in tracks for a in second_differences([(r[0], r[1]) for r in t], lag, dt)]
            sx, sy = sd_pair(acc)
            print(f"{args.commonroad}: differenced acceleration at {lag * dt:.1f} s, sd x {sx:.2f} "
                  f"y {sy:.2f} m/s² ({len(acc)} values)")
        print("constant velocity, RMSE at 1 s, by the velocity it starts from:")
        for name, (rmse, n) in cv_rmse_at_1s(tracks, dt).items():
            print(f"  {name}: {rmse:.3f} m ({n} samples)")


if __name__ == "__main__":
    main()
