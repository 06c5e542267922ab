"""Leader-follower formations: who takes its reference from whom (a directed graph), with weights and offsets.

Indexing, once for the whole package
------------------------------------
The paper numbers robots ``R_1 .. R_n`` with the leader last (``R_n``) and follower ``R_i`` keeping the
offset ``c_(i+1)i`` from ``R_(i+1)`` (eq. 5). The code keeps the paper's order and is 0-based:
**array index ``k`` is the paper's robot ``R_(k+1)``**, so in a chain the leader is index ``n-1`` and the
predecessor of index ``k`` is ``k+1``. Files written for people (CSV, JSON, TOML, plots, messages) use the
paper's 1-based numbers (:func:`paper_number`).

The graph
---------
An *edge* ``(i, j, w_ij, c_ij)`` says that follower ``i`` takes its reference from its *neighbour* ``j``
with weight ``w_ij > 0`` and desired offset ``c_ij`` = the desired ``z_i - z_j`` (world frame, metres).
The desired point of a follower is the weighted average over its neighbours (eq. 5 generalised)::

    z*_i = sum_j w_ij (z_j + c_ij) / sum_j w_ij,        z*_leader = m(t),

and ``e_i = z_i - z*_i`` (eq. 6). Weights need not be normalised. Exactly one robot, the leader, has no
edge; every other robot must reach it by following edges. The paper's open chain is one edge
``(k, k+1, 1, c_(k+2)(k+1))`` per follower; a *tree* is any formation with one neighbour per follower,
and keeps :attr:`Formation.parents` and :attr:`Formation.offsets` (``offsets[k]`` = ``c`` of robot ``k``'s
edge, ``c_(k+2)(k+1)`` in the chain). Followers may follow each other in directed cycles (``i`` follows
``j`` and ``j`` follows ``i``); the offsets must then describe one rigid shape: around every cycle of the
undirected graph they add up to zero within :data:`OFFSET_TOLERANCE`.

In matrix form, with ``W`` the row-normalised weights (``W_ij = w_ij / sum_j w_ij``, the leader's row 0)
and the followers ``F``, the *pinned normalised Laplacian* of the followers is ``L = I - W_FF``; it is
invertible exactly when every follower reaches the leader (see ``docs/graphs.md``).

The graph algorithms (checks, neighbour table, components, rigid slots) are :mod:`unimarch.model.graph`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import validate
from ..errors import InputError
from .graph import (
    OFFSET_TOLERANCE,
    Edge,
    EdgeList,
    NeighbourTable,
    check_edges,
    check_reach,
    components,
    neighbour_table,
    paper_number,
    rigid_slots,
    robot_names,
    tree_edges,
)

__all__ = ["Formation", "Edge", "NeighbourTable", "SHAPES", "NEIGHBOUR_PATTERNS", "OFFSET_TOLERANCE", "paper_number"]

SHAPES = ("line", "column", "wedge", "triangle")

#: Who a follower of a named shape takes its reference from (``docs/graphs.md``): ``ahead`` the robot in
#: front (a tree, the default); ``two-ahead`` also the second robot in front (on a V: the robot one rank
#: ahead on the other arm, a braced V); ``ahead+leader`` also the leader (predecessor-leader following);
#: ``both-sides`` also the robot behind (a bidirectional platoon: directed 2-cycles).
NEIGHBOUR_PATTERNS = ("ahead", "two-ahead", "ahead+leader", "both-sides")
#: up to this many robots :meth:`Formation.desired_positions` of recorded arrays goes robot by robot
_SLICED_ROBOTS = 64


class Formation:
    """A formation graph: one leader, and for every follower its neighbours, weights and offsets.

    Build it from a tree, ``Formation(parents=..., offsets=...)``, or from edges,
    ``Formation(n=..., edges=[(follower, neighbour, weight, offset), ...])`` (array indices), or with
    :meth:`chain`, :meth:`shape`, :meth:`from_networkx`. Immutable; validated when built (one-line
    :class:`~unimarch.errors.InputError` naming robots in paper numbering).

    Parameters
    ----------
    parents : sequence of int, optional
        Tree form: ``parents[k]`` is the array index robot ``k`` follows, ``-1`` for the single leader.
    offsets : array (n, 2), optional
        Tree form: ``offsets[k]`` = desired ``z_k - z_parents[k]``; the leader's row is ignored.
    edges : sequence of (int, int, float, pair), optional
        Graph form: ``(follower, neighbour, weight, offset)`` per edge (array indices), see the module
        docstring; a follower's edges keep the order given.
    n : int, optional
        Graph form: the number of robots.
    kind : str
        A label (``"chain"``, ``"tree"``, a shape name, ``"graph"``).

    Attributes
    ----------
    n : int
        Number of robots.
    leader : int
        Array index of the leader (``n - 1`` in the paper's chain).
    edges : EdgeList
        The edges as arrays sorted by follower; iterating gives :class:`Edge` tuples.
    table : NeighbourTable
        Every robot's neighbours as padded arrays (robot axis first), for the vectorised laws.
    order : tuple of int
        The robots, leader first, each after its neighbours outside its own directed cycle.
    components : tuple of tuple of int
        The strongly connected components (directed cycles) in that order; singletons for a tree.
    is_tree : bool
        One neighbour per follower.
    is_acyclic : bool
        No directed cycle of followers.

    Raises
    ------
    InputError
        Both or neither form given, no leader or several, a follower that does not reach the leader, bad
        indices, weights or offsets, offsets that do not close around a cycle (:data:`OFFSET_TOLERANCE`).
    """

    __slots__ = (
        "n",
        "leader",
        "kind",
        "edges",
        "table",
        "order",
        "components",
        "is_tree",
        "is_acyclic",
        "_parents",
        "_offsets",
        "_slots",
        "_depth",
    )

    def __init__(
        self, *, parents=None, offsets=None, edges=None, n: int | None = None, kind: str | None = None
    ) -> None:
        if edges is None:
            if parents is None or offsets is None:
                raise InputError("a Formation needs parents and offsets (a tree) or n and edges (a graph)")
            n, edges = tree_edges(parents, offsets)
            kind = kind or "tree"
        elif parents is not None or offsets is not None:
            raise InputError("give a Formation either parents and offsets (a tree) or n and edges, not both")
        else:
            if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
                raise InputError(f"formation must have at least one robot; got n = {n!r}")
            n = int(n)
            kind = kind or "graph"
        follower, neighbour, weight, offset = check_edges(edges, n)
        _set = object.__setattr__
        _set(self, "n", n)
        _set(self, "kind", str(kind))
        out_degree = np.bincount(follower, minlength=n)
        leaders = np.flatnonzero(out_degree == 0)
        if leaders.size != 1:
            if leaders.size == 0:
                raise InputError(
                    "every robot of the formation follows another one: a formation needs exactly "
                    "one leader (a robot with no edge, 0 in formation.parents)"
                )
            raise InputError(
                f"formation has {leaders.size} robots that follow no one ({robot_names(leaders)}): "
                "it needs exactly one leader; give every other robot an edge (formation.edges, or a "
                "parent in formation.parents)"
            )
        leader = int(leaders[0])
        _set(self, "leader", leader)
        check_reach(n, leader, follower, neighbour)
        sort = np.argsort(follower, kind="stable")
        follower, neighbour, weight, offset = follower[sort], neighbour[sort], weight[sort], offset[sort]
        for a in (follower, neighbour, weight, offset):
            a.setflags(write=False)
        _set(self, "edges", EdgeList(follower=follower, neighbour=neighbour, weight=weight, offset=offset))
        _set(self, "table", neighbour_table(n, leader, follower, neighbour, weight, offset))
        _set(self, "is_tree", bool(np.all(out_degree[np.arange(n) != leader] == 1)))
        comps, depth = components(n, leader, follower, neighbour)
        _set(self, "components", comps)
        _set(self, "order", tuple(k for c in comps for k in c))
        _set(self, "_depth", depth)
        _set(self, "is_acyclic", all(len(c) == 1 for c in comps))
        _set(self, "_slots", rigid_slots(n, leader, follower, neighbour, offset))
        if self.is_tree:
            par = np.full(n, -1, dtype=int)
            par[follower] = neighbour
            offs = np.zeros((n, 2))
            offs[follower] = offset
            offs.setflags(write=False)
            _set(self, "_parents", tuple(int(p) for p in par))
            _set(self, "_offsets", offs)
        else:
            _set(self, "_parents", None)
            _set(self, "_offsets", None)

    def __setattr__(self, name, value):
        raise AttributeError(f"Formation is immutable; cannot set {name!r}")

    def __reduce__(self):
        return Formation.from_arrays, (self.to_arrays(),)

    def __repr__(self) -> str:
        return (
            f"Formation(kind={self.kind!r}, n={self.n}, leader=R{paper_number(self.leader)}, edges={len(self.edges)})"
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def chain(cls, offsets) -> Formation:
        """The paper's open chain (eq. 5): robot ``k`` follows ``k + 1``; the leader is index ``n - 1``.

        Parameters
        ----------
        offsets : array_like, shape (n - 1, 2)
            ``offsets[k] = c_(k+2)(k+1)`` = desired ``z_k - z_(k+1)`` (m), i.e. ``[c_21, c_32, ...]``; the
            paper's Sec. 4.1 line is ``[[-0.3, 0], [-0.3, 0]]``.

        Returns
        -------
        Formation
            A tree of ``kind="chain"`` with ``n = len(offsets) + 1`` robots.
        """
        offs = np.asarray(offsets, dtype=float).reshape(-1, 2)
        n = offs.shape[0] + 1
        parents = tuple(range(1, n)) + (-1,)
        return cls(parents=parents, offsets=np.vstack([offs, [0.0, 0.0]]), kind="chain")

    @classmethod
    def shape(cls, name: str, n: int, spacing: float, *, neighbours: str = "ahead", weights=(1.0, 1.0)) -> Formation:
        """A named shape, expressed by slots relative to the leader (world frame).

        ``line``: followers on the leader's left along -x, ``spacing`` apart (the paper's chain of Sec. 4.1
        with ``c = [-0.3, 0]``). ``column``: the same along -y. ``wedge``: a V opening to -x with 45-degree
        arms, robots alternating between the upper and the lower arm, neighbours on an arm ``spacing``
        apart. ``triangle`` is the same V (for n = 3 the leader with one follower on each arm).

        ``neighbours`` (:data:`NEIGHBOUR_PATTERNS`) says whom each follower follows: ``"ahead"`` the robot
        in front on its line or arm (weight ``weights[0]``; a tree, the default); ``"two-ahead"`` also,
        with weight ``weights[1]``, the second robot in front (on a V: the robot one rank ahead on the
        other arm, a braced V); ``"ahead+leader"`` also the leader; ``"both-sides"`` also the robot behind
        (a bidirectional platoon). A follower with no such second robot keeps one neighbour.

        Parameters
        ----------
        name : {"line", "column", "wedge", "triangle"}
            The shape (:data:`SHAPES`).
        n : int
            Number of robots (>= 1), the leader included.
        spacing : float
            Distance between neighbours on a line or arm (m, > 0).
        neighbours : {"ahead", "two-ahead", "ahead+leader", "both-sides"}
            Whom each follower follows (:data:`NEIGHBOUR_PATTERNS`).
        weights : pair of float
            Weights (> 0) of the first and the second neighbour; only their ratio matters.

        Returns
        -------
        Formation
            The formation in paper order (the leader is index ``n - 1``), ``kind=name``.

        Raises
        ------
        InputError
            An unknown name or pattern, ``n < 1``, a spacing or weight that is not > 0.
        """
        validate.choice("formation.kind", name, SHAPES)
        validate.choice("formation.neighbours", neighbours, NEIGHBOUR_PATTERNS)
        if not isinstance(n, int) or n < 1:
            raise InputError(f"formation needs n >= 1 robots; got {n!r}")
        s = validate.positive("formation.spacing", spacing)
        try:
            w1, w2 = weights
        except (TypeError, ValueError):
            raise InputError(
                f"formation.weights must be two numbers [first, second neighbour]; got {weights!r}"
            ) from None
        w1 = validate.positive("formation.weights[1]", w1)
        w2 = validate.positive("formation.weights[2]", w2)
        # slots[j] = desired position of the j-th robot behind the leader (j = 0 the leader); ahead[j] the
        # slot it follows, behind[j] the slot following it (-1: none), second[j] the second robot in front.
        slots = np.zeros((n, 2))
        ahead, behind, second = np.zeros(n, dtype=int), np.full(n, -1), np.full(n, -1)
        for j in range(1, n):
            if name in ("line", "column"):
                slots[j] = (-j * s, 0.0) if name == "line" else (0.0, -j * s)
                ahead[j], second[j] = j - 1, j - 2
                behind[j] = j + 1 if j + 1 < n else -1
            else:
                rank = math.ceil(j / 2)
                side = 1.0 if j % 2 else -1.0
                slots[j] = (-rank * s / math.sqrt(2), side * rank * s / math.sqrt(2))
                ahead[j] = max(j - 2, 0)
                second[j] = (j - 1 if j % 2 else j - 3) if j >= 3 else -1
                behind[j] = j + 2 if j + 2 < n else -1
        # paper order: index n-1 is the leader (slot 0), index n-1-j is slot j
        index = n - 1 - np.arange(n)
        edges = []
        for j in range(1, n):
            others = {
                "ahead": -1,
                "two-ahead": second[j],
                "ahead+leader": 0 if ahead[j] != 0 else -1,
                "both-sides": behind[j],
            }[neighbours]
            for slot, w in ((ahead[j], w1), (others, w2)):
                if slot >= 0:
                    edges.append((int(index[j]), int(index[slot]), w, slots[j] - slots[slot]))
        return cls(n=n, edges=edges, kind=name)

    @classmethod
    def from_networkx(cls, graph, *, kind: str = "graph") -> Formation:
        """A formation from a ``networkx.DiGraph`` in paper numbering (needs ``pip install 'unimarch[graphs]'``).

        Nodes are the robot numbers ``1 .. n``; an edge ``i -> j`` says ``R_i`` follows ``R_j``, with
        attributes ``weight`` (default 1) and ``offset`` (``[x, y]`` = desired ``z_i - z_j``). Instead of
        offsets, nodes may carry ``slot`` (the desired position relative to the leader); an edge without
        ``offset`` then takes ``slot_i - slot_j``. The leader is the node without out-edges.

        Parameters
        ----------
        graph : networkx.DiGraph
            The graph, nodes ``1 .. n``.
        kind : str
            The formation's label.

        Returns
        -------
        Formation
            The formation in array indices (node ``i`` is index ``i - 1``).

        Raises
        ------
        InputError
            Not a ``DiGraph``, nodes other than ``1 .. n``, an edge with neither offset nor slots, or any
            rule of :class:`Formation`; networkx not installed (the message names the ``pip install``).
        """
        nx = _networkx("Formation.from_networkx")
        if not isinstance(graph, nx.DiGraph) or graph.is_multigraph():
            raise InputError(
                f"Formation.from_networkx needs a networkx.DiGraph (edge i -> j: R_i follows R_j); "
                f"got {type(graph).__name__}"
            )
        nodes = sorted(graph.nodes, key=repr)
        n = graph.number_of_nodes()
        if set(nodes) != set(range(1, n + 1)) or not all(isinstance(v, int) and not isinstance(v, bool) for v in nodes):
            raise InputError(
                f"Formation.from_networkx: nodes must be the robot numbers 1..{n} (paper numbering); "
                f"got {nodes[:8]!r}{' ...' if n > 8 else ''}"
            )
        edges = []
        for i, j, attr in graph.edges(data=True):
            if "offset" in attr:
                c = validate.vector2(f"edge R{i} -> R{j} offset", attr["offset"])
            else:
                si, sj = graph.nodes[i].get("slot"), graph.nodes[j].get("slot")
                if si is None or sj is None:
                    raise InputError(
                        f"Formation.from_networkx: edge R{i} -> R{j} has no 'offset' and its robots "
                        "no 'slot'; give the edge offset=[x, y] or both nodes slot=[x, y]"
                    )
                c = np.subtract(validate.vector2(f"R{i} slot", si), validate.vector2(f"R{j} slot", sj))
            edges.append((i - 1, j - 1, attr.get("weight", 1.0), c))
        return cls(n=n, edges=edges, kind=kind)

    def to_networkx(self):
        """The formation as a ``networkx.DiGraph`` in paper numbering (see :meth:`from_networkx`): nodes
        ``1 .. n`` with ``slot`` and ``leader`` attributes, edges ``i -> j`` with ``weight`` and ``offset``."""
        nx = _networkx("Formation.to_networkx")
        g = nx.DiGraph(kind=self.kind)
        slots = self.slots()
        for k in range(self.n):
            g.add_node(paper_number(k), slot=tuple(float(x) for x in slots[k]), leader=k == self.leader)
        for e in self.edges:
            g.add_edge(paper_number(e.follower), paper_number(e.neighbour), weight=e.weight, offset=e.offset)
        return g

    @classmethod
    def from_arrays(cls, data) -> Formation:
        """Inverse of :meth:`to_arrays` (also reads the ``parents``/``offsets`` arrays of a tree).

        Parameters
        ----------
        data : mapping of str to array
            The arrays of :meth:`to_arrays`, e.g. an opened ``result.npz``.

        Returns
        -------
        Formation
        """
        if "edge_follower" in data:
            edges = zip(
                np.asarray(data["edge_follower"]).tolist(),
                np.asarray(data["edge_neighbour"]).tolist(),
                np.asarray(data["edge_weight"]).tolist(),
                np.asarray(data["edge_offset"]),
                strict=True,
            )
            kind = str(data["formation_kind"]) if "formation_kind" in data else "graph"
            return cls(n=int(np.asarray(data["formation_n"])), edges=list(edges), kind=kind)
        return cls(parents=tuple(int(p) for p in data["parents"]), offsets=data["offsets"])

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The formation as plain arrays (for ``.npz`` files): :meth:`from_arrays` rebuilds it.

        Returns
        -------
        dict of str to ndarray
            ``formation_n``, ``formation_kind``, ``edge_follower``, ``edge_neighbour``, ``edge_weight``,
            ``edge_offset`` ``(E, 2)``; for a tree also ``parents`` ``(n,)`` and ``offsets`` ``(n, 2)``.
        """
        out = {
            "formation_n": np.array(self.n),
            "formation_kind": np.array(self.kind),
            "edge_follower": self.edges.follower,
            "edge_neighbour": self.edges.neighbour,
            "edge_weight": self.edges.weight,
            "edge_offset": self.edges.offset,
        }
        if self.is_tree:
            out |= {"parents": np.array(self.parents), "offsets": self.offsets}
        return out

    # ------------------------------------------------------------------ queries
    @property
    def parents(self) -> tuple[int, ...]:
        """Trees only: ``parents[k]`` is the index robot ``k`` follows, ``-1`` for the leader."""
        return self._tree_only("parents")[0]

    @property
    def offsets(self) -> np.ndarray:
        """Trees only: ``offsets[k]`` = desired ``z_k - z_parents[k]`` (the leader's row zeros), ``(n, 2)``."""
        return self._tree_only("offsets")[1]

    def _tree_only(self, what: str):
        if not self.is_tree:
            several = [int(k) for k in range(self.n) if np.sum(self.edges.follower == k) > 1]
            raise InputError(
                f"Formation.{what} exists for trees only; in this {self.kind} formation "
                f"{robot_names(several[:3])}{' ...' if len(several) > 3 else ''} follow several "
                "neighbours (Formation.edges has them; code that needs one parent per robot, such as "
                "the compiled engine or unimarch live, runs trees only)"
            )
        return self._parents, self._offsets

    @property
    def is_chain(self) -> bool:
        """Whether this is the paper's open chain: robot ``k`` follows ``k + 1``, the leader is ``n - 1``."""
        return self.is_tree and self.parents == tuple(range(1, self.n)) + (-1,)

    @property
    def followers(self) -> np.ndarray:
        """Array indices of the followers, in index order."""
        return np.flatnonzero(np.arange(self.n) != self.leader)

    @property
    def structure(self) -> tuple:
        """Who follows whom, hashable: ``(n, ((follower, neighbour), ...))`` (weights and offsets left out)."""
        return self.n, tuple(zip(self.edges.follower.tolist(), self.edges.neighbour.tolist(), strict=True))

    @property
    def depth(self) -> np.ndarray:
        """Steps from the leader: 0 for the leader, else 1 + the largest depth among the robot's neighbours
        outside its own directed cycle (members of a cycle share a depth)."""
        return self._depth.copy()

    def neighbours(self, k: int) -> tuple[Edge, ...]:
        """Robot ``k``'s edges, in the order given.

        Parameters
        ----------
        k : int
            Array index of the robot.

        Returns
        -------
        tuple of Edge
            ``(follower, neighbour, weight, offset)`` per edge; empty for the leader.
        """
        return tuple(e for e in self.edges if e.follower == k)

    def links(self) -> list[tuple[int, int]]:
        """Every edge as a ``(follower, neighbour)`` pair of array indices (what the figures draw).

        Returns
        -------
        list of (int, int)
        """
        return list(zip(self.edges.follower.tolist(), self.edges.neighbour.tolist(), strict=True))

    def parent_index(self) -> np.ndarray:
        """Trees only: parents as an int array with the leader pointing at itself (safe for gathering).

        Returns
        -------
        ndarray of int, shape (n,)

        Raises
        ------
        InputError
            The formation is not a tree.
        """
        idx = np.array(self.parents)
        idx[self.leader] = self.leader
        return idx

    def leader_mask(self) -> np.ndarray:
        """Which robot is the leader (the one that tracks ``m(t)`` with ``c_0, c_1`` in (7)-(9)).

        Returns
        -------
        ndarray of bool, shape (n,)
            True at :attr:`leader` only.
        """
        mask = np.zeros(self.n, dtype=bool)
        mask[self.leader] = True
        return mask

    def weight_matrix(self) -> np.ndarray:
        """The row-normalised weight matrix ``W`` of the graph.

        Returns
        -------
        ndarray, shape (n, n)
            ``W[i, j]`` = ``w_ij / sum_j w_ij`` for an edge ``i -> j``, 0 elsewhere (the leader's row is 0);
            the rows of the followers sum to 1.
        """
        W = np.zeros((self.n, self.n))
        np.add.at(
            W,
            (np.arange(self.n)[:, None].repeat(self.table.index.shape[1], 1), self.table.index),
            self.table.normalised,
        )
        return W

    def pinned_laplacian(self) -> tuple[np.ndarray, np.ndarray]:
        """The pinned (grounded) normalised Laplacian of the followers, ``L = I - W_FF``.

        Its eigenvalues give the closed form of the error dynamics (10) on a graph (``docs/graphs.md``).

        Returns
        -------
        followers : ndarray of int, shape (n - 1,)
            The followers' array indices, the order of ``L``'s rows and columns.
        L : ndarray, shape (n - 1, n - 1)
            ``I - W_FF`` (the leader's row and column removed); invertible since every follower reaches the
            leader.
        """
        f = self.followers
        return f, np.eye(f.size) - self.weight_matrix()[np.ix_(f, f)]

    def desired_positions(self, z: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Eq. (5) generalised: ``z*_k = sum_j W_kj (z_j + c_kj)`` for followers, ``z*_leader = m(t)``.

        For a tree this is ``z_parent(k) + c_k`` exactly (the weight is 1.0).

        Parameters
        ----------
        z : array_like, shape (..., n, 2)
            Robot positions (m).
        m : array_like, shape (..., 2)
            The path point ``m(t)`` (m), the leader's desired position.

        Returns
        -------
        ndarray, shape (..., n, 2)
            ``z*`` per robot.
        """
        z = np.asarray(z, dtype=float)
        t = self.table
        wn = t.normalised
        if self.n <= _SLICED_ROBOTS and z.ndim > 2:
            return self._desired_sliced(z, m)
        target = np.take(z, t.index[:, 0], axis=-2)  # a copy; take + in-place ops: ~6x fancy indexing
        target += t.offset[:, 0]
        target *= wn[:, 0, None]
        for d in range(1, t.index.shape[1]):
            term = np.take(z, t.index[:, d], axis=-2)
            term += t.offset[:, d]
            term *= wn[:, d, None]
            target += term
        target[..., self.leader, :] = m
        return target

    def _desired_sliced(self, z: np.ndarray, m) -> np.ndarray:
        """:meth:`desired_positions` robot by robot (a slice each: about half the time of ``np.take`` along
        the robot axis of a recorded run; the same operations on every element, so the same floats; a
        multiplication by a weight of exactly 1.0, a tree's, is left out, which changes no bit)."""
        t = self.table
        wn, index, offset = t.normalised, t.index, t.offset
        target = np.empty(z.shape[:-2] + (self.n, 2))
        for k in range(self.n):
            if k == self.leader:
                continue
            out = target[..., k, :]
            np.add(z[..., index[k, 0], :], offset[k, 0], out=out)
            if wn[k, 0] != 1.0:
                out *= wn[k, 0]
            for d in range(1, index.shape[1]):
                term = z[..., index[k, d], :] + offset[k, d]
                term *= wn[k, d]
                out += term
        target[..., self.leader, :] = m
        return target

    def errors(self, z: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Eq. (6): ``e_k = z_k - z*_k``: formation errors of the followers, path error of the leader.

        Parameters
        ----------
        z : array_like, shape (..., n, 2)
            Robot positions (m).
        m : array_like, shape (..., 2)
            The path point ``m(t)`` (m).

        Returns
        -------
        ndarray, shape (..., n, 2)
            ``e`` (m), with ``z*`` of :meth:`desired_positions`.
        """
        return np.asarray(z, dtype=float) - self.desired_positions(z, m)

    def slots(self) -> np.ndarray:
        """Desired position of every robot relative to the leader when the formation is exact.

        Returns
        -------
        ndarray, shape (n, 2)
            ``z_k - z_leader`` (m) at zero error; the leader's row is 0.
        """
        return self._slots.copy()

    def to_spec(self) -> dict:
        """The ``[formation]`` table of a scenario file (paper numbering) that builds this formation.

        Returns
        -------
        dict
            ``kind = "chain"`` with ``offsets``, ``"tree"`` with ``parents`` (0 for the leader) and
            ``offsets``, or ``"graph"`` with ``edges``; a named shape is written in one of these forms.
        """
        if self.is_chain:
            return {"kind": "chain", "offsets": self.offsets[:-1].tolist()}
        if self.is_tree:
            return {
                "kind": "tree",
                "parents": [p + 1 if p >= 0 else 0 for p in self.parents],
                "offsets": self.offsets.tolist(),
            }
        return {
            "kind": "graph",
            "edges": [
                {
                    "robot": paper_number(e.follower),
                    "neighbour": paper_number(e.neighbour),
                    "weight": e.weight,
                    "offset": list(e.offset),
                }
                for e in self.edges
            ],
        }


def _networkx(what: str):
    from ..extras import require

    return require("networkx", what)
