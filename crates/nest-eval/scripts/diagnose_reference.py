#!/usr/bin/env python3
"""Golden values for nest-eval's diagnose, computed independently with NumPy and networkx.

Writes
  * tests/golden/diagnose_records.jsonl: hand-designed predictions records (seeded NumPy):
    pedestrians at dt = 0.4 s with 8-step histories, K = 5 modes in generator order (one
    generator emits zig-zags, one is never best), and a hypergraph of s = 4 hyperedges per
    sample (members, shortcuts, C, alpha, beta);
  * tests/golden/diagnose_reference.json: the statistics of those records: hyperedge size
    fractions, distinct hyperedges, shortcut share, C / alpha / beta percentiles (np.percentile,
    linear), clique-expansion density, average clustering and path length (networkx), per
    generator ADE / FDE win counts, implausible modes (speed > 5 m/s or |a| > 8 m/s^2 along the
    path from the last two observed points), smoothness and best-of-K over all / plausible modes.

Run from the crate directory:
    pip install networkx==3.* numpy
    python3 scripts/diagnose_reference.py
"""
import json
import pathlib

import networkx as nx
import numpy as np

DT, TH, TF, K, S = 0.4, 8, 12, 5, 4
MAX_SPEED, MAX_ACCEL = 5.0, 8.0


def r6(a):
    return np.round(np.asarray(a, dtype=np.float64), 6)


def kinematics(path):
    """path: list of [x, y] (no gaps). Returns max speed, max accel, sum |d2|, triples."""
    p = np.asarray(path)
    v = np.diff(p, axis=0) / DT
    speed = np.linalg.norm(v, axis=1).max(initial=0.0)
    a = np.linalg.norm(np.diff(v, axis=0), axis=1) / DT
    d2 = np.linalg.norm(p[2:] - 2 * p[1:-1] + p[:-2], axis=1)
    return speed, a.max(initial=0.0), d2.sum(), len(d2)


