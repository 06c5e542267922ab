"""A sampled run whose held input turns a robot more than a radian per control period warns once (issue 19,
item 4)."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.sim.held_input import HELD_ROTATION_LIMIT, held_rotation_warning, peak_held_rotation
from unimarch.sim.metrics import compute_metrics


@pytest.fixture(scope="module")
def paper43():
    return load_preset("paper-4.3")


def test_the_held_rotation_is_the_peak_w_times_the_period(paper43):
    """Against the metrics' own peak |w| (the kernel's accumulation, not the samples)."""
    r = paper43.run()
    rotation, robot, t = peak_held_rotation(r, 0.02)
    peaks = compute_metrics(r)["peak_abs_w"]
    assert rotation == pytest.approx(max(peaks) * 0.02, rel=1e-12)
    assert robot == int(np.argmax(peaks))
    k = int(np.flatnonzero(r.samples.t == t)[0])
    assert abs(r.samples.w[k, robot]) == pytest.approx(max(peaks), rel=1e-12)


def test_paper_4_3_warns_once_naming_robot_time_value_and_fix(paper43):
    r = paper43.run()
    assert len(r.warnings) == 1
    line = r.warnings[0]
    rotation, robot, t = peak_held_rotation(r, 0.02)
    assert rotation > 10 * HELD_ROTATION_LIMIT
    for part in (
        f"R{robot + 1}",
        f"t = {t:.4g} s",
        f"{rotation:.3g} rad",
        "simulation.control_period",
        "delta_exit",
        "robot.max_wheel_speed",
    ):
        assert part in line, part
    assert held_rotation_warning(r, 0.02, limit=rotation * 1.01) is None


def test_a_fast_enough_period_and_other_methods_do_not_warn(paper43):
    fast = paper43.with_override("simulation.control_period", 0.001).run()
    assert peak_held_rotation(fast, 0.001)[0] < HELD_ROTATION_LIMIT and fast.warnings == ()
    assert paper43.with_override("simulation.method", "rk4").run().warnings == ()


def test_the_cli_prints_the_warning_once(tmp_path):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "unimarch", "run", "--preset", "paper-4.3", "--no-plots", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.count("one control period") == 1
    assert "warning: R1's held input turns it 11.4 rad" in done.stderr


def test_a_testbed_with_wheel_limits_is_judged_by_the_rotation_it_realises():
    """paper-4.3-live: the YSR-A's wheel limit bounds the realised |w| (the commanded one still peaks)."""
    r = load_preset("paper-4.3-live").run()
    rotation = peak_held_rotation(r, 0.02)[0]
    assert rotation == pytest.approx(float(np.max(np.abs(r.realised[..., 1]))) * 0.02)
    assert rotation < float(np.max(np.abs(r.inputs[..., 1]))) * 0.02
    assert (rotation > HELD_ROTATION_LIMIT) == bool(r.warnings)
