"""The MuJoCo plant: ``n`` rigid-body robots whose wheel servos follow the controller's set-points.

:class:`PhysicsPlant` owns a compiled MuJoCo model (:func:`.mjcf.robot_mjcf`) and its data. Each physics
step it turns the set-point ramp ``v(s) = v0 + a s``, ``w`` into wheel speeds (the inverse kinematics of
the differential drive), runs each wheel's PI velocity loop (the robot's built-in controller, torque
clipped to the motor's limit, integration stopped while clipped) and steps MuJoCo. It reads the pose at
the wheel-axis midpoint, the realised ``v`` and ``w``, and keeps what only physics shows: wheel slip,
motor torque, time at the torque limit and the chassis-chassis contacts of MuJoCo's contact list.

``propagate`` has the signature of the testbed loop's plant (:func:`unimarch.sim.testbed_loop.simulate_testbed`):
the loop's camera, radio link and recorder stay the testbed's own. States between physics steps (a camera
frame, an output point that falls inside a step) are linear interpolations of the two neighbouring steps.
MuJoCo is imported when a plant is built, nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...extras import require
from ..testbed_loop import Motion, Ramp
from .mjcf import QPOS_PER_ROBOT, body_name, chassis_geom, joint_names, robot_mjcf
from .robot import PhysicalRobot

__all__ = ["PhysicsPlant", "PhysicsRecord", "SLIP_THRESHOLD", "TORQUE_LIMIT_SHARE", "SKID_CREEP"]

#: A wheel slips when its surface speed and its ground speed differ by more than this (m/s).
SLIP_THRESHOLD = 0.005
#: Below this skid speed (m/s) its drag grows linearly from zero (Coulomb friction made continuous).
SKID_CREEP = 1e-3
#: A motor is at its limit when its commanded torque reaches this share of ``max_torque``.
TORQUE_LIMIT_SHARE = 1.0 - 1e-9


@dataclass
class PhysicsRecord:
    """What the plant saw, per physics step summed or maxed per robot, and the contact log.

    Attributes
    ----------
    step : float
        The physics step (s).
    peak_torque : ndarray (n,)
        Largest ``|torque|`` of either motor, N m.
    time_at_limit : ndarray (n,)
        Time either motor was at its torque limit, s.
    peak_slip : ndarray (n,)
        Largest ``|r omega - v_ground|`` of either wheel along its rolling direction, m/s.
    time_slipping : ndarray (n,)
        Time either wheel slipped by more than :data:`SLIP_THRESHOLD`, s.
    peak_skid : ndarray (n,)
        Largest sideways speed of the wheel-axis midpoint (the nonholonomic constraint's violation), m/s.
    time_in_contact : ndarray (n,)
        Time the chassis touched another chassis (MuJoCo's contact list), s.
    first_contact : dict
        ``(i, j) -> time`` of each pair's first contact, array indices ``i < j``.
    pair_time : dict
        ``(i, j) -> time`` the pair spent in contact, s.
    period_torque, period_slip : list of ndarray (n,)
        Per control period: the largest ``|torque|`` and the largest slip speed.
    """

    step: float
    peak_torque: np.ndarray
    time_at_limit: np.ndarray
    peak_slip: np.ndarray
    time_slipping: np.ndarray
    peak_skid: np.ndarray
    time_in_contact: np.ndarray
    first_contact: dict = field(default_factory=dict)
    pair_time: dict = field(default_factory=dict)
    period_torque: list = field(default_factory=list)
    period_slip: list = field(default_factory=list)

    @classmethod
    def empty(cls, n: int, step: float) -> PhysicsRecord:
        """Nothing seen yet, for ``n`` robots."""
        return cls(
            step=step,
            **{
                k: np.zeros(n)
                for k in ("peak_torque", "time_at_limit", "peak_slip", "time_slipping", "peak_skid", "time_in_contact")
            },
        )


def _servo_kernel():
    """The compiled servo step, or None where numba does not import (the numpy :meth:`PhysicsPlant._servo`)."""
    try:
        from ..kernels.servo import servo_step
    except Exception:  # numba is a core dependency; a broken install must still leave the numpy plant
        return None
    return servo_step


class PhysicsPlant:
    """``n`` MuJoCo robots started at ``x0``, stepped at ``rate`` Hz.

    Parameters
    ----------
    robot : PhysicalRobot
        Every robot's parameters.
    x0 : ndarray (n, 4)
        ``[x, y, v, theta]`` per robot: the wheel-axis midpoint, the forward speed (the wheels turn at
        ``v / r``) and the heading.
    rate : float
        Physics steps per second (> 0).
    w0 : ndarray (n,), optional
        Initial yaw rate per robot (rad/s; default 0), the wheels turning to match.

    Raises
    ------
    MissingExtraError
        MuJoCo is not installed (``pip install 'unimarch[physics]'``).
    """

    def __init__(self, robot: PhysicalRobot, x0: np.ndarray, rate: float, w0: np.ndarray | None = None) -> None:
        mujoco = require("mujoco", "simulation.method = 'physics'")
        self._mj = mujoco
        x0 = np.asarray(x0, dtype=float)
        self.n = n = x0.shape[0]
        self.robot = robot
        self.h = 1.0 / float(rate)
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf(robot, n, self.h))
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        obj = mujoco.mjtObj
        first = [mujoco.mj_name2id(m, obj.mjOBJ_JOINT, joint_names(k)[0]) for k in range(n)]
        if not (
            np.array_equal(m.jnt_qposadr[first], QPOS_PER_ROBOT * np.arange(n))
            and np.array_equal(m.jnt_dofadr[first], QPOS_PER_ROBOT * np.arange(n))
            and m.nq == m.nv
        ):
            raise RuntimeError("unexpected MuJoCo joint layout of the generated robots")
        # views: robot k's [x, y, z, yaw, right, left] positions and speeds, its motors, its chassis' force
        self._qpos, self._qvel = d.qpos.reshape(n, QPOS_PER_ROBOT), d.qvel.reshape(n, QPOS_PER_ROBOT)
        self._ctrl = d.ctrl.reshape(n, 2)
        chassis = np.array([mujoco.mj_name2id(m, obj.mjOBJ_BODY, body_name(k)) for k in range(n)])
        if not np.array_equal(chassis, 1 + 3 * np.arange(n)):
            raise RuntimeError("unexpected MuJoCo body layout of the generated robots")
        self._force = d.xfrc_applied[1:].reshape(n, 3, 6)[:, 0, :]
        self._robot_of_geom = np.full(m.ngeom, -1)
        for k in range(n):
            self._robot_of_geom[mujoco.mj_name2id(m, obj.mjOBJ_GEOM, chassis_geom(k))] = k
        self._set_initial(x0, np.zeros(n) if w0 is None else np.asarray(w0, dtype=float))
        self._force[:, 2] = robot.skid_load  # the skid holds up its share of the weight
        self._drag = robot.caster_friction * robot.skid_load
        self._skid = np.array([self._drag, robot.skid_distance, robot.com_offset, SKID_CREEP])
        self.integral = np.zeros((n, 2))  # the PI loops' integrators (rad)
        self.kp, self.ki = robot.servo_gains
        self.record = PhysicsRecord.empty(n, self.h)
        self.t = 0.0
        self.pose = self._pose(self._qpos[None], self._qvel[None])[0]

    # ------------------------------------------------------------------------------------------ state
    def _set_initial(self, x0: np.ndarray, w0: np.ndarray) -> None:
        r, half = self.robot.wheel_radius, self.robot.axle_length / 2
        th = x0[:, 3]
        q, v = self._qpos, self._qvel
        q[:] = 0.0
        q[:, 0], q[:, 1], q[:, 3] = x0[:, 0], x0[:, 1], th
        v[:] = 0.0
        v[:, 0], v[:, 1], v[:, 3] = x0[:, 2] * np.cos(th), x0[:, 2] * np.sin(th), w0
        v[:, 4], v[:, 5] = (x0[:, 2] + w0 * half) / r, (x0[:, 2] - w0 * half) / r
        self._mj.mj_forward(self.model, self.data)

    @staticmethod
    def _pose(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``[x, y, v, theta, w, v_lateral]`` ``(S, n, 6)`` of ``qpos``/``qvel`` rows ``(S, n, 6)``."""
        theta = q[..., 3]
        c, s = np.cos(theta), np.sin(theta)
        return np.stack(
            [q[..., 0], q[..., 1], v[..., 0] * c + v[..., 1] * s, theta, v[..., 3], -v[..., 0] * s + v[..., 1] * c],
            axis=-1,
        )

    def _skid_drag(self) -> None:
        """Coulomb drag of each skid at its point (linear below :data:`SKID_CREEP`), as a force and a yaw torque."""
        q, v = self._qpos, self._qvel
        c, s = np.cos(q[:, 3]), np.sin(q[:, 3])
        xs, xo = self.robot.skid_distance, self.robot.com_offset
        vx, vy = v[:, 0] + v[:, 3] * xs * s, v[:, 1] - v[:, 3] * xs * c  # the skid point's velocity
        scale = self._drag / np.maximum(np.hypot(vx, vy), SKID_CREEP)
        fx, fy = -scale * vx, -scale * vy
        lever = xs - xo  # skid behind the centre of mass
        self._force[:, 0], self._force[:, 1] = fx, fy
        self._force[:, 5] = -lever * c * fy + lever * s * fx

    @property
    def state(self) -> np.ndarray:
        """``[x, y, v, theta]`` per robot now (n, 4)."""
        return self.pose[:, :4].copy()

    # ------------------------------------------------------------------------------------------ stepping
    def wheel_setpoints(self, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Right and left wheel speed set-points ``(..., n, 2)`` of ``(v, w)``, rad/s."""
        r, half = self.robot.wheel_radius, self.robot.axle_length / 2
        return np.stack([(v + w * half) / r, (v - w * half) / r], axis=-1)

    def run(self, omega_ref: np.ndarray) -> np.ndarray:
        """Physics steps with the wheels' PI loops following ``omega_ref`` ``(S, n, 2)`` (rad/s), one row a step.

        Returns the poses after each step, ``(S, n, 6)`` as :meth:`_pose`; updates :attr:`record`. Between
        two MuJoCo steps the servos, the skid drag and the record of the state run in one compiled call
        (:func:`unimarch.sim.kernels.servo.servo_step`) where numba imports, else in numpy (:meth:`_servo`).
        """
        omega_ref = np.ascontiguousarray(omega_ref, dtype=float)
        steps = omega_ref.shape[0]
        n, h, lim = self.n, self.model.opt.timestep, self.robot.max_torque
        qs, vs = np.empty((steps + 1, n, QPOS_PER_ROBOT)), np.empty((steps + 1, n, QPOS_PER_ROBOT))
        torques = np.empty((steps, n, 2))
        gains = np.array([self.kp, self.ki, h, lim * TORQUE_LIMIT_SHARE])
        contacts = []
        step, model, data, geom_robot = self._mj.mj_step, self.model, self.data, self._robot_of_geom
        servo = _servo_kernel() or self._servo
        qpos, qvel, ctrl, xfrc = data.qpos, data.qvel, data.ctrl, data.xfrc_applied
        integral, skid = self.integral, self._skid
        wheels = 2 * n  # contacts when every wheel is on the floor and no chassis touches another
        for j in range(steps):
            servo(j, omega_ref, qpos, qvel, ctrl, xfrc, integral, qs, vs, torques, gains, skid)
            step(model, data)
            # level chassis on spheres: each wheel has its one floor contact, so more contacts mean a chassis
            # contact; the list is read in full also when fewer (a wheel off the floor)
            if data.ncon != wheels:
                who = geom_robot[data.contact.geom]
                touch = (who[:, 0] >= 0) & (who[:, 1] >= 0)
                if touch.any():
                    contacts.append((j, who[touch]))
        qs[steps], vs[steps] = self._qpos, self._qvel
        np.clip(torques, -lim, lim, out=torques)
        poses = self._pose(qs[1:], vs[1:])
        self._account(poses, vs[1:], np.abs(torques), contacts, h)
        self.t += steps * h
        self.pose = poses[-1]
        return poses

    def _servo(self, j, omega_ref, qpos, qvel, ctrl, xfrc, integral, qs, vs, torques, gains, skid) -> None:
        """:func:`~unimarch.sim.kernels.servo.servo_step` in numpy (numba missing): the same arguments."""
        kp, ki, h, share = gains
        q, v = self._qpos, self._qvel
        qs[j], vs[j] = q, v
        error = omega_ref[j] - v[:, 4:6]
        torque = kp * error + ki * (integral + error * h)
        integral += error * (h * (np.abs(torque) < share))  # conditional integration: no wind-up at the limit
        self._ctrl[:] = torque  # MuJoCo clamps it to ctrlrange (= the limit)
        torques[j] = torque
        if self._drag > 0:
            self._skid_drag()

    def _account(self, poses: np.ndarray, vs: np.ndarray, torque: np.ndarray, contacts: list, h: float) -> None:
        rec = self.record
        r, half = self.robot.wheel_radius, self.robot.axle_length / 2
        spin = vs[..., 4:6]  # the chassis does not pitch
        # the ground speed of each wheel centre along its rolling direction
        v, w = poses[..., 2], poses[..., 4]
        ground = np.stack([v + w * half, v - w * half], axis=-1)
        slip = np.max(np.abs(r * spin - ground), axis=-1)  # (S, n)
        peak = np.max(torque, axis=-1)
        at_limit = np.any(torque >= self.robot.max_torque * TORQUE_LIMIT_SHARE, axis=-1)
        np.maximum(rec.peak_torque, peak.max(axis=0), out=rec.peak_torque)
        rec.time_at_limit += h * at_limit.sum(axis=0)
        np.maximum(rec.peak_slip, slip.max(axis=0), out=rec.peak_slip)
        rec.time_slipping += h * (slip > SLIP_THRESHOLD).sum(axis=0)
        np.maximum(rec.peak_skid, np.abs(poses[..., 5]).max(axis=0), out=rec.peak_skid)
        rec.period_torque.append(peak.max(axis=0))
        rec.period_slip.append(slip.max(axis=0))
        for j, pairs in contacts:
            now = {(int(a), int(b)) for a, b in np.sort(pairs, axis=1)}
            t = self.t + j * h  # mj_step detects contacts of the state it starts from
            for pair in now:
                rec.first_contact.setdefault(pair, t)
                rec.pair_time[pair] = rec.pair_time.get(pair, 0.0) + h
            rec.time_in_contact[sorted({k for pair in now for k in pair})] += h

    def propagate(self, ramp: Ramp, period: float, taus: np.ndarray, qtaus: np.ndarray, frames: np.ndarray) -> Motion:
        """Follow ``ramp`` for ``period`` seconds; the motion at the offsets the testbed loop asks for.

        The period is cut into ``ceil(period / step)`` equal physics steps; the wheel set-points are the
        ramp's at the start of each step.

        Parameters
        ----------
        ramp : Ramp
            The set-point ``v(s) = v0 + a s``, ``w`` per robot (after the radio link and wheel saturation).
        period : float
            Seconds.
        taus, qtaus, frames : ndarray
            Offsets in ``[0, period]`` of the output points, the metric points and the camera frames.

        Returns
        -------
        Motion
        """
        steps = max(1, math.ceil(period / self.h - 1e-9))
        h = period / steps
        if abs(h - self.h) > 1e-12 * self.h:  # a last, shorter period: one-off steps of its own length
            self.model.opt.timestep = h
        offsets = np.arange(steps) * h
        v = ramp.v0[None] + ramp.a[None] * offsets[:, None]
        poses = np.empty((steps + 1, self.n, 5))
        poses[0] = self.pose[:, :5]
        poses[1:] = self.run(self.wheel_setpoints(v, np.broadcast_to(ramp.w, v.shape)))[..., :5]
        self.model.opt.timestep = self.h

        def at(offsets):
            x = np.clip(np.asarray(offsets, dtype=float) / h, 0.0, steps)
            lo = np.minimum(np.floor(x).astype(int), steps - 1)
            frac = (x - lo)[:, None, None]
            return poses[lo] * (1 - frac) + poses[lo + 1] * frac

        traj = at(taus)
        grab = at(frames)[..., :4].copy() if frames.size else None
        return Motion(
            traj=traj[..., :4].copy(),
            qtraj=at(qtaus)[..., :4].copy(),
            end=poses[-1, :, :4].copy(),
            grab=grab,
            real=traj[..., [2, 4]].copy(),
            w_real=poses[-1, :, 4].copy(),
        )
