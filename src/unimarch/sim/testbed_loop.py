"""The sampled-data loop of a realistic testbed: camera, controller, RF link, robots.

Reached through ``simulate(..., method="sampled", testbed=Testbed(...))``. With every option of the
:class:`~unimarch.sim.testbed.Testbed` at zero the loop performs, operation for operation, the ideal
sampled-data loop of :mod:`unimarch.sim.sampled` and returns the same numbers.

One control period ``[t_k, t_k + T_s)``
---------------------------------------
1. **Perceive.** The newest camera frame whose capture time plus latency is ``<= t_k`` gives the pose
   ``[x, y, theta]`` (with noise); a dropped frame is skipped, so the controller keeps the last pose and
   its age ``t_k - t_capture``. With ``compensation = "predict"`` the pose is propagated to ``t_k`` with the
   controller's own commanded history (:func:`unimarch.model.unicycle.zoh_propagate`).
2. **Decide the mode.** Rule (16) (:func:`unimarch.model.switching.next_mode`) on the controller's ``xi``, plus
   the optional minimum dwell in eta4.
3. **Compute the law.** ``[u, w] = GroupController.control([x, y, xi, theta], mode, m, m', m'')`` -- the
   unchanged law code, eqs. (7)-(9) and (15) -- then the controller-side limits on ``u`` and ``xi``; the
   controller's integrator advances ``xi <- xi + u T_s``.
4. **Transmit.** The set-point ramp ``v(s) = xi_k + u s``, ``w`` goes to each robot; a lost packet leaves
   the robot on its last set-point (or stopped after the timeout).
5. **Realise.** The robot scales its set-point so neither wheel exceeds its limit (one factor for the
   period, from the larger of the two endpoint wheel speeds, which bound a linear ramp; the curvature is
   kept), then realises it -- exactly through :func:`~unimarch.model.unicycle.zoh_propagate` without lag, or
   through the first-order velocity loop (closed form for ``v``, ``w``, ``theta``; quadrature for ``x, y``).
   Camera frames falling in ``(t_k, t_k + T_s]`` are captured from the true pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import InputError
from ..model.controller import GroupController
from ..model.paths import ReferencePath
from ..model.switching import hold_min_dwell, initial_mode, next_mode
from ..model.unicycle import THETA, XI, ZOH_QUADRATURE_NODES, ZOH_QUADRATURE_WEIGHTS, X, Y, wheel_speeds, zoh_propagate
from .result import (
    METRIC_SUBSTEPS,
    MetricSamples,
    SimulationResult,
    SwitchEvent,
    check_bounded,
    switch_events,
    trapezoid_weights,
)
from .settings import step_count
from .testbed import Testbed, wheel_scale

__all__ = [
    "TestbedResult",
    "simulate_testbed",
    "testbed_metrics",
    "switch_counts",
    "Ramp",
    "Motion",
    "predict_pose",
    "sample_times",
]

_EPS = 1e-9  # seconds: tolerance of time comparisons (frame arrival, timeouts, dwell)
_POSE = [X, Y, THETA]


@dataclass(frozen=True, kw_only=True, eq=False)
class TestbedResult(SimulationResult):
    """A :class:`~unimarch.sim.result.SimulationResult` of a testbed run, with what the testbed did.

    ``states`` hold the robots' true pose and their **realised** speed ``v`` in the ``xi`` column;
    ``inputs`` the controller's ``[u, w]`` (after its limits). Extra fields, on the output grid ``(T, ...)``:

    * ``xi_command (T, n)`` -- the controller's integrator ``xi`` (compare with ``states[..., XI]``);
    * ``setpoint (T, n, 2)`` -- the ``[v, w]`` set-point the robot is following (after a lost packet, the
      held one), before wheel saturation;
    * ``realised (T, n, 2)`` -- the ``[v, w]`` the robot realises.

    and per control sample ``(K, ...)`` with times ``sample_t (K,)``:

    * ``saturated (K, n)`` -- the wheel limit scaled the set-point down; ``scale (K, n)`` the factor;
    * ``packet_lost (K, n)``; ``pose_age (K,)`` -- age of the pose the controller used;
    * ``measured (K, n, 3)`` -- the pose ``[x, y, theta]`` the controller used (after prediction);
    * ``frames_dropped`` -- number of camera frames lost.
    """

    __test__ = False  # not a pytest test class, despite the name

    xi_command: np.ndarray
    setpoint: np.ndarray
    realised: np.ndarray
    sample_t: np.ndarray
    saturated: np.ndarray
    scale: np.ndarray
    packet_lost: np.ndarray
    pose_age: np.ndarray
    measured: np.ndarray
    frames_dropped: int
    testbed: Testbed

    def wheel_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """Realised right and left wheel speeds ``(T, n)``, rad/s (needs ``testbed.robot``)."""
        if self.testbed.robot is None:
            raise InputError("wheel speeds need the robot's geometry; set robot.wheel_radius and robot.axle_length")
        return wheel_speeds(self.realised[..., 0], self.realised[..., 1], self.testbed.robot)


class _Camera:
    """Frames captured from the true pose, delivered after the latency; keeps the newest delivered one."""

    def __init__(self, testbed: Testbed, control_period: float, pose0: np.ndarray, rngs) -> None:
        self.meas = testbed.measurement
        self.period = 1.0 / self.meas.camera_rate if self.meas.camera_rate else control_period
        self.noise_rng, self.drop_rng = rngs
        self.sigma = self.meas.sigma
        self.noisy = bool(np.any(self.sigma > 0))
        self.pending: list[tuple[float, np.ndarray]] = []
        self.pose, self.t_pose = pose0.copy(), 0.0  # the initial pose is known at t = 0
        self.next_index = 0
        self.dropped = 0
        self.synchronous = self.meas.camera_rate is None

    def frame_times(self, t: float, period: float) -> np.ndarray:
        """Capture offsets ``tau`` in ``(0, period]`` of frames after ``t`` (``[0, 0]`` at the very start)."""
        if self.synchronous:
            return np.array([period])
        out = []
        while self.next_index * self.period <= t + period + _EPS:
            out.append(min(max(self.next_index * self.period - t, 0.0), period))
            self.next_index += 1
        return np.array(out)

    def capture(self, t_capture: float, pose: np.ndarray) -> None:
        noise = self.noise_rng.standard_normal(pose.shape) * self.sigma
        if self.meas.drop_probability > 0 and self.drop_rng.random() < self.meas.drop_probability:
            self.dropped += 1
            return
        self.pending.append((t_capture, pose + noise if self.noisy else pose.copy()))

    def start(self, pose0: np.ndarray) -> None:
        """The frame at ``t = 0`` (both the synchronous camera and ``j = 0`` of a free-running one)."""
        if not self.synchronous:
            self.next_index = 1
        self.capture(0.0, pose0)

    def read(self, t: float) -> tuple[np.ndarray, float]:
        """Newest pose delivered by ``t`` and its capture time."""
        while self.pending and self.pending[0][0] + self.meas.latency <= t + _EPS:
            self.t_pose, self.pose = self.pending.pop(0)
        return self.pose, self.t_pose


def predict_pose(pose: np.ndarray, t_from: float, t_to: float, history) -> np.ndarray:
    """Propagate ``pose`` from ``t_from`` to ``t_to`` with the controller's commanded ramps (the testbed's
    ``measurement.compensation = "predict"``; the live controller's bridge over a lost frame).

    Parameters
    ----------
    pose : (n, 3) array
        ``[x, y, theta]`` at ``t_from``.
    t_from, t_to : float
        Times in seconds (``t_to >= t_from``).
    history : iterable of (t_start, period, xi_start, inputs)
        The commanded periods, oldest first: over ``[t_start, t_start + period)`` the speed is
        ``xi_start + u (s - t_start)`` and the turn rate ``w``, ``inputs = [[u, w], ...]`` (``(n, 2)``).
        Time not covered by a period is not propagated.

    Returns
    -------
    (n, 3) array
        The pose at ``t_to`` (exact under the held ramps, :func:`~unimarch.model.unicycle.zoh_propagate`).
    """
    state = np.empty((pose.shape[0], 4))
    state[:, _POSE] = pose
    t = t_from
    for t0, period, xi0, inputs in history:
        t1 = t0 + period
        if t1 <= t + _EPS or t0 >= t_to - _EPS:
            continue
        a, b = max(t0, t), min(t1, t_to)
        state[:, XI] = xi0 + inputs[:, 0] * (a - t0)
        state = zoh_propagate(state, inputs, b - a)
        t = b
    return state[:, _POSE]


def _lag_propagate(
    y0: np.ndarray, v0: np.ndarray, a: np.ndarray, w_set: np.ndarray, tau: float, targets: np.ndarray
) -> np.ndarray:
    """Robots behind a first-order velocity loop, ``tau [v, w]' = [v0 + a s, w_set] - [v, w]``.

    ``y0`` is ``(n, 5)`` = ``[x, y, theta, v, w]`` at ``s = 0``; returns ``y`` at ``targets`` (``(K,)``,
    in ``[0, period]``), ``(K, n, 5)``. ``v``, ``w`` and ``theta`` are the closed-form solutions of the
    linear loop under the ramp set-point::

        v(s)     = v0 + a s - a tau + (v(0) - v0 + a tau) e^{-s/tau}
        w(s)     = w_set + (w(0) - w_set) e^{-s/tau}
        theta(s) = theta(0) + w_set s + (w(0) - w_set) tau (1 - e^{-s/tau})

    and ``x + i y`` is the integral of ``v e^{i theta}`` by composite 8-point Gauss-Legendre on pieces no
    longer than ``tau`` and than ``0.5 / max |w|`` (so the quadrature is exact to rounding).
    """
    x0, th0, vr0, wr0 = y0[:, 0] + 1j * y0[:, 1], y0[:, 2], y0[:, 3], y0[:, 4]
    cv, cw = vr0 - v0 + a * tau, wr0 - w_set

    def speeds(s):
        e = np.exp(-s / tau)
        return (v0 + a * s - a * tau + cv * e, w_set + cw * e, th0 + w_set * s + cw * tau * (1.0 - e))

    w_big = float(np.max(np.abs(np.concatenate([w_set, wr0])))) if w_set.size else 0.0
    h_max = min(tau, 0.5 / w_big) if w_big > 0 else tau
    out = np.empty((targets.size,) + y0.shape)
    for j, target in enumerate(np.asarray(targets, dtype=float)):
        pieces = step_count(target, h_max)
        edges = np.linspace(0.0, target, pieces + 1)
        half = 0.5 * np.diff(edges)
        nodes = (edges[:-1, None] + half[:, None] * (ZOH_QUADRATURE_NODES + 1.0)).ravel()  # (pieces * 8,)
        v, _, th = speeds(nodes[:, None])
        weights = (half[:, None] * ZOH_QUADRATURE_WEIGHTS).ravel()
        z = x0 + np.sum(weights[:, None] * v * np.exp(1j * th), axis=0)
        v_t, w_t, th_t = speeds(target)
        out[j] = np.stack([z.real, z.imag, th_t, v_t, w_t], axis=-1)
    return out


def _lag_to_state(y: np.ndarray) -> np.ndarray:
    """``[x, y, theta, v, w]`` -> ``[x, y, v, theta]``."""
    return np.stack([y[..., 0], y[..., 1], y[..., 3], y[..., 2]], axis=-1)


@dataclass(frozen=True)
class _Setup:
    """What a run holds fixed: the law, the path, the testbed, its camera and the grid of one period."""

    controller: GroupController
    path: ReferencePath
    testbed: Testbed
    camera: _Camera
    loss_rng: np.random.Generator
    frac: np.ndarray  # output sub-steps of a period, as shares of it
    qfrac: np.ndarray  # the metric samples, whatever output_dt
    plant: object = None  # None: the kinematic robots; else .propagate(ramp, period, taus, qtaus, frames)
    method: str = "sampled"  # the result's method label
    law: object = None  # None: controller.control; else .control(state, mode, row) at the sample row


@dataclass(kw_only=True)
class _LoopState:
    """What carries over from one control period to the next."""

    plant: np.ndarray  # true [x, y, v_realised, theta]
    w_real: np.ndarray  # realised w (state of the velocity loop when wheel_lag > 0)
    xi: np.ndarray  # the controller's integrator
    hold: np.ndarray  # each robot's last set-point end values [v, w]
    last_rx: np.ndarray  # time of each robot's last received packet
    mode: np.ndarray
    eta4_since: np.ndarray
    history: list  # (t_start, period, xi_start, inputs) of past periods, for the predictor
    switches: list[SwitchEvent]

    @classmethod
    def initial(cls, x0: np.ndarray, mode: np.ndarray) -> _LoopState:
        """The state at ``t = 0``: robots at ``x0``, set-points at rest, in ``mode``."""
        n = x0.shape[0]
        return cls(
            plant=x0.copy(),
            w_real=np.zeros(n),
            xi=x0[:, XI].copy(),
            hold=np.stack([x0[:, XI], np.zeros(n)], axis=-1),
            last_rx=np.zeros(n),
            mode=mode,
            eta4_since=np.zeros(n),
            history=[],
            switches=[],
        )


@dataclass(frozen=True)
class Ramp:
    """A set-point over one period: ``v(s) = v0 + a s``, ``w(s) = w`` (what a robot is sent, per robot)."""

    v0: np.ndarray
    a: np.ndarray
    w: np.ndarray

    def at(self, taus: np.ndarray) -> np.ndarray:
        """``[v, w]`` at the offsets ``taus``, ``(K, n, 2)``."""
        return np.stack([self.v0 + self.a * taus[:, None], np.broadcast_to(self.w, (taus.size, self.w.size))], axis=-1)


@dataclass(frozen=True)
class Motion:
    """The realised motion of one period at the output, metric and camera offsets and at its end.

    What a plant returns for one period (the kinematic ones here, the rigid bodies of
    :mod:`unimarch.sim.physics`); states are ``[x, y, v_realised, theta]``.
    """

    traj: np.ndarray  # (sub, n, 4) states at the output offsets
    qtraj: np.ndarray  # (METRIC_SUBSTEPS, n, 4) states at the metric offsets
    end: np.ndarray  # (n, 4) state at the period's end
    grab: np.ndarray | None  # (F, n, 4) states at the camera frames, if any
    real: np.ndarray  # (sub, n, 2) realised [v, w] at the output offsets
    w_real: np.ndarray  # (n,) realised w at the period's end


def _check_testbed_inputs(x0: np.ndarray, control_period: float, testbed: Testbed) -> None:
    """Refuse a non-Testbed, a bad control period, or robots starting faster than ``max_xi``."""
    if not isinstance(testbed, Testbed):
        raise InputError(f"testbed must be a unimarch.sim.testbed.Testbed; got {type(testbed).__name__}")
    if not (math.isfinite(control_period) and control_period > 0):
        raise InputError(f"simulation.control_period must be > 0 (seconds); got {control_period!r}")
    lim = testbed.limits
    if lim.max_xi is not None and np.any(np.abs(x0[:, XI]) > lim.max_xi):
        raise InputError(
            f"robot.max_xi = {lim.max_xi} is below an initial |xi| = "
            f"{np.max(np.abs(x0[:, XI]))}; raise robot.max_xi or start the robots slower"
        )


def _perceive(setup: _Setup, history: list, t: float) -> tuple[np.ndarray, float]:
    """Step 1: the pose the controller uses at ``t`` and its capture time (``history`` is pruned)."""
    pose, t_pose = setup.camera.read(t)
    while history and history[0][0] + history[0][1] <= t_pose + _EPS:
        history.pop(0)  # periods before the newest pose are no longer needed by the predictor
    if setup.testbed.measurement.compensation == "predict" and t_pose < t - _EPS:
        pose = predict_pose(pose, t_pose, t, history)
    return pose, t_pose


def _decide_mode(setup: _Setup, st: _LoopState, t: float) -> np.ndarray:
    """Step 2: rule (16) and the minimum dwell; records the switches and eta4 entry times in ``st``."""
    mode = st.mode
    new = next_mode(mode, st.xi, setup.controller.commutation) if t > 0 else mode
    new = hold_min_dwell(mode, new, t, st.eta4_since, setup.testbed.min_dwell)
    st.switches.extend(switch_events(t, mode, new))
    return new


def _sample(setup: _Setup, st: _LoopState, t: float, row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Steps 1-3 at ``t`` (sample ``row``): the new mode, the law's ``[u, w]`` (before limits), the pose used and
    its age."""
    pose, t_pose = _perceive(setup, st.history, t)
    mode = _decide_mode(setup, st, t)
    state = np.empty((st.xi.size, 4))
    state[:, _POSE] = pose
    state[:, XI] = st.xi
    if setup.law is not None:
        return mode, setup.law.control(state, mode, row), pose, t - t_pose
    m, dm, ddm = setup.path.evaluate(t)
    inputs, _ = setup.controller.control(state, mode, m, dm, ddm)
    return mode, inputs, pose, t - t_pose


