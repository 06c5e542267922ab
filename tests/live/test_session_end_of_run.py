"""The end of a live run: the last command holds until t_f and the robots stop after it, so the state at t_f
(what ``final_formation_error`` is scored on) is the moving formation's, not that of braked robots.

One ``live run --private-network`` (a fresh network namespace, only ``lo``) of paper-4.3-live, 3 s.
"""

import json
import subprocess
import sys

import pytest

pytest.importorskip("cyclonedds.domain")
pytest.importorskip("mcap_ros2.decoder")

from unimarch.live.netns import private_network_available  # noqa: E402

T_FINAL = 3.0


@pytest.mark.slow
def test_the_robots_stop_after_t_f_and_are_scored_moving(tmp_path):
    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    out = tmp_path / "run"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "unimarch",
            "live",
            "run",
            "--private-network",
            "--preset",
            "paper-4.3-live",
            "--t-final",
            str(T_FINAL),
            "--out",
            str(out),
            "--no-plots",
            "--json",
            "--set",
            "live.realtime_priority=10",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    events = json.loads((out / "live" / "events.json").read_text())
    stop = [e for e in events if e["source"].startswith("control") and e["event"] == "stop"]
    assert len(stop) == 1 and stop[0]["t"] >= T_FINAL - 1e-4  # before: one period early
    zero = [e for e in events if e["source"] == "emulate" and e["event"] == "stopped" and e["reason"] == "zero command"]
    assert {e["robot"] for e in zero} == {"R1", "R2", "R3"} and min(e["t"] for e in zero) >= T_FINAL

    from unimarch.model.unicycle import XI
    from unimarch.study.output import load_result

    result = load_result(out / "result.npz")
    assert result.t[-1] == pytest.approx(T_FINAL)
    # scored on robots still driving: the emulated robots (no wheel lag) realise a zero command at once, so
    # braked robots would show exactly 0 here (observed 0.03-0.04 m/s at 3 s)
    assert (abs(result.states[-1, :, XI]) > 1e-3).all()
