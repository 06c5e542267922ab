"""A run killed mid-write (SIGKILL) leaves no process behind, and the next run removes its debris."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest


def _group(pgid: int) -> list[psutil.Process]:
    out = []
    for p in psutil.process_iter(["pid"]):
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except (ProcessLookupError, psutil.NoSuchProcess, PermissionError):
            pass
    return out


@pytest.mark.slow
def test_sigkill_mid_write_leaves_no_worker_and_the_next_run_cleans_up(tmp_path):
    target = tmp_path / "run"
    cmd = [sys.executable, "-m", "unimarch", "run", "--out", str(target), "--set", "simulation.t_final=4"]
    env = {**os.environ, "UNIMARCH_FIGURE_WORKERS": "2"}
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    pgid = proc.pid
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".run.tmp-*")):  # the output directory is being written
            assert proc.poll() is None, "the run ended before it was killed"
            assert time.monotonic() < deadline, "the run never started writing"
            time.sleep(0.005)
        assert len(_group(pgid)) >= 2, "figure workers were expected alongside the run"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 10
        while _group(pgid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = _group(pgid)
        assert not left, f"processes left behind: {[p.cmdline() for p in left]}"
    finally:
        for p in _group(pgid):
            p.kill()
    assert list(tmp_path.glob(".run.tmp-*")), "the killed run's temporary directory (debris to clean)"
    assert not target.exists()
    again = subprocess.run(cmd + ["--no-plots"], capture_output=True, text=True, env=env)
    assert again.returncode == 0, again.stderr
    assert target.is_dir()
    assert not list(tmp_path.glob(".run.tmp-*")), "the next run into the same place removes the debris"