def _radio_link(setup: _Setup, st: _LoopState, inputs: np.ndarray, t: float) -> tuple[Ramp, np.ndarray, np.ndarray]:
    """Step 4: the ramp each robot follows, which packets were lost, and the new last-receive times.

    A robot whose packet is lost holds its last set-point, or stops once ``stop_timeout`` has passed.
    """
    cmd = setup.testbed.command
    ramp = Ramp(st.xi.copy(), inputs[:, 0].copy(), inputs[:, 1].copy())
    n = st.xi.size
    lost = np.zeros(n, dtype=bool)
    last_rx = st.last_rx
    if cmd.loss_probability > 0:
        lost = setup.loss_rng.random(n) < cmd.loss_probability
        stop = lost & (cmd.on_loss == "stop") & (t - last_rx >= cmd.stop_timeout - _EPS)
        ramp = Ramp(
            np.where(lost, np.where(stop, 0.0, st.hold[:, 0]), ramp.v0),
            np.where(lost, 0.0, ramp.a),
            np.where(lost, np.where(stop, 0.0, st.hold[:, 1]), ramp.w),
        )
        last_rx = np.where(lost, last_rx, t)
    return ramp, lost, last_rx


def _wheel_saturation(setup: _Setup, ramp: Ramp, period: float) -> tuple[np.ndarray, np.ndarray, Ramp]:
    """Step 5a: one curvature-preserving factor per robot for the period; returns it, ``< 1`` and the ramp driven.

    The larger of the two endpoint wheel speeds bounds a linear ramp, so the endpoints decide the factor.
    """
    lim = setup.testbed.limits
    scale = np.ones(ramp.v0.size)
    if lim.max_wheel_speed is not None:
        robot = setup.testbed.robot
        scale = np.minimum(
            wheel_scale(ramp.v0, ramp.w, robot, lim.max_wheel_speed),
            wheel_scale(ramp.v0 + ramp.a * period, ramp.w, robot, lim.max_wheel_speed),
        )
    saturated = scale < 1.0
    driven = ramp if not np.any(saturated) else Ramp(scale * ramp.v0, scale * ramp.a, scale * ramp.w)
    return scale, saturated, driven


