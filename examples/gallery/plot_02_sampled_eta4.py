"""
Sec. 4.3 sampled at 20 ms, with the eta4 commutations
=====================================================

The experiment's set-up (preset ``paper-4.3``: eta2, k0 = c0 = 16, k1 = c1 = 8, delta = 0.03) simulated as
sampled data: the controller runs every T_s = 20 ms and holds its input in between, and the plant is
integrated exactly over each period. The robots start at rest, so rule (16) starts them in the orientation
law eta4 (15); each leaves it when its speed ``|xi|`` reaches delta. The compiled engine runs it.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from unimarch import Mode, compute_metrics, load_preset

scenario = load_preset("paper-4.3").with_override("simulation.t_final", 10.0)
result = scenario.run()
m = compute_metrics(result)
print(f"method {result.method}, control period {scenario.simulation.control_period * 1000:.0f} ms")
print(f"J_integral = {m['J_integral']:.4f} m s, final error = {m['final_formation_error']:.2e} m")
for k, (t4, n_sw) in enumerate(zip(m["time_in_eta4"], m["mode_switches"], strict=True)):
    print(f"R{k + 1}: {t4:.3f} s in eta4, {n_sw} switches")
for event in result.switches[:6]:
    print(f"  t = {event.t:.3f} s: R{event.robot + 1} {Mode(event.old).name} -> {Mode(event.new).name}")

# %%
# The speed xi of each robot (the state of the dynamic extension, eq. 3) with the threshold delta, and
# the mode of each robot (shaded: eta4).
fig, ax = plt.subplots(figsize=(7, 3.5))
early = result.t <= 2.0
for k in range(result.n):
    line, = ax.plot(result.t[early], result.states[early, k, 2], label=f"R{k + 1}")
    in_eta4 = result.modes[early, k] == Mode.ETA4
    ax.fill_between(result.t[early], 0, 1, where=in_eta4, color=line.get_color(), alpha=0.12,
                    transform=ax.get_xaxis_transform(), step="post")
ax.axhline(scenario.controller.commutation.delta, color="k", ls="--", lw=0.8, label="delta")
ax.set_xlabel("t (s)")
ax.set_ylabel("xi (m/s)")
ax.set_title("the first 2 s: eta4 (shaded) until |xi| reaches delta")
ax.legend(ncols=4, fontsize=8)
fig.tight_layout()
print(f"largest speed in the first 2 s: {np.max(np.abs(result.states[early, :, 2])):.3f} m/s")
