#!/usr/bin/env python3
"""Golden vectors for nest-eval from the reference implementations.

Writes, under tests/golden/:
  * nuscenes.json     per-sample cases (ties in probability, masks, a miss at exactly 2 m, one
                      to 25 modes) with the outputs of nuscenes-devkit's own metric classes
                      MinADEK, MinFDEK and MissRateTopK (nuscenes.eval.prediction.metrics), plus
                      SciPy's Laplace-mixture NLL and a NumPy brier-minFDE per case; and a record
                      of numpy's argsort tie order on this machine (see "Tie order" below);
  * predictions.jsonl 180 random samples in the nest-eval predictions format (classes, masks,
                      fully masked samples, ties, Laplace scales), dt = 0.5 s, 10 steps (RMSE
                      at 1..5 s, and at 6 s beyond the horizon: null);
  * summary.json      the expected score of predictions.jsonl, overall and per class, in the
                      exact summary format of nest-eval:
                        - minADE_k / minFDE_k / MR_k: the devkit metric objects called per sample
                          and aggregated with the devkit's RowMean (what compute_metrics does);
                        - rmse_at_s: a NumPy transcription of the CS-LSTM evaluation (below);
                        - nll: scipy.stats.laplace.logpdf + scipy.special.logsumexp;
                        - brier_minFDE: NumPy, AV2's definition.

Masked ground truth: the devkit has no mask. nest-eval defines ADE / FDE / max error over the
valid steps only (FDE at the last valid step), which is exactly the devkit evaluated on the valid
steps: this script calls the devkit on `gt[valid]` and `modes[:, valid]`.

The CS-LSTM transcription (nachiket92/conv-social-pooling, commit
d1abe198d61fef0f0dd4a80aabf74067de9990e0):
  * utils.py lines 254-266, maskedMSETest: out = (x - muX)^2 + (y - muY)^2 per [step, sample],
    multiplied by the output mask, lossVal = sum over samples (dim=1), counts = sum of the mask;
  * evaluate.py lines 41-42 (lossVals, counts = zeros(25)), 83-84 (accumulated over batches of
    128) and 89: rmse = (lossVals / counts) ** 0.5 (times 0.3048 there to convert feet; our data
    are metres, so the factor is 1).
  The mode fed to it is the most probable one, lines 71-77 (argmax of the manoeuvre
  probabilities); here the rank-0 mode of the devkit order, np.flip(p.argsort())[0], which is the
  same mode unless probabilities tie.

Tie order: the devkit ranks modes with np.flip(probs.argsort(axis=-1), axis=-1). numpy's default
argsort kind is 'quicksort' (introsort), which for float64 is
  * on CPUs with AVX-512 (numpy >= 1.25) dispatched to x86-simd-sort's avx512 argsort, NOT stable
    for 4 or more elements with ties;
  * otherwise numpy's own introsort, which uses insertion sort (stable) up to 16 elements and is
    not stable beyond.
So the devkit's tie order is platform dependent. nest-eval uses the portable order for up to 16
modes: stable ascending argsort, flipped = probability descending, ties by index DESCENDING. This
script disables numpy's SIMD dispatch (NPY_DISABLE_CPU_FEATURES, set below before numpy is
imported) so that the devkit runs the portable sort, asserts for every tied case that the devkit
order is that order, and records the measured tie behaviour of both paths in nuscenes.json.

Install and run (from crates/nest-eval):
    python3 -m venv /tmp/nuvenv && /tmp/nuvenv/bin/pip install nuscenes-devkit==1.2.0
    /tmp/nuvenv/bin/python scripts/golden.py
(the full install works on Python 3.11; it pulls numpy 1.26.4 and scipy 1.17.1.)
The outputs are committed; the Rust tests (tests/golden.rs) compare against them to 1e-6.
"""
import json
import os
import pathlib
import subprocess
import sys

PORTABLE = ("AVX2 FMA3 F16C AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX "
            "AVX512_CNL AVX512_ICL AVX512_SPR")
if __name__ == "__main__" and "--tie-study" not in sys.argv:
    os.environ["NPY_DISABLE_CPU_FEATURES"] = PORTABLE

import numpy as np  # noqa: E402


