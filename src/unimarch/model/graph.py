"""The graph algorithms of a formation's edges: checks, the neighbour table, the components and the rigid slots.

What :class:`unimarch.model.formation.Formation` builds on (it defines the formation; this module computes
with its edges). Robots are array indices; messages use the paper's numbers (:func:`paper_number`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import validate
from ..errors import InputError
from .laws import normalised_weights

__all__ = [
    "paper_number",
    "robot_names",
    "Edge",
    "NeighbourTable",
    "EdgeList",
    "OFFSET_TOLERANCE",
    "tree_edges",
    "check_edges",
    "check_reach",
    "neighbour_table",
    "components",
    "strong_components",
    "rigid_slots",
]

#: Offsets around a cycle of the graph may fail to close by at most this much (metres, per component of
#: the residual vector): rounding of decimal offsets, far below any robot's size.
OFFSET_TOLERANCE = 1e-6


def paper_number(index: int) -> int:
    """The paper's 1-based robot number of array index ``index``."""
    return index + 1


def robot_names(robots) -> str:
    return ", ".join(f"R{paper_number(int(k))}" for k in robots)


class Edge(NamedTuple):
    """Follower ``follower`` takes its reference from ``neighbour`` (array indices) with ``weight`` and the
    desired offset ``offset`` = ``z_follower - z_neighbour``."""

    follower: int
    neighbour: int
    weight: float
    offset: tuple[float, float]


@dataclass(frozen=True, kw_only=True, eq=False)
class NeighbourTable:
    """Every robot's neighbours as padded arrays (robot axis first), for vectorised laws.

    ``index[k, d]`` is robot ``k``'s ``d``-th neighbour, ``weight[k, d]`` its raw weight and ``offset[k, d]``
    its offset; rows are padded to the largest number of neighbours with weight 0 and the robot's own index
    (a padded slot never contributes). The leader's row is all padding.
    """

    index: np.ndarray  # (n, d) int
    weight: np.ndarray  # (n, d)
    offset: np.ndarray  # (n, d, 2)
    normalised: np.ndarray  # (n, d): W_ij = weight / sum(weight) per row (0 on padding and the leader's row)


@dataclass(frozen=True, kw_only=True, eq=False)
class EdgeList:
    """The edges as arrays (sorted by follower, each follower's edges in the order given); iterating gives
    :class:`Edge` tuples."""

    follower: np.ndarray  # (E,) int
    neighbour: np.ndarray  # (E,) int
    weight: np.ndarray  # (E,)
    offset: np.ndarray  # (E, 2)

    def __len__(self) -> int:
        return int(self.follower.size)

    def __iter__(self):
        for i, j, w, c in zip(
            self.follower.tolist(), self.neighbour.tolist(), self.weight.tolist(), self.offset.tolist(), strict=True
        ):
            yield Edge(i, j, w, (c[0], c[1]))


# ---------------------------------------------------------------------------------------------- building
def tree_edges(parents, offsets) -> tuple[int, list]:
    """Validate the tree form (the messages name formation.parents) and turn it into edges."""
    parents = tuple(int(p) for p in parents)
    n = len(parents)
    if n < 1:
        raise InputError("formation must have at least one robot; got 0")
    roots = [k for k, p in enumerate(parents) if p == -1]
    if len(roots) != 1:
        raise InputError(
            f"formation.parents must name exactly one leader (parent 0 in paper numbering); "
            f"got {len(roots)} in {[p + 1 for p in parents]}"
        )
    for k, p in enumerate(parents):
        if p != -1 and not 0 <= p < n or p == k:
            raise InputError(
                f"formation.parents[{k + 1}] must be another robot's number 1..{n} or 0 for the leader; got {p + 1}"
            )
    offs = np.array(offsets, dtype=float, copy=True)
    if offs.shape != (n, 2) or not np.all(np.isfinite(offs)):
        raise InputError(f"formation.offsets must be {n} finite pairs [x, y]; got shape {offs.shape}")
    children: list[list[int]] = [[] for _ in range(n)]
    for k, p in enumerate(parents):
        if p >= 0:
            children[p].append(k)
    seen, frontier = 1, [roots[0]]
    while frontier:
        frontier = [c for k in frontier for c in children[k]]
        seen += len(frontier)
    if seen != n:
        raise InputError(
            f"formation.parents must form a tree rooted at the leader (no cycles); got {[p + 1 for p in parents]}"
        )
    return n, [(k, p, 1.0, offs[k]) for k, p in enumerate(parents) if p >= 0]


