"""Reference paths m(t) for the leader, each with analytic first and second derivatives.

Every path is a frozen dataclass with ``evaluate(t) -> (m, m_dot, m_ddot)``: for ``t`` of shape
``(...)`` each returned array has shape ``(..., 2)``. ``to_spec()`` gives the scenario-file table that
rebuilds it with :func:`path_from_spec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .. import validate
from ..errors import InputError

__all__ = [
    "ReferencePath",
    "Parabola",
    "Circle",
    "StraightLine",
    "Lemniscate",
    "Waypoints",
    "ExpressionPath",
    "path_from_spec",
    "PATH_KINDS",
    "snap_rest",
    "REST_SPEED_FRACTION",
]


@runtime_checkable
class ReferencePath(Protocol):
    """What a marching path provides: ``m(t)`` of eq. (5) with ``m'`` and ``m''`` (laws (7)-(9), rule (17)).

    Attributes
    ----------
    kind : str
        The scenario file's ``path.kind`` (a key of :data:`PATH_KINDS`).
    """

    kind: str

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired leader position ``m(t)`` of eq. (5) and its first two time derivatives.

        Parameters
        ----------
        t : array_like, shape (...)
            Times (s), any shape; a scalar gives arrays of shape ``(2,)``.

        Returns
        -------
        m, m_dot, m_ddot : ndarray, shape (..., 2)
            Position (m), velocity (m/s) and acceleration (m/s^2). Velocities below
            ``REST_SPEED_FRACTION * speed_scale`` are exactly zero for paths that come to rest (see
            :func:`snap_rest`).

        Raises
        ------
        InputError
            An :class:`ExpressionPath` whose expressions are not finite at some ``t``.
        """
        ...

    def to_spec(self) -> dict[str, Any]:
        """The scenario file's ``[path]`` table of this path.

        Returns
        -------
        dict
            ``{"kind": ..., <field>: ...}`` with lists for pairs; :func:`path_from_spec` rebuilds an equal path.
        """
        ...


#: A path moving slower than this fraction of its own speed scale is at rest (its m' is roundoff there).
REST_SPEED_FRACTION = 1e-9


def snap_rest(dm: np.ndarray, speed_scale: float) -> np.ndarray:
    """``m'`` with the velocities below ``REST_SPEED_FRACTION * speed_scale`` set to exactly zero.

    Eq. (17) takes the heading at rest from ``m''`` and ``theta_d' = 0``
    (:func:`unimarch.model.switching.heading_reference`); a roundoff velocity such as ``1e-16`` at a clamped
    spline's end would instead give ``theta_d' ~ |m''| / |m'|`` of order 1e13 rad/s.

    Parameters
    ----------
    dm : ndarray, shape (..., 2)
        Path velocities (m/s).
    speed_scale : float
        The path's speed scale (m/s), e.g. its ``speed_scale`` property.

    Returns
    -------
    ndarray, shape (..., 2)
        ``dm`` with the rows slower than the threshold replaced by ``[0, 0]``.
    """
    speed = np.hypot(dm[..., 0], dm[..., 1])
    return np.where((speed <= REST_SPEED_FRACTION * speed_scale)[..., None], 0.0, dm)


