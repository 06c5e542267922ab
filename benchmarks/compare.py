"""The compiled engine against another version of unimarch, interleaved call by call (A-B-A-B).

    python benchmarks/compare.py --baseline /path/to/other/src [--rounds 3] [--repeats N] [--cases a,b] [--quick]
                                 [--out PATH]

Each round starts one child process per version (``PYTHONPATH`` this checkout's ``src`` or ``--baseline``);
both build the case and warm up (compilation and cache load excluded), then the parent has them run the
case one call at a time in alternation (A, B, then B, A, ...), so the two versions' calls are seconds
apart and a change of the machine's load reaches both alike; a child is idle while the other runs. Each
call reports its CPU seconds (process time, all threads) and wall seconds. A round's ratio is the median of
this version's calls over the median of the baseline's; the case's ratio is the median over rounds, and
the spread is the lowest and highest round ratio (each round is a fresh pair of processes: the same code
measured 4.9 and 7.4 ms per paper-4.1 call in two processes on the shared VM, so one process is one sample).
The target is checked on the CPU ratio (for the two-thread batch it is the work of both threads: read its
wall ratio beside it). The baseline may be an older layout of the package (``unimarch.engine`` /
``unimarch.simulate``, before ``sim/``). Writes ``benchmarks/compare_results.json`` (or ``--out``; atomically) with
every call's times and the load average before and after each case, and prints a table. The machine is
shared: read the ratios, not the seconds.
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

#: the child's code: find the API of either layout, build the case, warm up, then one timed call per
#: line read from stdin
CHILD = r"""
import json, sys, time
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

case = sys.argv[1]
if case in ("paper_metrics", "paper_full"):
    sc = scenario(); c, p, x0 = sc.controller, sc.path, sc.initial_state
    if case == "paper_metrics":
        fn = lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0)
    else:
        fn = lambda: simulate(c, p, x0, 20.0, method="rk4", engine="numba")
elif case.startswith("batch"):
    sc = scenario(); R = 1000
    x0s = np.repeat(sc.initial_state[None], R, 0)
    x0s[..., 3] += np.random.default_rng(1).normal(0, 0.1, (R, 3))
    numba.set_num_threads(int(case[-1]))
    fn = lambda: run_batch([sc.controller] * R, [sc.path] * R, x0s, method="rk4", t_final=20.0)
else:  # chain_<law>_<kernel>_<n>
    _, law, kernel, n = case.split("_")
    sc = scenario(int(n), law); c, p, x0 = sc.controller, sc.path, sc.initial_state
    run_batch([c], [p], x0[None], method="rk4", t_final=0.1, kernel=kernel)
    fn = lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0, kernel=kernel)
fn(); fn()
print("ready", flush=True)
for line in sys.stdin:
    c0 = time.process_time(); t0 = time.perf_counter(); fn()
    print(json.dumps([time.perf_counter() - t0, time.process_time() - c0]), flush=True)