def _propagate_exact(
    plant: np.ndarray, ramp: Ramp, period: float, taus: np.ndarray, qtaus: np.ndarray, frames: np.ndarray
) -> Motion:
    """Step 5b without wheel lag: the robots realise the ramp exactly (:func:`zoh_propagate`)."""
    s4 = plant.copy()
    s4[:, XI] = ramp.v0
    drive = np.stack([ramp.a, ramp.w], axis=-1)
    traj = zoh_propagate(s4[None], drive[None], taus[:, None])
    qtraj = zoh_propagate(s4[None], drive[None], qtaus[:, None])
    end = zoh_propagate(s4, drive, period)
    grab = None
    if frames.size:  # a frame at the period's end is the end state itself
        grab = zoh_propagate(s4[None], drive[None], frames[:, None])
        grab[frames >= period - _EPS] = end
    return Motion(traj=traj, qtraj=qtraj, end=end, grab=grab, real=ramp.at(taus), w_real=ramp.w.copy())


def _propagate_lagged(
    plant: np.ndarray,
    w_real: np.ndarray,
    ramp: Ramp,
    lag: float,
    period: float,
    taus: np.ndarray,
    qtaus: np.ndarray,
    frames: np.ndarray,
) -> Motion:
    """Step 5b with wheel lag: the robots follow the ramp through their velocity loop (:func:`_lag_propagate`)."""
    y0 = np.column_stack([plant[:, _POSE], plant[:, XI], w_real])
    targets = np.unique(np.concatenate([taus, qtaus, frames, [period]]))
    ys = _lag_propagate(y0, ramp.v0, ramp.a, ramp.w, lag, targets)
    at_taus, at_end = ys[np.searchsorted(targets, taus)], ys[np.searchsorted(targets, period)]
    grab = _lag_to_state(ys[np.searchsorted(targets, frames)]) if frames.size else None
    return Motion(
        traj=_lag_to_state(at_taus),
        qtraj=_lag_to_state(ys[np.searchsorted(targets, qtaus)]),
        end=_lag_to_state(at_end),
        grab=grab,
        real=at_taus[..., 3:5],
        w_real=at_end[:, 4].copy(),
    )


