"""
Avoidance on ``paper-4.3``: robots that touch, and a field that keeps them apart
================================================================================

The paper's experiment set-up drives R1 and R2 into each other (with the assumed 7.5 cm footprint):
:func:`~unimarch.sim.metrics.compute_metrics` reports the closest approach and the time in contact.
Preset ``paper-4.3-avoid`` adds the optional repulsive field (:doc:`/avoidance`).
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import compute_metrics, load_preset

runs = {}
for name in ("paper-4.3", "paper-4.3-avoid"):
    scenario = load_preset(name).with_override("simulation.t_final", 4.0)
    result = scenario.run()
    p = compute_metrics(result, scenario.robot)["proximity"]
    runs[name] = (result, p)
    contact = f"{p['time_in_contact']:.3f} s in contact" if p["contact"] else "no contact"
    print(f"{name}: closest {p['min_distance']:.4f} m ({'-'.join(p['min_distance_pair'])} at "
          f"t = {p['min_distance_t']:.2f} s); {contact}")

# %%
# The distance between R1 and R2, centre to centre, and twice the robot radius.
fig, ax = plt.subplots(figsize=(7, 3.5))
for name, (result, _) in runs.items():
    d = np.linalg.norm(result.states[:, 0, :2] - result.states[:, 1, :2], axis=-1)
    ax.plot(result.t, d, label=name)
ax.axhline(runs["paper-4.3"][1]["contact_distance"], color="k", ls="--", lw=0.8, label="2 x radius")
ax.set_xlabel("t (s)")
ax.set_ylabel("|z1 - z2| (m)")
ax.set_ylim(bottom=0)
ax.legend()
fig.tight_layout()