def check_edges(edges, n: int):
    """Arrays of the edges; one-line errors for a bad robot number, weight or offset, a self-loop or a repeat."""
    edges = list(edges)
    follower = np.empty(len(edges), dtype=np.int64)
    neighbour = np.empty(len(edges), dtype=np.int64)
    weight = np.empty(len(edges))
    offset = np.empty((len(edges), 2))
    seen: dict[tuple[int, int], int] = {}
    for e, edge in enumerate(edges):
        where = f"formation.edges[{e + 1}]"
        try:
            i, j, w, c = edge
        except (TypeError, ValueError):
            raise InputError(f"{where} must be (robot, neighbour, weight, offset); got {edge!r}") from None
        for key, k in (("robot", i), ("neighbour", j)):
            if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 0 <= k < n:
                shown = k + 1 if isinstance(k, (int, np.integer)) and not isinstance(k, bool) else k
                raise InputError(f"{where}.{key} must be a robot number 1..{n}; got {shown!r}")
        i, j = int(i), int(j)
        if i == j:
            raise InputError(
                f"{where}: R{paper_number(i)} follows itself (a self-loop); a robot's neighbour must be another robot"
            )
        weight[e] = validate.positive(
            f"{where}.weight (R{paper_number(i)} -> R{paper_number(j)})", w, "the desired point is a weighted average"
        )
        offset[e] = validate.vector2(f"{where}.offset", c)
        if (i, j) in seen:
            raise InputError(
                f"{where} repeats the edge R{paper_number(i)} -> R{paper_number(j)} of "
                f"formation.edges[{seen[(i, j)] + 1}]; give each (robot, neighbour) pair once "
                "(add the weights)"
            )
        seen[(i, j)] = e
        follower[e], neighbour[e] = i, j
    return follower, neighbour, weight, offset


def check_reach(n: int, leader: int, follower, neighbour) -> None:
    """Every robot must reach the leader by following edges (else ``L`` is singular)."""
    incoming: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(follower.tolist(), neighbour.tolist(), strict=True):
        incoming[j].append(i)
    reached = np.zeros(n, dtype=bool)
    reached[leader] = True
    stack = [leader]
    while stack:
        for i in incoming[stack.pop()]:
            if not reached[i]:
                reached[i] = True
                stack.append(i)
    if not reached.all():
        lost = np.flatnonzero(~reached)
        raise InputError(
            f"{robot_names(lost)} cannot reach the leader R{paper_number(leader)} by following the "
            "formation's edges (they follow only each other); give one of them an edge towards "
            "a robot that reaches the leader"
        )


def neighbour_table(n, leader, follower, neighbour, weight, offset) -> NeighbourTable:
    counts = np.bincount(follower, minlength=n)
    d = max(int(counts.max(initial=0)), 1)
    index = np.repeat(np.arange(n)[:, None], d, axis=1)
    w = np.zeros((n, d))
    off = np.zeros((n, d, 2))
    slot = np.zeros(n, dtype=int)
    for e, i in enumerate(follower.tolist()):
        index[i, slot[i]], w[i, slot[i]], off[i, slot[i]] = neighbour[e], weight[e], offset[e]
        slot[i] += 1
    wn = normalised_weights(w)
    for a in (index, w, off, wn):
        a.setflags(write=False)
    return NeighbourTable(index=index, weight=w, offset=off, normalised=wn)


