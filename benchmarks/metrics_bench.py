"""The compiled kernels' speed before and after the metrics moved to the method's own points.

Before: the metrics were accumulated at the output points only (J and peaks; no proximity). After: at
every RK4 step / 10 points per control period, with the peaks of xi and the wheel speeds, the settling
time and the closest pair (all pairs per point in the scalar and SIMD kernels, a sorted sweep on the
robot lanes). Both versions run in the same invocation, alternately in fresh worker processes (the
baseline's sources are taken from git, ``--baseline``, by default the merge base with ``main``), each
case a median of repeats after a warm-up (compilation excluded), one numba thread. Written to
``benchmarks/metrics_results.json`` (atomically); ratios are after / before of medians over rounds. The
machine may be shared: read ratios, not absolute numbers.

    python benchmarks/metrics_bench.py [--baseline REF] [--rounds 2] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "metrics_results.json"


def _cases(quick: bool):
    """(name, kwargs of run_batch without the runs, R, n, law, repeats)."""
    tf = 5.0 if quick else 20.0
    return [
        ("paper 4.1, 1 run, rk4 1 ms, output 2 ms (scalar)", {"method": "rk4", "t_final": tf, "dt": 0.001,
                                                               "output_dt": 0.002}, 1, 3, "eta1", 9),
        ("paper 4.1, 1 run, rk4 1 ms, output 20 ms (scalar)", {"method": "rk4", "t_final": tf, "dt": 0.001,
                                                                "output_dt": 0.02}, 1, 3, "eta1", 9),
        ("256 runs n=3, rk4 1 ms (SIMD blocks)", {"method": "rk4", "t_final": tf, "dt": 0.001,
                                                   "output_dt": 0.002}, 256, 3, "eta1", 5),
        ("64 runs n=3, sampled 20 ms, output 2 ms (scalar)", {"method": "sampled", "t_final": tf,
                                                              "control_period": 0.02, "output_dt": 0.002},
         64, 3, "eta1", 5),
        ("64 runs n=3, sampled 20 ms, output 20 ms (scalar)", {"method": "sampled", "t_final": tf,
                                                               "control_period": 0.02, "output_dt": 0.02},
         64, 3, "eta1", 5),
        ("32 runs n=10 chain, rk4 1 ms (SIMD blocks)", {"method": "rk4", "t_final": tf, "dt": 0.001,
                                                         "output_dt": 0.002}, 32, 10, "eta2", 5),
        ("chain n=1000, rk4 1 ms (robot lanes, eta1)", {"method": "rk4", "t_final": tf, "dt": 0.001,
                                                        "output_dt": 0.002}, 1, 1000, "eta1", 3),
    ]


def _scenario(n: int, law: str):
    import numpy as np

    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario

    data = load_preset("paper-4.1").to_dict()
    data["controller"]["law"] = law
    if n != 3:
        data["formation"] = {"kind": "line", "spacing": 0.3}
        rng = np.random.default_rng(0)
        data["robots"] = [{"x": -0.3 * (n - 1 - k) + float(rng.normal(0, 0.02)), "y": float(rng.normal(0, 0.02)),
                           "xi": 0.0, "theta": 0.0} for k in range(n)]
    return Scenario.from_dict(data)


def worker(quick: bool) -> dict:
    """Time every case with the ``unimarch`` on ``sys.path``; prints nothing, returns {case: seconds}."""
    import numba
    import numpy as np

    from unimarch.sim.batch import run_batch

    numba.set_num_threads(1)
    out = {}
    for name, kw, R, n, law, repeats in _cases(quick):
        sc = _scenario(n, law)
        x0s = np.repeat(sc.initial_state[None], R, 0)
        x0s[..., 3] += np.random.default_rng(1).normal(0, 0.1, (R, n))
        args = ([sc.controller] * R, [sc.path] * R, x0s)
        run_batch(*args, **{**kw, "t_final": 0.1})  # warm-up: compilation or cache load
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            run_batch(*args, **kw)
            times.append(time.perf_counter() - t0)
        out[name] = statistics.median(times)
    return out


def _baseline_tree(ref: str, into: Path) -> Path:
    """The ``src`` folder of git revision ``ref``, extracted under ``into``."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "src"], check=True, capture_output=True).stdout
    tar = into / "src.tar"
    tar.write_bytes(blob)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    return into / "src"


def _run_worker(src: Path, quick: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_NUM_THREADS": "1"}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker"] + (["--quick"] if quick else [])
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir())
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="git revision of the 'before' kernels (default: merge base "
                                                      "with main)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="5 s horizons instead of 20 s")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(a.quick)))
        return 0
    base = a.baseline or subprocess.run(["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], check=True,
                                        capture_output=True, text=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        before_src = _baseline_tree(base, Path(tmp))
        after_src = ROOT / "src"
        rounds = {"before": [], "after": []}
        for _ in range(a.rounds):
            rounds["before"].append(_run_worker(before_src, a.quick))
            rounds["after"].append(_run_worker(after_src, a.quick))
    rows = []
    for name, *_ in _cases(a.quick):
        before = statistics.median(r[name] for r in rounds["before"])
        after = statistics.median(r[name] for r in rounds["after"])
        rows.append({"case": name, "before_s": before, "after_s": after, "after_over_before": after / before,
                     "before_rounds": [r[name] for r in rounds["before"]],
                     "after_rounds": [r[name] for r in rounds["after"]]})
    result = {"info": {"baseline": base, "after": head, "after_worktree_dirty": bool(subprocess.run(
        ["git", "-C", str(ROOT), "status", "--porcelain", "src"], capture_output=True, text=True).stdout.strip()),
        "python": platform.python_version(), "cpus": os.cpu_count(), "load_average": os.getloadavg(),
        "numba_threads": 1, "quick": a.quick, "rounds": a.rounds,
        "note": "medians of repeats after a warm-up, then the median over rounds; shared machine: read the ratios"},
        "results": rows}
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, OUT)
    width = max(len(r["case"]) for r in rows)
    print(f"{'case':<{width}}  before (s)  after (s)  after/before")
    for r in rows:
        print(f"{r['case']:<{width}}  {r['before_s']:10.4f}  {r['after_s']:9.4f}  {r['after_over_before']:12.2f}")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