"""

#: case -> (what, timed calls per version and round, target ratio this / baseline or None)
CASES = {
    "paper_metrics": ("paper 4.1, 20 s at 1 ms, metrics only (run_batch)", 60, 1.0),
    "paper_full": ("paper 4.1, full SimulationResult (simulate, engine numba)", 40, 1.2),
    "batch_1": ("batch 1000 x n=3, 20 s, 1 thread", 4, 1 / 1.3),
    "batch_2": ("batch 1000 x n=3, 20 s, 2 threads", 4, 1 / 1.3),
    "chain_eta1_lanes_1000": ("chain n=1000, eta1, robot lanes", 3, 1.0),
    "chain_eta2_lanes_1000": ("chain n=1000, eta2, robot lanes", 3, 1.0),
    "chain_eta2_scalar_1000": ("chain n=1000, eta2, scalar kernel", 3, 1.2),
}


class _Child:
    """A warmed-up child process of one version that runs the case once per request."""

    def __init__(self, src: str, case: str):
        env = {**os.environ, "PYTHONPATH": src}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, case], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the {src} child of {case} did not start")

    def call(self) -> tuple[float, float]:
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        wall, cpu = json.loads(self.proc.stdout.readline())
        return wall, cpu

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def _quartiles(values):
    q = statistics.quantiles(values, n=4) if len(values) > 1 else [values[0]] * 3
    return [q[0], q[2]]


def main() -> int:
    args = sys.argv[1:]
    baseline = args[args.index("--baseline") + 1]
    rounds = int(args[args.index("--rounds") + 1]) if "--rounds" in args else 3
    names = args[args.index("--cases") + 1].split(",") if "--cases" in args else list(CASES)
    fixed = int(args[args.index("--repeats") + 1]) if "--repeats" in args else None
    quick = "--quick" in args
    out = Path(args[args.index("--out") + 1]) if "--out" in args else HERE / "compare_results.json"
    this = str(ROOT / "src")
    load_before = os.getloadavg()
    rows = []
    for name in names:
        what, repeats, target = CASES[name]
        repeats = fixed or (max(2, repeats // 3) if quick else repeats)
        case_load = os.getloadavg()
        per_round = []
        for _ in range(rounds):
            ours, theirs = _Child(this, name), _Child(baseline, name)
            a, b = [], []
            try:
                for i in range(repeats):  # A-B, then B-A: neither always runs first
                    pair = ((ours, a), (theirs, b)) if i % 2 == 0 else ((theirs, b), (ours, a))
                    for child, times in pair:
                        times.append(child.call())
            finally:
                ours.close()
                theirs.close()
            per_round.append((a, b))
        ratios, cpu_ratios = [], []
        for a, b in per_round:
            ratios.append(statistics.median(w for w, _ in a) / statistics.median(w for w, _ in b))
            cpu_ratios.append(statistics.median(c for _, c in a) / statistics.median(c for _, c in b))
        our_cpu = [c for a, _ in per_round for _, c in a]
        their_cpu = [c for _, b in per_round for _, c in b]
        cpu_ratio = statistics.median(cpu_ratios)
        rows.append(
            {
                "case": name,
                "what": what,
                "calls_per_round": repeats,
                "rounds": rounds,
                "cpu_seconds": statistics.median(our_cpu),
                "baseline_cpu_seconds": statistics.median(their_cpu),
                "cpu_seconds_quartiles": _quartiles(our_cpu),
                "baseline_cpu_seconds_quartiles": _quartiles(their_cpu),
                "seconds": statistics.median(w for a, _ in per_round for w, _ in a),
                "baseline_seconds": statistics.median(w for _, b in per_round for w, _ in b),
                "cpu_ratio": cpu_ratio,
                "cpu_ratio_rounds": cpu_ratios,
                "cpu_ratio_spread": [min(cpu_ratios), max(cpu_ratios)],
                "ratio": statistics.median(ratios),
                "ratio_rounds": ratios,
                "target_ratio": target,
                "met": None if target is None else cpu_ratio <= target,
                "load_average_before": case_load,
                "load_average_after": os.getloadavg(),
                "calls": [{"this": a, "baseline": b} for a, b in per_round],
            }
        )
        r = rows[-1]
        print(
            f"{what:<60} {r['cpu_seconds']:9.4f} CPU-s  baseline {r['baseline_cpu_seconds']:9.4f}  "
            f"CPU ratio {cpu_ratio:5.2f} (rounds {min(cpu_ratios):.2f}-{max(cpu_ratios):.2f}), wall ratio "
            f"{r['ratio']:5.2f} (target <= {target:.2f}), load {case_load[0]:.1f} -> {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    info = {
        "baseline": baseline,
        "this": this,
        "rounds": rounds,
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "cpus": os.cpu_count(),
        "when": time.strftime("%Y-%m-%d %H:%M"),
    }
    target = out
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps({"info": info, "results": rows}, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, target)
    print(f"load average before {load_before}, after {os.getloadavg()}; wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