def tie_study():
    """For each size, the fraction of random tied arrays where argsort != stable argsort."""
    rng = np.random.default_rng(0)
    out = {}
    for n in range(2, 26):
        diff = 0
        for _ in range(500):
            p = rng.integers(0, 3, size=n).astype(np.float64) / 3.0
            if not np.array_equal(p.argsort(), np.argsort(p, kind="stable")):
                diff += 1
        out[str(n)] = diff / 500
    return out


if __name__ == "__main__" and "--tie-study" in sys.argv:
    print(json.dumps(tie_study()))
    sys.exit(0)

from scipy.special import logsumexp  # noqa: E402
from scipy.stats import laplace  # noqa: E402
from nuscenes.eval.prediction.data_classes import Prediction  # noqa: E402
from nuscenes.eval.prediction.metrics import MinADEK, MinFDEK, MissRateTopK, RowMean  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "golden"
TOL = 2.0


def stable_rank(p):
    return np.flip(np.argsort(p, kind="stable"))


def devkit(gt, mask, xy, probs, ks):
    """The devkit metrics of one sample on its valid steps: (minADE, minFDE, miss) per k."""
    pred = Prediction("instance", "sample", xy[:, mask], probs)
    g = gt[mask]
    ade = MinADEK(ks, [RowMean()])(g, pred)
    fde = MinFDEK(ks, [RowMean()])(g, pred)
    miss = MissRateTopK(ks, [RowMean()], tolerance=TOL)(g, pred)
    return ade, fde, miss


def devkit_order(probs):
    # Exactly the devkit's ranking expression (rank_metric_over_top_k_modes).
    return np.flip(probs.argsort(axis=-1), axis=-1)


def nll_scipy(gt, mask, xy, probs, scale):
    w = probs / probs.sum()
    terms = []
    for m in range(len(probs)):
        if w[m] == 0:
            continue
        ll = np.log(w[m])
        ll += laplace.logpdf(gt[mask, 0], loc=xy[m, mask, 0], scale=scale[m, mask, 0]).sum()
        ll += laplace.logpdf(gt[mask, 1], loc=xy[m, mask, 1], scale=scale[m, mask, 1]).sum()
        terms.append(ll)
    return float(-logsumexp(terms))


def brier_numpy(gt, mask, xy, probs):
    last = np.nonzero(mask)[0][-1]
    fde = np.linalg.norm(xy[:, last] - gt[last], axis=-1)
    b = int(np.argmin(fde))
    return float(fde[b] + (1.0 - probs[b]) ** 2)


def as_json_gt(gt, mask):
    return [[float(x), float(y)] if v else None for (x, y), v in zip(gt, mask)]


def case(name, gt, mask, xy, probs, ks, scale=None):
    gt, xy, probs = np.asarray(gt, float), np.asarray(xy, float), np.asarray(probs, float)
    mask = np.asarray(mask, bool)
    if len(probs) <= 16:
        assert np.array_equal(devkit_order(probs), stable_rank(probs)), (
            f"{name}: numpy's argsort is not the portable stable sort here; "
            "run with NPY_DISABLE_CPU_FEATURES as this script sets it")
    ade, fde, miss = devkit(gt, mask, xy, probs, ks)
    entry = {
        "name": name,
        "gt": as_json_gt(gt, mask),
        "modes": [{"prob": float(p), "xy": m.tolist()} for p, m in zip(probs, xy)],
        "ks": ks,
        "order": devkit_order(probs).tolist(),
        "minADE": ade[0].tolist(),
        "minFDE": fde[0].tolist(),
        "miss": miss[0].tolist(),
        "brier_minFDE": brier_numpy(gt, mask, xy, probs),
        "nll": None,
    }
    if scale is not None:
        scale = np.asarray(scale, float)
        for mode, s in zip(entry["modes"], scale):
            mode["scale"] = s.tolist()
        entry["nll"] = nll_scipy(gt, mask, xy, probs, scale)
    return entry


