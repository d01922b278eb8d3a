#!/usr/bin/env python3
"""Independent check of the constant-velocity baseline on an ETH/UCY test file.

From the raw Social-GAN-format file alone (no nest code involved): build the Social-GAN
windows (20 consecutive distinct frames, targets present at the window's first and last frame,
windows with at least two targets), predict each target by constant velocity from its last two
observed positions, p(k) = p_7 + (k + 1)(p_7 - p_6) for k = 0..11, and average ADE / FDE over
all targets. With --predictions, also recompute ADE / FDE from a predictions file
(nest-eval's JSON Lines format: first mode against "gt") as a second, file-based check.

    python3 scripts/cv_eth_ucy.py ../nest-data/data/eth_ucy/crowds_zara01.txt \
        --predictions cv_zara1.jsonl --out tests/golden/cv_zara1.json
"""
import argparse
import json

import numpy as np

OBS, PRED = 8, 12
SEQ = OBS + PRED


def windows(path):
    data = np.loadtxt(path, delimiter="\t")
    frames = np.unique(data[:, 0])
    for start in range(0, len(frames) - SEQ + 1):
        win = frames[start:start + SEQ]
        rows = data[np.isin(data[:, 0], win)]
        targets = []
        for ped in np.unique(rows[:, 1]):
            ped_rows = rows[rows[:, 1] == ped]
            if ped_rows[0, 0] == win[0] and ped_rows[-1, 0] == win[-1] and len(ped_rows) == SEQ:
                targets.append(ped_rows[:, 2:4])
        if len(targets) >= 2:
            yield from targets


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("raw")
    ap.add_argument("--predictions")
    ap.add_argument("--out")
    args = ap.parse_args()
    ade, fde = [], []
    for traj in windows(args.raw):
        obs, gt = traj[:OBS], traj[OBS:]
        v = obs[-1] - obs[-2]
        pred = obs[-1] + v * np.arange(1, PRED + 1)[:, None]
        err = np.linalg.norm(pred - gt, axis=1)
        ade.append(err.mean())
        fde.append(err[-1])
    out = {"samples": len(ade), "minADE_1": float(np.mean(ade)), "minFDE_1": float(np.mean(fde))}
    if args.predictions:
        f_ade, f_fde = [], []
        with open(args.predictions) as f:
            for line in f:
                r = json.loads(line)
                gt = np.array(r["gt"], dtype=float)
                xy = np.array(r["modes"][0]["xy"], dtype=float)
                err = np.linalg.norm(xy - gt, axis=1)
                f_ade.append(err.mean())
                f_fde.append(err[-1])
        out["file_samples"] = len(f_ade)
        out["file_minADE_1"] = float(np.mean(f_ade))
        out["file_minFDE_1"] = float(np.mean(f_fde))
    print(json.dumps(out, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            f.write(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
