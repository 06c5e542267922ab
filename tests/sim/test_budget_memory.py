"""The memory estimate against the measured peak RSS of a run, its metrics and its data files (issue 19,
item 2), and the pieces that used to grow as n^2 or with the whole output: the final orientation spread and
the rows of timeseries.csv being formatted."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
from unimarch.model.switching import wrap_angle
from unimarch.sim.budget import estimate_run_bytes, run_points
from unimarch.sim.metrics import compute_metrics, orientation_spread
from unimarch.study.output import large_output_note, write_timeseries_csv


def _line(n: int, **simulation) -> Scenario:
    """A line of n robots, 0.3 m apart, from rest with small noise, on the paper's parabola (paper-4.1 gains)."""
    data = load_preset("paper-4.1").to_dict()
    if n != 3:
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
    data["simulation"].update(simulation)
    return Scenario.from_dict(data)


def _brute_spread(theta) -> float:
    return max((abs(float(wrap_angle(a - b))) for a, b in itertools.combinations(theta, 2)), default=0.0)


@given(st.lists(st.floats(-20.0, 20.0), min_size=0, max_size=40))
@example([0.0, np.pi])
@example([-np.pi, np.pi, 0.0])
@example([1.0, 1.0, 1.0])
@example([0.1, 0.1 + 2 * np.pi])
def test_orientation_spread_is_the_largest_wrapped_pairwise_difference(theta):
    assert orientation_spread(theta) == pytest.approx(_brute_spread(theta), abs=1e-12)


def test_compute_metrics_holds_no_array_per_pair_of_robots():
    """Before: one wrapped difference per pair over the output grid (n^2 T / 2 floats, 40 MB here)."""
    sc = _line(200, method="rk4", t_final=0.5, engine="numba")
    result = sc.run()
    T, n = result.modes.shape
    tracemalloc.start()
    compute_metrics(result, sc.robot)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    per_robot_sample = 8 * (T + result.samples.t.size)
    assert peak < 6 * n * per_robot_sample + 2e6, peak  # a few (K, n) temporaries; pairs would be ~n/2 times more


def test_timeseries_csv_formats_a_bounded_number_of_rows_at_a_time(tmp_path):
    """Before: ``chunk`` counted time samples, so 1000 robots formatted 1000 x chunk rows at once."""
    sc = _line(1000, method="rk4", t_final=0.05, dt=0.001, output_dt=0.001, engine="numba")
    result = sc.run()
    tracemalloc.start()
    write_timeseries_csv(result, tmp_path / "ts.csv", chunk=5_000)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rows = result.modes.size
    assert rows == 51_000
    assert peak < 8e6, peak  # 5000 rows of Python objects (~0.5 kB each); all 51000 rows were ~25 MB
    with (tmp_path / "ts.csv").open() as fh:
        assert sum(1 for _ in fh) == rows + 1


_MEASURE = r"""
import json, resource, sys, tempfile
from pathlib import Path
import numpy as np
from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
{line}
from unimarch.sim.metrics import compute_metrics
from unimarch.study.output import save_run
sc = _line({n}, **{sim!r})
r = sc.run()
m = compute_metrics(r, sc.robot)
with tempfile.TemporaryDirectory() as d:
    save_run(Path(d), sc.to_dict(), r, m, timeseries=True)  # the estimate counts timeseries.csv's rows
# VmHWM, the high-water mark of this process's own memory (ru_maxrss would also count the parent's pages,
# since Linux carries the maximum across the fork and exec that started this interpreter), less the shared
# libraries' file pages (RssFile): how many of those a process maps depends on what the page cache holds
# (numba's llvmlite took 55 MB in one checkout and 117 MB in a fresh one, the anonymous memory the same)
status = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
peak = (int(status["VmHWM"].split()[0]) - int(status["RssFile"].split()[0])) * 1024
print(json.dumps({{"T": int(r.t.size), "K": int(r.samples.t.size), "peak": peak}}))
"""


def _measure_peak(n: int, sim: dict, env: dict | None = None) -> dict:
    """A run, its metrics and its data files in a fresh process (no pytest or hypothesis loaded)."""
    import inspect

    code = _MEASURE.format(line=inspect.getsource(_line), n=n, sim=sim)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _estimate(n: int, sim: dict, **kwargs) -> tuple:
    s = _line(n, **sim).simulation
    points = run_points(s.method, s.t_final, dt=s.dt, output_dt=s.output_dt, control_period=s.control_period)
    return estimate_run_bytes(n, *points, compiled=sim["engine"] == "numba", **kwargs), points, s


@pytest.mark.slow
@pytest.mark.parametrize(
    "n, sim",
    [
        (3, {"method": "rk4", "t_final": 2.0, "engine": "numba"}),
        (100, {"method": "rk4", "t_final": 1.0, "engine": "numba"}),
        (300, {"method": "sampled", "t_final": 1.0, "engine": "numba", "output_dt": 0.002}),
        (1000, {"method": "rk4", "t_final": 0.3, "engine": "numba"}),
        (300, {"method": "rk4", "t_final": 0.4, "engine": "numpy"}),
    ],
    ids=["3-rk4", "100-rk4", "300-sampled", "1000-rk4", "300-rk4-numpy"],
)
def test_memory_estimate_covers_the_measured_peak_within_2x(n, sim):
    """Peak RSS <= estimate <= 2 x peak with the kernels cached (the first of two processes may compile
    them, or find them cached by an earlier test: it is held only under the estimate with the compiler)."""
    first = _measure_peak(n, sim)
    warm = _measure_peak(n, sim)  # the first process cached this run's kernels
    estimate, points, s = _estimate(n, sim)
    cached, _, _ = _estimate(n, sim, compiling=False)
    assert (warm["T"], warm["K"]) == (points[0] - (s.method == "rk4"), points[1]) or warm["T"] <= points[0]
    print(
        f"n = {n}, {sim}: peak {first['peak'] / 1e6:.0f} then {warm['peak'] / 1e6:.0f} MB, estimate "
        f"{estimate / 1e6:.0f} MB, cached kernels {cached / 1e6:.0f} MB"
    )
    assert first["peak"] <= estimate and warm["peak"] <= estimate, (first, warm, estimate)
    assert warm["peak"] <= cached <= 2 * warm["peak"], (warm, cached)


@pytest.mark.slow
def test_memory_estimate_covers_numba_compiling_the_kernels(tmp_path):
    """With an empty kernel cache (its own NUMBA_CACHE_DIR): peak RSS <= estimate <= 2 x peak. The case
    whose compile took the most memory when the estimate was measured (sampled_run, +162 MB; the *_swept
    kernels of 100 robots +124-137 MB, rk4_run +150 MB: budget.COMPILE_BYTES)."""
    import os

    n, sim = 3, {"method": "sampled", "t_final": 1.0, "engine": "numba"}
    cold = _measure_peak(n, sim, env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)})
    estimate, _, _ = _estimate(n, sim)
    print(f"n = {n}, {sim}, empty kernel cache: peak {cold['peak'] / 1e6:.0f} MB, estimate {estimate / 1e6:.0f} MB")
    assert cold["peak"] <= estimate <= 2 * cold["peak"], (cold, estimate)


def test_a_run_that_writes_hundreds_of_megabytes_says_so_before_it_starts():
    big = large_output_note(_line(300, method="rk4", t_final=20.0))
    assert big is not None and "timeseries.csv" in big and "result.npz" in big and "MB" in big
    assert large_output_note(load_preset("paper-4.1")) is None
