#!/usr/bin/env python3
"""Writes tests/fixtures/argoverse1/: hand-designed sequences in the Argoverse 1.1 forecasting
layout (argoverse-api's `ArgoverseForecastingLoader` reads them), since the real files
(CC BY-NC-SA 4.0) are never committed.

    python3 crates/nest-data/scripts/argoverse1_fixtures.py

Layouts:
- released/{train,val}/data/<n>.csv and released/test_obs/data/<n>.csv (20 observed steps);
- numbered/<n>.csv: one folder split by sequence number (<= 2800 train, <= 3200 val, test);
- bad/<case>.csv: one defect each (the tests expect the error's line and column).

Every sequence has the same hand-designed scene, offset per file so that files differ:
- AGENT  "...0001": x = x0 + 10 m/s * t, y = y0 (straight at 10 m/s), all 50 steps;
- AV     "...0000": 8 m behind the agent in x, 3.5 m to its left, same speed, all 50 steps;
- OTHERS "...0002": parked at (x0 + 20, y0 - 4), all 50 steps (still: not an extra target);
- OTHERS "...0003": enters at step 10, x = x0 - 30 + 12 m/s * t, y0 + 3.5 (not full);
- OTHERS "...0004": leaves after step 14 (observed only), crossing at x0 + 5.
Time stamps: t0 + 0.1 k plus a small deterministic jitter (up to 3 ms), as real sweeps.
Rows are grouped by time stamp, AV first, as in the released files.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "tests" / "fixtures" / "argoverse1"
HEADER = "TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME\n"
ID = "00000000-0000-0000-0000-00000000000{}"
T0 = 315969629.019686


def stamps(steps: int, dt: float = 0.1) -> list[float]:
    # A deterministic jitter of at most 3 ms, like the sweeps' time stamps.
    return [T0 + dt * k + 0.001 * ((k * 7) % 4 - 1.5) for k in range(steps)]


def rows(seq: int, steps: int = 50, dt: float = 0.1, city: str = "PIT") -> list[list[str]]:
    x0, y0 = 2000.0 + 10.0 * seq, 1000.0 + 5.0 * seq
    out = []
    for k, t in enumerate(stamps(steps, dt)):
        s = 0.1 * k  # the step grid in seconds: positions follow the grid, not the jitter
        tracks = [
            (ID.format(0), "AV", x0 - 8.0 + 10.0 * s, y0 + 3.5),
            (ID.format(1), "AGENT", x0 + 10.0 * s, y0),
            (ID.format(2), "OTHERS", x0 + 20.0, y0 - 4.0),
        ]
        if k >= 10:
            tracks.append((ID.format(3), "OTHERS", x0 - 30.0 + 12.0 * s, y0 + 3.5))
        if k <= 14:
            tracks.append((ID.format(4), "OTHERS", x0 + 5.0, y0 - 10.0 + 1.5 * s))
        for tid, ty, x, y in tracks:
            out.append([repr(t), tid, ty, repr(x), repr(y), city])
    return out


def write(path: Path, table: list[list[str]], header: str = HEADER) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        f.write(header)
        for r in table:
            f.write(",".join(r) + "\n")


def main() -> None:
    if OUT.exists():
        shutil.rmtree(OUT)
    # The released layout.
    for split, seqs in (("train", (1, 2)), ("val", (3,))):
        for n in seqs:
            write(OUT / "released" / split / "data" / f"{n}.csv", rows(n))
    write(OUT / "released" / "test_obs" / "data" / "4.csv", rows(4, steps=20))
    # A numbered folder split by number: 2 train, 1 val, 1 test.
    for n in (5, 2800, 2801, 3201):
        write(OUT / "numbered" / f"{n}.csv", rows(n, city="MIA"))

    bad = OUT / "bad"
    good = rows(9)
    # Line numbers below are 1-based file lines: line 1 is the header, row i is line i + 2.
    write(bad / "five_hz.csv", rows(9, dt=0.5))
    write(bad / "milliseconds.csv", [[repr(float(r[0]) * 1000.0)] + r[1:] for r in good])
    dup = list(good)
    dup.insert(8, list(good[6]))  # a second copy of row 6 (line 8) as line 10
    write(bad / "duplicated_row.csv", dup)
    write(bad / "no_agent.csv", [r for r in good if r[2] != "AGENT"])
    two = [list(r) for r in good]
    for r in two:
        if r[1] == ID.format(2):
            r[2] = "AGENT"
    write(bad / "two_agents.csv", two)
    write(bad / "agent_not_at_current.csv",
          [r for i, r in enumerate(good) if not (r[2] == "AGENT" and _step(good, i) == 19)])
    nan = [list(r) for r in good]
    nan[11][3] = "nan"  # line 13, column X
    write(bad / "nan.csv", nan)
    word = [list(r) for r in good]
    word[12][4] = "north"  # line 14, column Y
    write(bad / "not_a_number.csv", word)
    far = [list(r) for r in good]
    far[5][3] = "1e7"  # line 7, column X: beyond MAX_COORDINATE_M
    write(bad / "far.csv", far)
    kind = [list(r) for r in good]
    kind[20][2] = "PEDESTRIAN"  # line 22
    write(bad / "unknown_type.csv", kind)
    city = [list(r) for r in good]
    city[30][5] = "MIA"  # line 32
    write(bad / "two_cities.csv", city)
    changed = [list(r) for r in good]
    changed[40][2] = "AV" if changed[40][2] == "OTHERS" else "OTHERS"  # line 42
    write(bad / "type_changes.csv", changed)
    write(bad / "missing_column.csv",
          [r[:5] for r in good], header="TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y\n")
    write(bad / "short.csv", rows(9, steps=49))
    write(bad / "empty.csv", [], header="")
    # A numbered folder with a file whose stem is not a number.
    write(OUT / "misnamed" / "1.csv", rows(1))
    write(OUT / "misnamed" / "sequence_b.csv", rows(2))


def _step(table: list[list[str]], i: int) -> int:
    ts = sorted({float(r[0]) for r in table})
    return ts.index(float(table[i][0]))


if __name__ == "__main__":
    main()
    print(f"wrote {sum(len(f) for _, _, f in os.walk(OUT))} files under {OUT}")