def cases():
    rng = np.random.default_rng(2025)
    out = []
    T = 12
    gt = np.cumsum(rng.normal(0.0, 1.0, (T, 2)), axis=0)
    full = np.ones(T, bool)

    def modes(m, spread=2.0):
        return gt[None] + rng.normal(0.0, spread, (m, T, 2)).cumsum(axis=1) * 0.3

    out.append(case("three_modes", gt, full, modes(3), [0.2, 0.5, 0.3], [1, 2, 3, 5, 10],
                    scale=rng.uniform(0.3, 2.0, (3, T, 2))))
    out.append(case("one_mode", gt, full, modes(1), [1.0], [1, 5]))
    # Ties straddling the k boundary: which tied mode comes first changes minADE_1 / minADE_3.
    out.append(case("tie_pairs", gt, full, modes(4), [0.3, 0.3, 0.2, 0.2], [1, 2, 3, 4]))
    out.append(case("all_equal_5", gt, full, modes(5), [0.2] * 5, [1, 2, 3, 4, 5],
                    scale=rng.uniform(0.5, 1.5, (5, T, 2))))
    p10 = np.array([0.1, 0.2, 0.1, 0.05, 0.2, 0.1, 0.05, 0.1, 0.05, 0.05])
    out.append(case("ties_10", gt, full, modes(10), p10, [1, 2, 3, 5, 7, 10]))
    p16 = np.repeat([0.1, 0.05, 0.025, 0.025], 4)[rng.permutation(16)]
    out.append(case("ties_16", gt, full, modes(16), p16, [1, 3, 5, 8, 10, 16]))
    out.append(case("zero_probs_tie", gt, full, modes(4), [0.0, 1.0, 0.0, 0.0], [1, 2, 3],
                    scale=rng.uniform(0.5, 1.5, (4, T, 2))))
    p25 = rng.dirichlet(np.ones(25))
    out.append(case("distinct_25", gt, full, modes(25), p25, [1, 5, 10, 25]))
    # Misses at exactly the threshold: a constant 2 m offset is a miss (>=), 1.999 m is not.
    exact = np.stack([gt + [2.0, 0.0], gt + [0.0, 1.999], gt + [-2.0, 0.0]])
    out.append(case("miss_at_threshold", gt, full, exact, [0.5, 0.3, 0.2], [1, 2, 3]))
    # Masks: a truncated future (prefix valid) and holes including the last step.
    prefix = full.copy()
    prefix[7:] = False
    out.append(case("masked_prefix", gt, prefix, modes(3), [0.6, 0.1, 0.3], [1, 2, 3],
                    scale=rng.uniform(0.5, 1.5, (3, T, 2))))
    holes = full.copy()
    holes[[0, 3, 4, 11]] = False
    out.append(case("masked_holes", gt, holes, modes(6), [0.1, 0.25, 0.25, 0.1, 0.2, 0.1],
                    [1, 2, 3, 6]))
    single = np.zeros(T, bool)
    single[5] = True
    out.append(case("one_valid_step", gt, single, modes(3), [0.3, 0.3, 0.4], [1, 2, 3]))
    return out


def random_file(n=180, T=10, dt=0.5, seed=7):
    rng = np.random.default_rng(seed)
    classes = ["car", "pedestrian", "truck"]
    records = []
    for i in range(n):
        m = int(rng.integers(1, 9))
        v = rng.normal(0.0, 3.0, 2)
        gt = np.cumsum(np.tile(v * dt, (T, 1)) + rng.normal(0.0, 0.15, (T, 2)), axis=0)
        spread = rng.uniform(0.3, 2.0)  # some samples miss, some do not
        xy = gt[None] + rng.normal(0.0, spread, (m, T, 2)).cumsum(axis=1) * 0.35
        raw = rng.integers(1, 5, m).astype(float)  # quantised: many ties
        probs = raw / raw.sum()
        mask = np.ones(T, bool)
        r = rng.random()
        if r < 0.15:
            mask[int(rng.integers(5, T)):] = False
        elif r < 0.30:
            mask[rng.random(T) < 0.2] = False
        elif r < 0.33:
            mask[:] = False
        scale = rng.uniform(0.2, 2.5, (m, T, 2))
        # Millimetres in the file, and the rounded values are the ones scored.
        gt, xy, scale = gt.round(3), xy.round(3), scale.round(3)
        records.append({
            "sample_id": f"s{i // 3}",
            "agent_id": f"a{i % 3}",
            "class": classes[int(rng.integers(0, 3))],
            "dt": dt,
            "gt": gt, "mask": mask, "xy": xy, "probs": probs, "scale": scale,
        })
    return records


