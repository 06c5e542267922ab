"""
Rigid-body robots (MuJoCo) against the kinematic run
====================================================

``simulation.method = "physics"`` puts the same sampled-data controller in front of rigid bodies simulated
by MuJoCo: wheel inertia and a motor torque limit, a PI wheel-velocity loop, wheel-floor friction and slip,
and bodies that can hit each other (:doc:`/physics`; ``pip install 'unimarch[physics]'``). Here Sec. 4.3
(``paper-4.3``) with the (assumed) YSR-A robot preset, physics against the kinematic sampled-data run.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import compute_metrics, load_preset
from unimarch.sim.metrics import total_error

base = load_preset("paper-4.3").with_overrides([("simulation.t_final", 4.0), ("robot.preset", "ysr-a-assumed")])
runs = {"kinematic (sampled)": base.run(),
        "physics (MuJoCo)": base.with_override("simulation.method", "physics").run()}
for name, result in runs.items():
    m = compute_metrics(result)
    print(f"{name}: J_integral = {m['J_integral']:.4f} m s, final error = {m['final_formation_error']:.2e} m")
kin, phys = runs.values()
t = kin.t[kin.t <= phys.t[-1]]
xy_phys = np.stack([[np.interp(t, phys.t, phys.states[:, k, i]) for i in (0, 1)] for k in range(phys.n)])
gap = np.max(np.linalg.norm(xy_phys.transpose(2, 0, 1) - kin.states[: t.size, :, :2], axis=-1))
print(f"largest distance between a robot's two runs: {gap * 1000:.1f} mm")

# %%
fig, ax = plt.subplots(figsize=(7, 3.5))
for name, result in runs.items():
    ax.semilogy(result.t, total_error(result), label=name)
ax.set_xlabel("t (s)")
ax.set_ylabel("formation error (m)")
ax.legend()
fig.tight_layout()
