"""Linear probe: how much of a highway target's future do its neighbours predict?

A ridge regression on the target's own history, and the same regression with the features of
its neighbours in the six lane slots around it (leader, follower, and ahead / behind in the
lane to each side), fit on a training split and scored on a test split with nest-eval's
`RmseAt` (`sqrt(Σ mask·‖x̂ − x‖² / Σ mask)` of the one prediction at 1..5 s). The probe knows
nothing but the sample tensors a model gets, so the gain of the second regression over the
first is a lower bound on what a model can learn from the neighbours of that data.

Inputs are batch files of `cargo xtask data batch` (every sample of a split):

    cargo xtask data batch --checkpoint weights/highway.safetensors --dataset highd \
        --path runs/highd-gen --stride 5 --split train --samples 100000 --out gen-train.safetensors
    cargo xtask data batch ... --split test ... --out gen-test.safetensors
    python python/scripts/neighbour_probe.py gen-train.safetensors gen-test.safetensors

# Shapes
`agents [B, N, T_h, 8]` (`[x, y, vx, vy, ax, ay, sin h, cos h]`, target frame, agent 0 the
target), `agent_mask [B, N, T_h]`, `agent_valid [B, N]`, `future [B, T_f, 2]`,
`future_mask [B, T_f]`. The regression predicts the `[T_f, 2]` residual of the future from
constant velocity (the target's last `vx, vy` in its own frame).

With `--checkpoint CKPT` (needs torch and `python/nest_torch`), the same regressions on the
checkpoint's own features, to locate where a model loses what the neighbours tell: the
target's `F_a` row, the target's `F_a` with the interaction feature `F_i` the predictor
receives, and the target's `F_a` with the `F_a` rows of the six lane neighbours (zeros for an
empty slot). When the third regression gains over the first and the second does not, the
encoder keeps the neighbours' information and the interaction path drops it.

Design: the lane slots follow the highway studies' social grid (CS-LSTM's 13 × 3 grid reduced
to the six nearest neighbours in lanes −1, 0, +1): lane of a neighbour = `round(y / w)` at
its last observed step, `w` = 3.75 m (the generated recordings' lane width); ahead means
`x > 0`. A slot holds the nearest such neighbour; an empty slot has all features 0 and its
presence flag 0. Ridge `λ` = 1e-3 on standardised features, chosen by nothing (the probe is
linear and has ~100-300 features against tens of thousands of samples).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

LANE_WIDTH = 3.75
DT = 0.2
SLOTS = [(0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]  # (lane offset, ahead +1 / behind -1)


def load(path: str) -> dict[str, np.ndarray]:
    t = load_file(path)
    return {k: t[k].astype(np.float64) for k in ("agents", "agent_mask", "agent_valid", "future", "future_mask")}


def own_features(b: dict[str, np.ndarray]) -> np.ndarray:
    a = b["agents"][:, 0, :, :6] * b["agent_mask"][:, 0, :, None]  # [B, T_h, 6]
    v_last = a[:, -1, 2:4]
    rel = a.copy()
    rel[:, :, 2:4] -= v_last[:, None, :]  # velocity history relative to the current one
    return np.concatenate([rel.reshape(len(a), -1), b["agent_mask"][:, 0, :]], axis=1)


def slot_indices(b: dict[str, np.ndarray]) -> np.ndarray:
    """`[B, 6]` index of the agent in each lane slot of `SLOTS`, -1 where the slot is empty: the
    nearest (in `|x|`) real neighbour annotated at the current step in that lane and on that
    side."""
    agents, mask, valid = b["agents"], b["agent_mask"], b["agent_valid"]
    last = mask[:, :, -1] > 0.5
    x, y = agents[:, :, -1, 0], agents[:, :, -1, 1]
    lane = np.rint(y / LANE_WIDTH)
    out = []
    for dl, side in SLOTS:
        ok = last & (valid > 0.5) & (lane == dl) & (side * x > 0)
        ok[:, 0] = False
        dist = np.where(ok, np.abs(x), np.inf)
        j = dist.argmin(axis=1)
        out.append(np.where(np.isfinite(dist[np.arange(len(j)), j]), j, -1))
    return np.stack(out, axis=1)


def neighbour_features(b: dict[str, np.ndarray]) -> np.ndarray:
    """`[B, 6 (7 T_h + 1)]`: per lane slot ([`slot_indices`]) the neighbour's `[T_h, 6]`
    history (velocities relative to the target's current one), its `[T_h]` mask and a presence
    flag; all 0 for an empty slot."""
    agents, mask = b["agents"], b["agent_mask"]
    bsz = len(agents)
    target_v = agents[:, 0, -1, 2:4]  # [B, 2]
    rows = np.arange(bsz)
    feats = []
    for j in slot_indices(b).T:  # [B] per slot
        present = j >= 0
        jj = np.maximum(j, 0)
        h = agents[rows, jj, :, :6] * mask[rows, jj, :, None]  # [B, T_h, 6]
        rel = h.copy()
        rel[:, :, 2:4] -= target_v[:, None, :]
        f = np.concatenate([rel.reshape(bsz, -1), mask[rows, jj, :]], axis=1)
        f[~present] = 0.0
        feats.append(np.concatenate([f, present[:, None].astype(np.float64)], axis=1))
    return np.concatenate(feats, axis=1)


def model_features(checkpoint: str, path: str, chunk: int = 1024) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`F_a` of the target `[B, d]`, `F_i [B, d]` and the six slots' `F_a` `[B, 6 d]` of the
    checkpoint on the batch file at `path` (evaluation sampling, seed 0)."""
    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import nest_torch
    from nest_torch.io import load_batch

    model = nest_torch.load(checkpoint).eval()
    full = load_batch(path)
    n = len(full)
    target, inter, slots = [], [], []
    # Hyperedge co-membership with the target: per slot [occupied, shared a hyperedge], and
    # over all real non-target agents.
    shared = np.zeros((len(SLOTS) + 1, 2))
    with torch.inference_mode():
        for lo in range(0, n, chunk):
            hi = min(lo + chunk, n)
            part = dataclasses.replace(
                full,
                **{k: v[lo:hi] for k, v in full.tensors().items()},
                sample_ids=full.sample_ids[lo:hi],
                agent_ids=None if full.agent_ids is None else full.agent_ids[lo:hi],
                frames=None if full.frames is None else full.frames[lo:hi],
            )
            out = model.predict(part)
            fa = out.fa.double().numpy()  # [b, N, d]
            nb = {k: v[lo:hi].double().numpy() for k, v in full.tensors().items()}
            idx = slot_indices(nb)  # [b, 6]
            rows = np.arange(hi - lo)[:, None]
            picked = fa[rows, np.maximum(idx, 0)] * (idx >= 0)[:, :, None]  # [b, 6, d]
            if out.incidence is not None:
                inc = out.incidence.double().numpy() > 0.5  # [b, N, s]
                with_target = (inc & inc[:, :1, :]).any(axis=2)  # [b, N]
                for k in range(len(SLOTS)):
                    occ = idx[:, k] >= 0
                    shared[k] += (occ.sum(), with_target[rows[:, 0], np.maximum(idx[:, k], 0)][occ].sum())
                others = nb["agent_valid"] > 0.5
                others[:, 0] = False
                shared[-1] += (others.sum(), (with_target & others).sum())
            target.append(fa[:, 0])
            inter.append(out.interaction.double().numpy())
            slots.append(picked.reshape(hi - lo, -1))
    if shared[-1, 0] > 0:
        names = [f"lane {dl:+d} {'ahead' if side > 0 else 'behind'}" for dl, side in SLOTS]
        print(f"{path}: share of occupied lane slots in a hyperedge with the target")
        for name, (occ, hit) in zip(names + ["any real neighbour"], shared):
            print(f"  {name:20s} {hit / max(occ, 1):6.1%} of {int(occ)}")
    return np.concatenate(target), np.concatenate(inter), np.concatenate(slots)


def residual_target(b: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    fut = b["future"]  # [B, T_f, 2]
    tf = fut.shape[1]
    t = DT * np.arange(1, tf + 1)
    cv = b["agents"][:, 0, -1, None, 2:4] * t[None, :, None]
    return np.nan_to_num(fut - cv), cv


def ridge(x: np.ndarray, y: np.ndarray, w: np.ndarray, lam: float = 1e-3):
    """The weighted ridge regression of `y [S, O]` on `x [S, F]` (sample weights `w [S]`), on
    standardised features with an unpenalised intercept and `lam · S` on the diagonal; returns
    the predictor `q [Q, F] → [Q, O]`. Constant features (zero spread) are left at 0."""
    mu, sd = x.mean(0), x.std(0)
    sd = np.where(sd > 1e-12, sd, 1.0)
    z = np.concatenate([(x - mu) / sd, np.ones((len(x), 1))], axis=1)
    zw = z * w[:, None]
    penalty = lam * len(x) * np.eye(z.shape[1])
    penalty[-1, -1] = 0.0
    coef = np.linalg.solve(z.T @ zw + penalty, zw.T @ y)
    return lambda q: np.concatenate([(q - mu) / sd, np.ones((len(q), 1))], axis=1) @ coef


def rmse_at(pred: np.ndarray, b: dict[str, np.ndarray]) -> list[float]:
    fut, m = np.nan_to_num(b["future"]), b["future_mask"]
    out = []
    for s in (1, 2, 3, 4, 5):
        k = int(round(s / DT)) - 1
        if k >= fut.shape[1]:
            break
        e = ((pred[:, k] - fut[:, k]) ** 2).sum(-1)
        out.append(float(np.sqrt((e * m[:, k]).sum() / m[:, k].sum())))
    return out


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("train")
    p.add_argument("test")
    p.add_argument("--json")
    p.add_argument("--checkpoint", help="also probe this checkpoint's F_a and F_i")
    args = p.parse_args(argv)
    tr, te = load(args.train), load(args.test)
    y_tr, _ = residual_target(tr)
    _, cv_te = residual_target(te)
    # Fit on the samples with a full future (the masked steps have no target).
    w = (tr["future_mask"].min(axis=1) > 0.5).astype(np.float64)
    rows = {"constant velocity": rmse_at(cv_te, te)}
    for name, fx in (
        ("ridge, own history", lambda b: own_features(b)),
        ("ridge, own history + six lane neighbours", lambda b: np.concatenate([own_features(b), neighbour_features(b)], 1)),
    ):
        f = ridge(fx(tr), y_tr.reshape(len(y_tr), -1), w)
        pred = f(fx(te)).reshape(cv_te.shape) + cv_te
        rows[name] = rmse_at(pred, te)
    if args.checkpoint:
        ftr, fte = model_features(args.checkpoint, args.train), model_features(args.checkpoint, args.test)
        for name, pick in (
            ("ridge, model's target F_a", lambda f: f[0]),
            ("ridge, model's target F_a + F_i", lambda f: np.concatenate([f[0], f[1]], 1)),
            ("ridge, model's target F_a + six lane neighbours' F_a", lambda f: np.concatenate([f[0], f[2]], 1)),
        ):
            f = ridge(pick(ftr), y_tr.reshape(len(y_tr), -1), w)
            rows[name] = rmse_at(f(pick(fte)).reshape(cv_te.shape) + cv_te, te)
    print(f"train {len(y_tr)} samples ({int(w.sum())} with a full future), test {len(cv_te)}")
    print("| method | 1 s | 2 s | 3 s | 4 s | 5 s |\n|---|---:|---:|---:|---:|---:|")
    for k, v in rows.items():
        print(f"| {k} | " + " | ".join(f"{x:.3f}" for x in v) + " |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
