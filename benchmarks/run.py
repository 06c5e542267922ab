"""Speed and memory of the compiled engine against the numpy reference, measured in the same process.

`make bench` runs this; it writes benchmarks/results.json (atomically) and prints a table. Every timing
is the median of several repeats after a warm-up (compilation and cache load excluded). The numpy
reference is too slow to run the long cases in full, so it runs a shorter horizon of the same case and
is scaled linearly in the number of steps (stated in the table as "ref scaled from ...").
The machine may be shared with other jobs: read the numbers as indications, compare ratios.

``--compile``: only each entry kernel compiled alone into an empty cache (benchmarks/compile_results.json;
``--only rk4_run,sampled_run``: those kernels, their rows replaced in the file);
``--cli``: only the whole-process ``unimarch run`` cases with their baselines (benchmarks/cli_results.json);
``--first-run``: only the first run with an empty kernel cache against a warm one
(benchmarks/first_run_results.json); both flags: benchmarks/cli_first_run_results.json. ``--quick``: fewer
repeats.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BIN = Path(sys.executable).parent


def _median_time(fn, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def _scenario(n: int = 3):
    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario

    sc = load_preset("paper-4.1")
    if n == 3:
        return sc
    data = sc.to_dict()
    data["formation"] = {"kind": "line", "spacing": 0.3}
    rng = np.random.default_rng(0)
    data["robots"] = [
        {
            "x": -0.3 * (n - 1 - k) + float(rng.normal(0, 0.02)),
            "y": float(rng.normal(0, 0.02)),
            "xi": 0.0,
            "theta": 0.0,
        }
        for k in range(n)
    ]
    return Scenario.from_dict(data)


def bench_paper(results: list, repeats: int) -> None:
    from unimarch.sim.batch import run_batch
    from unimarch.sim.simulate import simulate

    sc = _scenario()
    c, p, x0 = sc.controller, sc.path, sc.initial_state
    steps = 20_000
    work = 3 * steps
    run_batch([c], [p], x0[None], method="rk4", t_final=20.0)
    simulate(c, p, x0, 20.0, method="rk4", engine="numba")
    t_kernel, _ = _median_time(lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0), 9)
    t_full, _ = _median_time(lambda: simulate(c, p, x0, 20.0, method="rk4", engine="numba"), 7)
    t_ref, _ = _median_time(lambda: simulate(c, p, x0, 2.0, method="rk4", engine="numpy"), 3)
    t_ref *= 10
    from rk4_limit import limit_case

    limit = limit_case(c, p, x0, 20.0)
    limit()  # compiles (not cached)
    t_limit, _ = _median_time(limit, 9)
    for name, t in (
        ("paper 4.1 run, metrics only (run_batch)", t_kernel),
        ("paper 4.1 run, full SimulationResult (simulate)", t_full),
        ("  per-core limit: the same RK4 loop compiled, no metrics (rk4_limit.py)", t_limit),
    ):
        results.append(
            {
                "case": name,
                "n": 3,
                "runs": 1,
                "threads": 1,
                "seconds": t,
                "robot_steps_per_s": work / t,
                "numpy_ref_seconds": t_ref,
                "speedup_vs_numpy": t_ref / t,
                "ref_note": "ref scaled from 2 s",
                "over_per_core_limit": t / t_limit,
                "target": "<= 0.005 s" if t is not t_limit else "-",
                "met": t <= 0.005 if t is not t_limit else None,
            }
        )


def bench_chain(results: list, repeats: int) -> None:
    """One chain of n = 1000 under eta1 and under eta2 on the robot-lane kernel, each against its own
    numpy reference measured here (the numpy eta2 walks the chain level by level, ~0.7 s per step, so it
    runs a shorter horizon); the scalar kernel's eta2 time is informational (1 repeat, no target)."""
    from unimarch.sim.batch import run_batch
    from unimarch.sim.simulate import simulate

    n = 1000
    base = _scenario(n)

    def row(case, t, t_ref, ref_note, informational=False):
        return {
            "case": case,
            "n": n,
            "runs": 1,
            "threads": 1,
            "seconds": t,
            "robot_steps_per_s": n * 20_000 / t,
            "numpy_ref_seconds": t_ref,
            "speedup_vs_numpy": t_ref / t,
            "ref_note": ref_note,
            "target": "-" if informational else "<= 1 s",
            "met": None if informational else t <= 1.0,
        }

    for law, ref_horizon, ref_repeats in (("eta1", 0.1, 2), ("eta2", 0.01, 1)):
        sc = base.with_override("controller.law", law)
        c, p, x0 = sc.controller, sc.path, sc.initial_state
        run_batch([c], [p], x0[None], method="rk4", t_final=0.1)  # warm-up (compilation, cache load)
        t, _ = _median_time(lambda c=c, p=p, x0=x0: run_batch([c], [p], x0[None], method="rk4", t_final=20.0),
                            repeats)
        t_ref, _ = _median_time(
            lambda c=c, p=p, x0=x0, tf=ref_horizon: simulate(c, p, x0, tf, method="rk4", engine="numpy"),
            ref_repeats,
        )
        t_ref *= 20.0 / ref_horizon
        note = f"ref scaled from {ref_horizon:g} s" + ("; ref 1 repeat" if ref_repeats == 1 else "")
        results.append(row(f"chain n=1000, 20 s at 1 ms ({law}), robot-lane kernel", t, t_ref, note))
    # c, p, x0, t_ref, note: the eta2 case
    run_batch([c], [p], x0[None], method="rk4", t_final=0.1, kernel="scalar")
    t, _ = _median_time(lambda: run_batch([c], [p], x0[None], method="rk4", t_final=20.0, kernel="scalar"), 1)
    results.append(row("  informational: same (eta2), scalar kernel", t, t_ref, f"{note}; kernel 1 repeat", True))


