"""The Argoverse 1 tables of weights/README.md from the JSON files that
`weights/argoverse1_eval.sh` writes (`cargo xtask eval --json`, `cargo xtask diagnose --json`).

Usage: python3 weights/argoverse1_tables.py runs/argoverse1-eval

Standard library only. Every number is read from those files; means and sample standard
deviations (n - 1) over the seeds are computed here.
"""

import json
import statistics
import sys
from pathlib import Path

AV = ["minADE_1", "minFDE_1", "MR_1", "minADE_6", "minFDE_6", "MR_6", "brier-minFDE_6"]


def load(folder, name):
    return json.loads((folder / f"{name}.json").read_text())


def av_rows(doc):
    """The Argoverse 1 rows of an eval file, by name."""
    return {r["name"]: r for r in doc["argoverse1"]["rows"]}


def model(doc):
    """The Argoverse 1 row of the checkpoint (the first row, whatever its name)."""
    return doc["argoverse1"]["rows"][0]


def f(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def mean_sd(values):
    m = statistics.fmean(values)
    s = statistics.stdev(values) if len(values) > 1 else 0.0
    return m, s


def pm(values, digits=3):
    m, s = mean_sd(values)
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main(folder):
    folder = Path(folder)
    main_doc = load(folder, "main")
    rows = av_rows(main_doc)
    nest = model(main_doc)
    n = nest["samples"]
    target = [model(load(folder, f"study-target-seed{s}")) for s in range(3)]
    print(f"Test part ({n} sequences), Argoverse 1 metrics (argoverse-api semantics)\n")
    print("| method | " + " | ".join(AV) + " |")
    print("|---|" + "---:|" * len(AV))
    names = [(nest["name"], "**NEST (shipped)**"), ("cv", "constant velocity (1 mode)"),
             ("mmcv", "cv-multi (6)"), ("nn", "nearest neighbour (6)")]
    for key, label in names:
        if key in rows:
            print(f"| {label} | " + " | ".join(f(rows[key][c]) for c in AV) + " |")
    seeds = [nest, model(load(folder, "central-seed1"))]
    print("| NEST, the shipped settings and budget, seeds 0-1 | "
          + " | ".join(pm([t[c] for t in seeds]) for c in AV) + " |")
    alone = [model(load(folder, f"target-trained-seed{s}")) for s in range(3)]
    print("| NEST trained on the targets alone (the shipped settings and budget, seed 0) | "
          + " | ".join(f(alone[0][c]) for c in AV) + " |")
    print("| NEST trained on the targets alone (the shipped settings and budget, seeds 0-2) | "
          + " | ".join(pm([t[c] for t in alone]) for c in AV) + " |")
    print("| NEST trained on the targets alone (seeds 0-2, the study's 8 epochs) | "
          + " | ".join(pm([t[c] for t in target]) for c in AV) + " |")

    # The interaction of the shipped model, in the devkit's minADE_6 (the minimum over the six
    # modes, as the draws are reported; minFDE_6 is the same in both semantics at k = M).
    def devkit(doc):
        return doc["rows"]["rows"][0]

    learned = devkit(main_doc)
    empty = devkit(load(folder, "empty"))
    alone = devkit(load(folder, "target-only-input"))
    dp = load(folder, "degree-preserving")["draws"]
    k = 6
    print("\nThe shipped model's interaction (test part; minADE_6: the minimum over the 6 modes)\n")
    print("| hypergraph | minADE_6 | minFDE_6 | minFDE_6 against learned |")
    print("|---|---:|---:|---:|")
    lf = learned["minFDE_6"]
    print(f"| learned | {f(learned['minADE_6'])} | {f(lf)} | |")
    print(f"| empty (`--hypergraph empty`) | {f(empty['minADE_6'])} | {f(empty['minFDE_6'])} "
          f"| {100 * (empty['minFDE_6'] / lf - 1):+.2f} % |")
    per = dp["per_draw"]
    fd = [d[f"minFDE_{k}"] for d in per]
    ad = [d[f"minADE_{k}"] for d in per]
    m, s = mean_sd(fd)
    print(f"| degree-preserving, {len(per)} draws (mean ± sd) | {pm(ad)} | {pm(fd)} "
          f"| {100 * (m / lf - 1):+.2f} % (sd {100 * s / lf:.2f} %) |")
    print(f"| no neighbour in the input (`--target-only`) | {f(alone['minADE_6'])} "
          f"| {f(alone['minFDE_6'])} | {100 * (alone['minFDE_6'] / lf - 1):+.2f} % |")
    gap = f"{(m - lf) / s:+.2f}" if s > 0 else "-"
    print("\nper draw minFDE_6: " + ", ".join(f"{x:.4f}" for x in fd)
          + f"; learned {lf:.4f}; (mean - learned) / sd = {gap}")

    # The seed study.
    print("\nSeed study (same budget, test part, mean ± sample sd over seeds 0, 1, 2)\n")
    print("| model | minADE_6 | minFDE_6 | MR_6 | minADE_1 | minFDE_1 | minFDE_6 per seed |")
    print("|---|---:|---:|---:|---:|---:|---|")
    labels = [("F", "F, full NEST"), ("B", "B, no small world"), ("C", "C, pairwise graph"),
              ("target", "trained on the targets alone")]
    for key, label in labels:
        runs = [model(load(folder, f"study-{key}-seed{s}")) for s in range(3)]
        cells = [pm([r[c] for r in runs]) for c in ["minADE_6", "minFDE_6", "MR_6",
                                                   "minADE_1", "minFDE_1"]]
        seeds = ", ".join(f"{r['minFDE_6']:.3f}" for r in runs)
        print(f"| {label} | " + " | ".join(cells) + f" | {seeds} |")

    # Groups and modes.
    for name, title in [("diagnose", "limits at every step (0.1 s)"),
                        ("diagnose-0.5s", "limits every 0.5 s")]:
        d = load(folder, name)["diagnosis"]
        h = d["hypergraph_min_agents"]
        mo = d["modes"]
        least = min(g["ade_win_rate"] for g in mo["generators"])
        print(f"\nGroups (samples with at least {d['min_agents']} agents) and modes, {title}\n")
        print("| samples | size / agents | distinct of 8 | shortcuts | sigma (median) "
              "| dead | least ADE win rate | implausible modes | ground truths breaking the limits |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        print(f"| {h['samples']} | {h['size_fraction']['mean']:.3f} | {h['distinct']['mean']:.2f} "
              f"| {100 * h['shortcut_share']:.2f} % | {h['clique']['sigma']['p50']:.3f} "
              f"| {len(mo['dead'])} of {len(mo['generators'])} | {100 * least:.2f} % "
              f"| {100 * mo['implausible_share']:.2f} % "
              f"| {mo['gt_implausible']} of {mo['samples']} |")

    av2 = load(folder, "av2")
    r2 = av_rows(av2)
    print(f"\nArgoverse 2 (every bundled scenario with a future: {model(av2)['samples']}), "
          "20 -> 30 steps\n")
    print("| method | " + " | ".join(AV) + " |")
    print("|---|" + "---:|" * len(AV))
    for key, label in names:
        if key in r2:
            print(f"| {label} | " + " | ".join(f(r2[key][c]) for c in AV) + " |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/argoverse1-eval")
