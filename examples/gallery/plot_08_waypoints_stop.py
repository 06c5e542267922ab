"""
A waypoint path that stops
==========================

A ``waypoints`` path is a C^2 cubic spline through timed points; its ``clamped`` ends have zero velocity,
so the formation starts and stops at rest and holds the last point. When the path stops, the robots' speeds
fall below delta and rule (16) hands them to the orientation law eta4 (15), which keeps their headings.
"""

# %%
import matplotlib.pyplot as plt

from unimarch import compute_metrics, load_preset
from unimarch.sim.metrics import total_error

path = {"kind": "waypoints", "times": [0.0, 3.0, 6.0, 9.0],
        "points": [[0.3, -0.6], [0.8, -0.2], [1.2, 0.3], [1.8, 0.4]]}
scenario = load_preset("paper-4.1").with_overrides([("path", path), ("simulation.t_final", 14.0),
                                                    ("simulation.method", "rk4")])   # compiled
result = scenario.run()
m = compute_metrics(result)
print(f"J_integral = {m['J_integral']:.4f} m s, final error = {m['final_formation_error']:.2e} m")
print("time in eta4 per robot:", [round(t, 2) for t in m["time_in_eta4"]], "s")
print("leader's final position:", result.states[-1, result.formation.leader, :2].round(4))
print(f"largest speed in the last 3 s (the path stopped at t = 9 s): "
      f"{abs(result.states[result.t >= 11.0, :, 2]).max():.2e} m/s")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
for k in range(result.n):
    ax1.plot(result.states[:, k, 0], result.states[:, k, 1], label=f"R{k + 1}")
ax1.plot(result.path[:, 0], result.path[:, 1], "k--", lw=0.8, label="m(t)")
ax1.plot([p[0] for p in path["points"]], [p[1] for p in path["points"]], "ks", ms=4)
ax1.set_aspect("equal")
ax1.legend(fontsize=8)
ax2.semilogy(result.t, total_error(result))
ax2.axvline(9.0, color="k", lw=0.6, ls=":")
ax2.set_xlabel("t (s)")
ax2.set_ylabel("formation error (m)")
fig.tight_layout()
