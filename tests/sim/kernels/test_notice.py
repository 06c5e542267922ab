"""The first run that compiles a kernel says so once on stderr; a run with a warm kernel cache says nothing.

Real ``unimarch run`` processes with ``NUMBA_CACHE_DIR`` pointed at a new folder (nothing compiled yet)
and then at the same folder again (every kernel of the run cached); ``--json`` keeps stdout one JSON
document either way. Whether a kernel is cached is numba's own answer (its ``numba:compile`` event fires
only on a cache miss), so the oracle here is the cache folder itself: empty, then filled by the first run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

from unimarch.sim.kernels import cache, compile_notice, notice  # noqa: E402

NOTICE = "first run: compiling"
SHORT = ("--no-plots", "--set", "simulation.t_final=2")


def unimarch(cache_dir: Path, *args) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "NUMBA_CACHE_DIR": str(cache_dir)}
    return subprocess.run(
        [sys.executable, "-m", "unimarch", *map(str, args)], capture_output=True, text=True, env=env, timeout=600
    )


def compile_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "compiling" in line]


@pytest.mark.slow
def test_the_first_run_says_once_what_it_compiles_and_a_warm_run_says_nothing(tmp_path):
    numba_dir = tmp_path / "numba"
    numba_dir.mkdir()
    first = unimarch(numba_dir, "run", *SHORT, "--out", tmp_path / "a")
    assert first.returncode == 0, first.stderr
    lines = compile_lines(first.stderr)
    assert len(lines) == 1 and NOTICE in lines[0], first.stderr
    # what (the continuous method's kernel), that it happens once, roughly how long, where it is kept
    assert "closed_loop_rhs" in lines[0] and "once" in lines[0] and " s," in lines[0]
    assert str(numba_dir) in lines[0]
    # said as the run starts (right after its "simulating" line), before the pause it explains
    err = first.stderr.splitlines()
    assert "simulating" in err[0] and NOTICE in err[1] and NOTICE not in first.stdout
    assert any(numba_dir.rglob("*.nbi")), "the first run must leave the kernel in the cache"

    again = unimarch(numba_dir, "run", *SHORT, "--out", tmp_path / "b")
    assert again.returncode == 0, again.stderr
    assert compile_lines(again.stderr) == [], again.stderr
    assert json.loads((tmp_path / "a" / "metrics.json").read_text()) == json.loads(
        (tmp_path / "b" / "metrics.json").read_text()
    )


@pytest.mark.slow
def test_json_stdout_stays_one_document_with_a_cold_and_a_warm_cache(tmp_path):
    numba_dir = tmp_path / "numba"
    numba_dir.mkdir()
    cold = unimarch(numba_dir, "run", *SHORT, "--json", "--out", tmp_path / "a")
    warm = unimarch(numba_dir, "run", *SHORT, "--json", "--out", tmp_path / "b")
    for proc in (cold, warm):
        assert proc.returncode == 0, proc.stderr
        assert "J_integral" in json.loads(proc.stdout)
    assert json.loads(cold.stdout) == json.loads(warm.stdout)
    # under --json the notice is the only line on stderr of a cold run; a warm run's stderr is empty
    assert len(compile_lines(cold.stderr)) == 1 and cold.stderr.strip() == compile_lines(cold.stderr)[0].strip()
    assert warm.stderr.strip() == ""


@pytest.mark.slow
def test_an_unwritable_cache_says_that_every_run_compiles(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    proc = unimarch(blocker, "run", *SHORT, "--json", "--out", tmp_path / "a")
    assert proc.returncode == 0, proc.stderr
    (line,) = compile_lines(proc.stderr)
    assert "every run" in line and "NUMBA_CACHE_DIR" in line and "once" not in line
    assert "J_integral" in json.loads(proc.stdout)


def test_a_run_that_compiles_nothing_imports_no_numba(tmp_path):
    """The notice is installed by every command; asking for it must not load numba (0.3 s)."""
    code = (
        "import sys\nfrom unimarch.cli.main import main\n"
        "rc = main(['presets'])\nprint(rc, 'numba' in sys.modules, file=sys.stderr)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stderr.split()[-2:] == ["0", "False"], proc.stderr


def test_the_notice_is_said_once_per_kernel_and_process_and_only_inside_compile_notice(monkeypatch):
    """Each entry kernel that compiles is announced, once per process (issue 19: only the first kernel of a
    process was, so a second one compiled for seconds in silence); callees are not announced apart."""
    monkeypatch.setattr(notice.NOTICE, "said", set())
    heard: list[str] = []
    notice.announce(lambda: "rk4_run compiles", "rk4_run")  # no notice active: nothing said, nothing used up
    with compile_notice(heard.append):
        notice.announce(lambda: cache.first_compile_message("rk4_run"), "rk4_run")
        notice.announce(lambda: "a callee compiles")  # inside rk4_run's compile: not said apart
        notice.announce(lambda: cache.first_compile_message("closed_loop_rhs"), "closed_loop_rhs")
        notice.announce(lambda: cache.first_compile_message("rk4_run"), "rk4_run")
    assert len(heard) == 2 and "rk4_run" in heard[0] and "RK4" in heard[0] and "closed_loop_rhs" in heard[1]
    with compile_notice(heard.append):
        notice.announce(lambda: cache.first_compile_message("sampled_run"), "sampled_run")
        notice.announce(lambda: "closed_loop_rhs again", "closed_loop_rhs")
    assert len(heard) == 3 and "sampled_run" in heard[2]
    assert notice.NOTICE.say is None  # left as it was found


def test_the_message_names_the_kernel_the_time_and_the_cache(tmp_path):
    text = cache.first_compile_message("sampled_run", tmp_path / "k", True)
    assert "sampled-data" in text and "sampled_run" in text and "once" in text and str(tmp_path / "k") in text
    assert f"about {cache.ENTRY_KERNELS['sampled_run'][1]} s" in text
    text = cache.first_compile_message("sampled_run", tmp_path / "k", False)
    assert "every run" in text and "NUMBA_CACHE_DIR" in text
    assert "vsincos" in cache.first_compile_message("vsincos", tmp_path, True)  # a kernel not in the table


def test_every_entry_kernel_named_in_the_table_is_a_compiled_kernel():
    import numba

    from unimarch.sim.kernels import agent, continuous, lanes, scalar, servo, simd

    dispatchers = {
        name
        for m in (agent, continuous, lanes, scalar, servo, simd)
        for name, v in vars(m).items()
        if isinstance(v, numba.core.registry.CPUDispatcher)
    }
    assert set(cache.ENTRY_KERNELS) <= dispatchers, set(cache.ENTRY_KERNELS) - dispatchers
