#!/usr/bin/env python3
"""Golden values for nest-hypergraph's Erdős-Rényi G(n, m) and small-world sigma.

Writes tests/golden/sigma.json with
  * "gnm": for small (n, m), the EXACT expectation over all graphs with n vertices and m
    edges (every edge subset enumerated) of networkx's average_clustering and of the
    characteristic path length over connected ordered pairs (networkx's
    average_shortest_path_length on connected graphs; disconnected graphs average over the
    pairs joined by a path, nest-hypergraph's convention);
  * "graphs": small graphs with networkx's average clustering and path length and
    sigma = (C / E[C_r]) / (L / E[L_r]) with the exact expectations above for their (n, m).

Run from the crate directory:
    pip install networkx==3.*
    python3 scripts/sigma_reference.py
The output is committed; tests/small_world.rs compares nest-hypergraph's sampled references
(many draws) against these exact values.
"""
import itertools
import json
import pathlib

import networkx as nx


def path_length(g):
    total, pairs = 0, 0
    for _, dist in nx.all_pairs_shortest_path_length(g):
        for d in dist.values():
            if d > 0:
                total += d
                pairs += 1
    return total / pairs if pairs else 0.0


def exact_gnm(n, m):
    pairs = list(itertools.combinations(range(n), 2))
    c_sum, l_sum, count = 0.0, 0.0, 0
    for edges in itertools.combinations(pairs, m):
        g = nx.Graph()
        g.add_nodes_from(range(n))
        g.add_edges_from(edges)
        c_sum += nx.average_clustering(g)
        l_sum += path_length(g)
        count += 1
    return {"n": n, "m": m, "graphs": count,
            "avg_clustering": c_sum / count, "path_length": l_sum / count}


def main():
    gnm = [exact_gnm(5, 4), exact_gnm(6, 7), exact_gnm(7, 15)]
    by_size = {(e["n"], e["m"]): e for e in gnm}
    named = {
        "two_triangles_bridged": (6, [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5), (2, 3)]),
        "triangle_pendant_isolated": (5, [(0, 1), (1, 2), (0, 2), (2, 3)]),
        "path_5": (5, [(0, 1), (1, 2), (2, 3), (3, 4)]),
        "gnm_7_15_seed3": (7, sorted(tuple(sorted(e)) for e in nx.gnm_random_graph(7, 15, seed=3).edges())),
    }
    graphs = []
    for name, (n, edges) in named.items():
        g = nx.Graph()
        g.add_nodes_from(range(n))
        g.add_edges_from(edges)
        ref = by_size[(n, g.number_of_edges())]
        c, l = nx.average_clustering(g), path_length(g)
        sigma = (c / ref["avg_clustering"]) / (l / ref["path_length"])
        graphs.append({"name": name, "n": n, "edges": [list(e) for e in edges],
                       "avg_clustering": c, "path_length": l, "sigma": sigma})
    out = {"generator": f"scripts/sigma_reference.py with networkx {nx.__version__}",
           "gnm": gnm, "graphs": graphs}
    path = pathlib.Path(__file__).resolve().parent.parent / "tests" / "golden" / "sigma.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
