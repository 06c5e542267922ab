"""Gain design for the 2x2 blocks of Theorem 1: settling time, damping <-> gains k0, k1, c0, c1.

Every diagonal block of ``M`` (eq. 12) has the characteristic polynomial ``s^2 + b s + a`` with
``(a, b) = (k0, k1)`` for a follower and ``(c0, c1)`` for the leader, i.e. ``omega_n = sqrt(a)`` and
``zeta = b / (2 sqrt(a))``. The **2 % settling time** of a block is defined here exactly, without the
``4 / (zeta omega_n)`` rule of thumb: the last time at which the free response from a unit position error
at rest (``e(0) = 1, e'(0) = 0``) has ``|e(t)| > 0.02``. It scales exactly as ``1/omega_n``
(``t_s = T(zeta) / omega_n``), so a design for given ``(t_s, zeta)`` is ``omega_n = T(zeta) / t_s``,
``b = 2 zeta omega_n``, ``a = omega_n^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import InputError
from .error_dynamics import block_roots

__all__ = [
    "BlockDesign",
    "free_response",
    "block_settling_time",
    "design_from_settling",
    "design_from_poles",
    "describe_block",
    "SETTLING_FRACTION",
]

SETTLING_FRACTION = 0.02


def free_response(a: float, b: float, t: np.ndarray) -> np.ndarray:
    """``e(t)`` of ``e'' + b e' + a e = 0`` from ``e(0) = 1, e'(0) = 0``.

    With roots ``r1, r2``: ``e = (r2 e^{r1 t} - r1 e^{r2 t}) / (r2 - r1) = Re{e^{r1 t} (1 - r1 t phi(d t))}``,
    ``d = r2 - r1``, ``phi(x) = (e^x - 1)/x``; this form stays exact at and near a double root.
    """
    r1, r2 = block_roots(b, a)
    t = np.asarray(t, dtype=float)
    x = (r2 - r1) * t
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(x == 0, 1.0, np.expm1(x) / np.where(x == 0, 1.0, x))
    return np.real(np.exp(r1 * t) * (1.0 - r1 * t * phi))


def block_settling_time(a: float, b: float, fraction: float = SETTLING_FRACTION) -> float:
    """Exact settling time (s) of the block ``s^2 + b s + a``; ``inf`` if it is not Hurwitz."""
    from scipy.optimize import brentq

    if not (a > 0 and b > 0):
        return math.inf
    r1, r2 = block_roots(b, a)
    decay = -max(r1.real, r2.real)
    horizon = (math.log(1.0 / fraction) + 10.0) / decay + 10.0 * (b / a)
    t = np.linspace(0.0, horizon, 20001)
    e = free_response(a, b, t)
    outside = np.flatnonzero(np.abs(e) > fraction)
    last = int(outside[-1])
    if last == t.size - 1:  # pragma: no cover - the horizon is long enough by construction
        raise RuntimeError("settling horizon too short")
    sign = math.copysign(1.0, e[last])

    def excess(s: float) -> float:
        return sign * free_response(a, b, np.array([s]))[0] - fraction

    return float(brentq(excess, t[last], t[last + 1], xtol=1e-13))


@dataclass(frozen=True, kw_only=True)
class BlockDesign:
    """One block's gains and what they imply: ``s^2 + b s + a`` (``a = k0|c0``, ``b = k1|c1``)."""

    a: float
    b: float

    @property
    def poles(self) -> tuple[complex, complex]:
        return block_roots(self.b, self.a)

    @property
    def omega_n(self) -> float:
        return math.sqrt(self.a) if self.a > 0 else math.nan

    @property
    def zeta(self) -> float:
        return self.b / (2.0 * math.sqrt(self.a)) if self.a > 0 else math.nan

    @property
    def settling_time(self) -> float:
        return block_settling_time(self.a, self.b)

    def to_dict(self, names: tuple[str, str]) -> dict:
        ts = self.settling_time
        return {
            names[0]: self.a,
            names[1]: self.b,
            "poles": [[p.real, p.imag] for p in self.poles],
            "omega_n": None if math.isnan(self.omega_n) else self.omega_n,
            "zeta": None if math.isnan(self.zeta) else self.zeta,
            "settling_time_2pct": None if math.isinf(ts) else ts,
        }


def describe_block(a: float, b: float) -> BlockDesign:
    """The inverse direction: what a gain pair implies (poles, omega_n, zeta, settling time)."""
    return BlockDesign(a=float(a), b=float(b))


def design_from_settling(settling_time: float, damping: float, *, who: str = "followers") -> BlockDesign:
    """Gains whose block settles (2 %, exact definition above) in ``settling_time`` s, damping ``damping``."""
    ts = validate.positive(f"{who} settling time", settling_time, "seconds")
    zeta = validate.positive(f"{who} damping ratio", damping, "zeta > 0 for a Hurwitz block")
    omega = block_settling_time(1.0, 2.0 * zeta) / ts
    return BlockDesign(a=omega * omega, b=2.0 * zeta * omega)


def design_from_poles(poles, *, who: str = "followers") -> BlockDesign:
    """Gains placing the block's poles at ``poles`` (two reals, or a complex-conjugate pair).

    ``b = -(p1 + p2)``, ``a = p1 p2``. Poles need not be stable (the result is then reported not Hurwitz).
    """
    try:
        p = [complex(x) for x in poles]
    except (TypeError, ValueError):
        raise InputError(f"{who} poles must be two numbers like -2,-3, -2+1j,-2-1j; got {poles!r}") from None
    if len(p) != 2 or not all(math.isfinite(x.real) and math.isfinite(x.imag) for x in p):
        raise InputError(f"{who} poles must be two finite numbers like -2,-3 or -2+1j,-2-1j; got {poles}")
    p1, p2 = p
    tol = 1e-12 * (1 + abs(p1))
    if abs(p1.imag + p2.imag) > tol or (p1.imag != 0 and abs(p1.real - p2.real) > tol):
        raise InputError(f"{who} poles must be real or a complex-conjugate pair (real gains); got {p1}, {p2}")
    return BlockDesign(a=float((p1 * p2).real), b=float(-(p1 + p2).real))
