"""Figures of merit of a run: the performance index J (Sec. 4.2) and friends.

The index J
-----------
Sec. 4.2 prints ``J = (1/t_f) int_0^t_f sqrt(e_1^2 + e_2^2 + e_3^2) dt`` with ``e_i = ||z_i - z_i*||``
(the leader's e_n is its tracking error). Both readings are reported:

* ``J_normalized`` -- exactly as printed, with the factor ``1/t_f`` (a time-averaged error, metres);
* ``J_integral`` -- the same integral without ``1/t_f`` (metre-seconds).

The paper's printed values (0.1627, 0.1616, 0.1456 for t_f = 20 s) are about ``t_f = 20`` times larger
than ``J_normalized`` computed from the printed set-up and consistent with the bare integral, so the
reproduction compares them with ``J_integral``.

Where the numbers come from
---------------------------
J, the peaks, the maximum error and the settling time come from the points the method itself evaluated
(:class:`~unimarch.sim.result.MetricSamples`: every RK4 step, 10 points per control period of the
sampled-data loop, Gauss-Legendre nodes of every step of the adaptive solver), never from the output grid
the user chose to save, so ``simulation.output_dt`` changes what is written, not the metrics. J is the
method's quadrature of the integrand (trapezoid, or Gauss-Legendre per solver step). A result without
samples (read from an older ``result.npz``) falls back to its output grid.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..model.formation import paper_number
from ..model.switching import Mode, wrap_angle
from ..model.unicycle import DifferentialDrive, wheel_speeds
from .result import SimulationResult

__all__ = [
    "error_norms",
    "total_error",
    "J_integral",
    "J_normalized",
    "orientation_differences",
    "orientation_spread",
    "settling_time",
    "compute_metrics",
    "METRIC_DESCRIPTIONS",
    "proximity",
    "realised_motion",
    "wheel_speed_peaks",
]

#: The metrics vocabulary: every key :func:`compute_metrics` returns (and the compiled engine's
#: :meth:`unimarch.sim.batch.BatchResult.metrics`, the sweep's columns reduce them), what it means for people.
METRIC_DESCRIPTIONS = {
    "law": "marching law (eta1, eta2, eta3 of Sec. 3)",
    "method": "simulation method",
    "t_final": "final time t_f (s)",
    "robots": "robots, in the paper's numbering",
    "leader": "the leader (tracks the path m(t))",
    "J_integral": "J without 1/t_f: integral of sqrt(sum_i e_i^2) dt (m s); compared with the paper's J",
    "J_normalized": "J as printed in Sec. 4.2, with 1/t_f (m)",
    "final_formation_error": "sqrt(sum_i e_i^2) at t_f (m)",
    "final_errors": "||e_i|| at t_f per robot (m)",
    "max_formation_error": "largest sqrt(sum_i e_i^2) over the run (m)",
    "settling_time_2pct": "time after which sqrt(sum_i e_i^2) stays below 2 % of its peak (s)",
    "time_in_eta4": "time spent in eta4 per robot (s)",
    "starts_in_eta4": "robot starts in eta4 (|xi| below the threshold delta)",
    "mode_switches": "number of switches between the marching law and eta4, per robot",
    "final_orientation_spread": "largest |theta_i - theta_j| at t_f (rad)",
    "peak_abs_u": "peak |u| per robot (m/s^2)",
    "peak_abs_w": "peak commanded |w| per robot (rad/s)",
    "peak_abs_xi": "peak |xi| (linear speed) per robot (m/s)",
    "peak_abs_v_realised": "peak realised |v| per robot where the wheel limit scaled it (m/s)",
    "peak_abs_w_realised": "peak realised |w| per robot where the wheel limit scaled it (rad/s)",
    "peak_wheel_speed_right": "peak realised right-wheel speed per robot (rad/s)",
    "peak_wheel_speed_left": "peak realised left-wheel speed per robot (rad/s)",
    "peak_commanded_wheel_speed": "peak wheel speed the commanded (xi, w) would need, per robot (rad/s)",
    "proximity": "closest approach of two robots (m, pair, time) and, with a robot radius, the contacts: time "
    "closer than 2 radius (s) and the first contact (see the Proximity section)",
}


def error_norms(result: SimulationResult) -> np.ndarray:
    """``e_i(t) = ||z_i - z_i*||`` for every robot, ``(T, n)``."""
    return np.linalg.norm(result.errors, axis=-1)


def total_error(result: SimulationResult) -> np.ndarray:
    """``sqrt(sum_i e_i^2)``, the integrand of J, ``(T,)``."""
    return np.sqrt(np.sum(error_norms(result) ** 2, axis=-1))


def J_integral(result: SimulationResult) -> float:
    """J of Sec. 4.2 without the printed ``1/t_f``: ``int_0^t_f sqrt(sum_i e_i^2) dt``, from the method's own points.

    The paper's printed J values (0.1627, 0.1616, 0.1456) are consistent with this reading (module docstring).

    Parameters
    ----------
    result : SimulationResult
        A run; its :class:`~unimarch.sim.result.MetricSamples` if it has them, else its output grid
        (trapezoid rule).

    Returns
    -------
    float
        The integral (m s), with ``e_i = ||z_i - z*_i||`` of eq. (6) over all robots, the leader included.
    """
    if result.samples is not None:
        return result.samples.J_integral
    return float(np.trapezoid(total_error(result), result.t))


def _sampled(result: SimulationResult):
    """``(t, total_error, xi, u, w)`` at the method's own points (or the output grid without samples)."""
    s = result.samples
    if s is not None:
        return s.t, s.total_error, s.xi, s.u, s.w
    return (result.t, total_error(result), result.states[..., 2], result.inputs[..., 0], result.inputs[..., 1])