#: a child process: one line formation of n robots, eta1, 20 s at 1 ms on the robot lanes; prints the run's
#: seconds (after a short warm-up run) and its peak RSS
LARGE_CHAIN = """
import json, resource, sys, time
sys.path.insert(0, {here!r})
from run import _scenario
from unimarch.sim.batch import run_batch
sc = _scenario({n})
c, p, x0 = sc.controller, sc.path, sc.initial_state
run_batch([c], [p], x0[None], method="rk4", t_final=0.01)
t0 = time.perf_counter()
b = run_batch([c], [p], x0[None], method="rk4", t_final=20.0)
t = time.perf_counter() - t0
print(json.dumps({{"seconds": t, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "min_distance": float(b.min_distance[0])}}))
"""


def bench_large(results: list, n: int = 10_000) -> None:
    """One formation of ``n`` robots (the chain of :func:`bench_chain`), 20 s at 1 ms, robot lanes, in a
    process of its own: time of the run and the process's peak memory (imports and path table included)."""
    out = subprocess.run([sys.executable, "-c", LARGE_CHAIN.format(here=str(HERE), n=n)], check=True,
                         capture_output=True, text=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    results.append({"case": f"chain n={n}, 20 s at 1 ms (eta1), robot-lane kernel, 1 run", "n": n, "runs": 1,
                    "threads": 1, "seconds": got["seconds"], "robot_steps_per_s": n * 20_000 / got["seconds"],
                    "peak_rss_mb": got["peak_rss_mb"], "target": "-", "met": None,
                    "ref_note": "process peak RSS incl. imports"})


def bench_batch(results: list, repeats: int, ref_rate: float) -> None:
    import numba

    from unimarch.sim.batch import run_batch

    sc = _scenario()
    R = 1000
    x0s = np.repeat(sc.initial_state[None], R, 0)
    x0s[..., 3] += np.random.default_rng(1).normal(0, 0.1, (R, 3))
    ctrls, paths = [sc.controller] * R, [sc.path] * R
    work = R * 3 * 20_000
    run_batch(ctrls[:2], paths[:2], x0s[:2], method="rk4", t_final=0.1)
    for threads, target in ((1, 2.5e7), (min(2, numba.config.NUMBA_NUM_THREADS), 5e7)):
        numba.set_num_threads(threads)
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        t, times = _median_time(lambda: run_batch(ctrls, paths, x0s, method="rk4", t_final=20.0), repeats)
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cores = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) / sum(times)
        rate = work / t
        results.append(
            {
                "case": f"batch 1000 x n=3, 20 s, 1 ms, {threads} thr, SIMD (got {cores:.2f} cores)",
                "effective_cores": cores,
                "n": 3,
                "runs": R,
                "threads": threads,
                "seconds": t,
                "robot_steps_per_s": rate,
                "numpy_ref_seconds": work / ref_rate,
                "speedup_vs_numpy": rate / ref_rate,
                "ref_note": "ref = per-run numpy rate of the paper run",
                "target": f">= {target:.2g}/s",
                "met": rate >= target,
            }
        )
    numba.set_num_threads(1)
    run_batch(ctrls[:2], paths[:2], x0s[:2], method="rk4", t_final=0.1, kernel="scalar")
    t, _ = _median_time(lambda: run_batch(ctrls, paths, x0s, method="rk4", t_final=20.0, kernel="scalar"), 1)
    results.append(
        {
            "case": "  informational: same, 1 thread, scalar kernel",
            "n": 3,
            "runs": R,
            "threads": 1,
            "seconds": t,
            "robot_steps_per_s": work / t,
            "numpy_ref_seconds": work / ref_rate,
            "speedup_vs_numpy": work / t / ref_rate,
            "ref_note": "1 repeat; the kernel a batch would use without SIMD blocks",
            "target": "-",
            "met": None,
        }
    )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def bench_compile(results: list) -> None:
    """Cold start: every kernel compiled into an empty numba cache (what a fresh CI clone pays once).

    The six kinds of run of the paper's preset: RK4 and sampled-data, one run and a batch of two (scalar),
    SIMD blocks, robot lanes. The row keeps its name; since the sixth session of issue 23 a batch of scalar
    runs calls the run's kernel on threads instead of a ``prange`` wrapper of its own, so the six runs
    compile four kernels (``rk4_run``, ``sampled_run``, ``rk4_blocks``, ``robot_lanes_rk4``)."""
    code = (
        "import numpy as np; from unimarch.config.presets import load_preset;"
        "from unimarch.sim.batch import run_batch;"
        "s = load_preset('paper-4.1'); c, p, x = s.controller, s.path, s.initial_state;"
        "[run_batch([c] * r, [p] * r, np.repeat(x[None], r, 0), method=m, t_final=0.1, kernel=k)"
        " for m, k, r in (('rk4', 'scalar', 1), ('rk4', 'scalar', 2), ('sampled', 'scalar', 1),"
        " ('sampled', 'scalar', 2), ('rk4', 'simd', 2), ('rk4', 'lanes', 1))]"
    )
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": tmp}
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=env)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=env)
        warm = time.perf_counter() - t0
    results.append(
        {
            "case": "compile all 6 kernels, empty cache (process incl. imports)",
            "seconds": cold,
            "target": "<= 60 s",  # issue 23, item 5
            "met": cold <= 60,
        }
    )
    results.append({"case": "same, warm on-disk cache", "seconds": warm, "target": "-", "met": None})


