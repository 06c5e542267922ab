"""
A path given as an expression of t
==================================

An ``expression`` path gives ``x(t)`` and ``y(t)`` as strings. They are parsed from a whitelist (numbers,
``t``, declared parameters, ``+ - * / **`` and a few functions), never executed, and differentiated
symbolically for ``m'`` and ``m''``. Here a figure-eight, in a scenario built from a preset.
"""

# %%
import numpy as np

from unimarch import compute_metrics, load_preset, path_from_spec
from unimarch.viz.figures import fig_trajectories

spec = {"kind": "expression", "x": "0.6*sin(w*t)", "y": "0.3*sin(2*w*t)", "parameters": {"w": 0.5}}
path = path_from_spec(spec)
m, dm, ddm = (np.asarray(v) for v in path.evaluate(np.array([0.0, np.pi])))
print("m(0) =", m[0], " m'(0) =", dm[0], " m''(pi) =", ddm[1].round(4))

scenario = load_preset("paper-4.1").with_overrides([("path", spec), ("simulation.t_final", 15.0),
                                                    ("simulation.method", "rk4")])   # compiled
result = scenario.run()
metrics = compute_metrics(result)
print(f"J_integral = {metrics['J_integral']:.4f} m s, final error = {metrics['final_formation_error']:.2e} m")

# %%
fig = fig_trajectories(result)