def realised_motion(result: SimulationResult) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``(v, w)`` the robots realised, each ``(K, n)``, where a wheel limit made them differ from the
    commanded ``(xi, w)``; None when nothing limits the wheels (realised = commanded).

    At the method's own points for a wheel-limited ``rk4`` or ``continuous`` run (its samples' ``scale``),
    on the output grid for a testbed run (its ``realised``, which holds every sub-step of a period).

    Parameters
    ----------
    result : SimulationResult
        A run.

    Returns
    -------
    (ndarray, ndarray) or None
    """
    s = result.samples
    if s is not None and s.scale is not None:
        return s.scale * s.xi, s.scale * s.w
    if result.realised is not None:
        return result.realised[..., 0], result.realised[..., 1]
    return None


def wheel_speed_peaks(result: SimulationResult, robot: DifferentialDrive) -> tuple[np.ndarray, np.ndarray]:
    """The peak realised wheel speeds ``(right, left)`` per robot (rad/s): what ``metrics.json`` reports
    and the wheel figures show.

    Parameters
    ----------
    result : SimulationResult
        A run.
    robot : DifferentialDrive
        Wheel radius and axle length.

    Returns
    -------
    (ndarray, ndarray)
        Each of shape ``(n,)``.
    """
    real = realised_motion(result)
    if real is None:
        _t, _e, v, _u, w = _sampled(result)
    else:
        v, w = real
    right, left = wheel_speeds(v, w, robot)
    return np.max(np.abs(right), axis=0), np.max(np.abs(left), axis=0)


def J_normalized(result: SimulationResult) -> float:
    """J exactly as printed in Sec. 4.2: ``(1/t_f) int_0^t_f sqrt(sum_i e_i^2) dt``.

    Parameters
    ----------
    result : SimulationResult
        A run.

    Returns
    -------
    float
        :func:`J_integral` divided by the run's duration (m): a time-averaged error.
    """
    return J_integral(result) / (result.t[-1] - result.t[0])


def orientation_differences(result: SimulationResult) -> dict[tuple[int, int], np.ndarray]:
    """``theta_i - theta_j`` wrapped to (-pi, pi] for each pair ``i < j`` (array indices), ``(T,)`` each.

    ``n (n - 1) / 2`` arrays over the whole output grid (4 GB for 300 robots and 10^4 points): for the
    largest difference at one instant use :func:`orientation_spread`, which needs ``O(n)`` memory."""
    th = result.states[..., 3]
    return {(i, j): wrap_angle(th[:, i] - th[:, j]) for i, j in itertools.combinations(range(result.n), 2)}


def orientation_spread(theta) -> float:
    """The largest wrapped ``|theta_i - theta_j|`` over all pairs of robots at one instant (Theorem 1's
    consensus of headings), in ``O(n log n)`` time and ``O(n)`` memory.

    On the circle the robot farthest from robot ``i`` is the one nearest to ``i``'s antipode
    ``theta_i + pi``, and among the sorted angles that is one of the two neighbours of where the antipode
    falls; so only ``2 n`` candidate pairs are wrapped (with :func:`~unimarch.model.switching.wrap_angle`,
    as every pair would be).

    Parameters
    ----------
    theta : array_like, shape (n,)
        Headings (rad), any range.

    Returns
    -------
    float
        ``max_{i<j} |wrap(theta_i - theta_j)|`` in ``[0, pi]`` (rad); 0 for fewer than two robots.
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    n = theta.size
    if n < 2:
        return 0.0
    if not np.all(np.isfinite(theta)):
        return float("nan")
    circle = np.sort(np.mod(theta, 2.0 * np.pi))  # positions on [0, 2 pi), sorted
    order = np.argsort(np.mod(theta, 2.0 * np.pi), kind="stable")
    at = np.searchsorted(circle, np.mod(circle + np.pi, 2.0 * np.pi))
    best = 0.0
    for shift in (-1, 0):  # the sorted neighbours of each antipode, circularly
        j = order[(at + shift) % n]
        best = max(best, float(np.max(np.abs(wrap_angle(theta[order] - theta[j])))))
    return best


