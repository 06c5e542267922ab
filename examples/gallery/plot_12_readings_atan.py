"""
A reading of the paper: ``tan^-1`` in eq. (17)
==============================================

Eq. (17) prints the desired heading as ``theta_d = tan^-1(y_d'/x_d')``. Taken literally
(``theta_reading = "atan"``, the default) theta_d stays in (-pi/2, pi/2), so where the parabola's velocity
points to -x the desired speed ``xi_d`` turns negative and the robots reverse along the path instead of
turning round. ``"atan2"`` gives the heading of the velocity, and the robots turn (:doc:`/readings`).
Both run with fixed-step RK4 (compiled): in continuous time the ``atan2`` run slides on ``|xi| = delta``
at a commutation, which rule (16) cannot resolve without hysteresis (``controller.delta_exit``).
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import compute_metrics, load_preset

runs = {}
for reading in ("atan", "atan2"):
    scenario = load_preset("paper-4.1").with_overrides([("controller.theta_reading", reading),
                                                        ("simulation.method", "rk4")])
    runs[reading] = result = scenario.run()
    m = compute_metrics(result)
    leader = result.formation.leader
    reversing = float(np.mean(result.states[:, leader, 2] < 0))
    print(f"{reading}: J_integral = {m['J_integral']:.4f} m s; the leader drives backwards "
          f"{100 * reversing:.0f} % of the time; final heading {result.states[-1, leader, 3]:.3f} rad")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4), sharex=True)
for reading, result in runs.items():
    leader = result.formation.leader
    ax1.plot(result.t, result.states[:, leader, 2], label=reading)
    ax2.plot(result.t, result.states[:, leader, 3], label=reading)
ax1.set_ylabel("leader's speed xi (m/s)")
ax2.set_ylabel("leader's heading theta (rad)")
for ax in (ax1, ax2):
    ax.set_xlabel("t (s)")
    ax.legend()
fig.tight_layout()