class _Recorder:
    """Collects the outputs (per sub-step), the metric samples and the per-period records of a run."""

    def __init__(self) -> None:
        self.rec = {k: [] for k in ("t", "s", "u", "m", "xi", "sp", "re")}
        self.met = {k: [] for k in ("t", "s", "u")}
        self.smp = {k: [] for k in ("t", "sat", "scale", "lost", "age", "meas")}

    def period(
        self,
        t: float,
        taus: np.ndarray,
        qtaus: np.ndarray,
        *,
        inputs: np.ndarray,
        mode: np.ndarray,
        xi: np.ndarray,
        setpoint: Ramp,
        motion: Motion,
        saturated: np.ndarray,
        scale: np.ndarray,
        lost: np.ndarray,
        age: float,
        pose: np.ndarray,
    ) -> None:
        """Record one period starting at ``t`` (``xi`` the controller's integrator at ``t``)."""
        rec, met, smp = self.rec, self.met, self.smp
        sub = taus.size
        rec["t"].extend(t + taus), rec["s"].extend(motion.traj), rec["u"].extend([inputs] * sub)
        rec["m"].extend([mode] * sub), rec["xi"].extend(xi + inputs[:, 0] * taus[:, None])
        rec["sp"].extend(setpoint.at(taus))
        rec["re"].extend(motion.real)
        met["t"].extend(t + qtaus), met["s"].extend(motion.qtraj), met["u"].extend([inputs] * METRIC_SUBSTEPS)
        smp["t"].append(t), smp["sat"].append(saturated), smp["scale"].append(scale), smp["lost"].append(lost)
        smp["age"].append(age), smp["meas"].append(pose)

    def final(self, t: float, st: _LoopState, inputs: np.ndarray, mode: np.ndarray) -> None:
        """Record the last output sample, at ``t_final``."""
        rec, met = self.rec, self.met
        rec["t"].append(t), rec["s"].append(st.plant), rec["u"].append(inputs), rec["m"].append(mode)
        rec["xi"].append(st.xi), rec["sp"].append(st.hold)
        rec["re"].append(np.column_stack([st.plant[:, XI], st.w_real]))
        met["t"].append(t), met["s"].append(st.plant), met["u"].append(inputs)

    def result(self, setup: _Setup, init_modes: np.ndarray, switches: list[SwitchEvent]) -> TestbedResult:
        """The :class:`TestbedResult` of what was recorded."""
        rec, met, smp = self.rec, self.met, self.smp
        controller, path = setup.controller, setup.path
        qt = np.array(met["t"])
        samples = MetricSamples.of(
            controller.formation,
            qt,
            trapezoid_weights(qt),
            np.array(met["s"]),
            np.array(met["u"]),
            path.evaluate(qt)[0],
        )
        base = SimulationResult.assemble(
            controller,
            path,
            np.array(rec["t"]),
            np.array(rec["s"]),
            np.array(rec["u"]),
            np.array(rec["m"]),
            init_modes,
            switches,
            setup.method,
            samples=samples,
        )
        return TestbedResult(
            **{f.name: getattr(base, f.name) for f in fields(SimulationResult) if f.name != "realised"},
            xi_command=np.array(rec["xi"]),
            setpoint=np.array(rec["sp"]),
            realised=np.array(rec["re"]),
            sample_t=np.array(smp["t"]),
            saturated=np.array(smp["sat"]),
            scale=np.array(smp["scale"]),
            packet_lost=np.array(smp["lost"]),
            pose_age=np.array(smp["age"]),
            measured=np.array(smp["meas"]),
            frames_dropped=setup.camera.dropped,
            testbed=setup.testbed,
        )