def components(n: int, leader: int, follower, neighbour) -> tuple[tuple[tuple[int, ...], ...], np.ndarray]:
    """Strongly connected components of "follows", ordered so that a robot comes after every robot it
    follows outside its own component (leader first; breadth-first, so for a tree the order is the
    breadth-first order from the leader), and the depth of every robot."""
    out: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(follower.tolist(), neighbour.tolist(), strict=True):
        out[i].append(j)
    comp = strong_components(n, out)
    members: dict[int, list[int]] = {}
    for k in range(n):
        members.setdefault(int(comp[k]), []).append(k)
    # Kahn's algorithm on the condensation, first-in first-out from the leader's component
    waiting = {c: len({int(comp[j]) for k in ks for j in out[k]} - {c}) for c, ks in members.items()}
    followers_of: dict[int, set[int]] = {c: set() for c in members}
    for k in range(n):
        for j in out[k]:
            if comp[j] != comp[k]:
                followers_of[int(comp[j])].add(int(comp[k]))
    depth = np.zeros(n, dtype=int)
    queue, order = deque([int(comp[leader])]), []
    while queue:
        c = queue.popleft()
        ks = members[c]
        order.append(tuple(ks))
        outside = [depth[j] for k in ks for j in out[k] if comp[j] != c]
        depth[ks] = 1 + max(outside) if outside else 0
        # a tree visits children in index order of the robots, as a breadth-first search does
        for f in sorted(followers_of[c], key=lambda x: members[x][0]):
            waiting[f] -= 1
            if waiting[f] == 0:
                queue.append(f)
    depth.setflags(write=False)
    return tuple(order), depth


def strong_components(n: int, out: list[list[int]]) -> np.ndarray:
    """Component number of every node (iterative Tarjan: chains of thousands of robots)."""
    index = np.full(n, -1)
    low = np.zeros(n, dtype=int)
    on_stack = np.zeros(n, dtype=bool)
    comp = np.full(n, -1)
    stack: list[int] = []
    counter = ncomp = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on_stack[v] = True
            recurse = False
            for k in range(i, len(out[v])):
                w = out[v][k]
                if index[w] < 0:
                    work.append((v, k + 1))
                    work.append((w, 0))
                    recurse = True
                    break
                if on_stack[w]:
                    low[v] = min(low[v], index[w])
            if recurse:
                continue
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp[w] = ncomp
                    if w == v:
                        break
                ncomp += 1
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
    return comp


def rigid_slots(n, leader, follower, neighbour, offset) -> np.ndarray:
    """Slots from a breadth-first spanning tree of the undirected graph; every other edge closes a cycle
    whose offsets must add up to zero (else one-line error naming the cycle and its residual)."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n)]  # (other robot, edge number)
    for e, (i, j) in enumerate(zip(follower.tolist(), neighbour.tolist(), strict=True)):
        adj[j].append((i, e))
        adj[i].append((j, e))
    pos = np.zeros((n, 2))
    via = np.full(n, -1)  # the tree edge that reached each robot
    up = np.full(n, -1)  # the robot it was reached from
    seen = np.zeros(n, dtype=bool)
    seen[leader] = True
    queue = deque([leader])
    used = np.zeros(len(follower), dtype=bool)
    while queue:
        a = queue.popleft()
        for b, e in adj[a]:
            if seen[b]:
                continue
            seen[b], via[b], up[b], used[e] = True, e, a, True
            # edge e is follower -> neighbour with c = z_follower - z_neighbour
            pos[b] = pos[a] + offset[e] if follower[e] == b else pos[a] - offset[e]
            queue.append(b)
    for e in np.flatnonzero(~used):
        i, j = int(follower[e]), int(neighbour[e])
        residual = (pos[i] - pos[j]) - offset[e]
        if np.max(np.abs(residual)) > OFFSET_TOLERANCE:
            raise InputError(
                f"the offsets around the cycle {_cycle(i, j, up)} do not describe one rigid shape: "
                f"going round it they add up to [{residual[0]:.6g}, {residual[1]:.6g}] m instead of "
                f"0 (tolerance {OFFSET_TOLERANCE:g} m); correct the offset of one of its edges "
                f"(e.g. R{paper_number(i)} -> R{paper_number(j)})"
            )
    pos.setflags(write=False)
    return pos


def _cycle(i: int, j: int, up: np.ndarray) -> str:
    """``R_i - ... - R_j - R_i``: the spanning-tree path from i to j closed by the edge between them."""

    def to_root(k):
        path = [k]
        while up[path[-1]] >= 0:
            path.append(int(up[path[-1]]))
        return path

    pi, pj = to_root(i), to_root(j)
    common = set(pi) & set(pj)
    top = next(k for k in pi if k in common)
    path = pi[: pi.index(top) + 1] + list(reversed(pj[: pj.index(top)]))
    return " - ".join(f"R{paper_number(k)}" for k in path + [i])
