"""Cost curves: wall time and peak memory against the number of robots, of runs and of hosted robots.

    python benchmarks/cost_curves.py [--quick] [--only robots,sweeps,live] [--max-runs R] [--methods S]
    (--methods S: only the robot curves whose method name contains S, merged into the saved results)

* **robots** (3 ... 10 000): one run of a line formation (``benchmarks/run.py``'s chain) per method and
  engine, each point in a process of its own (so its peak RSS is that run's): time per simulated second
  (the horizon is shortened where a point would take long and the time scaled by it, stated per point),
  and peak RSS;
* **sweeps** (10 ... 10^6 runs of paper-4.1, 0.2 s each): one compiled batch in this process on one and
  on two threads, and the same runs as chunks on a local two-worker Dask cluster (loopback, one thread
  per worker), with the parallel efficiency ``rate(2 workers) / (2 rate(1 thread))``;
* **live** (1 ... 1000 hosted robots): the live controller's compiled tick (``ControlCore.step``, as
  ``benchmarks/live_bench.py``), median per tick.

Each curve gets the exponent of a least-squares line through its upper half in log-log (the asymptotic
regime; the small sizes are dominated by fixed costs). Writes ``benchmarks/cost_results.json`` and the
figures ``docs/figures/cost_robots.png``, ``cost_sweeps.png``, ``cost_live.png``. The machine is shared:
the exponents are what to read.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FIGURES = ROOT / "docs" / "figures"

#: method/engine -> (largest n, horizon in s for n <= 300, horizon beyond)
METHODS = {
    "rk4 numba, metrics only (run_batch)": (10_000, 1.0, 0.2),
    "rk4 numba, recorded (simulate)": (3000, 1.0, 0.2),
    "rk4 numpy reference (simulate)": (1000, 0.2, 0.02),
    "sampled numba, metrics only (run_batch)": (3000, 1.0, 0.2),
    "continuous, DOP853 + compiled rhs (simulate)": (1000, 1.0, 0.1),
}

ROBOT_CHILD = r'''
import json, resource, sys, time
sys.path.insert(0, {here!r})
from run import _scenario
from unimarch.sim.batch import run_batch
from unimarch.sim.simulate import simulate
method, n, tf = {method!r}, {n}, {tf}
sc = _scenario(n)
c, p, x0 = sc.controller, sc.path, sc.initial_state
if method.startswith("rk4 numba, metrics"):
    fn = lambda t: run_batch([c], [p], x0[None], method="rk4", t_final=t)
elif method.startswith("rk4 numba, recorded"):
    fn = lambda t: simulate(c, p, x0, t, method="rk4", engine="numba")
elif method.startswith("rk4 numpy"):
    fn = lambda t: simulate(c, p, x0, t, method="rk4", engine="numpy")
elif method.startswith("sampled"):
    fn = lambda t: run_batch([c], [p], x0[None], method="sampled", t_final=t)
else:   # from rest the line slides on |xi| = delta, which continuous time refuses (SlidingError): hysteresis
    sc = sc.with_override("controller.delta_exit", 2 * sc.to_dict()["controller"]["delta"])
    c = sc.controller
    fn = lambda t: simulate(c, p, x0, t, method="continuous")
fn(0.02)
t0 = time.perf_counter()
fn(tf)
t = time.perf_counter() - t0
print(json.dumps({{"seconds": t, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
'''


def exponent(x, y) -> float:
    """Slope of log y against log x over the upper half of the points (at least two)."""
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    k = min(len(x) - 2, len(x) // 2) if len(x) > 2 else 0
    return float(np.polyfit(x[k:], y[k:], 1)[0])


def curve_robots(quick: bool, methods: str = "") -> dict:
    """Per method (those whose name contains ``methods``; all when empty) its points and fitted exponents."""
    sizes = [3, 10, 30, 100, 300, 1000, 3000, 10_000]
    out = {}
    for method, (largest, short, long) in METHODS.items():
        if methods not in method:
            continue
        pts = []
        for n in sizes:
            if n > largest or (quick and n > 1000):
                break
            tf = short if n <= 300 else long
            code = ROBOT_CHILD.format(here=str(HERE), method=method, n=n, tf=tf)
            got = json.loads(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                                            text=True).stdout.strip().splitlines()[-1])
            pts.append({"n": n, "horizon_s": tf, "seconds_per_simulated_s": got["seconds"] / tf,
                        "peak_rss_mb": got["peak_rss_mb"]})
            print(f"  {method:<48} n={n:<6} {got['seconds'] / tf:9.4g} s per simulated s  "
                  f"{got['peak_rss_mb']:7.0f} MB", flush=True)
        ns = [p["n"] for p in pts]
        out[method] = {"points": pts,
                       "time_exponent": exponent(ns, [p["seconds_per_simulated_s"] for p in pts]),
                       "memory_exponent": exponent(ns, [p["peak_rss_mb"] for p in pts])}
    return out


def _batch_args(R: int):
    from unimarch.config.presets import load_preset

    sc = load_preset("paper-4.1")
    x0s = np.repeat(sc.initial_state[None], R, 0)
    x0s[..., 3] += np.random.default_rng(1).normal(0, 0.1, (R, 3))
    return sc, x0s


def _chunk(first: int, stop: int, t_final: float) -> float:
    """Runs ``first .. stop`` of the sweep (a Dask task): their mean J, so the result travels back small."""
    import numba

    from unimarch.sim.batch import run_batch

    numba.set_num_threads(1)
    sc, x0s = _batch_args(stop)
    x0s = x0s[first:stop]
    b = run_batch([sc.controller] * len(x0s), [sc.path] * len(x0s), x0s, method="rk4", t_final=t_final)
    return float(np.mean(b.J_integral))


def curve_sweeps(quick: bool, max_runs: int = 1_000_000) -> dict:
    import resource

    import numba

    from unimarch.sim.batch import run_batch

    t_final = 0.2
    counts = [R for R in [10, 100, 1000, 10_000, 100_000] + ([] if quick else [1_000_000]) if R <= max_runs]
    work = lambda R: R * 3 * round(t_final / 0.001)  # noqa: E731 - robot-steps
    out = {"t_final": t_final}
    sc, x0s = _batch_args(10)
    run_batch([sc.controller] * 2, [sc.path] * 2, x0s[:2], method="rk4", t_final=0.01)
    for threads in (1, 2):
        numba.set_num_threads(threads)
        pts = []
        for R in counts:
            if threads == 1 and R > 100_000:
                break
            sc, x0s = _batch_args(R)
            t0 = time.perf_counter()
            run_batch([sc.controller] * R, [sc.path] * R, x0s, method="rk4", t_final=t_final)
            t = time.perf_counter() - t0
            pts.append({"runs": R, "seconds": t, "robot_steps_per_s": work(R) / t,
                        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
            print(f"  local, {threads} thread(s), {R:>8} runs: {t:8.3f} s", flush=True)
        out[f"local_{threads}_thread"] = {"points": pts, "time_exponent": exponent(counts[:len(pts)],
                                                                                  [p["seconds"] for p in pts])}
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    out["dask_2_workers"] = _dask_curve(counts, t_final, work)
    one = {p["runs"]: p["robot_steps_per_s"] for p in out["local_1_thread"]["points"]}
    for p in out["dask_2_workers"]["points"]:
        if p["runs"] in one:
            p["parallel_efficiency"] = p["robot_steps_per_s"] / (2 * one[p["runs"]])
    return out


def _dask_curve(counts, t_final, work) -> dict:
    from distributed import Client, LocalCluster

    pts = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(sys.path.insert, 0, str(HERE))
        client.gather(client.map(_chunk, [0, 0], [2, 2], [0.01, 0.01], pure=False))  # warm: imports, cache
        for R in counts:
            chunks = max(2, min(64, R // 5000))
            edges = np.linspace(0, R, chunks + 1).astype(int)
            t0 = time.perf_counter()
            client.gather(client.map(_chunk, edges[:-1].tolist(), edges[1:].tolist(), [t_final] * chunks,
                                     pure=False))
            t = time.perf_counter() - t0
            pts.append({"runs": R, "chunks": chunks, "seconds": t, "robot_steps_per_s": work(R) / t})
            print(f"  dask, 2 workers, {R:>8} runs: {t:8.3f} s", flush=True)
    return {"points": pts, "time_exponent": exponent(counts, [p["seconds"] for p in pts])}


def curve_live(quick: bool) -> dict:
    from live_bench import _core_step, scenario_of

    pts = []
    for n in [1, 3, 10, 30, 100, 300, 1000]:
        sc = scenario_of(n)
        state = np.random.default_rng(1).normal(size=(n, 4))
        state[:, 2] = 0.5
        us = _core_step(sc, state, "compiled", 200 if quick else 1000)
        pts.append({"robots": n, "tick_p50_us": float(np.median(us)), "tick_p99_us": float(np.percentile(us, 99))})
        print(f"  live tick, {n:>5} hosted robots: p50 {pts[-1]['tick_p50_us']:9.1f} us", flush=True)
    return {"points": pts, "time_exponent": exponent([p["robots"] for p in pts], [p["tick_p50_us"] for p in pts])}


def figures(res: dict) -> None:
    sys.path.insert(0, str(ROOT / "src"))
    from unimarch.viz.files import atomic_savefig
    from unimarch.viz.style import subplots

    FIGURES.mkdir(parents=True, exist_ok=True)
    if "robots" in res:
        fig, (a, b) = subplots(1, 2, figsize=(11, 4.2))
        for method, c in res["robots"].items():
            if not isinstance(c, dict) or len(c.get("points", ())) < 2:  # the run's notes; a curve of one point
                continue
            n = [p["n"] for p in c["points"]]
            a.loglog(n, [p["seconds_per_simulated_s"] for p in c["points"]], "o-",
                     label=f"{method} (∝ n^{c['time_exponent']:.2f})")
            b.loglog(n, [p["peak_rss_mb"] for p in c["points"]], "o-",
                     label=f"{method} (∝ n^{c['memory_exponent']:.2f})")
        a.set(xlabel="robots n", ylabel="wall time per simulated second (s)", title="one run")
        b.set(xlabel="robots n", ylabel="peak RSS of the process (MB)", title="memory (imports included)")
        a.legend(fontsize=6.5)
        b.legend(fontsize=6.5)
        atomic_savefig(fig, FIGURES / "cost_robots.png")
    if "sweeps" in res:
        fig, (a, b) = subplots(1, 2, figsize=(11, 4.2))
        for key, label in (("local_1_thread", "one process, 1 thread"), ("local_2_thread", "one process, 2 threads"),
                           ("dask_2_workers", "local Dask cluster, 2 workers")):
            c = res["sweeps"][key]
            R = [p["runs"] for p in c["points"]]
            a.loglog(R, [p["seconds"] for p in c["points"]], "o-", label=f"{label} (∝ R^{c['time_exponent']:.2f})")
        eff = [(p["runs"], p["parallel_efficiency"]) for p in res["sweeps"]["dask_2_workers"]["points"]
               if "parallel_efficiency" in p]
        if eff:
            b.semilogx(*zip(*eff, strict=True), "o-")
        b.set(xlabel="runs R", ylabel="rate(2 workers) / (2 rate(1 thread))", title="Dask parallel efficiency",
              ylim=(0, 1.1))
        a.set(xlabel="runs R (paper-4.1, 0.2 s each)", ylabel="wall time (s)", title="sweeps")
        a.legend(fontsize=7)
        atomic_savefig(fig, FIGURES / "cost_sweeps.png")
    if "live" in res:
        fig, a = subplots(figsize=(5.5, 4.2))
        c = res["live"]
        a.loglog([p["robots"] for p in c["points"]], [p["tick_p50_us"] for p in c["points"]], "o-",
                 label=f"median tick (∝ n^{c['time_exponent']:.2f})")
        a.loglog([p["robots"] for p in c["points"]], [p["tick_p99_us"] for p in c["points"]], "s--", label="p99")
        a.set(xlabel="hosted robots", ylabel="controller tick (µs)", title="live controller, compiled laws")
        a.legend(fontsize=7)
        atomic_savefig(fig, FIGURES / "cost_live.png")


def main() -> int:
    args = sys.argv[1:]
    quick = "--quick" in args
    only = args[args.index("--only") + 1].split(",") if "--only" in args else ["robots", "sweeps", "live"]
    load_before = os.getloadavg()
    target = HERE / "cost_results.json"
    res = json.loads(target.read_text()) if target.exists() else {}
    max_runs = int(args[args.index("--max-runs") + 1]) if "--max-runs" in args else 1_000_000
    methods = args[args.index("--methods") + 1] if "--methods" in args else ""   # e.g. "continuous": only those
    curves = (("robots", lambda q: curve_robots(q, methods)), ("sweeps", lambda q: curve_sweeps(q, max_runs)),
              ("live", curve_live))
    for name, fn in curves:
        if name in only:
            print(name, flush=True)
            got = fn(quick) | {"load_average": [load_before, os.getloadavg()],
                               "when": time.strftime("%Y-%m-%d %H:%M"), "quick": quick}
            res[name] = (res.get(name, {}) | got) if name == "robots" and methods else got   # a subset: merged
            # written after each curve: a long run stopped later keeps what it measured
            tmp = target.with_name(target.name + ".tmp")
            tmp.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
            os.replace(tmp, target)
    figures(res)
    print(f"load average before {load_before}, after {os.getloadavg()}; wrote {target} and {FIGURES}/cost_*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