def cslstm_rmse(records, T):
    """The CS-LSTM evaluation: per-step masked squared error summed over batches of 128."""
    loss_vals = np.zeros(T)
    counts = np.zeros(T)
    for b in range(0, len(records), 128):
        batch = records[b:b + 128]
        fut = np.zeros((T, len(batch), 2))
        pred = np.zeros((T, len(batch), 2))
        op_mask = np.zeros((T, len(batch), 2))
        for j, r in enumerate(batch):
            top = devkit_order(r["probs"])[0]
            fut[:, j] = np.where(r["mask"][:, None], r["gt"], 0.0)
            pred[:, j] = r["xy"][top]
            op_mask[:, j] = r["mask"][:, None]
        # maskedMSETest
        out = (fut[:, :, 0] - pred[:, :, 0]) ** 2 + (fut[:, :, 1] - pred[:, :, 1]) ** 2
        acc = np.zeros_like(op_mask)
        acc[:, :, 0] = out
        acc[:, :, 1] = out
        acc = acc * op_mask
        loss_vals += acc[:, :, 0].sum(axis=1)
        counts += op_mask[:, :, 0].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.power(loss_vals / counts, 0.5)


def expected_summary(records, ks, dt, T, seconds):
    included = [r for r in records if r["mask"].any()]
    rows = {"ade": [], "fde": [], "miss": []}
    for r in included:
        ade, fde, miss = devkit(r["gt"], r["mask"], r["xy"], r["probs"], ks)
        rows["ade"].append(ade)
        rows["fde"].append(fde)
        rows["miss"].append(miss)
    out = {"samples": len(included), "excluded": len(records) - len(included)}
    agg = {key: RowMean()(np.concatenate(v)) if v else [None] * len(ks)
           for key, v in rows.items()}
    for i, k in enumerate(ks):
        out[f"minADE_{k}"] = agg["ade"][i]
        out[f"minFDE_{k}"] = agg["fde"][i]
        out[f"MR_{k}"] = agg["miss"][i]
    rmse = cslstm_rmse(records, T)
    out["rmse_at_s"] = {}
    for s in seconds:
        step = int(round(s / dt))
        v = rmse[step - 1] if 1 <= step <= T else float("nan")
        out["rmse_at_s"][str(s)] = None if np.isnan(v) else float(v)
    nll = [nll_scipy(r["gt"], r["mask"], r["xy"], r["probs"], r["scale"]) for r in included]
    out["nll"] = float(np.mean(nll)) if nll else None
    brier = [brier_numpy(r["gt"], r["mask"], r["xy"], r["probs"]) for r in included]
    out["brier_minFDE"] = float(np.mean(brier)) if brier else None
    return out


def run_tie_study(portable):
    env = dict(os.environ)
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    if portable:
        env["NPY_DISABLE_CPU_FEATURES"] = PORTABLE
    res = subprocess.run([sys.executable, __file__, "--tie-study"], env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(res.stdout)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    import nuscenes
    meta = {
        "numpy": np.__version__,
        "nuscenes_devkit": getattr(nuscenes, "__version__", "1.2.0"),
        "npy_disable_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES"),
        "argsort_unstable_fraction_default_dispatch": run_tie_study(portable=False),
        "argsort_unstable_fraction_portable": run_tie_study(portable=True),
    }
    (OUT / "nuscenes.json").write_text(json.dumps({"meta": meta, "tolerance": TOL,
                                                    "cases": cases()}, indent=1) + "\n")

    T, dt, ks, seconds = 10, 0.5, [1, 3, 5, 10], [1, 2, 3, 4, 5, 6]
    records = random_file(T=T, dt=dt)
    for r in records:
        if len(r["probs"]) <= 16:
            assert np.array_equal(devkit_order(r["probs"]), stable_rank(r["probs"]))
    with open(OUT / "predictions.jsonl", "w") as f:
        for r in records:
            f.write(json.dumps({
                "sample_id": r["sample_id"], "agent_id": r["agent_id"], "class": r["class"],
                "dt": r["dt"], "gt": as_json_gt(r["gt"], r["mask"]),
                "modes": [{"prob": float(p), "xy": x.tolist(), "scale": s.tolist()}
                          for p, x, s in zip(r["probs"], r["xy"], r["scale"])],
            }) + "\n")
    summary = {"ks": ks, "rmse_seconds": seconds,
               "overall": expected_summary(records, ks, dt, T, seconds),
               "by_class": {c: expected_summary([r for r in records if r["class"] == c],
                                                ks, dt, T, seconds)
                            for c in sorted({r["class"] for r in records})}}
    (OUT / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {OUT}/nuscenes.json, predictions.jsonl, summary.json")


if __name__ == "__main__":
    main()
