"""The ETH/UCY k = 1 / 5 / 20 table of README.md and weights/README.md from the files that
`weights/eth_ucy_eval.sh` writes (`cargo xtask eval --json` and `--predictions`).

Usage: python3 weights/eth_ucy_tables.py runs/eth_ucy-eval [runs/eth_ucy-eval-before]

Standard library only. Every number is read from those files; the five-fold averages are the
means of the folds' values (the convention of the published tables), and the median
probability of the most probable mode is computed here from the predictions. With a second
folder (the models before issue 32, evaluated the same way) their rows are printed beside.
"""

import json
import statistics
import sys
from pathlib import Path

FOLDS = ["eth", "hotel", "univ", "zara1", "zara2"]
KS = [1, 5, 20]


def rows(folder, fold):
    doc = json.loads((folder / f"{fold}.json").read_text())
    return {r["name"]: r for r in doc["rows"]["rows"]}


def model_row(table):
    return next(r for name, r in table.items() if name not in ("cv", "mmcv"))


def top_probability(folder, fold):
    """Median over the test samples of the most probable mode's probability (uniform: 1/20)."""
    tops = []
    with (folder / f"{fold}.jsonl").open() as fh:
        for line in fh:
            tops.append(max(m["prob"] for m in json.loads(line)["modes"]))
    return statistics.median(tops)


def cells(r):
    return [f"{r[f'minADE_{k}']:.2f} / {r[f'minFDE_{k}']:.2f}" for k in KS]


def table(folders):
    header = "| fold | method | " + " | ".join(f"k = {k}" for k in KS) + " | median top P |"
    print(header)
    print("|---|---|" + "---:|" * (len(KS) + 1))
    avg = {}
    for fold in FOLDS:
        for label, folder in folders:
            t = rows(folder, fold)
            r = model_row(t)
            p = top_probability(folder, fold)
            print(f"| {fold} | {label} | " + " | ".join(cells(r)) + f" | {p:.3f} |")
            avg.setdefault(label, []).append((r, p))
        cv = rows(folders[0][1], fold)["cv"]
        print(f"| {fold} | constant velocity | " + " | ".join(cells(cv)) + " | 1 |")
        avg.setdefault("constant velocity", []).append((cv, 1.0))
    for label, values in avg.items():
        mean = {f"min{m}_{k}": statistics.fmean(r[f"min{m}_{k}"] for r, _ in values)
                for m in ("ADE", "FDE") for k in KS}
        p = statistics.fmean(p for _, p in values)
        print(f"| average | {label} | " + " | ".join(
            f"{mean[f'minADE_{k}']:.4f} / {mean[f'minFDE_{k}']:.4f}" for k in KS) + f" | {p:.3f} |")
    print()
    label, folder = folders[0]
    wins = []
    for fold in FOLDS:
        t = rows(folder, fold)
        r, cv = model_row(t), t["cv"]
        wins.append((fold, r["minADE_1"] < cv["minADE_1"] and r["minFDE_1"] < cv["minFDE_1"],
                     r["minADE_1"] / cv["minADE_1"] - 1, r["minFDE_1"] / cv["minFDE_1"] - 1))
    print(f"{label}: most probable mode against constant velocity (minADE_1, minFDE_1):")
    for fold, win, da, df in wins:
        print(f"  {fold}: {'below' if win else 'NOT below'} ({da:+.1%} / {df:+.1%})")


def main(args):
    label = "NEST, central mode" if len(args) > 1 else "NEST"
    folders = [(label, Path(args[0]))]
    if len(args) > 1:
        folders.append(("NEST, default folds", Path(args[1])))
    table(folders)


if __name__ == "__main__":
    main(sys.argv[1:])