def _control_period(setup: _Setup, st: _LoopState, rec: _Recorder, t: float, period: float, row: int) -> None:
    """One control period ``[t, t + period)`` (sample ``row``), steps 1-5 of the module docstring; advances ``st``."""
    mode, inputs, pose_used, age = _sample(setup, st, t, row)
    st.mode = mode
    inputs[:, 0] = setup.testbed.limits.clip_acceleration(inputs[:, 0], st.xi, period)
    st.history.append((t, period, st.xi.copy(), inputs.copy()))
    ramp, lost, st.last_rx = _radio_link(setup, st, inputs, t)
    st.hold = np.stack([ramp.v0 + ramp.a * period, ramp.w], axis=-1)
    scale, saturated, driven = _wheel_saturation(setup, ramp, period)
    taus = setup.frac * period
    qtaus = setup.qfrac * period
    frames = setup.camera.frame_times(t, period)
    lag = setup.testbed.command.wheel_lag
    if setup.plant is not None:
        motion = setup.plant.propagate(driven, period, taus, qtaus, frames)
    elif lag == 0.0:
        motion = _propagate_exact(st.plant, driven, period, taus, qtaus, frames)
    else:
        motion = _propagate_lagged(st.plant, st.w_real, driven, lag, period, taus, qtaus, frames)
    if motion.grab is not None:
        for tau, g in zip(frames, motion.grab, strict=True):
            setup.camera.capture(t + tau, g[:, _POSE])
    rec.period(
        t,
        taus,
        qtaus,
        inputs=inputs,
        mode=mode,
        xi=st.xi,
        setpoint=ramp,
        motion=motion,
        saturated=saturated,
        scale=scale,
        lost=lost,
        age=age,
        pose=pose_used,
    )
    st.plant, st.w_real = motion.end, motion.w_real
    st.xi = st.xi + inputs[:, 0] * period  # the controller's integrator, xi' = u (eq. 3)
    check_bounded(t + period, st.plant)
    check_bounded(t + period, np.column_stack([st.plant, st.xi]))


