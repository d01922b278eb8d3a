"""How far the ETH/UCY pedestrians walk, against constant velocity, scene by scene (issue 32).

For every fold, the targets walking at 0.6-1.5 m/s at the current step: the mean along-track
progress of the true final position (4.8 s ahead, in the target's heading frame) divided by
constant velocity's, on the fold's test split (the held-out scene) and its train split (the
other four scenes); with a checkpoint prefix, generator 0's (the central mode's) as well.
A fold whose scene keeps its speed better than the training scenes (ratio nearer 1) is one
where a mode trained on the others decelerates too much.

Usage: python3 python/scripts/speed_persistence.py [PREFIX]
  (e.g. eth_ucy-central: weights/eth_ucy-central-<fold>.safetensors; needs nest_rs, see
  crates/nest-py/README.md)
"""

import sys

import numpy as np

import nest_rs

FOLDS = ["eth", "hotel", "univ", "zara1", "zara2"]
LO, HI = 0.6, 1.5


def progress(ds, predictor=None):
    """Mean along-track final progress of the truth (and generator 0) over CV's, and the count."""
    gt, cv, g0 = [], [], []
    for b in ds.batches(512):
        v = b["agents"][:, 0, -1, 2:4]
        speed = np.linalg.norm(v, axis=1)
        keep = (speed >= LO) & (speed < HI) & (b["future_mask"][:, -1] > 0.5)
        t = b["dt"] * b["future"].shape[1]
        gt.append(b["future"][keep, -1, 0])
        cv.append(v[keep, 0] * t)
        if predictor is not None:
            g0.append(predictor.predict(b)["loc"][keep, 0, -1, 0])
    gt, cv = np.concatenate(gt), np.concatenate(cv)
    out = [gt.mean() / cv.mean(), len(gt)]
    if predictor is not None:
        out.append(np.concatenate(g0).mean() / cv.mean())
    return out


def main():
    prefix = sys.argv[1] if len(sys.argv) > 1 else None
    head = "| fold | split | targets | truth / CV |" + (" generator 0 / CV |" if prefix else "")
    print(head)
    print("|---|---|---:|---:|" + ("---:|" if prefix else ""))
    for fold in FOLDS:
        ck = f"weights/{prefix}-{fold}.safetensors" if prefix else None
        predictor = nest_rs.Predictor(ck) if ck else None
        for split in ["test", "train"]:
            ds = nest_rs.Dataset("eth_ucy", fold=fold, split=split, checkpoint=ck)
            r = progress(ds, predictor)
            row = f"| {fold} | {split} | {r[1]} | {r[0]:.3f} |"
            if prefix:
                row += f" {r[2]:.3f} |"
            print(row)


if __name__ == "__main__":
    main()
