"""A long run on the numpy reference says how far it is and how long it has left (issue 19, item 5)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from unimarch.sim import progress as progress_module
from unimarch.sim.progress import RunProgress, run_progress


def test_the_estimate_is_the_time_per_simulated_second_so_far(monkeypatch):
    clock = iter([100.0, 102.0, 110.0, 111.0, 130.0])
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: next(clock))
    lines = []
    with run_progress(lines.append, quiet=5.0, every=5.0):
        p = RunProgress("rk4 on the numpy reference", 20.0)  # starts at 100
        p(1.0)  # 102: still quiet
        p(5.0)  # 110: 10 s for 5 of 20 simulated seconds -> 30 s left
        p(5.5)  # 111: within 5 s of the last line
        p(10.0)  # 130: 30 s for half -> 30 s left
    assert lines == [
        "rk4 on the numpy reference: t = 5 of 20 s (25 %), 10 s so far, about 30 s left",
        "rk4 on the numpy reference: t = 10 of 20 s (50 %), 30 s so far, about 30 s left",
    ]


def test_nobody_listening_means_no_line_and_no_clock():
    p = RunProgress("x", 1.0)
    assert p.say is None
    p(0.5)


_LOG = r"""
import sys
from unimarch.sim import progress
progress.QUIET_SECONDS = progress.EVERY_SECONDS = 0.0   # a line at every step: a fast machine ran this in < 0.3 s
from unimarch.cli.main import main
sys.argv = ["unimarch", "run", "--preset", "paper-4.3-avoid", "--set", "simulation.method=rk4",
            "--set", "simulation.t_final=0.6", "--set", "simulation.dt=0.005", "--no-plots", "--out", {out!r}]
main()
"""


@pytest.mark.slow
def test_a_numpy_run_logs_progress_lines_to_a_pipe(tmp_path):
    """Avoidance runs on the numpy reference; stderr is a pipe (not a terminal): lines, not a bar."""
    done = subprocess.run(
        [sys.executable, "-c", _LOG.format(out=str(tmp_path / "o"))], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    lines = re.findall(
        r"rk4 on the numpy reference: t = ([0-9.]+) of 0.6 s \((\d+) %\), .* so far, about .* left", done.stderr
    )
    assert lines, done.stderr
    times = [float(t) for t, _ in lines]
    assert times == sorted(times) and all(0 < t < 0.6 for t in times)
    assert "\r" not in done.stderr
