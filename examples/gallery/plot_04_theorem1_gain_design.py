"""
Theorem 1: the eigenvalues of the error dynamics, and a gain design
===================================================================

:func:`~unimarch.theory.error_dynamics.derive_error_dynamics` derives the matrices of eq. (10) and M of
eq. (12) from the law code itself (not from the printed formulas), and
:func:`~unimarch.theory.error_dynamics.stability` gives M's eigenvalues and the Hurwitz verdict of
Theorem 1. Each robot's block is ``s^2 + b s + a`` (followers ``a = k0, b = k1``, leader ``a = c0, b = c1``),
so gains follow from a settling time and a damping ratio
(:func:`~unimarch.theory.gain_design.design_from_settling`); the simulation then checks the prediction
(:doc:`/analysis`).
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import compute_metrics, derive_error_dynamics, load_preset, stability
from unimarch.theory.gain_design import describe_block, design_from_settling

paper = load_preset("paper-4.1")
report = stability(derive_error_dynamics(paper.controller))
print("paper gains, eigenvalues of M:", np.round(np.sort_complex(np.asarray(report.eigenvalues)), 3))
print(f"spectral abscissa {report.spectral_abscissa:.3f} 1/s, Hurwitz: {report.hurwitz}")
print(f"followers' block settles (2 %) in {describe_block(5.0, 5.0).settling_time:.2f} s")

# %%
# Design: every block settling in 1.5 s with damping 0.9.
block = design_from_settling(1.5, 0.9)
print(f"designed k0 = c0 = {block.a:.3f}, k1 = c1 = {block.b:.3f}, poles {np.round(block.poles, 3)}")
designed = paper.with_overrides([("controller.k0", block.a), ("controller.c0", block.a),
                                 ("controller.k1", block.b), ("controller.c1", block.b),
                                 ("controller.law", "eta2")])
designed_report = stability(derive_error_dynamics(designed.controller))
print(f"designed spectral abscissa {designed_report.spectral_abscissa:.3f} 1/s")
m = compute_metrics(designed.run())
print(f"simulated (eta2, from the paper's initial conditions): J_integral = {m['J_integral']:.4f} m s, "
      f"2 % settling of the formation error at {m['settling_time_2pct']:.2f} s")

# %%
fig, ax = plt.subplots(figsize=(5.5, 4))
for rep, label, marker in ((report, "paper gains", "o"), (designed_report, "designed", "x")):
    ev = np.asarray(rep.eigenvalues)
    ax.scatter(ev.real, ev.imag, marker=marker, s=60, label=label)
ax.axvline(0, color="k", lw=0.6)
ax.set_xlabel("Re (1/s)")
ax.set_ylabel("Im (1/s)")
ax.set_title("eigenvalues of M (eq. 12)")
ax.legend()
fig.tight_layout()