#: how a child compiles each entry kernel (and its compiled callees) into an empty cache
COMPILE_CASES = {
    "closed_loop_rhs": "compiled_rhs(c, p)",
    "rk4_run": "run_batch([c], [p], x[None], method='rk4', t_final=0.1, kernel='scalar')",
    "sampled_run": "run_batch([c], [p], x[None], method='sampled', t_final=0.1, kernel='scalar')",
    "rk4_blocks": "run_batch([c] * 2, [p] * 2, np.repeat(x[None], 2, 0), method='rk4', t_final=0.1, kernel='simd')",
    "robot_lanes_rk4": "run_batch([c], [p], x[None], method='rk4', t_final=0.1, kernel='lanes')",
    "graph_rk4_run": ("g = load_preset('graph-5'); run_batch([g.controller], [g.path], g.initial_state[None], "
                      "method='rk4', t_final=0.1, kernel='scalar')"),
    "graph_sampled_run": ("g = load_preset('graph-5'); run_batch([g.controller], [g.path], g.initial_state[None], "
                          "method='sampled', t_final=0.1, kernel='scalar')"),
    # from SWEEP_FROM (24) robots: the closest pair by the sweep (a line of 24 robots, a wedge graph of 30)
    "rk4_run_swept": ("g = big('line', 24); run_batch([g.controller], [g.path], g.initial_state[None], "
                      "method='rk4', t_final=0.1, kernel='scalar')"),
    "sampled_run_swept": ("g = big('line', 24); run_batch([g.controller], [g.path], g.initial_state[None], "
                          "method='sampled', t_final=0.1, kernel='scalar')"),
    "graph_rk4_run_swept": ("g = big('wedge', 30); run_batch([g.controller], [g.path], g.initial_state[None], "
                            "method='rk4', t_final=0.1, kernel='scalar')"),
    "graph_sampled_run_swept": ("g = big('wedge', 30); run_batch([g.controller], [g.path], g.initial_state[None], "
                                "method='sampled', t_final=0.1, kernel='scalar')"),
}