def main():
    rng = np.random.default_rng(2024)
    records, samples = [], []
    for i in range(40):
        n = int(rng.integers(2, 11))
        vel = rng.normal(0, 0.6, 2) + np.array([1.2, 0.0])
        start = rng.normal(0, 3, 2)
        hist = r6(start + np.outer(np.arange(-TH + 1, 1) * DT, vel) + rng.normal(0, 0.02, (TH, 2)))
        t = np.arange(1, TF + 1)[:, None] * DT
        gt = r6(hist[-1] + t * vel + rng.normal(0, 0.05, (TF, 2)))
        modes = []
        for k in range(K):
            if k == 3:  # zig-zag generator: implausible, never best on ADE (far off)
                xy = hist[-1] + t * vel + np.where(np.arange(TF)[:, None] % 2 == 0, 3.0, -3.0)
            elif k == 4 and i % 2 == 0:  # implausible on even samples only: one fast jump
                xy = hist[-1] + t * vel + rng.normal(0, 0.1, (TF, 2))
                xy[5:] += np.array([4.0, 0.0])
            else:
                xy = hist[-1] + t * (vel + rng.normal(0, 0.25, 2)) + rng.normal(0, 0.03, (TF, 2))
            modes.append(r6(xy))
        probs = r6(rng.dirichlet(np.ones(K)))
        agents = [f"a{i}_{j}" for j in range(n)]
        members, shortcuts, clustering = [], [], []
        alpha = r6(rng.uniform(0.3, 0.7, n)).astype(np.float32)
        beta = r6(rng.uniform(0.0, 0.2, n)).astype(np.float32)
        for e in range(S):
            c = rng.uniform(0, 1, n).astype(np.float32)
            if e == S - 1 and i % 3 == 0:
                mem = list(members[0])  # a duplicate of hyperedge 0
                sc = list(shortcuts[0])
            else:
                mem = [j for j in range(n) if c[j] >= alpha[j]]
                sc = [j for j in range(n) if c[j] < alpha[j] and rng.uniform() < beta[j]]
                mem = sorted(mem + sc)
            members.append(mem)
            shortcuts.append(sc)
            clustering.append(c)
        rec = {
            "sample_id": f"s{i}", "agent_id": agents[0], "class": "pedestrian", "dt": DT,
            "gt": gt.tolist(),
            "modes": [{"prob": float(probs[k]), "xy": modes[k].tolist(), "generator": k}
                      for k in range(K)],
            "history": hist.tolist(),
            "agents": agents,
            "hyperedges": [{"members": [agents[j] for j in members[e]],
                            "shortcuts": [agents[j] for j in shortcuts[e]],
                            "clustering": [float(x) for x in clustering[e]]}
                           for e in range(S)],
            "alpha": [float(x) for x in alpha],
            "beta": [float(x) for x in beta],
        }
        records.append(rec)
        samples.append((n, members, shortcuts, clustering, alpha, beta, hist, gt, modes, probs))

    def hypergraph_stats(min_agents):
        fr, distinct, nmem, nsc, cs, al, be, am = [], [], 0, 0, [], [], [], []
        dens, cc, pl = [], [], []
        for (n, members, shortcuts, clustering, alpha, beta, *_rest) in samples:
            if n < min_agents:
                continue
            fr += [len(m) / n for m in members]
            distinct.append(len({tuple(m) for m in members if m}))
            nmem += sum(len(m) for m in members)
            nsc += sum(len(s) for s in shortcuts)
            cs += [float(x) for c in clustering for x in c]
            al += [float(x) for x in alpha]
            be += [float(x) for x in beta]
            am.append(float(np.mean(alpha.astype(np.float64))))
            if n >= 3:
                g = nx.Graph()
                g.add_nodes_from(range(n))
                for m in members:
                    g.add_edges_from((u, v) for a, u in enumerate(m) for v in m[a + 1:])
                dens.append(g.number_of_edges() / (n * (n - 1) / 2))
                cc.append(nx.average_clustering(g))
                tot, pairs = 0, 0
                for _, d in nx.all_pairs_shortest_path_length(g):
                    for x in d.values():
                        if x > 0:
                            tot, pairs = tot + x, pairs + 1
                pl.append(tot / pairs if pairs else 0.0)
        pct = lambda v: [float(np.percentile(v, q)) for q in (5, 50, 95)]
        return {
            "samples": int(sum(1 for s in samples if s[0] >= min_agents)),
            "size_fraction_mean": float(np.mean(fr)), "size_fraction_pct": pct(fr),
            "distinct_mean": float(np.mean(distinct)),
            "memberships": nmem, "shortcut_memberships": nsc,
            "c_pct": pct(cs), "c_mean": float(np.mean(cs)),
            "alpha_pct": pct(al), "alpha_std": float(np.std(al)),
            "alpha_sample_mean_std": float(np.std(am)),
            "beta_pct": pct(be),
            "density_mean": float(np.mean(dens)), "clustering_mean": float(np.mean(cc)),
            "path_length_mean": float(np.mean(pl)), "clique_samples": len(dens),
        }

    ade_wins, fde_wins = [0] * K, [0] * K
    bad_total, modes_total, mass = 0, 0, 0.0
    sm_all, sm_top, sm_gt = [0.0, 0], [0.0, 0], [0.0, 0]
    ade_all, fde_all, ade_pl, fde_pl = [], [], [], []
    for (n, *_h, hist, gt, modes, probs) in samples:
        err = [np.linalg.norm(m - gt, axis=1) for m in modes]
        ade = [e.mean() for e in err]
        fde = [e[-1] for e in err]
        ade_wins[int(np.argmin(ade))] += 1
        fde_wins[int(np.argmin(fde))] += 1
        bad = []
        for k, m in enumerate(modes):
            sp, ac, d2, tr = kinematics(np.vstack([hist[-2:], m]))
            bad.append(sp > MAX_SPEED or ac > MAX_ACCEL)
            sm_all[0] += d2
            sm_all[1] += tr
        top = int(np.flip(np.argsort(probs, kind="stable"))[0])
        _, _, d2, tr = kinematics(np.vstack([hist[-2:], modes[top]]))
        sm_top[0] += d2
        sm_top[1] += tr
        _, _, d2, tr = kinematics(np.vstack([hist[-2:], gt]))
        sm_gt[0] += d2
        sm_gt[1] += tr
        bad_total += sum(bad)
        modes_total += K
        mass += float(sum(p for p, b in zip(probs, bad) if b))
        ade_all.append(min(ade))
        fde_all.append(min(fde))
        keep = [k for k in range(K) if not bad[k]]
        ade_pl.append(min(ade[k] for k in keep))
        fde_pl.append(min(fde[k] for k in keep))
    modes_ref = {
        "ade_wins": ade_wins, "fde_wins": fde_wins,
        "implausible_modes": int(bad_total), "modes": modes_total,
        "implausible_prob_mass": mass / len(samples),
        "smoothness_modes": sm_all[0] / sm_all[1], "smoothness_top": sm_top[0] / sm_top[1],
        "smoothness_gt": sm_gt[0] / sm_gt[1],
        "min_ade": float(np.mean(ade_all)), "min_fde": float(np.mean(fde_all)),
        "plausible_min_ade": float(np.mean(ade_pl)), "plausible_min_fde": float(np.mean(fde_pl)),
    }
    out = {"generator": f"scripts/diagnose_reference.py with networkx {nx.__version__}, "
                        f"numpy {np.__version__}",
           "hypergraph": hypergraph_stats(0), "hypergraph_min_agents_6": hypergraph_stats(6),
           "modes": modes_ref}
    golden = pathlib.Path(__file__).resolve().parent.parent / "tests" / "golden"
    (golden / "diagnose_records.jsonl").write_text(
        "".join(json.dumps(r) + "\n" for r in records))
    (golden / "diagnose_reference.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