def _stack(x: np.ndarray, y: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    return np.stack([np.broadcast_to(x, shape), np.broadcast_to(y, shape)], axis=-1).astype(float)


@dataclass(frozen=True, kw_only=True)
class Parabola:
    """The paper's path (Sec. 4.1): ``m(t) = [a sin(wt), a sin^2(wt)]``, ``w = 2 pi / T``.

    The point runs back and forth along the arc ``y = x^2 / a``; its velocity vanishes at
    ``wt = pi/2 + k pi``, which is where the marching laws meet the singularity xi = 0.

    Parameters
    ----------
    amplitude : float
        ``a`` (m, > 0); the paper's 0.1.
    period : float
        ``T`` (s, > 0); the paper's 10.

    Raises
    ------
    InputError
        A parameter that is not a finite number > 0.
    """

    amplitude: float = 0.1
    period: float = 10.0
    kind: str = field(default="parabola", init=False)

    def __post_init__(self) -> None:
        validate.positive("path.amplitude", self.amplitude)
        validate.positive("path.period", self.period)

    def evaluate(self, t):
        """``m = [a sin(wt), a sin^2(wt)]``, ``m' = a w [cos(wt), sin(2wt)]``, ``m'' = a w^2 [-sin(wt), 2 cos(2wt)]``.

        ``m'`` is snapped to zero at the turning points. See :meth:`ReferencePath.evaluate`.
        """
        t = np.asarray(t, dtype=float)
        a, om = self.amplitude, 2.0 * math.pi / self.period
        s, c = np.sin(om * t), np.cos(om * t)
        s2, c2 = np.sin(2 * om * t), np.cos(2 * om * t)
        m = _stack(a * s, a * s * s, t.shape)
        dm = snap_rest(_stack(a * om * c, a * om * s2, t.shape), self.speed_scale)  # at the turning points
        ddm = _stack(-a * om**2 * s, 2 * a * om**2 * c2, t.shape)
        return m, dm, ddm

    @property
    def speed_scale(self) -> float:
        """Peak speed order ``a w`` (m/s): the scale against which "at rest" is decided."""
        return self.amplitude * 2.0 * math.pi / self.period

    def to_spec(self):
        """``{"kind": "parabola", "amplitude", "period"}``. See :meth:`ReferencePath.to_spec`."""
        return {"kind": self.kind, "amplitude": self.amplitude, "period": self.period}


@dataclass(frozen=True, kw_only=True)
class Circle:
    """A circle: ``m(t) = center + R [cos(wt + phase), sin(wt + phase)]``, ``w = +-2 pi / T``.

    Parameters
    ----------
    radius : float
        ``R`` (m, > 0).
    period : float
        ``T`` (s, > 0), the time of one lap.
    center : pair of float
        Centre ``[x, y]`` (m).
    phase : float
        Angle of ``m(0)`` from the centre (rad).
    clockwise : bool
        Direction of travel: ``w = -2 pi / T`` if true, else ``+2 pi / T`` (counter-clockwise).

    Raises
    ------
    InputError
        A radius or period that is not a finite number > 0, a centre that is not a finite pair, a non-finite phase.
    """

    radius: float = 1.0
    period: float = 20.0
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0
    clockwise: bool = False
    kind: str = field(default="circle", init=False)

    def __post_init__(self) -> None:
        validate.positive("path.radius", self.radius)
        validate.positive("path.period", self.period)
        object.__setattr__(self, "center", validate.vector2("path.center", self.center))
        validate.finite("path.phase", self.phase)

    def evaluate(self, t):
        """Uniform circular motion: speed ``R |w|``, acceleration ``R w^2`` toward the centre.

        See :meth:`ReferencePath.evaluate`.
        """
        t = np.asarray(t, dtype=float)
        om = (-1.0 if self.clockwise else 1.0) * 2.0 * math.pi / self.period
        ang = om * t + self.phase
        c, s = np.cos(ang), np.sin(ang)
        r = self.radius
        m = _stack(self.center[0] + r * c, self.center[1] + r * s, t.shape)
        dm = _stack(-r * om * s, r * om * c, t.shape)
        ddm = _stack(-r * om**2 * c, -r * om**2 * s, t.shape)
        return m, dm, ddm

    def to_spec(self):
        """``{"kind": "circle", "radius", "period", "center", "phase", "clockwise"}``.

        See :meth:`ReferencePath.to_spec`.
        """
        return {
            "kind": self.kind,
            "radius": self.radius,
            "period": self.period,
            "center": list(self.center),
            "phase": self.phase,
            "clockwise": self.clockwise,
        }


@dataclass(frozen=True, kw_only=True)
class StraightLine:
    """A straight line: ``m(t) = start + velocity t`` (constant velocity, zero acceleration).

    Parameters
    ----------
    start : pair of float
        ``m(0)`` (m).
    velocity : pair of float
        ``m'`` (m/s); ``[0, 0]`` gives a path at rest.

    Raises
    ------
    InputError
        ``start`` or ``velocity`` not a finite pair.
    """

    start: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (0.1, 0.0)
    kind: str = field(default="line", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", validate.vector2("path.start", self.start))
        object.__setattr__(self, "velocity", validate.vector2("path.velocity", self.velocity))

    def evaluate(self, t):
        """``m = start + velocity t``, ``m' = velocity``, ``m'' = 0``. See :meth:`ReferencePath.evaluate`."""
        t = np.asarray(t, dtype=float)
        m = _stack(self.start[0] + self.velocity[0] * t, self.start[1] + self.velocity[1] * t, t.shape)
        dm = _stack(self.velocity[0], self.velocity[1], t.shape)
        return m, dm, np.zeros_like(dm)

    def to_spec(self):
        """``{"kind": "line", "start", "velocity"}``. See :meth:`ReferencePath.to_spec`."""
        return {"kind": self.kind, "start": list(self.start), "velocity": list(self.velocity)}


@dataclass(frozen=True, kw_only=True)
class Lemniscate:
    """Figure-eight (lemniscate of Gerono): ``m(t) = center + [a sin(wt), (a/2) sin(2wt)]``.

    Its speed never vanishes, so the marching laws never meet xi = 0 once the formation has converged.

    Parameters
    ----------
    amplitude : float
        ``a`` (m, > 0): half the width of the eight.
    period : float
        ``T`` (s, > 0), ``w = 2 pi / T``: the time of one full eight.
    center : pair of float
        Centre and crossing point ``m(0)`` (m).

    Raises
    ------
    InputError
        An amplitude or period that is not a finite number > 0, a centre that is not a finite pair.
    """

    amplitude: float = 1.0
    period: float = 30.0
    center: tuple[float, float] = (0.0, 0.0)
    kind: str = field(default="lemniscate", init=False)

    def __post_init__(self) -> None:
        validate.positive("path.amplitude", self.amplitude)
        validate.positive("path.period", self.period)
        object.__setattr__(self, "center", validate.vector2("path.center", self.center))

    def evaluate(self, t):
        """``m = center + [a sin(wt), (a/2) sin(2wt)]`` and its analytic derivatives.

        See :meth:`ReferencePath.evaluate`.
        """
        t = np.asarray(t, dtype=float)
        a, om = self.amplitude, 2.0 * math.pi / self.period
        s, c = np.sin(om * t), np.cos(om * t)
        s2, c2 = np.sin(2 * om * t), np.cos(2 * om * t)
        m = _stack(self.center[0] + a * s, self.center[1] + 0.5 * a * s2, t.shape)
        dm = _stack(a * om * c, a * om * c2, t.shape)
        ddm = _stack(-a * om**2 * s, -2 * a * om**2 * s2, t.shape)
        return m, dm, ddm

    def to_spec(self):
        """``{"kind": "lemniscate", "amplitude", "period", "center"}``. See :meth:`ReferencePath.to_spec`."""
        return {"kind": self.kind, "amplitude": self.amplitude, "period": self.period, "center": list(self.center)}


@dataclass(frozen=True, kw_only=True, eq=False)
class Waypoints:
    """A C^2 cubic spline through timed waypoints (``scipy.interpolate.CubicSpline``).

    Outside ``[times[0], times[-1]]`` the path holds its end point with zero velocity and acceleration
    (C^1 there when clamped).

    Parameters
    ----------
    times : sequence of float
        Knot times (s): at least 2, finite, strictly increasing.
    points : sequence of pairs of float
        ``m`` at each knot time (m), one ``[x, y]`` per time. A point repeated at consecutive times is a
        stop: the path comes to rest there, holds it until the second time, and starts again from rest.
    boundary : {"clamped", "natural", "not-a-knot"}
        The spline's end condition: ``"clamped"`` (default) has zero velocity at both ends, so the formation
        starts and stops at rest.

    Raises
    ------
    InputError
        Times, points or boundary that break these rules.
    """

    times: tuple[float, ...]
    points: tuple[tuple[float, float], ...]
    boundary: str = "clamped"
    kind: str = field(default="waypoints", init=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        times = np.asarray(self.times, dtype=float)
        points = np.asarray(self.points, dtype=float)
        if times.ndim != 1 or times.size < 2 or not np.all(np.isfinite(times)):
            raise InputError(f"path.times must be a list of at least 2 finite times; got {self.times!r}")
        if np.any(np.diff(times) <= 0):
            raise InputError(f"path.times must be strictly increasing; got {self.times!r}")
        if points.shape != (times.size, 2) or not np.all(np.isfinite(points)):
            raise InputError(f"path.points must be {times.size} pairs [x, y] (one per time); got {self.points!r}")
        validate.choice("path.boundary", self.boundary, ("clamped", "natural", "not-a-knot"))
        object.__setattr__(self, "times", tuple(times.tolist()))
        object.__setattr__(self, "points", tuple(map(tuple, points.tolist())))
        # a point repeated at consecutive times is a stop: the path holds it, and the pieces between stops
        # are splines that come to rest there (clamped), so the formation does not loop through the point
        holds = [i for i in range(times.size - 1) if np.array_equal(points[i], points[i + 1])]
        cuts = sorted({0, times.size - 1, *holds, *(i + 1 for i in holds)})
        pieces = []
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if a in holds:  # [t_a, t_b] is a hold
                continue
            start = (1, np.zeros(2)) if a in [i + 1 for i in holds] else self.boundary
            end = (1, np.zeros(2)) if b in holds else self.boundary
            pieces.append(
                (times[a], times[b], CubicSpline(times[a : b + 1], points[a : b + 1], axis=0, bc_type=_bc(start, end)))
            )
        object.__setattr__(self, "_pieces", tuple(pieces))
        fine = np.linspace(times[0], times[-1], 64 * times.size)
        speed = np.hypot(*self._derivatives(fine)[1].T) if pieces else np.zeros(1)
        object.__setattr__(self, "_speed_scale", float(np.max(speed)))

    def _derivatives(self, tc):
        """m, m', m'' at times inside ``[times[0], times[-1]]``: each piece's spline, a held point between."""
        times, points = np.asarray(self.times), np.asarray(self.points)
        idx = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, times.size - 1)
        m = points[idx].astype(float)
        dm, ddm = np.zeros_like(m), np.zeros_like(m)
        for a, b, spline in self._pieces:  # type: ignore[attr-defined]
            sel = (tc >= a) & (tc <= b)
            if np.any(sel):
                m[sel], dm[sel], ddm[sel] = spline(tc[sel]), spline(tc[sel], 1), spline(tc[sel], 2)
        return m, dm, ddm

    def evaluate(self, t):
        """The spline and its first two derivatives; held end points outside the knots.

        See :meth:`ReferencePath.evaluate`.
        """
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.times[0], self.times[-1])
        inside = ((t >= self.times[0]) & (t <= self.times[-1]))[..., None]
        flat = tc.reshape(-1)
        m, dm, ddm = (x.reshape(*tc.shape, 2) for x in self._derivatives(flat))
        dm = snap_rest(np.where(inside, dm, 0.0), self.speed_scale)  # clamped ends and stops: exactly 0
        ddm = np.where(inside, ddm, 0.0)
        return m, dm, ddm

    @property
    def speed_scale(self) -> float:
        """The spline's largest speed (m/s), sampled; "at rest" is decided against it."""
        return self._speed_scale  # type: ignore[attr-defined]

    def to_spec(self):
        """``{"kind": "waypoints", "times", "points", "boundary"}``. See :meth:`ReferencePath.to_spec`."""
        return {
            "kind": self.kind,
            "times": list(self.times),
            "points": [list(p) for p in self.points],
            "boundary": self.boundary,
        }


def _bc(start, end):
    """A CubicSpline ``bc_type`` of two ends, each a named condition or ``(order, value)``."""
    return start if isinstance(start, str) and start == end else (start, end)


_SCALE_HORIZON = 100.0


@dataclass(frozen=True, kw_only=True, eq=False)
class ExpressionPath:
    """A user path ``m(t) = [x(t), y(t)]`` given as expressions of ``t``; derivatives are symbolic.

    The expressions are parsed by :func:`unimarch.model.expression.parse_expression`, which reads them
    without executing anything (numbers, ``t``, the ``parameters``, ``pi``, ``e``, ``+ - * / **`` and a
    list of functions such as ``sin``, ``cos``, ``exp``, ``sqrt``, ``atan2``), differentiated twice with
    sympy and compiled with ``lambdify`` to numpy.

    Parameters
    ----------
    x : str
        ``x(t)`` (m), an expression of ``t`` (s), twice differentiable and finite over the run.
    y : str
        ``y(t)`` (m), likewise.
    parameters : sequence of (str, float) pairs
        Named constants usable in the expressions (a table ``{name = value}`` in a scenario file).

    Raises
    ------
    InputError
        An expression that does not parse, uses an unknown name, is not twice differentiable (``abs``,
        ``sign``, ``min``, ``max`` of ``t``) or is not finite on the first 100 s; a bad parameter name or value.
    """

    x: str
    y: str
    parameters: tuple[tuple[str, float], ...] = ()
    kind: str = field(default="expression", init=False)

    def __post_init__(self) -> None:
        import sympy

        from .expression import check_parameter_name, parse_expression

        t = sympy.Symbol("t", real=True)
        params = dict(self.parameters)
        for name, value in params.items():
            check_parameter_name(name, "path.parameters")
            validate.finite(f"path.parameters.{name}", value)
        symbols = {"t": t, **{k: sympy.Float(v) for k, v in params.items()}}
        funcs = []
        for axis in ("x", "y"):
            expr = parse_expression(getattr(self, axis), symbols, where=f"path.{axis}")
            derivs = [expr, sympy.diff(expr, t), sympy.diff(expr, t, 2)]
            if any(d.has(sympy.DiracDelta, sympy.Derivative, sympy.Subs) for d in derivs):
                raise InputError(
                    f"path.{axis} = {getattr(self, axis)!r} is not twice differentiable everywhere "
                    "(abs, sign, min or max of t); the laws (7)-(9) need m'' (use a smooth expression)"
                )
            funcs.append([sympy.lambdify(t, d, modules="numpy") for d in derivs])
        object.__setattr__(self, "_funcs", funcs)
        object.__setattr__(self, "parameters", tuple(sorted(params.items())))
        object.__setattr__(self, "_speed_scale", 0.0)
        probe = self._raw(np.linspace(0.0, _SCALE_HORIZON, 2001))  # fails here, not mid-run, if not finite
        object.__setattr__(self, "_speed_scale", float(np.max(np.hypot(*probe[1].T))))

    @property
    def speed_scale(self) -> float:
        """The largest speed (m/s) over the first 100 s, sampled; "at rest" is decided against it."""
        return self._speed_scale  # type: ignore[attr-defined]

    def evaluate(self, t):
        """The expressions and their symbolic derivatives, evaluated with numpy.

        See :meth:`ReferencePath.evaluate`.
        """
        m, dm, ddm = self._raw(t)
        return m, snap_rest(dm, self.speed_scale), ddm

    def _raw(self, t):
        t = np.asarray(t, dtype=float)
        funcs = self._funcs  # type: ignore[attr-defined]
        with np.errstate(all="ignore"):
            out = [
                _stack(np.asarray(fx(t), float), np.asarray(fy(t), float), t.shape)
                for fx, fy in zip(*funcs, strict=True)
            ]
        finite = np.all([np.all(np.isfinite(a), axis=-1) for a in out], axis=0)
        if not np.all(finite):
            bad = float(np.ravel(np.broadcast_to(t, finite.shape))[np.argmin(np.ravel(finite))])
            raise InputError(
                f"path expressions x={self.x!r}, y={self.y!r} (or their derivatives) are not finite at "
                f"t = {bad:g} s; use expressions defined on the whole time span"
            )
        return out[0], out[1], out[2]

    def to_spec(self):
        """``{"kind": "expression", "x", "y"}``, plus ``"parameters"`` if any. See :meth:`ReferencePath.to_spec`."""
        spec: dict[str, Any] = {"kind": self.kind, "x": self.x, "y": self.y}
        if self.parameters:
            spec["parameters"] = dict(self.parameters)
        return spec


PATH_KINDS: dict[str, type] = {
    "parabola": Parabola,
    "circle": Circle,
    "line": StraightLine,
    "lemniscate": Lemniscate,
    "waypoints": Waypoints,
    "expression": ExpressionPath,
}

_PATH_FIELDS = {
    "parabola": {"amplitude", "period"},
    "circle": {"radius", "period", "center", "phase", "clockwise"},
    "line": {"start", "velocity"},
    "lemniscate": {"amplitude", "period", "center"},
    "waypoints": {"times", "points", "boundary"},
    "expression": {"x", "y", "parameters"},
}


def path_from_spec(spec: dict[str, Any], *, where: str = "path") -> ReferencePath:
    """Build a path from its scenario table, e.g. ``{"kind": "parabola", "amplitude": 0.1}``.

    Parameters
    ----------
    spec : dict
        ``kind`` (a key of :data:`PATH_KINDS`) and that path's fields; missing fields take the defaults.
    where : str
        The table's name in error messages (``"path"`` in a scenario file).

    Returns
    -------
    ReferencePath
        The path (:class:`Parabola`, :class:`Circle`, ...).

    Raises
    ------
    InputError
        Not a table, an unknown kind or field (with a "did you mean"), a missing required field, a bad value.
    """
    if not isinstance(spec, dict):
        raise InputError(f"{where} must be a table with a 'kind' key; got {spec!r}")
    kind = spec.get("kind")
    if kind not in PATH_KINDS:
        fix = validate.did_you_mean(kind, PATH_KINDS)
        raise InputError(f"{where}.kind must be one of {', '.join(PATH_KINDS)}; got {kind!r}{fix}")
    allowed = _PATH_FIELDS[kind]
    kwargs = {}
    for key, value in spec.items():
        if key == "kind":
            continue
        if key not in allowed:
            hint = validate.suggest(key, sorted(allowed))
            fix = f"; did you mean {hint!r}?" if hint else f"; allowed: {', '.join(sorted(allowed))}"
            raise InputError(f"{where}.{key} is not a field of a {kind} path{fix}")
        kwargs[key] = value
    if kind == "expression" and isinstance(kwargs.get("parameters"), dict):
        kwargs["parameters"] = tuple(kwargs["parameters"].items())
    if kind == "circle" and "clockwise" in kwargs and not isinstance(kwargs["clockwise"], bool):
        raise InputError(f"{where}.clockwise must be true or false; got {kwargs['clockwise']!r}")
    try:
        return PATH_KINDS[kind](**kwargs)
    except TypeError as exc:  # a missing required field
        raise InputError(f"{where}: {exc}".replace("__init__() ", "")) from None