#: the large formations of :data:`COMPILE_CASES` (the robots a little off a line, at rest)
_BIG = """
def big(kind, n):
    from unimarch.config.scenario import Scenario
    d = load_preset('paper-4.1').to_dict()
    d['formation'] = {'kind': 'line', 'spacing': 0.3} if kind == 'line' else {
        'kind': 'wedge', 'spacing': 0.3, 'neighbours': 'two-ahead'}
    d['robots'] = [{'x': -0.2 * (n - 1 - k), 'y': 0.03 * (k % 5 - 2), 'xi': 0.0, 'theta': 0.0} for k in range(n)]
    return Scenario.from_dict(d)
"""


def bench_compile_each(results: list, only: list[str] | None = None) -> None:
    """Each entry kernel compiled alone into an empty ``NUMBA_CACHE_DIR`` (a process each, as a first run
    that calls only it): wall time of the process and CPU seconds of the compile (after the imports; what
    an idle machine of this kind would wait, and what ``ENTRY_KERNELS`` quotes). ``only``: these kernels
    (names of :data:`COMPILE_CASES`), in that order."""
    head = ("import time, numpy as np\nfrom unimarch.config.presets import load_preset\n"
            "from unimarch.sim.batch import compiled_rhs, run_batch\n"
            "s = load_preset('paper-4.1'); c, p, x = s.controller, s.path, s.initial_state\n" + _BIG +
            "t0 = time.process_time()\n")
    unknown = sorted(set(only or ()) - set(COMPILE_CASES))
    if unknown:
        raise SystemExit(f"--only: unknown kernels {unknown}; known: {', '.join(COMPILE_CASES)}")
    for name in only or COMPILE_CASES:
        call = COMPILE_CASES[name]
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", head + call + "\nprint(time.process_time() - t0)"],
                                 check=True, capture_output=True, text=True, env={**os.environ, "NUMBA_CACHE_DIR": tmp})
            wall = time.perf_counter() - t0
        cpu = float(out.stdout.strip().splitlines()[-1])
        results.append({"case": f"compile {name} alone, empty cache", "seconds": wall, "compile_cpu_seconds": cpu,
                        "load_average": os.getloadavg(), "target": "<= 60 s", "met": cpu <= 60})
        print(f"{name:<18} wall {wall:7.1f} s  compile CPU {cpu:6.1f} s  load {os.getloadavg()[0]:.1f}", flush=True)


def bench_sweep_memory(results: list) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            str(BIN / "unimarch"),
            "sweep",
            "paper-4.1",
            "--runs",
            "10000",
            "--seed",
            "1",
            "--set",
            "simulation.t_final=5",
            "--out",
            f"{tmp}/sweep",
            "--quiet",
            "--no-figures",
        ]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    results.append(
        {
            "case": "sweep 1e4 runs (paper 4.1, t_f = 5 s, rk4), peak RSS",
            "n": 3,
            "runs": 10_000,
            "threads": None,
            "seconds": wall,
            "robot_steps_per_s": 10_000 * 3 * 5000 / wall,
            "peak_rss_mb": peak_mb,
            "target": "< 1024 MB",
            "met": peak_mb < 1024,
            "ref_note": "whole process incl. start-up",
        }
    )


