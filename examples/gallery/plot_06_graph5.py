"""
A braced V: the formation graph ``graph-5``
===========================================

Beyond the paper's chain (its Sec. 5 outlook), a follower may take its reference from several neighbours:
its desired point is the weighted average of ``z_j + c_ij``. In preset ``graph-5`` the two rear robots each
follow both robots of the first rank (weights 2 and 1). The error dynamics follow from the law code; their
eigenvalues are those of the graph's pinned Laplacian (:doc:`/graphs`). Graphs run on the compiled engine with
``rk4``, which the run below uses.
"""

# %%
import numpy as np

from unimarch import compute_metrics, derive_error_dynamics, load_preset, stability
from unimarch.theory.closed_form import pinned_laplacian_eigenvalues
from unimarch.viz.figures import fig_trajectories

scenario = load_preset("graph-5").with_override("simulation.method", "rk4")   # the compiled engine
result = scenario.run()
m = compute_metrics(result)
print(f"J_integral = {m['J_integral']:.4f} m s, final error = {m['final_formation_error']:.2e} m")
print("pinned Laplacian eigenvalues:", np.round(pinned_laplacian_eigenvalues(scenario.controller.formation), 6))
report = stability(derive_error_dynamics(scenario.controller))
print(f"Hurwitz: {report.hurwitz}, spectral abscissa {report.spectral_abscissa:.3f} 1/s")

# %%
# The figure ``unimarch run`` draws: the robots at five instants, joined by the graph's links.
fig = fig_trajectories(result)
