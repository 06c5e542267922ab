"""The matrices printed in the proof of Theorem 1 (eqs. 10-12) against those derived from the laws.

:func:`printed_matrices` transcribes the printed matrices for a chain of ``n`` robots -- only to compare
them with :func:`unimarch.theory.error_dynamics.derive_error_dynamics`, which never uses them. Where the printed
layout is not a well-formed ``n x n`` pattern the reading taken is stated in :data:`MISPRINTS`:

* ``D_2`` has a spurious row of zeros between its dotted rows; it is transcribed as that extra row,
  inserted after the second row (the printed matrix then has ``n + 1`` rows).
* ``M_2``'s last two block rows both read ``[0 ... B_c 0]``.
* ``M_3``'s last three block rows read ``[... R R_2 0 0]``, ``[... 0 R R_2 0]``, ``[... 0 0 0 R_c]``;
  with each ``R`` on the diagonal (as in the rows above them) ``R_2`` sits at blocks ``(n-2, n-1)``
  and ``(n-1, n)``.

All indices in this module's messages are the paper's (1-based, leader ``R_n`` last).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.laws import Gains
from ..model.unicycle import output_velocity
from .error_dynamics import ErrorDynamics, gamma_matrix

__all__ = [
    "printed_matrices",
    "derived_matrices",
    "MatrixCheck",
    "check_matrices",
    "check_velocity_claim",
    "check_gamma_ordering",
    "MISPRINTS",
    "paper_check",
]


def _bidiagonal(n: int, diag: float, sup: float, last_diag: float, last_sup: float) -> np.ndarray:
    X = np.diag(np.full(n, diag)) + np.diag(np.full(n - 1, sup), 1)
    X[n - 1, n - 1] = last_diag
    X[n - 2, n - 1] = last_sup
    return X


def _blocks(n: int, entries: dict[tuple[int, int], np.ndarray]) -> np.ndarray:
    M = np.zeros((2 * n, 2 * n))
    for (i, j), block in entries.items():
        M[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = block
    return M


def printed_matrices(n: int, gains: Gains) -> dict[str, np.ndarray]:
    """The printed ``F_i, D_i`` (eq. 10) and ``M_i`` (eq. 12) for a chain of ``n >= 2`` robots."""
    if n < 2:
        raise InputError(f"the printed matrices need a chain of n >= 2 robots; got n = {n}")
    k0, k1, c0, c1 = gains.k0, gains.k1, gains.c0, gains.c1
    A, A1 = np.array([[0, 1], [-k0, -k1]]), np.array([[0, 0], [k0, k1]])
    A2, Ac = np.array([[0, 0], [c0, c1]]), np.array([[0, 1], [-c0, -c1]])
    B, Bc = A, Ac
    R, Rc = A, Ac
    R1, R2 = np.array([[0, 0], [k0, 0]]), np.array([[0, 0], [c0, -k1 + c1]])
    out = {
        "F1": _bidiagonal(n, -k1, k1, -c1, c1),
        "D1": _bidiagonal(n, -k0, k0, -c0, c0),
        "F2": np.diag([-k1] * (n - 1) + [-c1]),
        "F3": _bidiagonal(n, -k1, 0.0, -c1, -k1 + c1),
        "D3": _bidiagonal(n, -k0, k0, -c0, c0),
    }
    d2 = np.diag([-k0] * (n - 1) + [-c0])
    at = min(2, n - 1)
    out["D2"] = np.vstack([d2[:at], np.zeros((1, n)), d2[at:]])
    m1 = {(i, i): A for i in range(n)} | {(i, i + 1): A1 for i in range(n - 2)} | {(n - 2, n - 1): A2}
    out["M1"] = _blocks(n, m1)
    m2 = {(i, i): B for i in range(n - 2)} | {(n - 2, n - 2): Bc, (n - 1, n - 2): Bc}
    out["M2"] = _blocks(n, m2)
    m3 = (
        {(i, i): R for i in range(n - 1)}
        | {(n - 1, n - 1): Rc}
        | {(i, i + 1): R1 for i in range(n - 3)}
        | {(n - 2, n - 1): R2}
    )
    if n >= 3:
        m3[(n - 3, n - 2)] = R2
    out["M3"] = _blocks(n, m3)
    return out


def derived_matrices(dynamics: dict[str, ErrorDynamics]) -> dict[str, np.ndarray]:
    """``F_i, D_i, M_i`` from derived dynamics keyed by law (``"eta1"`` .. ``"eta3"``), chain order."""
    out = {}
    for i, law in enumerate(("eta1", "eta2", "eta3"), start=1):
        dyn = dynamics[law]
        if not dyn.formation.is_chain:
            raise InputError("the paper prints matrices for the chain only; use formation.kind = 'chain'")
        out[f"F{i}"], out[f"D{i}"] = dyn.F, dyn.D
        out[f"M{i}"] = gamma_matrix(dyn.F, dyn.D)
    return out


#: What is misprinted, the correct form, and why (paper's 1-based indices; eq. numbers of the paper).
MISPRINTS: dict[str, dict[str, str]] = {
    "D2": {
        "printed": "diag(-k0, ..., -k0, -c0) with an extra row of zeros between the dotted rows",
        "correct": "D_2 = diag(-k0, ..., -k0, -c0)  (n x n)",
        "derivation": "eta2 (8): z_i'' = a_i = z_(i+1)'' - k1 e_i' - k0 e_i, so e_i'' = z_i'' - z_(i+1)'' = "
        "-k1 e_i' - k0 e_i for every follower and e_n'' = -c1 e_n' - c0 e_n; no row is zero. "
        "Read as a row of an n x n matrix, a zero row would give that follower no restoring "
        "term, an eigenvalue 0 and no convergence, contradicting Theorem 1.",
    },
    "M1": {
        "printed": "last diagonal block A = [[0, 1], [-k0, -k1]] (A_c is defined but never used)",
        "correct": "last diagonal block A_c = [[0, 1], [-c0, -c1]]",
        "derivation": "block (i, j) of M is [[0, delta_ij], [D_ij, F_ij]]; for the leader D_nn = -c0 and "
        "F_nn = -c1 (its law is m'' - c1 e_n' - c0 e_n in all three strategies), so the last "
        "diagonal block is A_c and the leader's poles are the roots of s^2 + c1 s + c0.",
    },
    "M2": {
        "printed": "last two block rows both [0 ... 0 B_c 0]",
        "correct": "M_2 = blockdiag(B, ..., B, B_c)",
        "derivation": "F_2 and D_2 are diagonal, so M_2 is block diagonal: block (n-1, n-1) is B (robot "
        "R_(n-1) is a follower), block (n, n-1) is 0 and block (n, n) is B_c. As printed the "
        "last diagonal block is 0, giving a double eigenvalue 0 (not Hurwitz), contradicting "
        "Theorem 1.",
    },
    "M3": {
        "printed": "R_2 in block rows n-2 and n-1 ([... R R_2 0 0], [... 0 R R_2 0]), rows shifted by one "
        "block column against the last row [... 0 0 0 R_c]",
        "correct": "superdiagonal blocks R_1 = [[0, 0], [k0, 0]] except block (n-1, n) = R_2 = "
        "[[0, 0], [c0, c1 - k1]]; diagonal R, ..., R, R_c",
        "derivation": "eta3 (9): z_i' - m' = sum_(j=i)^n e_j', so for i <= n-2 (predecessor a follower) "
        "e_i'' = a_i - a_(i+1) = -k1 e_i' - k0 e_i + k0 e_(i+1): block (i, i+1) = [[0, 0], "
        "[k0, 0]] = R_1. Only R_(n-1), whose predecessor is the leader, sees c0, c1: "
        "e_(n-1)'' = -k1 (e_(n-1)' + e_n') - k0 e_(n-1) + c1 e_n' + c0 e_n, block (n-1, n) = "
        "R_2. "
        "F_3 and D_3 as printed agree with this.",
    },
    "velocity_claim": {
        "printed": "z_i' - m' = sum_(i=1)^n e_i'",
        "correct": "z_i' - m' = sum_(j=i)^n e_j'  (for a tree: the sum over R_i and its ancestors)",
        "derivation": "z_i = z_(i+1) + c_(i+1)i + e_i gives z_i' = z_(i+1)' + e_i', and z_n' = m' + e_n'; "
        "telescoping, z_i' - m' = e_i' + e_(i+1)' + ... + e_n'. The printed sum runs over all "
        "robots, including those behind R_i, whose errors do not enter z_i.",
    },
    "gamma_ordering": {
        "printed": "gamma = [e_11, e_11', e_12, e_12', ..., e_n2, e_n2']^T (11) with gamma' = (M_i (x) I_2) gamma (12)",
        "correct": "gamma = [e_1^T, e_1'^T, ..., e_n^T, e_n'^T]^T with e_i in R^2 (the Kronecker factor I_2 "
        "acts on the x, y pair); per coordinate c, [e_1c, e_1c', ..., e_nc, e_nc']' = M_i [...]",
        "derivation": "(M (x) I_2) pairs consecutive entries of gamma as (x, y) of one vector; with the "
        "printed interleaving it pairs e_11 with e_11' instead, and gamma' = (M (x) I_2) gamma "
        "fails (see the evidence). Eq. (10) uses the vector reading e = [e_1; ...; e_n].",
    },
}


@dataclass(frozen=True, kw_only=True)
class MatrixCheck:
    """One printed matrix against the derived one."""

    name: str
    agrees: bool
    differences: tuple[str, ...]  # human-readable, paper indices
    printed: np.ndarray
    derived: np.ndarray

    def to_dict(self) -> dict:
        out = {
            "name": self.name,
            "agrees": self.agrees,
            "differences": list(self.differences),
            "printed_matrix": self.printed.tolist(),
            "derived_matrix": self.derived.tolist(),
        }
        if self.name in MISPRINTS:
            out.update({k: v for k, v in MISPRINTS[self.name].items()})
        return out


def _diff(name: str, printed: np.ndarray, derived: np.ndarray) -> tuple[str, ...]:
    if printed.shape != derived.shape:
        (pr, pc), (dr, dc) = printed.shape, derived.shape
        return (f"shape {pr} x {pc} printed, {dr} x {dc} derived",)
    bad = np.argwhere(~np.isclose(printed, derived, rtol=1e-9, atol=1e-12))
    if name.startswith("M"):
        cells = sorted({(int(i) // 2, int(j) // 2) for i, j in bad})

        def blk(X, i, j):
            return X[2 * i : 2 * i + 2, 2 * j : 2 * j + 2].tolist()

        return tuple(
            f"block ({i + 1}, {j + 1}): printed {blk(printed, i, j)}, derived {blk(derived, i, j)}" for i, j in cells
        )
    return tuple(f"entry ({i + 1}, {j + 1}): printed {printed[i, j]:g}, derived {derived[i, j]:g}" for i, j in bad)


def check_matrices(dynamics: dict[str, ErrorDynamics], gains: Gains) -> list[MatrixCheck]:
    """Compare every printed matrix with the derived one."""
    derived = derived_matrices(dynamics)
    printed = printed_matrices(dynamics["eta1"].n, gains)
    out = []
    for name in ("F1", "D1", "F2", "D2", "F3", "D3", "M1", "M2", "M3"):
        diffs = _diff(name, printed[name], derived[name])
        out.append(
            MatrixCheck(name=name, agrees=not diffs, differences=diffs, printed=printed[name], derived=derived[name])
        )
    return out


def check_velocity_claim(formation, rng: np.random.Generator) -> dict[str, float]:
    """Largest error of the printed and of the corrected formula for ``z_i' - m'`` on a random state."""
    n = formation.n
    state = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(0.5, 2.0, n), rng.uniform(-np.pi, np.pi, n)])
    dm = rng.normal(size=2)
    z_dot = output_velocity(state)
    zero = np.zeros((n, 2))
    e_dot = formation.errors(z_dot, dm) - formation.errors(zero, np.zeros(2))
    printed = np.broadcast_to(e_dot.sum(axis=0), (n, 2))
    corrected = np.empty((n, 2))
    for k in range(n):
        chain, j = [], k
        while j != -1:
            chain.append(j)
            j = formation.parents[j]
        corrected[k] = e_dot[chain].sum(axis=0)
    truth = z_dot - dm
    return {
        "printed_max_error": float(np.max(np.abs(printed - truth))),
        "corrected_max_error": float(np.max(np.abs(corrected - truth))),
    }


def check_gamma_ordering(dyn: ErrorDynamics, rng: np.random.Generator) -> dict[str, float]:
    """Residual of ``gamma' = (M (x) I_2) gamma`` for the printed interleaving (11) and the vector reading."""
    n = dyn.n
    e, e_dot = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    e_ddot = dyn.F @ e_dot + dyn.D @ e  # eq. (10), per coordinate
    big = np.kron(gamma_matrix(dyn.F, dyn.D), np.eye(2))
    # printed (11): [e_11, e_11', e_12, e_12', ...]
    lit = np.stack([e, e_dot], axis=-1).reshape(-1)
    lit_dot = np.stack([e_dot, e_ddot], axis=-1).reshape(-1)
    # vector reading: [e_1 (2), e_1' (2), ...]
    vec = np.stack([e, e_dot], axis=1).reshape(-1)
    vec_dot = np.stack([e_dot, e_ddot], axis=1).reshape(-1)
    return {
        "printed_ordering_residual": float(np.max(np.abs(big @ lit - lit_dot))),
        "vector_ordering_residual": float(np.max(np.abs(big @ vec - vec_dot))),
    }


def paper_check(dynamics: dict[str, ErrorDynamics], gains: Gains, *, seed: int = 0) -> dict:
    """Everything ``analyze --paper-check`` reports, as plain data."""
    rng = np.random.default_rng(seed)
    checks = check_matrices(dynamics, gains)
    return {
        "n": dynamics["eta1"].n,
        "matrices": [c.to_dict() for c in checks],
        "misprinted": [c.name for c in checks if not c.agrees],
        "velocity_claim": MISPRINTS["velocity_claim"] | check_velocity_claim(dynamics["eta1"].formation, rng),
        "gamma_ordering": MISPRINTS["gamma_ordering"] | check_gamma_ordering(dynamics["eta1"], rng),
    }
