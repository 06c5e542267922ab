"""
String (in)stability of a 20-robot chain: eta1 against eta2
===========================================================

Theorem 1's eigenvalues do not depend on the chain's length, but the follower-to-follower link gain decides
whether a disturbance grows along the chain. Under eta1 (7) the link ``E_i / E_(i+1) = (k1 s + k0) /
(s^2 + k1 s + k0)`` peaks above 1 (1.128 at the paper's gains); under eta2 (8) the predecessor's realised
acceleration cancels it. A line of 20 robots 0.3 m apart starts at rest on the paper's parabola; the
commutations at every reversal of the path disturb the chain, and the errors grow link by link under eta1
only (:doc:`/analysis`, "Long chains").
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import Scenario, derive_error_dynamics, load_preset
from unimarch.sim.metrics import error_norms
from unimarch.theory.error_dynamics import link_gains, string_gain

n = 20
data = load_preset("paper-4.1").to_dict()
data["formation"] = {"kind": "line", "spacing": 0.3}
rng = np.random.default_rng(0)
data["robots"] = [{"x": -0.3 * (n - 1 - k) + rng.normal(0, 0.02), "y": rng.normal(0, 0.02), "xi": 0.0,
                   "theta": 0.0} for k in range(n)]
data["simulation"].update(method="rk4", dt=0.002, t_final=20.0)
base = Scenario.from_dict(data)

runs, links = {}, {}
for law in ("eta1", "eta2"):
    scenario = base.with_override("controller.law", law)
    dyn = derive_error_dynamics(scenario.controller)
    links[law] = link_gains(dyn)
    peak = string_gain(dyn, links[law])
    runs[law] = result = scenario.run()
    late = error_norms(result)[result.t >= 8.0].max(axis=0)   # after the start-up transient
    print(f"{law}: follower-to-follower link gain {peak.peak:.3f} (at {peak.at:.2f} rad/s); "
          f"peak error after t = 8 s: R19 {late[n - 2]:.1e} m, R1 (19 links behind) {late[0]:.1e} m")

# %%
# Left: the peak error of every follower after t = 8 s, from the leader's neighbour R19 to the end of the
# chain R1. Right: ``|G(j w)|`` of a follower-to-follower link.
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
for law, result in runs.items():
    late = error_norms(result)[result.t >= 8.0].max(axis=0)[: n - 1][::-1]
    ax1.semilogy(np.arange(1, n), np.maximum(late, 1e-12), marker="o", ms=3, label=law)
ax1.set_xlabel("links behind the leader")
ax1.set_ylabel("peak error after t = 8 s (m)")
ax1.legend()
w = np.logspace(-2, 2, 400)
for law, gains in links.items():
    follower_link = next(g for g in gains if not g.parent_is_leader)
    ax2.semilogx(w, np.abs(follower_link.response(w)), label=law)
ax2.axhline(1.0, color="k", lw=0.6, ls="--")
ax2.set_xlabel("w (rad/s)")
ax2.set_ylabel("|G(jw)|")
ax2.legend()
fig.tight_layout()
