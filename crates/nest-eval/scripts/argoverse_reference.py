#!/usr/bin/env python3
"""Golden vectors for nest-eval's Argoverse 1 metrics (`SampleMetrics::argoverse_*`).

Writes tests/golden/argoverse1_metrics.json: hand-designed cases and seeded random cases, with the
per-sample minADE_k, minFDE_k, miss_k, brier-minFDE_k (and the chosen mode and its renormalised
probability) and the mean over all cases at k = 1 and 6, computed by an independent NumPy
implementation of argoverse-api's forecasting evaluation.

Source read (not copied): argoverse/argoverse-api, argoverse/evaluation/eval_forecasting.py at
commit f886ac54fba9f06f8a7d109eb663c7f501b3aa8e (last change to the file:
895c84984874d4beed3a367b9c68e9046aab7e46, 2021-06-04), functions get_ade, get_fde,
get_displacement_errors_and_miss_rate (called by compute_forecasting_metrics). What it does,
per sample, with max_guesses = k and probabilities given:

  1. rank the modes by `np.argsort([-p for p in probs], kind="stable")`: probability descending,
     ties by mode index ascending (the earlier mode first), the same on every platform;
  2. keep the first min(k, M) ranked modes and divide their probabilities by their sum
     (renormalised over the kept modes only);
  3. scan the kept modes in rank order for the lowest FDE with a strict `<` from +inf: among
     equal FDEs the earliest-ranked mode wins;
  4. minADE_k = the ADE of *that* mode (not the minimum ADE), minFDE_k = its FDE;
  5. miss = FDE > miss_threshold (strict: an FDE of exactly 2 m is not a miss);
  6. brier-minFDE_k = FDE + (1 - p)^2, p that mode's renormalised probability, with no clipping:
     LOW_PROB_THRESHOLD_FOR_METRICS = 0.05 only clips -log(p) in p-minADE / p-minFDE, which
     nest-eval does not compute;
  7. the dataset metrics are plain means over samples (MR the share of misses).

ADE = mean over the steps of sqrt(dx^2 + dy^2), FDE = that distance at the last step.
Argoverse has no masks: nest-eval evaluates over the valid ground-truth steps only (FDE at the last
valid one), so this script runs the algorithm on gt[valid] and modes[:, valid].

Run from crates/nest-eval: python3 scripts/argoverse_reference.py (NumPy only).
"""
import json
import math
import pathlib

import numpy as np

OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "golden" / "argoverse1_metrics.json"
KS = [1, 2, 3, 6]
MISS = 2.0


def ade(pred, gt):
    d = [math.sqrt((pred[t, 0] - gt[t, 0]) ** 2 + (pred[t, 1] - gt[t, 1]) ** 2) for t in range(len(gt))]
    return float(sum(d) / len(d))


def fde(pred, gt):
    return math.sqrt((pred[-1, 0] - gt[-1, 0]) ** 2 + (pred[-1, 1] - gt[-1, 1]) ** 2)


def argoverse_sample(gt, modes, probs, k):
    """The metrics of one sample at k, following eval_forecasting.py's algorithm."""
    order = np.argsort(-np.asarray(probs, dtype=np.float64), kind="stable")
    kept = [int(i) for i in order[: min(k, len(modes))]]
    total = sum(probs[i] for i in kept)
    renorm = [probs[i] / total for i in kept]
    best, best_fde = 0, math.inf
    for j, i in enumerate(kept):
        f = fde(modes[i], gt)
        if f < best_fde:
            best, best_fde = j, f
    chosen = kept[best]
    p = renorm[best]
    return {
        "mode": chosen,
        "prob": p,
        "minADE": ade(modes[chosen], gt),
        "minFDE": best_fde,
        "miss": bool(best_fde > MISS),
        "brier_minFDE": best_fde + (1.0 - p) ** 2,
    }


def line(start, step, n):
    return [[start[0] + step[0] * t, start[1] + step[1] * t] for t in range(1, n + 1)]