def _process(cmd, env=None) -> float:
    """Run ``cmd``; its CPU seconds (user + system of the process and the children it waited for).

    ``PYTHONDONTWRITEBYTECODE`` is removed from the child's environment: with it set, every module
    without a ``__pycache__`` is compiled from source in every repeat (~0.1-0.15 s for the package),
    which users, who write bytecode, do not pay."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run(cmd, check=True, capture_output=True, env={**child, **(env or {})})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def bench_cli(results: list, repeats: int = 5) -> None:
    """Whole ``unimarch run`` processes (start-up, simulation, data files, figures, report), warm caches.

    The default run is the 1.5 s target; beside it, measured in the same session and interleaved with it
    (one repeat of every case per round, so a change of the machine's load reaches every case alike),
    baselines that show what part of the run is what: an empty interpreter, ``import unimarch``, the imports
    the default run cannot avoid (numpy, scipy.integrate, numba with its first cached call, matplotlib's
    pyplot), the same command with the figures drawn serially in the main process
    (``UNIMARCH_FIGURE_WORKERS=0``) and with ``--no-plots``. Ratios to these are what to compare between
    sessions; the machine is shared. The children run without ``PYTHONDONTWRITEBYTECODE`` (see
    :func:`_process`): the warm-up round writes the bytecode caches, as a user's first run does."""
    py = str(BIN / "python")
    exe = str(BIN / "unimarch")
    floor = ("import numpy, scipy.integrate, numba\n@numba.njit(cache=True)\ndef f(x):\n    return x\n"
             "f(1)\nimport matplotlib.pyplot")
    with tempfile.TemporaryDirectory() as tmp:
        rk4 = ["--set", "simulation.method='rk4'"]
        run = [exe, "run", "--out", f"{tmp}/r", "--force"]
        Path(f"{tmp}/floor.py").write_text(floor + "\n", encoding="utf-8")  # numba caches file functions only
        cases = (
            ("unimarch run (default: continuous, figures)", run, {}, 1.5),
            ("  baseline: python -c pass", [py, "-c", "pass"], {}, None),
            ("  baseline: python -c 'import unimarch'", [py, "-c", "import unimarch"], {}, None),
            ("  baseline: numpy, scipy.integrate, numba call, pyplot", [py, f"{tmp}/floor.py"],
             {"NUMBA_CACHE_DIR": f"{tmp}/floor"}, None),
            ("  baseline: same run, figures drawn serially", run, {"UNIMARCH_FIGURE_WORKERS": "0"}, None),
            ("  baseline: same run, two figure workers", run, {"UNIMARCH_FIGURE_WORKERS": "2"}, None),
            ("  baseline: same run, --no-plots", [*run, "--no-plots"], {}, None),
            ("unimarch run, rk4 (figures)", [*run, *rk4], {}, 1.5),
            ("unimarch run --no-plots, rk4", [*run, *rk4, "--no-plots"], {}, None),
        )
        for _, cmd, env, _ in cases:  # warm-up: caches (kernels, fonts), page cache
            _process(cmd, env)
        times: list[list[float]] = [[] for _ in cases]
        cpus: list[list[float]] = [[] for _ in cases]
        for _ in range(repeats):
            for k, (_, cmd, env, _) in enumerate(cases):
                t0 = time.perf_counter()
                cpus[k].append(_process(cmd, env))
                times[k].append(time.perf_counter() - t0)
    for (label, _, _, target), all_times, all_cpu in zip(cases, times, cpus, strict=True):
        t = statistics.median(all_times)
        results.append(
            {
                "case": f"{label}: process, warm",
                "seconds": t,
                "all_seconds": all_times,
                "cpu_seconds": statistics.median(all_cpu),
                "all_cpu_seconds": all_cpu,
                "load_average": os.getloadavg(),
                # per round (the cases of a round ran within seconds of each other), then the median
                "default_run_over_this": statistics.median(d / x for d, x in zip(times[0], all_times, strict=True)),
                "default_run_over_this_cpu": statistics.median(d / x for d, x in zip(cpus[0], all_cpu, strict=True)),
                "target": f"<= {target} s" if target else "baseline",
                "met": t <= target if target else None,
            }
        )


#: the commands of :func:`bench_first_run`: the default run and an rk4 run, figures included
FIRST_RUN_COMMANDS = {"default": [], "rk4": ["--set", "simulation.method='rk4'"]}


def bench_first_run(results: list, repeats: int = 3) -> None:
    """The first run after installing: ``unimarch run`` with an empty kernel cache (``NUMBA_CACHE_DIR`` a
    new folder each repeat), then the same command warm (the folder the cold run filled), for the default
    command and for an rk4 run. Whole processes; matplotlib's font cache is warm (only the kernels are
    cold). Also checks that the cold run printed the first-compile notice and the warm one did not."""
    exe = str(BIN / "unimarch")
    for name, extra in FIRST_RUN_COMMANDS.items():
        cold, warm = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                cmd = [exe, "run", *extra, "--out", f"{tmp}/r", "--force"]
                env = {**os.environ, "NUMBA_CACHE_DIR": f"{tmp}/numba"}
                for times, said in ((cold, True), (warm, False)):
                    t0 = time.perf_counter()
                    proc = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
                    times.append(time.perf_counter() - t0)
                    if ("first run: compiling" in proc.stderr) != said:
                        raise SystemExit(f"first-run notice {'missing' if said else 'unexpected'}: {proc.stderr}")
        extra_cost = [c - w for c, w in zip(cold, warm, strict=True)]  # paired: the load changes slowly
        for label, times in (("cold (empty kernel cache)", cold), ("warm", warm),
                             ("cold - warm of the same repeat", extra_cost)):
            judged = (name, label) == ("rk4", "cold (empty kernel cache)")  # issue 23, item 5: <= 10 s
            results.append(
                {
                    "case": f"first run: unimarch run, {name}, {label}",
                    "seconds": statistics.median(times),
                    "all_seconds": times,
                    "target": "<= 10 s" if judged else "-",
                    "met": statistics.median(times) <= 10 if judged else None,
                }
            )


def _write(name: str, results: list, info: dict) -> Path:
    target = HERE / name
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps({"info": info, "results": results}, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, target)
    return target


def _info(load_before) -> dict:
    import numba

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average_before": load_before,
        "load_average": os.getloadavg(),
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "svml": svml_state(),
        "note": "medians of repeats after warm-up; the machine is shared with other jobs",
    }


