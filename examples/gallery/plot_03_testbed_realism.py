"""
The testbed: camera noise, latency and lost packets against the ideal run
=========================================================================

Preset ``paper-4.3-testbed`` is Sec. 4.3 with the experiment's imperfections as data: a 64 frames/s camera
with 2 mm / 1 degree noise, 30 ms latency and 1 % dropped frames, 1 % lost radio packets, a 20 ms wheel
velocity loop and the wheel-speed limit of the (assumed) YSR-A robots (:doc:`/realism`).
:meth:`~unimarch.config.scenario.Scenario.ideal` gives the same scenario without them; the testbed's
metrics compare the two runs. The noise is seeded, so the numbers repeat.
"""

# %%
import matplotlib.pyplot as plt

from unimarch import load_preset
from unimarch.sim.metrics import total_error
from unimarch.sim.testbed_loop import testbed_metrics

scenario = load_preset("paper-4.3-testbed").with_override("simulation.t_final", 6.0)
real, ideal = scenario.run(), scenario.ideal().run()
tm = testbed_metrics(real, ideal)
print(f"J_integral: testbed {tm['J_integral']:.4f} m s, ideal {tm['J_integral_ideal']:.4f} m s "
      f"(ratio {tm['J_ratio']:.2f})")
print(f"final error: testbed {tm['final_formation_error']:.2e} m, ideal {tm['final_formation_error_ideal']:.2e} m")
print(f"largest distance from the ideal run: {tm['max_deviation_from_ideal'] * 1000:.1f} mm")
print(f"packets lost {sum(tm['packets_lost'])}, camera frames dropped {tm['frames_dropped']}, "
      f"wheel limit hit in {100 * tm['saturated_share_all']:.1f} % of robot-periods")

# %%
# The formation error of both runs: the testbed's floor is set by the camera noise.
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.semilogy(ideal.t, total_error(ideal), color="0.5", label="ideal sampled loop")
ax.semilogy(real.t, total_error(real), color="tab:red", lw=0.9, label="testbed")
ax.set_xlabel("t (s)")
ax.set_ylabel("formation error (m)")
ax.set_title("paper-4.3-testbed against its ideal run")
ax.legend()
fig.tight_layout()
