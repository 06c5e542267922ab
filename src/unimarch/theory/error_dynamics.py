"""Theorem 1 as a computation: the closed-loop error dynamics (10)-(12), derived from the control laws.

Derivation
----------
While every robot runs its marching law (``xi_k != 0``, mode MARCHING) the decoupling matrix is
invertible and the plant realises the demanded output acceleration exactly, ``z_k'' = A(theta, xi)
A^{-1}(theta, xi) a_k = a_k``. Every law of eqs. (7)-(9) makes ``a_k`` affine in ``z, z', m, m', m''``, and
the errors of eq. (6) are affine in ``z`` (``e = L z + b(m)``), so the error dynamics are *exactly* affine::

    e'' = (F (x) I_2) e' + (D (x) I_2) e + r,        r = 0 for eqs. (7)-(9).

:func:`derive_error_dynamics` obtains ``F``, ``D`` and ``r`` without using their printed form: it builds
states from chosen errors ``(e, e')`` (inverting ``L`` numerically from :meth:`Formation.errors`), calls
the controller (:meth:`GroupController.control`, the same code the simulator runs), applies the plant's
decoupling matrix (eq. 4) to the inputs and maps the accelerations back to ``e''``. Perturbing one error
component at a time extracts the columns; because the map is affine this is exact up to rounding (not a
finite-difference approximation). The derivation is repeated at a second path point to confirm that
``F, D`` do not depend on ``m`` and that ``r = 0`` (the dynamics are autonomous).

Nothing here is specific to the chain: any formation with ``n``, ``order`` (neighbours before
followers), ``components`` (its directed cycles), ``errors(z, m)`` (affine in ``z``) and a controller with
``control(state, mode, m, dm, ddm)`` plugs in, trees and graphs alike (under eta2 the controller solves a
directed cycle's accelerations, so its robots come out decoupled). The coordinates are ordered
descendants first (the reverse of :attr:`Formation.order`): for a tree or an acyclic graph ``M`` of eq.
(12) is then block upper triangular (for the chain this is the paper's order ``R_1 .. R_n``); a directed
cycle of followers makes one diagonal block per cycle, whose eigenvalues are computed together
(:func:`stability`). :mod:`.closed_form` gives the same spectrum from the graph's pinned Laplacian.

Notes
-----
Eqs. (11)-(12) are read with ``gamma = [e_1^T, e_1'^T, ..., e_n^T, e_n'^T]^T`` (``e_i`` in R^2), the only
ordering for which ``gamma' = (M (x) I_2) gamma`` holds; per coordinate ``c`` (x or y) this is
``[e_1c, e_1c', ..., e_nc, e_nc']' = M [...]``. See ``docs/analysis.md`` and :mod:`unimarch.theory.paper_check`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DerivationError
from ..model.controller import GroupController
from ..model.formation import Formation, paper_number
from ..model.switching import Mode
from ..model.unicycle import apply_decoupling

__all__ = [
    "ErrorDynamics",
    "DiagonalBlock",
    "StabilityReport",
    "DerivationError",
    "derive_error_dynamics",
    "gamma_matrix",
    "diagonal_blocks",
    "stability",
    "linear_error_response",
    "block_roots",
    "jordan_index",
    "LinkGain",
    "link_gains",
    "StringGain",
    "string_gain",
    "CycleBlock",
]

#: Path points at which the derivation is evaluated: (m, m', m''). Two, to confirm independence of m.
_PATH_POINTS = (
    (np.array([0.3, -0.2]), np.array([0.9, 0.6]), np.array([0.25, -0.4])),
    (np.array([-1.7, 2.4]), np.array([-0.5, 1.1]), np.array([-0.8, 0.3])),
)
_DIGITS = 12  # the extraction is exact to rounding (~1e-15 relative); keep 12 significant digits


def _clean(a: np.ndarray, scale: float) -> np.ndarray:
    """Remove rounding noise of the exact extraction: zero below 1e-12 scale, 12 significant digits."""
    a = np.where(np.abs(a) < 1e-12 * scale, 0.0, a)
    with np.errstate(divide="ignore"):
        mag = np.where(a != 0.0, np.floor(np.log10(np.abs(np.where(a != 0.0, a, 1.0)))), 0.0)
    factor = 10.0 ** (_DIGITS - 1 - mag)
    return np.round(a * factor) / factor + 0.0


@dataclass(frozen=True, kw_only=True, eq=False)
class ErrorDynamics:
    """``e'' = (F (x) I_2) e' + (D (x) I_2) e`` of eq. (10), derived from a controller.

    Attributes
    ----------
    F, D : array (n, n)
        In array-index order (index ``k`` is robot ``R_(k+1)``; for the chain the paper's order).
    order : tuple of int
        Descendants-first order of the robots (the reverse of :attr:`Formation.order`); ``M`` is block upper
        triangular in it, with one diagonal block per robot or per directed cycle of followers.
    residual : float
        Largest ``|r|`` (the constant term) over the derivation points; 0 up to rounding for eqs. (7)-(9).
    path_dependence : float
        Largest change of ``F, D`` between the two path points (0: the dynamics do not depend on m).
    """

    law: str
    formation: Formation
    F: np.ndarray
    D: np.ndarray
    order: tuple[int, ...]
    residual: float
    path_dependence: float

    @property
    def n(self) -> int:
        return self.F.shape[0]

    @property
    def F_ordered(self) -> np.ndarray:
        """``F`` with rows and columns in :attr:`order`."""
        idx = np.array(self.order)
        return self.F[np.ix_(idx, idx)]

    @property
    def D_ordered(self) -> np.ndarray:
        idx = np.array(self.order)
        return self.D[np.ix_(idx, idx)]

    @property
    def M(self) -> np.ndarray:
        """Eq. (12): the ``2n x 2n`` matrix on ``[e_1c, e_1c', ..., e_nc, e_nc']`` (order :attr:`order`)."""
        return gamma_matrix(self.F_ordered, self.D_ordered)

    def system_matrix(self) -> np.ndarray:
        """``M (x) I_2``: the ``4n x 4n`` matrix on ``gamma = [e_1, e_1', ..., e_n, e_n']`` (vectors)."""
        return np.kron(self.M, np.eye(2))


def gamma_matrix(F: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Eq. (12) from eq. (10): block ``(i, j)`` of ``M`` is ``[[0, delta_ij], [D_ij, F_ij]]``."""
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[0::2, 1::2] = np.eye(n)
    M[1::2, 0::2] = D
    M[1::2, 1::2] = F
    return M


def _error_jacobians(controller: GroupController, m, dm, ddm, step: float):
    """``d e''/d e``, ``d e''/d e'`` (``2n x 2n`` each) and the constant term, at one path point."""
    formation = controller.formation
    n = formation.n
    zero = np.zeros((n, 2))
    b_pos = formation.errors(zero, m)  # e = L z + b_pos
    b0 = formation.errors(zero, np.zeros(2))
    L = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        unit = np.zeros(2 * n)
        unit[j] = 1.0
        L[:, j] = (formation.errors(unit.reshape(n, 2), np.zeros(2)) - b0).ravel()
    if np.linalg.matrix_rank(L) < 2 * n:
        raise DerivationError("the formation's errors are not coordinates for the positions (L singular)")

    def b_rate(path_term):  # e' = L z' + b_rate(m'), e'' = L z'' + b_rate(m'')
        return (formation.errors(zero, path_term) - b0).ravel()

    def e_ddot(e, e_dot):
        z = np.linalg.solve(L, e - b_pos.ravel()).reshape(n, 2)
        z_dot = np.linalg.solve(L, e_dot - b_rate(dm)).reshape(n, 2)
        xi = np.hypot(z_dot[:, 0], z_dot[:, 1])
        state = np.column_stack([z, xi, np.arctan2(z_dot[:, 1], z_dot[:, 0])])
        mode = np.full(n, Mode.MARCHING, dtype=np.int8)
        inputs, _ = controller.control(state, mode, m, dm, ddm)
        return L @ apply_decoupling(state, inputs).ravel() + b_rate(ddm)

    base = e_ddot(np.zeros(2 * n), np.zeros(2 * n))
    J_e, J_v = np.empty((2 * n, 2 * n)), np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        unit = np.zeros(2 * n)
        unit[j] = step
        J_e[:, j] = (e_ddot(unit, np.zeros(2 * n)) - base) / step
        J_v[:, j] = (e_ddot(np.zeros(2 * n), unit) - base) / step
    return J_e, J_v, base


def _kronecker_factor(J: np.ndarray, what: str, tol: float) -> np.ndarray:
    """``X`` with ``J = X (x) I_2``; raises if x and y are coupled or treated differently."""
    X = J[0::2, 0::2]
    mismatch = max(np.max(np.abs(J[1::2, 1::2] - X)), np.max(np.abs(J[0::2, 1::2])), np.max(np.abs(J[1::2, 0::2])))
    if mismatch > tol:
        raise DerivationError(f"the law does not act identically and separately on x and y ({what}: {mismatch:.3g})")
    return X


def derive_error_dynamics(controller: GroupController) -> ErrorDynamics:
    """Derive ``F``, ``D`` of eq. (10) from ``controller``'s law, gains and formation (see module docstring).

    The closed loop (3)-(7), (3)-(8) or (3)-(9) of Theorem 1 in the marching mode, from the controller's own
    code (not from the printed matrices: :mod:`unimarch.theory.paper_check` compares with those).

    Parameters
    ----------
    controller : GroupController
        Law, gains and formation (tree or graph); gains of any sign are accepted, since the derivation does
        not need stability. Every robot is put in the marching mode (rule (16) plays no part).

    Returns
    -------
    ErrorDynamics
        ``F``, ``D`` ``(n, n)`` in array order, the descendants-first ``order`` in which ``M`` of eq. (12) is
        block upper triangular, and the derivation's residual and path dependence (both 0 to rounding).

    Raises
    ------
    DerivationError
        The closed loop is not of the form (10): the error dynamics depend on ``m`` or have a constant term.
    """
    gains = controller.gains
    scale = 1.0 + max(abs(gains.k0), abs(gains.k1), abs(gains.c0), abs(gains.c1))
    tol = 1e-8 * scale
    # Perturbation size: below |m'| so that every robot keeps xi != 0 (eq. 4 invertible).
    results = []
    for m, dm, ddm in _PATH_POINTS:
        J_e, J_v, base = _error_jacobians(controller, m, dm, ddm, step=0.4 * float(np.hypot(*dm)))
        results.append((_kronecker_factor(J_e, "D", tol), _kronecker_factor(J_v, "F", tol), base))
    (D, F, r0), (D2, F2, r1) = results
    dependence = float(max(np.max(np.abs(D - D2)), np.max(np.abs(F - F2))))
    residual = float(max(np.max(np.abs(r0)), np.max(np.abs(r1))))
    if dependence > tol or residual > tol:
        raise DerivationError(
            f"the error dynamics of law {controller.law} are not autonomous (dependence on m: "
            f"{dependence:.3g}, "
            f"constant term: {residual:.3g})"
        )
    order = tuple(reversed(controller.formation.order))
    return ErrorDynamics(
        law=str(controller.law),
        formation=controller.formation,
        F=_clean(F, scale),
        D=_clean(D, scale),
        order=order,
        residual=residual,
        path_dependence=dependence,
    )


# ---------------------------------------------------------------------------------------------- spectrum
def block_roots(b: float, a: float) -> tuple[complex, complex]:
    """Roots of ``s^2 + b s + a``, computed so that a double root is returned exactly double."""
    disc = b * b - 4.0 * a
    if disc == 0.0:
        return complex(-b / 2), complex(-b / 2)
    if disc > 0.0:
        big = -(b + np.copysign(np.sqrt(disc), b)) / 2.0 if b != 0.0 else np.sqrt(disc) / 2.0
        small = a / big if big != 0.0 else 0.0
        return tuple(sorted((complex(big), complex(small)), key=lambda s: s.real))  # type: ignore[return-value]
    im = np.sqrt(-disc) / 2.0
    return complex(-b / 2, im), complex(-b / 2, -im)


@dataclass(frozen=True, kw_only=True)
class DiagonalBlock:
    """A 2x2 diagonal block ``[[0, 1], [-a, -b]]`` of ``M``: characteristic polynomial ``s^2 + b s + a``."""

    robot: int  # array index
    role: str  # "leader" or "follower"
    a: float  # constant coefficient (k0 or c0 for eqs. 7-9)
    b: float  # linear coefficient (k1 or c1)
    roots: tuple[complex, complex]

    @property
    def hurwitz(self) -> bool:
        """A monic quadratic is Hurwitz iff both coefficients are positive (Routh-Hurwitz)."""
        return self.a > 0 and self.b > 0

    @property
    def polynomial(self) -> str:
        return f"s^2 {_signed(self.b)} s {_signed(self.a)}"

    @property
    def names(self) -> tuple[str, str]:
        return ("c0", "c1") if self.role == "leader" else ("k0", "k1")

    def reason(self) -> str:
        """Why the block is (not) Hurwitz, naming the gain."""
        if self.hurwitz:
            return "Hurwitz"
        a_name, b_name = self.names
        parts = []
        if self.a < 0:
            parts.append(f"{a_name} = {self.a:g} < 0 gives a positive real root (exponential divergence)")
        elif self.a == 0:
            parts.append(f"{a_name} = 0 gives a root at s = 0 (no restoring force: the error does not decay)")
        if self.b < 0:
            parts.append(f"{b_name} = {self.b:g} < 0 gives roots with positive real part (the error grows)")
        elif self.b == 0 and self.a > 0:
            parts.append(f"{b_name} = 0 gives roots on the imaginary axis (undamped oscillation)")
        return "; ".join(parts)


def _signed(x: float) -> str:
    return f"- {-x:g}" if x < 0 else f"+ {x:g}"


def diagonal_blocks(dyn: ErrorDynamics) -> tuple[DiagonalBlock, ...]:
    """The 2x2 diagonal blocks of ``M`` (eq. 12), in :attr:`ErrorDynamics.order`."""
    leader = dyn.formation.leader
    out = []
    for k in dyn.order:
        a, b = -float(dyn.D[k, k]), -float(dyn.F[k, k])
        out.append(
            DiagonalBlock(
                robot=k, role="leader" if k == leader else "follower", a=a + 0.0, b=b + 0.0, roots=block_roots(b, a)
            )
        )
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class CycleBlock:
    """The diagonal block of ``M`` of a directed cycle of followers (``robots``, array indices): their
    errors depend on each other, so its eigenvalues are those of the whole ``2k x 2k`` block."""

    robots: tuple[int, ...]
    eigenvalues: tuple[complex, ...]

    @property
    def hurwitz(self) -> bool:
        return max(e.real for e in self.eigenvalues) < 0

    def describe(self) -> str:
        worst = max(self.eigenvalues, key=lambda e: e.real)
        names = ", ".join(f"R{paper_number(k)}" for k in self.robots)
        return (
            f"directed cycle {names}: eigenvalue {worst.real:.4g}{worst.imag:+.4g}j of its block of M "
            f"(spectral abscissa {worst.real:.4g} 1/s); see the closed form s^2 + b(lambda) s + a(lambda)"
        )


@dataclass(frozen=True, kw_only=True)
class StabilityReport:
    """Eigenvalues of ``M`` (eq. 12), spectral abscissa and the Hurwitz verdict of Theorem 1.

    Attributes
    ----------
    eigenvalues : tuple of complex
        The ``2n`` eigenvalues of ``M`` (1/s).
    spectral_abscissa : float
        Their largest real part (1/s); < 0 exactly when the errors (6) converge.
    block_triangular : bool
        Whether ``M`` is block upper triangular in the robot order (always, for a tree).
    blocks : tuple of DiagonalBlock
        One 2x2 diagonal block per robot, in :attr:`ErrorDynamics.order`.
    cycles : tuple of CycleBlock
        The joint blocks of directed cycles of followers (empty for a tree).
    """

    eigenvalues: tuple[complex, ...]
    spectral_abscissa: float
    block_triangular: bool
    blocks: tuple[DiagonalBlock, ...]
    cycles: tuple[CycleBlock, ...] = ()

    @property
    def hurwitz(self) -> bool:
        return self.spectral_abscissa < 0

    @property
    def offending(self) -> tuple[DiagonalBlock, ...]:
        """Robots outside directed cycles whose own block is not Hurwitz."""
        inside = {k for c in self.cycles for k in c.robots}
        return tuple(b for b in self.blocks if not b.hurwitz and b.robot not in inside)

    @property
    def verdict(self) -> str:
        if self.hurwitz:
            return "Hurwitz: the formation and tracking errors converge exponentially (Theorem 1)"
        if self.spectral_abscissa == 0:
            return "not Hurwitz (marginal): eigenvalues on the imaginary axis, the errors do not converge"
        return "not Hurwitz (unstable): an eigenvalue has positive real part, the errors diverge"

    def describe_offending(self) -> list[str]:
        return [f"R{paper_number(b.robot)} ({b.role}) block {b.polynomial}: {b.reason()}" for b in self.offending] + [
            c.describe() for c in self.cycles if not c.hurwitz
        ]


def stability(dyn: ErrorDynamics) -> StabilityReport:
    """Eigenvalues of ``M`` of eq. (12) and the Hurwitz verdict of Theorem 1.

    When ``M`` is block upper triangular in :attr:`ErrorDynamics.order` (the argument of Theorem 1's proof)
    the eigenvalues are the roots of the diagonal blocks, computed in closed form; this keeps repeated
    eigenvalues exact where a general eigen-solver would split them by ``eps^(1/m)`` (``M`` has Jordan
    chains when followers share gains). A directed cycle of followers is one diagonal block, whose
    eigenvalues :func:`numpy.linalg.eigvals` computes; if ``M`` is not block triangular even so, the
    eigenvalues of the whole ``M`` are used.

    Parameters
    ----------
    dyn : ErrorDynamics
        From :func:`derive_error_dynamics`.

    Returns
    -------
    StabilityReport
        Eigenvalues (1/s, each of ``M`` once; ``M (x) I_2`` repeats them for x and y), the spectral
        abscissa, ``hurwitz`` and ``verdict``, the diagonal blocks ``s^2 + b s + a`` per robot and the blocks
        of directed cycles; ``describe_offending()`` names the gains of the blocks that are not Hurwitz.
    """
    M = dyn.M
    n = dyn.n
    lower = np.tril(np.ones((n, n), dtype=bool), -1)
    below = np.kron(lower, np.ones((2, 2), dtype=bool))
    triangular = bool(np.all(M[below] == 0.0))
    blocks = diagonal_blocks(dyn)
    cycles: list[CycleBlock] = []
    if triangular:
        eig = tuple(r for blk in blocks for r in blk.roots)
    else:
        pos = {k: p for p, k in enumerate(dyn.order)}
        groups = [sorted(pos[k] for k in c) for c in reversed(dyn.formation.components)]
        group_of = np.empty(n, dtype=int)
        for g, members in enumerate(groups):
            group_of[members] = g
        later = np.kron(group_of[:, None] > group_of[None, :], np.ones((2, 2), dtype=bool))
        if np.all(M[later] == 0.0):
            eig_list: list[complex] = []
            for members in groups:
                if len(members) == 1:
                    eig_list += blocks[members[0]].roots
                    continue
                rows = np.concatenate([[2 * p, 2 * p + 1] for p in members])
                values = tuple(complex(x) for x in np.linalg.eigvals(M[np.ix_(rows, rows)]))
                cycles.append(CycleBlock(robots=tuple(sorted(dyn.order[p] for p in members)), eigenvalues=values))
                eig_list += values
            eig = tuple(eig_list)
        else:
            eig = tuple(complex(x) for x in np.linalg.eigvals(M))
    abscissa = max(e.real for e in eig) + 0.0
    return StabilityReport(
        eigenvalues=eig, spectral_abscissa=abscissa, block_triangular=triangular, blocks=blocks, cycles=tuple(cycles)
    )


def jordan_index(M: np.ndarray, eigenvalues) -> list[tuple[complex, int, int]]:
    """``(eigenvalue, multiplicity, index)`` for each distinct eigenvalue: index = largest Jordan block.

    The index is the smallest ``k`` with ``rank((M - s I)^k) = rank((M - s I)^(k+1))`` (relative rank
    tolerance of :func:`numpy.linalg.matrix_rank`). A repeated eigenvalue with index > 1 makes the error
    decay like ``t^(index-1) e^(Re s t)``: slower than the spectral abscissa alone suggests.
    """
    distinct: list[list] = []
    for ev in eigenvalues:
        for group in distinct:
            if abs(group[0] - ev) <= 1e-9 * (1 + abs(ev)):
                group[1] += 1
                break
        else:
            distinct.append([complex(ev), 1])
    out = []
    size = M.shape[0]
    for ev, mult in distinct:
        N = M - ev * np.eye(size)
        power, ranks = np.eye(size, dtype=complex), [size]
        for _ in range(mult + 1):
            power = power @ N
            ranks.append(int(np.linalg.matrix_rank(power)))
            if ranks[-1] == ranks[-2]:
                break
        out.append((ev, mult, len(ranks) - 2))
    return out


# ---------------------------------------------------------------------------------------------- response
def linear_error_response(dyn: ErrorDynamics, e0: np.ndarray, e0_dot: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Errors ``e(t)`` ``(T, n, 2)`` of the linear dynamics (10) from ``e(0), e'(0)`` (``(n, 2)`` each).

    ``t`` must be an increasing grid starting at 0 with constant spacing (the response is propagated by
    the exact transition matrix ``expm(M dt)``).
    """
    from scipy.linalg import expm

    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    n = dyn.n
    idx = np.array(dyn.order)
    # per coordinate c: gamma_c = [e_1c, e_1c', ...] in dyn.order
    gamma = np.empty((2 * n, 2))
    gamma[0::2] = np.asarray(e0, float)[idx]
    gamma[1::2] = np.asarray(e0_dot, float)[idx]
    step = expm(dyn.M * dt)
    out = np.empty((t.size, n, 2))
    for j in range(t.size):
        out[j, idx] = gamma[0::2]
        gamma = step @ gamma
    return out


# ---------------------------------------------------------------------------------------------- string stability
@dataclass(frozen=True)
class LinkGain:
    """How the error of robot ``parent`` (a neighbour of ``robot``; its parent in a tree) drives the error of
    ``robot`` (array indices), from the row of ``e_robot''`` in eq. (10):
    ``E_robot(s) / E_parent(s) = (b1 s + b0) / (s^2 + a1 s + a0)``.

    ``peak`` is the largest ``|G(j w)|`` over frequency and ``at`` where it is (rad/s; 0 for the static
    gain). A peak above 1 on the links of a chain means a disturbance can grow from robot to robot by up to
    that factor per link (string instability), even though every eigenvalue is stable."""

    robot: int
    parent: int
    parent_is_leader: bool
    numerator: tuple[float, float]  # (b1, b0)
    denominator: tuple[float, float]  # (a1, a0)
    peak: float
    at: float

    @property
    def neighbour(self) -> int:
        return self.parent

    @property
    def text(self) -> str:
        b1, b0 = self.numerator
        a1, a0 = self.denominator
        num = "0" if b1 == 0 and b0 == 0 else (f"{b1:g} s {_signed(b0)}" if b1 else f"{b0:g}")
        return f"({num}) / (s^2 {_signed(a1)} s {_signed(a0)})"

    def response(self, w: np.ndarray) -> np.ndarray:
        """``G(j w)`` on frequencies ``w`` (rad/s)."""
        b1, b0 = self.numerator
        a1, a0 = self.denominator
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (b1 * s + b0) / (s * s + a1 * s + a0)


_FREQUENCIES = np.concatenate([[0.0], np.logspace(-4, 4, 40_001)])


def _peak(mag: np.ndarray) -> tuple[float, float]:
    mag = np.where(np.isfinite(mag), mag, np.inf)
    i = int(np.argmax(mag))
    return float(mag[i]), float(_FREQUENCIES[i])


def link_gains(dyn: ErrorDynamics) -> tuple[LinkGain, ...]:
    """One :class:`LinkGain` per edge from a follower to a neighbour, followers in
    :attr:`ErrorDynamics.order`, each follower's neighbours in the order of its edges.

    Raises :class:`DerivationError` if a follower's error depends on errors other than its own and its
    neighbours' (not the case for eqs. 7-9): the link picture would not be the whole story."""
    f = dyn.formation
    out = []
    for k in dyn.order:
        if k == f.leader:
            continue
        nbrs = [e.neighbour for e in f.neighbours(k)]
        coupled = np.flatnonzero((dyn.F[k] != 0) | (dyn.D[k] != 0))
        others = [int(j) for j in coupled if j != k and j not in nbrs]
        if others:
            raise DerivationError(
                f"the error of R{paper_number(k)} depends on robots other than its neighbours "
                f"({', '.join(f'R{paper_number(j)}' for j in others)})"
            )
        for p in nbrs:
            b1, b0, a1, a0 = dyn.F[k, p], dyn.D[k, p], -dyn.F[k, k], -dyn.D[k, k]
            link = LinkGain(
                robot=k,
                parent=p,
                parent_is_leader=p == f.leader,
                numerator=(b1, b0),
                denominator=(a1, a0),
                peak=0.0,
                at=0.0,
            )
            peak, at = _peak(np.abs(link.response(_FREQUENCIES)))
            out.append(
                LinkGain(
                    robot=k,
                    parent=p,
                    parent_is_leader=p == f.leader,
                    numerator=(b1, b0),
                    denominator=(a1, a0),
                    peak=peak,
                    at=at,
                )
            )
    return tuple(out)


@dataclass(frozen=True)
class StringGain:
    """The largest amplification of errors from followers to a follower: for robot ``robot`` (array index),
    ``peak = max_w sum_j |G_robot,j(j w)|`` over its follower neighbours ``neighbours``, at ``at`` rad/s.

    It bounds how much a follower's error can exceed the largest error among its follower neighbours at
    any frequency (``|E_i| <= sum_j |G_ij| |E_j|``): at most 1 for every follower means no error grows from
    robot to robot, however long the formation (the induced infinity-norm of the follower-to-follower
    transfer matrix). For a tree it is the single link's peak."""

    robot: int
    neighbours: tuple[int, ...]
    peak: float
    at: float

    @property
    def parent(self) -> int:
        """The first neighbour (a tree's parent)."""
        return self.neighbours[0]


def string_gain(dyn: ErrorDynamics, links: tuple[LinkGain, ...] | None = None) -> StringGain | None:
    """The follower with the largest :class:`StringGain` (errors passed on from follower neighbours); None
    when no follower follows a follower. ``links``: :func:`link_gains` of ``dyn`` if the caller has them."""
    inner = [g for g in (link_gains(dyn) if links is None else links) if not g.parent_is_leader]
    rows: dict[int, list[LinkGain]] = {}
    for g in inner:
        rows.setdefault(g.robot, []).append(g)
    best = None
    for robot, gs in rows.items():
        if len(gs) == 1:
            peak, at = gs[0].peak, gs[0].at
        else:
            peak, at = _peak(sum(np.abs(g.response(_FREQUENCIES)) for g in gs))
        if best is None or peak > best.peak:
            best = StringGain(robot=robot, neighbours=tuple(g.parent for g in gs), peak=peak, at=at)
    return best