def settling_time(signal: np.ndarray, t: np.ndarray, *, fraction: float = 0.02) -> float | None:
    """First time after which ``signal`` stays within ``fraction`` of its peak; ``None`` if it never does."""
    signal = np.asarray(signal, dtype=float)
    peak = float(np.max(signal))
    if peak == 0.0:
        return float(t[0])
    outside = np.flatnonzero(signal > fraction * peak)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last == signal.size - 1:
        return None
    return float(t[last + 1])


def proximity(result: SimulationResult, radius: float | None = None) -> dict:
    """The closest approach of two robots over the run (distance, pair, time) and, given the robots' body
    ``radius``, the contacts: time closer than ``2 radius`` and the first contact (see
    :mod:`unimarch.sim.proximity`), from the method's own points."""
    from .proximity import closest_pairs, proximity_summary
    from .result import trapezoid_weights

    s = result.samples
    if s is not None and s.min_distance is not None:  # the time each sample stands for: half its gaps
        return proximity_summary(s.t, trapezoid_weights(s.t), s.min_distance, s.closest, radius)
    distance, pair = closest_pairs(result.states[..., :2])
    return proximity_summary(result.t, trapezoid_weights(result.t), distance, pair, radius)


def compute_metrics(result: SimulationResult, robot: DifferentialDrive | None = None) -> dict:
    """All metrics of a run as plain JSON-ready values (robots listed in the paper's order R1..Rn).

    Parameters
    ----------
    result : SimulationResult
        A run (peaks, J, maximum error and settling time from its metric samples when it has them).
    robot : DifferentialDrive, optional
        The robots' geometry: adds the peak wheel speeds and, with its ``radius``, the contacts.

    Returns
    -------
    dict
        ``law``, ``method``, ``t_final``, ``robots``, ``leader``; ``J_integral`` (m s) and ``J_normalized``
        (m) of Sec. 4.2; ``final_formation_error``, ``max_formation_error`` (m), ``final_errors`` (m, per
        robot, eq. 6); ``settling_time_2pct`` (s, or None); ``time_in_eta4`` (s), ``starts_in_eta4``,
        ``mode_switches`` per robot (rule 16); ``final_orientation_spread`` (rad, the largest wrapped
        ``|theta_i - theta_j|`` at the end, Theorem 1); ``peak_abs_u``, ``peak_abs_w``, ``peak_abs_xi`` per
        robot, as commanded (``xi`` is the controller's integrator); where a wheel limit acted
        (:func:`realised_motion`) also ``peak_abs_v_realised`` and ``peak_abs_w_realised``;
        ``proximity`` (:func:`proximity`); with ``robot``, ``peak_wheel_speed_right`` and
        ``peak_wheel_speed_left`` (rad/s, realised), and where a limit acted ``peak_commanded_wheel_speed``
        (the larger wheel of the commanded ``(xi, w)``).
    """
    final_norms = np.linalg.norm(result.errors[-1], axis=-1)  # the last instant only: O(n) memory
    t_s, total_s, xi_s, u_s, w_s = _sampled(result)
    metrics = {
        "law": result.law,
        "method": result.method,
        "t_final": result.t_final,
        "robots": [f"R{paper_number(k)}" for k in range(result.n)],
        "leader": f"R{paper_number(result.formation.leader)}",
        "J_integral": J_integral(result),
        "J_normalized": J_normalized(result),
        "final_formation_error": float(np.sqrt(np.sum(final_norms**2))),
        "final_errors": final_norms.tolist(),
        "max_formation_error": float(np.max(total_s)),
        "settling_time_2pct": settling_time(total_s, t_s),
        "time_in_eta4": result.time_in_mode(Mode.ETA4).tolist(),
        "starts_in_eta4": (result.initial_modes == Mode.ETA4).tolist(),
        "mode_switches": result.switch_counts(),
        "final_orientation_spread": orientation_spread(result.states[-1, :, 3]),
        "peak_abs_u": np.max(np.abs(u_s), axis=0).tolist(),
        "peak_abs_w": np.max(np.abs(w_s), axis=0).tolist(),
        "peak_abs_xi": np.max(np.abs(xi_s), axis=0).tolist(),
    }
    real = realised_motion(result)
    if real is not None:
        metrics["peak_abs_v_realised"] = np.max(np.abs(real[0]), axis=0).tolist()
        metrics["peak_abs_w_realised"] = np.max(np.abs(real[1]), axis=0).tolist()
    metrics["proximity"] = proximity(result, None if robot is None else robot.radius)
    if robot is not None:
        right, left = wheel_speed_peaks(result, robot)
        metrics["peak_wheel_speed_right"] = right.tolist()
        metrics["peak_wheel_speed_left"] = left.tolist()
        if real is not None:  # a testbed's commanded set-point is its own record (its xi column is realised)
            setpoint = getattr(result, "setpoint", None)
            cv, cw = (xi_s, w_s) if setpoint is None else (setpoint[..., 0], setpoint[..., 1])
            cr, cl = wheel_speeds(cv, cw, robot)
            metrics["peak_commanded_wheel_speed"] = np.max(np.maximum(np.abs(cr), np.abs(cl)), axis=0).tolist()
    return metrics