def simulate_testbed(
    controller: GroupController,
    path: ReferencePath,
    x0: np.ndarray,
    t_final: float,
    *,
    control_period: float,
    output_dt: float,
    testbed: Testbed,
    plant=None,
    method: str = "sampled",
    law=None,
) -> TestbedResult:
    """Simulate the closed loop on a testbed; see the module docstring for one period's steps.

    Parameters
    ----------
    controller, path, x0, t_final :
        As for :func:`unimarch.sim.simulate.simulate` (``x0`` already checked, ``(n, 4)``).
    control_period : float
        ``T_s``, seconds.
    output_dt : float
        Outputs every sub-step of a period no longer than ``output_dt`` (as ``method="sampled"``).
    testbed : Testbed
        Measurement, command path, robot limits, minimum dwell and seed.
    plant : object, optional
        Who realises the set-points: None, the kinematic robots of this module (exact, or behind
        ``command.wheel_lag``); else an object whose ``propagate(ramp, period, taus, qtaus, frames)``
        returns the period's :class:`Motion` (the rigid bodies of :mod:`unimarch.sim.physics.plant`).
    method : str
        The result's ``method`` label.
    law : callable, optional
        None: the law is ``controller.control`` (the numpy reference). Else a function of the sample times
        (:func:`sample_times`) returning an object whose ``control(state, mode, row)`` gives the ``[u, w]``
        at ``times[row]`` (:class:`unimarch.sim.compiled_law.CompiledLaw`).

    Returns
    -------
    TestbedResult
    """
    _check_testbed_inputs(x0, control_period, testbed)
    noise_rng, drop_rng, loss_rng = testbed.generators()
    camera = _Camera(testbed, control_period, x0[:, _POSE], (noise_rng, drop_rng))
    periods = step_count(t_final, control_period)
    sub = step_count(control_period, output_dt)
    setup = _Setup(
        controller,
        path,
        testbed,
        camera,
        loss_rng,
        frac=np.arange(sub) / sub,
        qfrac=np.arange(METRIC_SUBSTEPS) / METRIC_SUBSTEPS,
        plant=plant,
        method=method,
        law=None if law is None else law(sample_times(t_final, control_period)),
    )
    st = _LoopState.initial(x0, initial_mode(x0[:, XI], controller.commutation))
    init_modes = st.mode.copy()
    rec = _Recorder()
    camera.start(x0[:, _POSE])
    for k in range(periods):
        t = k * control_period
        _control_period(setup, st, rec, t, min(control_period, t_final - t), k)
    mode_f, inputs, _, _ = _sample(setup, st, t_final, periods)  # the input the controller would apply at t_final
    rec.final(t_final, st, inputs, mode_f)
    return rec.result(setup, init_modes, st.switches)


