"""
The three marching laws of Sec. 4.1 compared
============================================

The paper's Sec. 4.1 set-up (three robots in a chain on the parabola, k0 = k1 = c1 = 5, c0 = 3, q0 = 2,
delta = 0.017) run with each of the laws eta1, eta2 and eta3 (eqs. 7-9), in continuous time. The
performance index J of Sec. 4.2 ranks them eta3 < eta2 < eta1, as the paper's does (see
:doc:`/reproduction` for the comparison with the printed values).
"""

# %%
# One preset, three laws: :meth:`~unimarch.config.scenario.Scenario.with_override` changes one field and
# validates the result; :meth:`~unimarch.config.scenario.Scenario.run` simulates it.
import matplotlib.pyplot as plt

from unimarch import compute_metrics, load_preset
from unimarch.sim.metrics import total_error

base = load_preset("paper-4.1")
results = {law: base.with_override("controller.law", law).run() for law in ("eta1", "eta2", "eta3")}

for law, result in results.items():
    m = compute_metrics(result)
    print(f"{law}: J_integral = {m['J_integral']:.4f} m s   J_normalized = {m['J_normalized']:.5f} m   "
          f"final error = {m['final_formation_error']:.2e} m")

# %%
# The formation error ``sum_i |e_i|`` (eq. 6) of each law, on a log scale.
fig, ax = plt.subplots(figsize=(7, 3.5))
for law, result in results.items():
    ax.semilogy(result.t, total_error(result), label=law)
ax.set_xlabel("t (s)")
ax.set_ylabel("formation error (m)")
ax.set_title("Sec. 4.1: the three laws")
ax.legend()
fig.tight_layout()
