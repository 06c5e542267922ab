"""The live emulator's robots as MuJoCo bodies: :class:`PhysicsWorld`, with the interface of ``RobotWorld``.

A scenario with ``simulation.method = "physics"`` makes ``unimarch live emulate`` (and ``live run``) drive
the rigid-body robots of :mod:`unimarch.sim.physics` instead of exact unicycles: the newest velocity
command ``(v, w)`` of each robot, after the wheel limit, becomes its wheel set-points, which its PI servos
follow against inertia, the torque limit, friction and skid drag; the camera takes the bodies' poses.
Physics advances in whole steps of ``1 / simulation.physics_rate``: a pose asked for between two steps is
the one of the last step taken (at most one step, 2 ms at 500 Hz, old).
"""

from __future__ import annotations

import numpy as np

from ..sim.testbed import Testbed, saturate_wheels

__all__ = ["PhysicsWorld"]


class PhysicsWorld:
    """``n`` MuJoCo robots commanded by velocity set-points; time ``t`` in seconds since the start.

    Parameters
    ----------
    x0 : (n, 4)
        Initial ``[x, y, xi, theta]``; ``xi`` the initial speed (the wheels turning to match).
    testbed : Testbed or None
        The wheel-speed limit (``limits.max_wheel_speed``, ``robot``).
    physics : unimarch.sim.physics.loop.PhysicsSettings
        The robot and the physics rate.
    """

    def __init__(self, x0, testbed: Testbed | None, physics) -> None:
        from ..sim.physics.plant import PhysicsPlant

        x0 = np.asarray(x0, dtype=float)
        self.n = x0.shape[0]
        # one step of a scratch robot now, before the emulator reports ready: the first step loads the
        # compiled servo step (numba, about 0.5 s), which in the run's first frame stalled the camera
        # into the controllers' pose timeout
        PhysicsPlant(physics.robot, x0[:1], physics.rate).run(np.zeros((1, 1, 2)))
        self.plant = PhysicsPlant(physics.robot, x0, physics.rate)
        self.steps = 0  # physics steps taken (counted, not summed: no drift over a long emulation)
        self.set_v, self.set_w = x0[:, 2].copy(), np.zeros(self.n)
        tb = testbed or Testbed()
        self.robot, self.max_wheel = physics.robot.drive(), tb.limits.max_wheel_speed
        self.saturated = np.zeros(self.n, dtype=int)
        self.t = 0.0  # world time; the plant is at whole steps up to it

    def command(self, i: int, v: float, w: float) -> None:
        """New set-point of robot ``i`` (from the next physics step on), after the wheel limit."""
        self._catch_up()  # the old set-points up to now
        if self.max_wheel is not None:
            sv, sw, scale = saturate_wheels(np.array([v]), np.array([w]), self.robot, self.max_wheel)
            self.saturated[i] += int(scale[0] < 1.0)
            v, w = float(sv[0]), float(sw[0])
        self.set_v[i], self.set_w[i] = v, w

    def advance(self, t: float) -> None:
        """Move the world's time to ``t`` (never back); the bodies catch up when they are read or commanded.

        The emulator wakes at ``live.physics_rate`` for its timeouts; stepping MuJoCo there, one step per
        call, would cost a call's overhead each time, so the steps are taken in batches.
        """
        if t > self.t:
            self.t = t

    def _catch_up(self) -> None:
        """Whole physics steps up to :attr:`t` with the current set-points."""
        steps = int(np.floor(self.t / self.plant.h + 1e-9)) - self.steps
        if steps > 0:
            ref = self.plant.wheel_setpoints(self.set_v, self.set_w)
            self.plant.run(np.broadcast_to(ref, (steps, *ref.shape)))
            self.steps += steps

    @property
    def state(self) -> np.ndarray:
        """``(n, 4)`` true ``[x, y, v_realised, theta]`` of the last physics step."""
        self._catch_up()
        return self.plant.state

    @property
    def w(self) -> np.ndarray:
        """``(n,)`` realised yaw rates of the last physics step."""
        self._catch_up()
        return self.plant.pose[:, 4].copy()

    def pose(self) -> np.ndarray:
        """``(n, 3)`` true ``[x, y, theta]`` (theta continuous)."""
        self._catch_up()
        return self.plant.state[:, [0, 1, 3]]