def sample_times(t_final: float, control_period: float) -> np.ndarray:
    """The loop's sample times: ``k T_s`` for each period ``k`` and ``t_final`` last (seconds).

    Parameters
    ----------
    t_final : float
        The run's length, s.
    control_period : float
        ``T_s``, s.

    Returns
    -------
    (K + 1,) ndarray
        The ``K`` period starts and ``t_final``.
    """
    periods = step_count(t_final, control_period)
    return np.append(np.arange(periods) * control_period, t_final)


# ---------------------------------------------------------------------------------------------- metrics
def switch_counts(result: SimulationResult) -> list[int]:
    """Mode switches per robot (both directions), in array order; a measure of chattering."""
    return result.switch_counts()


def testbed_metrics(result: TestbedResult, ideal: SimulationResult | None = None) -> dict:
    """Figures of merit of a testbed run, as plain JSON-ready values (per robot in array order R1..Rn).

    * ``saturated_samples`` / ``saturated_share`` -- control periods in which the wheel limit scaled the
      set-point down, per robot, and their share of all robot-periods (``saturated_share_all``);
    * ``mode_switches`` -- per robot (chattering), ``mode_switches_total``;
    * ``J_integral``, ``final_formation_error`` and, given the ``ideal`` run of the same scenario, their
      ideal values, the ratio ``J_ratio = J / J_ideal`` and ``max_deviation_from_ideal`` (largest
      distance between a robot's realistic and ideal positions, when both share the output grid);
    * ``peak_wheel_speed_right`` / ``_left`` -- realised, rad/s, and ``peak_setpoint_wheel_speed`` (the
      largest the controller asked for, before saturation), when the robot's geometry is known;
    * ``max_xi_mismatch`` -- ``max |xi_controller - v_realised|`` per robot, m/s;
    * ``packets_lost``, ``frames_dropped``, ``max_pose_age``, ``mean_pose_age``.
    """
    from .metrics import J_integral, total_error

    total = total_error(result)
    out = {
        "saturated_samples": result.saturated.sum(axis=0).tolist(),
        "saturated_share": result.saturated.mean(axis=0).tolist(),
        "saturated_share_all": float(result.saturated.mean()),
        "mode_switches": switch_counts(result),
        "mode_switches_total": len(result.switches),
        "J_integral": J_integral(result),
        "final_formation_error": float(total[-1]),
        "max_xi_mismatch": np.max(np.abs(result.xi_command - result.states[..., XI]), axis=0).tolist(),
        "packets_lost": result.packet_lost.sum(axis=0).tolist(),
        "frames_dropped": int(result.frames_dropped),
        "max_pose_age": float(np.max(result.pose_age)),
        "mean_pose_age": float(np.mean(result.pose_age)),
    }
    robot = result.testbed.robot
    if robot is not None:
        right, left = result.wheel_speeds()
        out["peak_wheel_speed_right"] = np.max(np.abs(right), axis=0).tolist()
        out["peak_wheel_speed_left"] = np.max(np.abs(left), axis=0).tolist()
        sr, sl = wheel_speeds(result.setpoint[..., 0], result.setpoint[..., 1], robot)
        out["peak_setpoint_wheel_speed"] = np.max(np.maximum(np.abs(sr), np.abs(sl)), axis=0).tolist()
        if result.testbed.limits.max_wheel_speed is not None:
            out["max_wheel_speed"] = result.testbed.limits.max_wheel_speed
    if ideal is not None:
        j_ideal = J_integral(ideal)
        out["J_integral_ideal"] = j_ideal
        out["J_ratio"] = out["J_integral"] / j_ideal if j_ideal > 0 else None
        out["final_formation_error_ideal"] = float(total_error(ideal)[-1])
        out["mode_switches_ideal"] = switch_counts(ideal)
        if ideal.t.shape == result.t.shape and np.allclose(ideal.t, result.t, rtol=0, atol=1e-12):
            dev = np.linalg.norm(result.states[..., :2] - ideal.states[..., :2], axis=-1)
            out["max_deviation_from_ideal"] = float(np.max(dev))
    return out
