"""The cycles of a directed graph, for tests that look for them (import cycles, the loops of a kernel's IR)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import connected_components


def cycles(edges: dict) -> list[list]:
    """The strongly connected components of ``{node: successors}`` that hold a cycle (two or more nodes, or
    one with an edge to itself), each as a list of nodes in the order the graph first names them."""
    nodes = list(dict.fromkeys([*edges, *(t for ts in edges.values() for t in ts)]))
    at = {v: i for i, v in enumerate(nodes)}
    pairs = [(at[v], at[t]) for v, ts in edges.items() for t in ts]
    rows = np.array([r for r, _ in pairs], dtype=np.int64)
    cols = np.array([c for _, c in pairs], dtype=np.int64)
    graph = csr_array((np.ones(rows.size), (rows, cols)), shape=(len(nodes), len(nodes)))
    _, label = connected_components(graph, directed=True, connection="strong")
    looped = {r for r, c in pairs if r == c}
    parts: dict[int, list] = {}
    for i, v in enumerate(nodes):
        parts.setdefault(int(label[i]), []).append(v)
    return [p for p in parts.values() if len(p) > 1 or at[p[0]] in looped]
