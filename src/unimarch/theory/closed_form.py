"""The error dynamics of a formation graph in closed form, from its pinned normalised Laplacian.

Independent of :mod:`.error_dynamics` (which derives ``F``, ``D`` from the law code), this module writes
them down by hand, so the two can be checked against each other (``docs/graphs.md`` has the derivation).

With ``W`` the row-normalised weights (:meth:`Formation.weight_matrix`), the followers ``F``, the leader
``l``, and ``L = I - W_FF`` the pinned (grounded) normalised Laplacian of the followers, row-stochasticity
gives ``W_Fl = L 1``, so the errors of eq. (6) are ``e_F = L (z_F - 1 z_l) - c`` and ``z_i' - z*_i' =
e_i'`` in every law. The laws (7)-(9) generalised then give, with ``e_l'' = -c1 e_l' - c0 e_l`` for the
leader::

    eta1:  e_F'' = -k1 L e_F' - k0 L e_F + L1 (c1 e_l' + c0 e_l)
    eta2:  e_F'' = -k1 e_F'   - k0 e_F                            (L a_F = ... solved; L invertible)
    eta3:  e_F'' = -k1 e_F'   - k0 L e_F + L1 ((c1 - k1) e_l' + c0 e_l)

The leader's error does not depend on the followers', so the spectrum of eq. (12) is the leader's block
``s^2 + c1 s + c0`` and, for each eigenvalue ``lambda`` of ``L`` (``L`` commutes with ``I``, so a
similarity that makes ``L`` triangular factorises the follower block):

    eta1:  s^2 + k1 lambda s + k0 lambda       eta2:  s^2 + k1 s + k0       eta3:  s^2 + k1 s + k0 lambda

For a tree or any acyclic graph ``L`` is unit triangular in a topological order (``lambda = 1``): the
chain's spectrum, whatever the weights; only directed cycles among followers move ``lambda`` and can make
it complex. A quadratic ``s^2 + b s + a`` with complex coefficients is Hurwitz iff ``Re b > 0`` and
``Re(a) Re(b)^2 + Im(a) Im(b) Re(b) - Im(a)^2 > 0`` (:func:`quadratic_hurwitz`), i.e. for eta3
``k1^2 Re(lambda) > k0 Im(lambda)^2`` and for eta1 ``k1^2 / k0 > Im(lambda)^2 / (Re(lambda) |lambda|^2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.formation import Formation
from ..model.laws import Gains, Law

__all__ = [
    "ClosedFormFactor",
    "pinned_laplacian_eigenvalues",
    "closed_form_matrices",
    "closed_form_factors",
    "closed_form_eigenvalues",
    "quadratic_roots",
    "quadratic_hurwitz",
]


def pinned_laplacian_eigenvalues(formation: Formation) -> np.ndarray:
    """Eigenvalues of ``L = I - W_FF`` (sorted by real, then imaginary part); 1 for every follower of a
    tree or an acyclic graph (returned exactly), complex only with directed cycles."""
    followers, L = formation.pinned_laplacian()
    if followers.size == 0:
        return np.zeros(0, dtype=complex)
    lam = np.ones(followers.size, dtype=complex)
    pos = {int(k): p for p, k in enumerate(followers)}
    for comp in formation.components:  # L is block triangular over the directed cycles
        if len(comp) > 1:
            idx = [pos[k] for k in comp]
            lam[idx] = np.linalg.eigvals(L[np.ix_(idx, idx)])
    return np.array(sorted(lam, key=lambda x: (round(x.real, 12), round(x.imag, 12))))


def closed_form_matrices(law: str, gains: Gains, formation: Formation) -> tuple[np.ndarray, np.ndarray]:
    """``F``, ``D`` of eq. (10) (array-index order) from the formulas in the module docstring."""
    law = Law(law)
    n, ell = formation.n, formation.leader
    f, L = formation.pinned_laplacian()
    ones = L @ np.ones(f.size)  # W_Fl: the weight each follower gives the leader
    F, D = np.zeros((n, n)), np.zeros((n, n))
    F[ell, ell], D[ell, ell] = -gains.c1, -gains.c0
    FF = {Law.ETA1: -gains.k1 * L, Law.ETA2: -gains.k1 * np.eye(f.size), Law.ETA3: -gains.k1 * np.eye(f.size)}[law]
    DF = {Law.ETA1: -gains.k0 * L, Law.ETA2: -gains.k0 * np.eye(f.size), Law.ETA3: -gains.k0 * L}[law]
    Fl = {Law.ETA1: gains.c1 * ones, Law.ETA2: 0.0 * ones, Law.ETA3: (gains.c1 - gains.k1) * ones}[law]
    Dl = {Law.ETA1: gains.c0 * ones, Law.ETA2: 0.0 * ones, Law.ETA3: gains.c0 * ones}[law]
    F[np.ix_(f, f)], D[np.ix_(f, f)] = FF, DF
    F[f, ell], D[f, ell] = Fl, Dl
    return F, D


def quadratic_roots(b: complex, a: complex) -> tuple[complex, complex]:
    """Roots of ``s^2 + b s + a`` (complex coefficients), smaller real part first.

    Scaled by ``sigma = max(|b|, sqrt|a|)`` (``s = sigma t``) so that neither b^2 nor the products
    underflow or overflow, and the larger root is taken first (no cancellation)."""
    b, a = complex(b), complex(a)
    sigma = max(abs(b), np.sqrt(abs(a)))
    if sigma == 0:
        return 0j, 0j
    bt, at = b / sigma, a / sigma / sigma
    disc = np.sqrt(bt * bt - 4.0 * at)
    big = -(bt + disc) / 2.0 if (bt.conjugate() * disc).real >= 0 else -(bt - disc) / 2.0
    small = at / big if big != 0 else 0j
    roots = (complex(big) * sigma, complex(small) * sigma)
    return tuple(sorted(roots, key=lambda s: (s.real, s.imag)))  # type: ignore[return-value]


def quadratic_hurwitz(b: complex, a: complex) -> bool:
    """Whether both roots of ``s^2 + b s + a`` have negative real part (complex Routh-Hurwitz for degree 2:
    ``Re b > 0`` and ``Re(a) Re(b)^2 + Im(a) Im(b) Re(b) - Im(a)^2 > 0``; the boundary is a root on the
    imaginary axis, ``s = j w`` with ``w = -Im(a) / Re(b)``)."""
    b, a = complex(b), complex(a)
    return b.real > 0 and a.real * b.real**2 + a.imag * b.imag * b.real - a.imag**2 > 0


@dataclass(frozen=True, kw_only=True)
class ClosedFormFactor:
    """One factor ``s^2 + b s + a`` of the characteristic polynomial of eq. (12), for the leader or for one
    eigenvalue ``lam`` of ``L``."""

    role: str  # "leader" or "followers"
    lam: complex | None  # the eigenvalue of L (None for the leader)
    b: complex
    a: complex
    roots: tuple[complex, complex]

    @property
    def hurwitz(self) -> bool:
        return quadratic_hurwitz(self.b, self.a)

    @property
    def text(self) -> str:
        b, a = complex(self.b), complex(self.a)
        if _real(b) and _real(a):
            return f"s^2 {_sign(b.real)} s {_sign(a.real)}"
        return f"s^2 + ({_c(b)}) s + ({_c(a)})"


def _real(x: complex) -> bool:
    return abs(x.imag) <= 1e-12 * max(1.0, abs(x))


def _sign(x: float) -> str:
    return f"- {-x:.6g}" if x < 0 else f"+ {x:.6g}"


def _c(x: complex) -> str:
    x = complex(x)
    if _real(x):
        return f"{x.real:.6g}"
    return f"{x.real:.6g} {'+' if x.imag > 0 else '-'} {abs(x.imag):.6g}j"


def closed_form_factors(law: str, gains: Gains, formation: Formation) -> tuple[ClosedFormFactor, ...]:
    """The leader's factor, then one per eigenvalue of ``L`` (see the module docstring)."""
    law = Law(law)
    out = [ClosedFormFactor(role="leader", lam=None, b=gains.c1, a=gains.c0, roots=quadratic_roots(gains.c1, gains.c0))]
    for lam in pinned_laplacian_eigenvalues(formation):
        b = {Law.ETA1: gains.k1 * lam, Law.ETA2: gains.k1 + 0j, Law.ETA3: gains.k1 + 0j}[law]
        a = {Law.ETA1: gains.k0 * lam, Law.ETA2: gains.k0 + 0j, Law.ETA3: gains.k0 * lam}[law]
        out.append(
            ClosedFormFactor(
                role="followers", lam=complex(lam), b=complex(b), a=complex(a), roots=quadratic_roots(b, a)
            )
        )
    return tuple(out)


def closed_form_eigenvalues(law: str, gains: Gains, formation: Formation) -> np.ndarray:
    """The ``2n`` eigenvalues of ``M`` (eq. 12) from :func:`closed_form_factors`."""
    return np.array([r for fac in closed_form_factors(law, gains, formation) for r in fac.roots])