def hand_cases():
    cases = []
    gt = line([0.0, 0.0], [1.0, 0.0], 4)  # (1,0) .. (4,0)
    # Mode 0: best ADE (close all the way, off at the end); mode 1: best FDE (far early, exact end).
    cases.append({
        "name": "best_ade_is_not_best_fde",
        "gt": gt,
        "probs": [0.5, 0.3, 0.2],
        "modes": [
            [[1.0, 0.1], [2.0, 0.1], [3.0, 0.1], [4.0, 1.0]],
            [[1.0, 3.0], [2.0, 3.0], [3.0, 2.0], [4.0, 0.5]],
            [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
        ],
    })
    # Modes 0 and 1 tie in probability; mode 1 is the better one. At k = 1 the stable sort keeps
    # mode 0 (the nuscenes-devkit order would keep mode 1); at k = 2 mode 1 wins on FDE.
    cases.append({
        "name": "tie_in_probability",
        "gt": gt,
        "probs": [0.35, 0.35, 0.3],
        "modes": [
            [[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 3.0]],
            [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.5]],
            [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]],
        ],
    })
    # Modes 1 and 2 end at mirror points (equal FDE, 1 m) with different ADEs; mode 2 is ranked
    # first (higher probability), so it is chosen although mode 1 has the lower ADE.
    cases.append({
        "name": "tie_in_fde",
        "gt": gt,
        "probs": [0.5, 0.2, 0.3],
        "modes": [
            [[1.0, 5.0], [2.0, 5.0], [3.0, 5.0], [4.0, 5.0]],
            [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 1.0]],
            [[1.0, -2.0], [2.0, -2.0], [3.0, -2.0], [4.0, -1.0]],
        ],
    })
    # Two modes, k up to 6: k is capped at M.
    cases.append({
        "name": "k_above_the_number_of_modes",
        "gt": gt,
        "probs": [0.6, 0.4],
        "modes": [
            [[1.0, 0.5], [2.0, 0.5], [3.0, 0.5], [4.0, 2.5]],
            [[1.0, -0.5], [2.0, -0.5], [3.0, -0.5], [4.0, -1.5]],
        ],
    })
    # Probabilities summing to 0.45: renormalised over the kept modes at every k.
    cases.append({
        "name": "unnormalised_probabilities",
        "gt": gt,
        "probs": [0.05, 0.2, 0.1, 0.1],
        "modes": [
            [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.1]],
            [[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 3.0]],
            [[1.0, 0.5], [2.0, 0.5], [3.0, 0.5], [4.0, 1.0]],
            [[1.0, -0.5], [2.0, -0.5], [3.0, -0.5], [4.0, -0.6]],
        ],
    })
    # An FDE of exactly 2 m is not a miss (strict >); 2 m plus a little is.
    cases.append({
        "name": "fde_of_exactly_2m_is_not_a_miss",
        "gt": gt,
        "probs": [1.0],
        "modes": [[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [6.0, 0.0]]],
    })
    cases.append({
        "name": "fde_just_above_2m_is_a_miss",
        "gt": gt,
        "probs": [1.0],
        "modes": [[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [6.0, 1e-3]]],
    })
    # A zero-probability mode that wins on FDE: brier adds (1 - 0)^2 = 1.
    cases.append({
        "name": "zero_probability_mode_wins",
        "gt": gt,
        "probs": [0.7, 0.3, 0.0],
        "modes": [
            [[1.0, 2.0], [2.0, 2.0], [3.0, 2.0], [4.0, 2.0]],
            [[1.0, 3.0], [2.0, 3.0], [3.0, 3.0], [4.0, 3.0]],
            [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]],
        ],
    })
    # The last step is masked: FDE at step 2, ADE over steps 0, 1, 2 (and step 1 masked too).
    cases.append({
        "name": "masked_ground_truth",
        "gt": [[1.0, 0.0], None, [3.0, 0.0], None],
        "probs": [0.5, 0.5],
        "modes": [
            [[1.0, 1.0], [9.0, 9.0], [3.0, 0.5], [100.0, 0.0]],
            [[1.0, 0.0], [9.0, 9.0], [3.0, 1.5], [4.0, 0.0]],
        ],
    })
    return cases


def random_cases(rng, n):
    cases = []
    for i in range(n):
        m = int(rng.integers(1, 9))
        t = 12
        v = rng.normal(0.0, 1.0, size=2)
        gt = np.cumsum(np.tile(v, (t, 1)) + rng.normal(0.0, 0.3, size=(t, 2)), axis=0)
        modes = gt[None] + np.cumsum(rng.normal(0.0, 0.25, size=(m, t, 2)), axis=1)
        probs = rng.random(m)
        if i % 3 == 0:
            probs[rng.integers(0, m)] = probs[0]  # a tie
        probs = probs / probs.sum() if i % 2 == 0 else probs / (probs.sum() * 2.0)
        cases.append({
            "name": f"random_{i}",
            "gt": gt.tolist(),
            "probs": probs.tolist(),
            "modes": modes.tolist(),
        })
    return cases


def evaluate(case):
    valid = [t for t, g in enumerate(case["gt"]) if g is not None]
    gt = np.asarray([case["gt"][t] for t in valid], dtype=np.float64)
    modes = [np.asarray(m, dtype=np.float64)[valid] for m in case["modes"]]
    per_k = [argoverse_sample(gt, modes, case["probs"], k) for k in KS]
    return {
        "name": case["name"],
        "gt": case["gt"],
        "modes": [{"prob": p, "xy": xy} for p, xy in zip(case["probs"], case["modes"])],
        "ks": KS,
        "mode": [r["mode"] for r in per_k],
        "prob": [r["prob"] for r in per_k],
        "minADE": [r["minADE"] for r in per_k],
        "minFDE": [r["minFDE"] for r in per_k],
        "miss": [r["miss"] for r in per_k],
        "brier_minFDE": [r["brier_minFDE"] for r in per_k],
    }


def main():
    rng = np.random.default_rng(20190601)
    cases = [evaluate(c) for c in hand_cases() + random_cases(rng, 16)]
    summary = {}
    for k in (1, 6):
        i = KS.index(k)
        n = len(cases)
        summary[f"minADE_{k}"] = sum(c["minADE"][i] for c in cases) / n
        summary[f"minFDE_{k}"] = sum(c["minFDE"][i] for c in cases) / n
        summary[f"MR_{k}"] = sum(c["miss"][i] for c in cases) / n
        summary[f"brier-minFDE_{k}"] = sum(c["brier_minFDE"][i] for c in cases) / n
    out = {
        "source": "argoverse/argoverse-api argoverse/evaluation/eval_forecasting.py @ "
                  "f886ac54fba9f06f8a7d109eb663c7f501b3aa8e",
        "miss_threshold": MISS,
        "numpy": np.__version__,
        "cases": cases,
        "summary": summary,
    }
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {len(cases)} cases to {OUT}")


if __name__ == "__main__":
    main()