def svml_state() -> dict:
    import numba

    out = {"numba": numba.__version__, "USING_SVML": bool(numba.config.USING_SVML)}
    try:
        import llvmlite.binding as llvm

        flag = getattr(llvm, "has_svml", False)
        out["llvmlite_svml_patched"] = bool(flag() if callable(flag) else flag)
    except Exception:  # noqa: BLE001 - informational only
        out["llvmlite_svml_patched"] = None
    return out


def main() -> int:
    quick = "--quick" in sys.argv
    repeats = 2 if quick else 5
    load_before = os.getloadavg()
    results: list[dict] = []
    if "--compile" in sys.argv:  # per entry kernel, into compile_results.json
        only = sys.argv[sys.argv.index("--only") + 1].split(",") if "--only" in sys.argv else None
        bench_compile_each(results, only)
        if only and (HERE / "compile_results.json").exists():  # a subset: replaces its rows, keeps the others
            saved = json.loads((HERE / "compile_results.json").read_text(encoding="utf-8"))["results"]
            fresh = {r["case"] for r in results}
            results = [r for r in saved if r["case"] not in fresh] + results
        print(f"load average before {load_before}, after {os.getloadavg()}; wrote "
              f"{_write('compile_results.json', results, _info(load_before))}")
        return 0
    # whole-process cases only, each into its own file (results.json untouched)
    if "--cli" in sys.argv or "--first-run" in sys.argv:
        if "--cli" in sys.argv:
            bench_cli(results, repeats)
        if "--first-run" in sys.argv:
            bench_first_run(results, 2 if quick else 3)
        name = "cli_results.json" if "--first-run" not in sys.argv else "first_run_results.json"
        if "--cli" in sys.argv and "--first-run" in sys.argv:
            name = "cli_first_run_results.json"
        target = _write(name, results, _info(load_before))
        for r in results:
            ratio = f"  (default run = {r['default_run_over_this']:.2f} x this)" if "default_run_over_this" in r else ""
            if "default_run_over_this_cpu" in r:
                ratio += f"  CPU {r['cpu_seconds']:.3f} s (default run = {r['default_run_over_this_cpu']:.2f} x this)"
            print(f"{r['case']:<72} {r['seconds']:>8.3f} s  {r['target']}{ratio}")
        print(f"load average before {load_before}, after {os.getloadavg()}; wrote {target}")
        return 0
    bench_paper(results, repeats)
    ref_rate = 3 * 20_000 / results[0]["numpy_ref_seconds"]
    bench_chain(results, 3 if not quick else 1)
    bench_batch(results, 3 if not quick else 1, ref_rate)
    bench_large(results)
    if not quick:
        bench_sweep_memory(results)
        bench_cli(results)
        bench_first_run(results)
        bench_compile(results)
    info = _info(load_before)
    target = _write("results.json", results, info)
    print(f"{'case':<62} {'median s':>10} {'robot-steps/s':>14} {'x numpy':>9}  target        met")
    for r in results:
        rate = f"{r['robot_steps_per_s']:.3g}" if r.get("robot_steps_per_s") else "-"
        sp = f"{r['speedup_vs_numpy']:.0f}" if r.get("speedup_vs_numpy") else "-"
        extra = f"  peak RSS {r['peak_rss_mb']:.0f} MB" if "peak_rss_mb" in r else ""
        extra += f"  {r['over_per_core_limit']:.2f} x the per-core limit" if "over_per_core_limit" in r else ""
        print(
            f"{r['case']:<62} {r['seconds']:>10.4g} {rate:>14} {sp:>9}  {r['target']:<13} "
            f"{'-' if r['met'] is None else 'yes' if r['met'] else 'NO'}{extra}"
        )
    print(f"load average {info['load_average']}, SVML {info['svml']}; wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
