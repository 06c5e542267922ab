"""
A live run, scored from its bag
===============================

``unimarch live run`` starts the robot + camera emulator, the controllers and a recorder as separate
processes that talk over DDS with ROS 2's topic and message types, in real time, and records every topic to
a rosbag2 (MCAP) directory (:doc:`/live`). ``--private-network`` runs them inside a network namespace of
their own (only ``lo``), so nothing reaches the host's network. The bag alone is then scored like a
simulation: :func:`~unimarch.live.score.read_run` turns it into a result, and
:func:`~unimarch.study.run.live_run` gives it the metrics of every run, beside the sampled-data simulation
of the same scenario. Preset ``paper-4.3-live`` is Sec. 4.3 with the YSR-A's (assumed) wheel limit, which keeps the
live run within a few per cent of its simulation (the plain ``paper-4.3`` start is chaotic: a millisecond
of timing changes the run). This example takes about 10 s: 3 s of robots in real time, plus start-up.
"""

# %%
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from unimarch import load_preset
from unimarch.live.netns import private_network_available
from unimarch.live.score import read_run
from unimarch.live.settings import live_settings
from unimarch.sim.metrics import total_error
from unimarch.study.run import live_run, run_scenario, simulated_counterpart

ok, why = private_network_available()
print("private network namespace:", "available" if ok else f"not available ({why})")
out = Path(tempfile.mkdtemp()) / "live"
cmd = [sys.executable, "-m", "unimarch", "live", "run", "--private-network", "--preset", "paper-4.3-live",
       "--t-final", "3", "--no-plots", "--out", str(out)]
done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
print(done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr.strip()[-300:])

# %%
# Score the bag alone (no controller records), like a bag recorded on real robots.
scenario = load_preset("paper-4.3-live")
live, stats, events = read_run(out / "bag", scenario, live_settings(scenario), t_final=3.0)
metrics = live_run(scenario, live, stats).metrics
simulated = run_scenario(simulated_counterpart(scenario, live.t_final)).result
print(f"live (from the bag): J_integral = {metrics['J_integral']:.4f} m s over {live.t_final:.2f} s, "
      f"final error {metrics['final_formation_error']:.2e} m")
print(f"sampled-data simulation: J_integral = {metrics['live_J_integral_simulated']:.4f} m s "
      f"(live / simulated {metrics['live_J_ratio']:.3f})")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.semilogy(simulated.t, total_error(simulated), color="0.5", label="simulation (sampled data)")
ax.semilogy(live.t, total_error(live), color="tab:green", lw=0.9, label="live run (bag)")
ax.set_xlabel("t (s)")
ax.set_ylabel("formation error (m)")
ax.legend()
fig.tight_layout()
