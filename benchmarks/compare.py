"""The compiled engine against another version of unimarch, interleaved in one session (A-B-A-B).

    python benchmarks/compare.py --baseline /path/to/other/src [--rounds 3] [--cases a,b] [--quick]

Each case runs in a child process per version and round (``PYTHONPATH`` switched between this checkout's
``src`` and ``--baseline``), the versions alternating case by case, so a change of the machine's load
reaches both alike; a child warms up (compilation and cache load excluded) and reports the median of its
repeats. The ratio of a case is the median over rounds of (this / baseline) within a round. The baseline
may be an older layout of the package (``unimarch.engine`` / ``unimarch.simulate``, before ``sim/``).
Each child reports wall and CPU (process) seconds; the target is checked on the CPU ratio, which the load
of a shared machine moves far less (for the two-thread batch it is the work of both threads, not their
wall time: read its wall ratio beside it). Writes ``benchmarks/compare_results.json`` (atomically) and
prints a table. The machine is shared: read the ratios, not the seconds.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: the child's code: find the API of either layout, build the case, warm up, time it
CHILD = r'''
import json, statistics, sys, time
import numpy as np
try:
    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario
    from unimarch.sim.batch import run_batch
    from unimarch.sim.simulate import simulate
except ImportError:
    from unimarch.scenario import Scenario, load_preset
    from unimarch.engine import run_batch
    from unimarch.simulate import simulate
import numba

def scenario(n=3, law=None):
    sc = load_preset("paper-4.1")
    if n != 3:
        data = sc.to_dict()
        data["formation"] = {"kind": "line", "spacing": 0.3}
        rng = np.random.default_rng(0)
        data["robots"] = [{"x": -0.3 * (n - 1 - k) + float(rng.normal(0, 0.02)), "y": float(rng.normal(0, 0.02)),
                           "xi": 0.0, "theta": 0.0} for k in range(n)]
        sc = Scenario.from_dict(data)
    return sc.with_override("controller.law", law) if law else sc

def timed(fn, repeats):
    fn()
    out, cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time(); t0 = time.perf_counter(); fn()
        out.append(time.perf_counter() - t0); cpu.append(time.process_time() - c0)
    return statistics.median(out), statistics.median(cpu)

case, repeats = sys.argv[1], int(sys.argv[2])
if case in ("paper_metrics", "paper_full"):
    sc = scenario(); c, p, x0 = sc.controller, sc.path, sc.initial_state
    if case == "paper_metrics":
        fn = lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0)
    else:
        fn = lambda: simulate(c, p, x0, 20.0, method="rk4", engine="numba")
    t = timed(fn, repeats)
elif case.startswith("batch"):
    sc = scenario(); R = 1000
    x0s = np.repeat(sc.initial_state[None], R, 0)
    x0s[..., 3] += np.random.default_rng(1).normal(0, 0.1, (R, 3))
    numba.set_num_threads(int(case[-1]))
    t = timed(lambda: run_batch([sc.controller] * R, [sc.path] * R, x0s, method="rk4", t_final=20.0), repeats)
else:  # chain_<law>_<kernel>_<n>
    _, law, kernel, n = case.split("_")
    sc = scenario(int(n), law); c, p, x0 = sc.controller, sc.path, sc.initial_state
    run_batch([c], [p], x0[None], method="rk4", t_final=0.1, kernel=kernel)
    t = timed(lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0, kernel=kernel), repeats - 1)
print(json.dumps({"seconds": t[0], "cpu_seconds": t[1]}))
'''

#: case -> (what, repeats per child, target ratio this / baseline or None)
CASES = {
    "paper_metrics": ("paper 4.1, 20 s at 1 ms, metrics only (run_batch)", 9, 1.0),
    "paper_full": ("paper 4.1, full SimulationResult (simulate, engine numba)", 7, 1.2),
    "batch_1": ("batch 1000 x n=3, 20 s, 1 thread", 3, 1 / 1.3),
    "batch_2": ("batch 1000 x n=3, 20 s, 2 threads", 3, 1 / 1.3),
    "chain_eta1_lanes_1000": ("chain n=1000, eta1, robot lanes", 2, 1.0),
    "chain_eta2_lanes_1000": ("chain n=1000, eta2, robot lanes", 2, 1.0),
    "chain_eta2_scalar_1000": ("chain n=1000, eta2, scalar kernel", 2, 1.2),
}


def _child(src: str, case: str, repeats: int) -> tuple[float, float]:
    """The child's median wall and CPU seconds (process time of all its threads: far less moved by the load
    of a shared machine than wall time)."""
    env = {**os.environ, "PYTHONPATH": src}
    out = subprocess.run([sys.executable, "-c", CHILD, case, str(repeats)], env=env, check=True,
                         capture_output=True, text=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    return got["seconds"], got["cpu_seconds"]


def main() -> int:
    args = sys.argv[1:]
    baseline = args[args.index("--baseline") + 1]
    rounds = int(args[args.index("--rounds") + 1]) if "--rounds" in args else 3
    names = args[args.index("--cases") + 1].split(",") if "--cases" in args else list(CASES)
    quick = "--quick" in args
    this = str(ROOT / "src")
    load_before = os.getloadavg()
    rows = []
    for name in names:
        what, repeats, target = CASES[name]
        repeats = max(2, repeats // 3) if quick else repeats
        ours, theirs, ours_cpu, theirs_cpu = [], [], [], []
        for r in range(rounds):  # A-B, then B-A: neither always runs first
            order = (((this, ours, ours_cpu), (baseline, theirs, theirs_cpu)) if r % 2 == 0
                     else ((baseline, theirs, theirs_cpu), (this, ours, ours_cpu)))
            for src, times, cpus in order:
                wall, cpu = _child(src, name, repeats)
                times.append(wall)
                cpus.append(cpu)
        ratio = statistics.median(a / b for a, b in zip(ours, theirs, strict=True))
        cpu_ratio = statistics.median(a / b for a, b in zip(ours_cpu, theirs_cpu, strict=True))
        rows.append({"case": name, "what": what, "seconds": statistics.median(ours),
                     "baseline_seconds": statistics.median(theirs), "all_seconds": ours, "all_baseline_seconds": theirs,
                     "cpu_seconds": statistics.median(ours_cpu), "baseline_cpu_seconds": statistics.median(theirs_cpu),
                     "ratio": ratio, "cpu_ratio": cpu_ratio, "target_ratio": target,
                     "met": None if target is None else cpu_ratio <= target, "load_average": os.getloadavg()})
        print(f"{what:<60} {rows[-1]['cpu_seconds']:9.4f} CPU-s  baseline {rows[-1]['baseline_cpu_seconds']:9.4f}  "
              f"CPU ratio {cpu_ratio:5.2f}, wall ratio {ratio:5.2f} (target <= {target:.2f}), "
              f"load {os.getloadavg()[0]:.1f}", flush=True)
    info = {"baseline": baseline, "this": this, "rounds": rounds, "load_average_before": load_before,
            "load_average_after": os.getloadavg(), "cpus": os.cpu_count(), "when": time.strftime("%Y-%m-%d %H:%M")}
    target = HERE / "compare_results.json"
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps({"info": info, "results": rows}, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, target)
    print(f"load average before {load_before}, after {os.getloadavg()}; wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
