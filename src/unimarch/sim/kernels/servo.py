"""The physics plant's work between two MuJoCo steps, for every robot in one call (:mod:`unimarch.sim.physics.plant`).

MuJoCo's ``mj_step`` is called from Python once a physics step; what the plant adds around it -- each wheel's
PI velocity loop with conditional integration, the skid's Coulomb drag, the copy of the state just reached --
was some 20 numpy operations on 3-row arrays a step, costing more than the step itself. Here it is one call.
The arithmetic is the numpy plant's, in the same order and without fused multiply-adds (``fastmath`` off,
unlike :data:`.cache.OPTIONS`), so the compiled and the numpy plant give the same bits.

Layout (the plant's MuJoCo model, :mod:`unimarch.sim.physics.mjcf`): robot ``k``'s six joints
``[x, y, z, yaw, right, left]`` at ``qpos[6k:6k+6]`` and ``qvel[6k:6k+6]``; its two motors at ``ctrl[2k:2k+2]``;
its chassis is body ``1 + 3k`` (the rows of ``xfrc_applied``).
"""

from __future__ import annotations

import math

from .cache import compiled

__all__ = ["servo_step"]


@compiled(fastmath=False)
def servo_step(j, omega_ref, qpos, qvel, ctrl, xfrc, integral, qs, vs, torques, gains, skid):
    """Record the state reached (``qs[j]``, ``vs[j]``), then set the motors and the skid drag of step ``j``.

    ``omega_ref`` ``(S, n, 2)`` wheel set-points (rad/s); ``qpos``, ``qvel`` ``(6 n,)``, ``ctrl`` ``(2 n,)``,
    ``xfrc`` ``(bodies, 6)`` MuJoCo's arrays (written in place: ``ctrl``, the chassis' force and yaw torque);
    ``integral`` ``(n, 2)`` the PI integrators (rad); ``qs``, ``vs`` ``(S + 1, n, 6)``; ``torques`` ``(S, n, 2)`` the
    unclipped torques; ``gains`` ``[kp, ki, h, share]`` (``share`` the torque below which the integrator runs);
    ``skid`` ``[drag, x_skid, com_offset, creep]`` (``drag = 0``: no skid force).
    """
    n = integral.shape[0]
    kp, ki, h, share = gains[0], gains[1], gains[2], gains[3]
    drag, xs, xo, creep = skid[0], skid[1], skid[2], skid[3]
    for k in range(n):
        for c in range(6):
            qs[j, k, c] = qpos[6 * k + c]
            vs[j, k, c] = qvel[6 * k + c]
        for wheel in range(2):
            error = omega_ref[j, k, wheel] - qvel[6 * k + 4 + wheel]
            torque = kp * error + ki * (integral[k, wheel] + error * h)
            if abs(torque) < share:  # conditional integration: no wind-up at the limit
                integral[k, wheel] += error * h
            ctrl[2 * k + wheel] = torque  # MuJoCo clamps it to ctrlrange (= the limit)
            torques[j, k, wheel] = torque
        if drag > 0.0:  # Coulomb drag at the skid point (linear below creep), as a force and a yaw torque
            c, s = math.cos(qpos[6 * k + 3]), math.sin(qpos[6 * k + 3])
            w = qvel[6 * k + 3]
            vx, vy = qvel[6 * k] + w * xs * s, qvel[6 * k + 1] - w * xs * c
            scale = drag / max(math.hypot(vx, vy), creep)
            fx, fy = -scale * vx, -scale * vy
            lever = xs - xo
            body = 1 + 3 * k
            xfrc[body, 0], xfrc[body, 1] = fx, fy
            xfrc[body, 5] = -lever * c * fy + lever * s * fx
