#!/usr/bin/env python3
"""Golden vectors for nest-hypergraph from independent reference implementations.

Writes tests/golden/reference.json with
  * "graphs": small graphs (edge lists) with networkx's average_clustering, transitivity,
    average_shortest_path_length and per-vertex clustering;
  * "newman_watts": networkx's newman_watts_strogatz_graph statistics averaged over seeds
    (n = 1000, k = 2 per side, i.e. networkx k = 4, p = 0.1, seeds 0..19);
  * "hgnn": a small weighted incidence, features and hyperedge weights with the dense NumPy
    evaluation of D_v^-1/2 H W D_e^-1 H^T D_v^-1/2 X, and of H^T X and H Y.

Run from the crate directory:
    pip install networkx==3.* numpy
    python3 scripts/reference.py
The output is committed; the Rust tests compare against it.
"""
import json
import pathlib

import networkx as nx
import numpy as np


def graph_entry(name, g):
    g = nx.convert_node_labels_to_integers(g)
    clustering = nx.clustering(g)
    entry = {
        "name": name,
        "n": g.number_of_nodes(),
        "edges": sorted([sorted(e) for e in g.edges()]),
        "avg_clustering": nx.average_clustering(g),
        "transitivity": nx.transitivity(g),
        "clustering": [clustering[v] for v in range(g.number_of_nodes())],
    }
    if nx.is_connected(g):
        entry["path_length"] = nx.average_shortest_path_length(g)
    return entry


def main():
    graphs = [
        graph_entry("karate_club", nx.karate_club_graph()),
        graph_entry("les_miserables", nx.les_miserables_graph()),
        graph_entry("nw_60_2_0.3_seed5", nx.newman_watts_strogatz_graph(60, 4, 0.3, seed=5)),
        graph_entry("gnp_80_0.08_seed1", nx.gnp_random_graph(80, 0.08, seed=1)),
        graph_entry("petersen", nx.petersen_graph()),
    ]

    n, k, p, seeds = 1000, 2, 0.1, 20
    stats = {"avg_clustering": [], "transitivity": [], "path_length": [], "edges": []}
    for seed in range(seeds):
        g = nx.newman_watts_strogatz_graph(n, 2 * k, p, seed=seed)
        stats["avg_clustering"].append(nx.average_clustering(g))
        stats["transitivity"].append(nx.transitivity(g))
        stats["path_length"].append(nx.average_shortest_path_length(g))
        stats["edges"].append(g.number_of_edges())
    newman_watts = {"n": n, "k": k, "p": p, "seeds": seeds}
    newman_watts.update({key: float(np.mean(v)) for key, v in stats.items()})

    rng = np.random.default_rng(7)
    nv, ne, d = 7, 4, 3
    h = (rng.random((nv, ne)) < 0.45).astype(np.float64) * rng.uniform(0.5, 2.0, (nv, ne))
    h[6, :] = 0.0  # an isolated vertex
    h[:, 3] = 0.0  # an empty hyperedge
    x = rng.normal(size=(nv, d))
    y = rng.normal(size=(ne, d))
    w = rng.uniform(0.5, 1.5, ne)
    hgnn = {
        "n": nv, "m": ne, "d": d,
        "h": h.round(6).tolist(), "x": x.round(6).tolist(), "y": y.round(6).tolist(),
        "edge_weights": w.round(6).tolist(),
    }
    # Evaluate on the rounded inputs, which are what the test feeds in.
    h, x, y, w = (np.array(hgnn[key]) for key in ("h", "x", "y", "edge_weights"))
    dv = h @ w
    de = h.sum(axis=0)
    dv_isqrt = np.where(dv > 0, 1.0 / np.sqrt(np.where(dv > 0, dv, 1.0)), 0.0)
    de_inv = np.where(de > 0, 1.0 / np.where(de > 0, de, 1.0), 0.0)
    conv = np.diag(dv_isqrt) @ h @ np.diag(w) @ np.diag(de_inv) @ h.T @ np.diag(dv_isqrt) @ x
    hgnn["hgnn_conv"] = conv.tolist()
    hgnn["ht_x"] = (h.T @ x).tolist()
    hgnn["h_y"] = (h @ y).tolist()

    out = {
        "generator": f"scripts/reference.py with networkx {nx.__version__}, numpy {np.__version__}",
        "graphs": graphs,
        "newman_watts": newman_watts,
        "hgnn": hgnn,
    }
    path = pathlib.Path(__file__).resolve().parent.parent / "tests" / "golden" / "reference.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    print(json.dumps(newman_watts, indent=1))


if __name__ == "__main__":
    main()
