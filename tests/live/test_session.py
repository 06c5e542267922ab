"""`unimarch live run` end to end: emulator, controllers and recorder as processes over DDS, and faults.

Every run goes through ``--private-network``: the command re-executes itself in a fresh network namespace
(``unshare --net``, only ``lo``, brought up), so nothing here touches the host network; where no namespace
can be created the tests skip with the reason. Each run uses ``live.realtime_priority = 10`` (SCHED_FIFO;
without the privilege the processes run normally and say so). No test asserts a timing figure: those are
benchmarks (``benchmarks/live_bench.py``). After every run no process of it may be left.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("cyclonedds.domain")
pytest.importorskip("mcap_ros2.decoder")
psutil = pytest.importorskip("psutil")

from unimarch.config.presets import preset_text  # noqa: E402
from unimarch.live.netns import private_network_available  # noqa: E402

T = 0.02  # paper-4.3's control period
COMMAND_TIMEOUT = 0.1  # live.command_timeout default
SIGNAL_TIMEOUT = 3 * T  # live.signal_timeout default


def leftovers(marker: str) -> list:
    """Processes whose command line mentions ``marker`` (every process of a run has its paths in argv)."""
    out = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        try:
            if any(marker in part for part in proc.info["cmdline"] or ()):
                out.append((proc.info["pid"], " ".join(proc.info["cmdline"])[:200]))
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return out


def live_run(out, *args, timeout=180):
    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    cmd = [
        sys.executable,
        "-m",
        "unimarch",
        "live",
        "run",
        "--private-network",
        "--out",
        str(out),
        "--no-plots",
        "--json",
        "--set",
        "live.realtime_priority=10",
        *args,
    ]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    finally:
        left = leftovers(str(out))
        assert not left, f"processes of the run are still running: {left}"
    assert done.returncode == 0, done.stderr[-4000:]
    events = json.loads((out / "live" / "events.json").read_text())
    return json.loads(done.stdout), events


def first(events, **match):
    hits = [e for e in events if all(e.get(k) == v for k, v in match.items())]
    return hits[0] if hits else None


def error_at(out, t):
    from unimarch.sim.metrics import total_error
    from unimarch.study.output import load_result

    result = load_result(out / "result.npz")
    return float(total_error(result)[np.searchsorted(result.t, t - 1e-9)])


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "paper-4.3"
    metrics, events = live_run(out, "--preset", "paper-4.3-live", "--t-final", "4")
    return out, metrics, events


# ------------------------------------------------------------------------------------------ end to end
def test_paper_4_3_converges_live_and_its_J_is_near_the_sampled_data_simulation(paper_run):
    """``paper-4.3-live``: paper-4.3 on robots with the YSR-A's (assumed) wheel limit. Plain paper-4.3 is
    not a set-up a real-time test can hold to a J band: it leaves eta4 at |xi| = delta with w of several
    hundred rad/s for one period, so J depends chaotically on the loop delay (0.8 ... 3.4 x). With the
    limit the spike is clipped and J depends on the delay only weakly: in virtual time, random delays of
    0 ... 10 ms give 0.99 ... 1.02 x the sampled-data simulation of the same scenario
    (``tests/live/test_controller.py``). The band here, 0.9 ... 1.15, leaves room for what real time adds on a
    loaded machine (a late frame, a tick late by more than a period); the formation must converge."""
    out, m, _ = paper_run
    assert m["live_source"] == "live run" and m["live_poses_from"] == "ground truth"
    assert 0.9 <= m["J_integral"] / m["live_J_integral_simulated"] <= 1.15
    assert m["final_formation_error"] < 5e-3  # simulation: 8.7e-4 m at 4 s
    assert m["final_formation_error"] < 0.05 * m["max_formation_error"]
    # every period is computed or counted as missed (a process descheduled for a whole period skips it rather
    # than catching up: the scheduler's share, not the loop's); a few on a loaded machine, never many
    assert m["live_ticks"] + m["live_deadline_misses"] >= 200 and m["live_ticks"] >= 190
    assert m["live_watchdog_events"] == 0
    assert m["live_commands_saturated"] > 0  # the limit is what the robots did
    for name in ("metrics.json", "report.html", "result.npz", "timeseries.csv", "scenario.toml"):
        assert (out / name).exists()
    assert 'data-key="live_deadline_misses"' in (out / "report.html").read_text(encoding="utf-8")


def test_the_bag_is_a_rosbag2_mcap_directory_that_the_mcap_reader_decodes(paper_run):
    """Written with rosbags, read here with mcap + mcap-ros2-support (a different library)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, m, _ = paper_run
    bag = out / "bag"
    assert (bag / "metadata.yaml").exists()
    (mcap_file,) = bag.glob("*.mcap")
    counts, last = {}, {}
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            last[channel.topic] = (schema.name, decoded)
    assert last["/robot3/cmd_vel"][0] == "geometry_msgs/msg/TwistStamped"
    assert last["/robot3/cmd_vel"][1].twist.linear.x == 0.0  # the final zero command is recorded
    assert last["/robot1/pose"][0] == "geometry_msgs/msg/PoseStamped"
    assert last["/robot2/formation/acceleration"][0] == "geometry_msgs/msg/AccelStamped"
    assert counts["/formation/start_time"] >= 1
    for k in (1, 2, 3):  # a command per tick (and the final stop); frames at 50 Hz over 4 s and before the start
        assert counts[f"/robot{k}/cmd_vel"] >= m["live_ticks"] and counts[f"/robot{k}/ground_truth"] >= 200
    assert m["live_bag_messages"] == sum(counts.values())


def test_score_reads_the_bag_alone_like_a_bag_recorded_elsewhere(paper_run, tmp_path):
    """Without the processes' records the inputs and modes come from the commands; the trajectory is the
    same ground truth, so J is the live run's."""
    out, m, _ = paper_run
    bag_only = tmp_path / "bag"
    import shutil

    shutil.copytree(out / "bag", bag_only)
    (tmp_path / "scenario.toml").write_text((out / "scenario.toml").read_text())
    done = subprocess.run(
        [sys.executable, "-m", "unimarch", "live", "score", str(bag_only), "--no-simulation", "--no-plots", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    scored = json.loads(done.stdout)
    assert scored["live_source"] == "bag"
    assert scored["J_integral"] == pytest.approx(m["J_integral"], rel=1e-9)
    assert (tmp_path / "bag-score" / "report.html").exists()


def test_a_moving_start_matches_the_simulation_closely(tmp_path):
    """Started at 0.3 m/s no robot passes through eta4's transient: the simulation's J then moves by only
    0.2-1.3 % for loop delays of 0.5-6 ms, and the live J must be within 5 % of it (observed ~1 %)."""
    scenario = tmp_path / "moving.toml"
    scenario.write_text(preset_text("paper-4.3").replace("xi = 0.0", "xi = 0.3"))
    m, _ = live_run(tmp_path / "run", str(scenario), "--t-final", "3")
    assert m["J_integral"] == pytest.approx(m["live_J_integral_simulated"], rel=0.05)
    assert m["final_formation_error"] < 0.01


# ------------------------------------------------------------------------------------------ faults
def test_a_killed_controller_stops_its_robot_by_the_timeout_and_its_follower_holds(tmp_path):
    m, events = live_run(
        tmp_path / "run", "--preset", "paper-4.3-live", "--t-final", "2.5", "--split", "--fault", "kill:R2@1.2"
    )
    kill = first(events, event="fault", robot="R2")["t"]
    stop = first([e for e in events if e["t"] > kill], source="emulate", robot="R2", event="stopped")
    assert stop["reason"].startswith("command timeout")
    assert stop["t"] - kill <= COMMAND_TIMEOUT + T
    hold = first([e for e in events if e["t"] > kill], robot="R1", event="hold")
    assert "R2's signals" in hold["reason"] and hold["t"] - kill <= SIGNAL_TIMEOUT + 2 * T
    # the held follower brakes straight at live.hold_deceleration from its speed at the hold (or is stopped
    # by the end of the run first)
    from unimarch.config.presets import load_preset
    from unimarch.live.settings import live_settings

    decel = live_settings(load_preset("paper-4.3-live")).hold_deceleration
    r1_stop = first([e for e in events if e["t"] >= hold["t"]], source="emulate", robot="R1", event="stopped")
    with np.load(tmp_path / "run" / "live" / "controller-R1.npz") as rec:  # the integrator it brakes from
        late = (rec["tick"] * T >= hold["t"] - T) & ~rec["active"][:, 0]
        xi_at_hold = float(rec["xi"][np.flatnonzero(late)[0], 0])
    braked = min(hold["t"] + abs(xi_at_hold) / decel, 2.5)
    assert r1_stop is not None and braked - 2 * T <= r1_stop["t"] <= braked + 2 * T
    assert first([e for e in events if kill < e["t"] < 2.4], robot="R3", event="stopped") is None
    assert first([e for e in events if e["t"] > hold["t"]], robot="R1", event="resume") is None


def test_a_camera_blackout_holds_the_robot_and_its_follower_then_they_recover_and_the_estop_stops_all(tmp_path):
    out = tmp_path / "run"
    m, events = live_run(
        out, "--preset", "paper-4.3-live", "--t-final", "5", "--fault", "blackout:R2@1.0-1.8", "--fault", "estop@4.5"
    )
    for robot in ("R2", "R1"):
        hold = first(events, robot=robot, event="hold")
        resume = first(events, robot=robot, event="resume")
        assert 1.0 < hold["t"] <= 1.0 + SIGNAL_TIMEOUT + 2 * T
        assert 1.8 <= resume["t"] <= 1.8 + 2 * T
    assert first(events, robot="R3", event="hold", reason="e-stop") is not None
    assert first([e for e in events if e["t"] < 4.5], robot="R3", event="hold") is None
    # recovery: after the resume (from rest, through eta4's transient again) the formation error falls well
    # below its peak
    after = [error_at(out, t) for t in np.arange(1.8, 4.41, 0.1)]
    assert after[-1] < 0.5 * max(after) and after[-1] < after[0]
    estop = first(events, event="estop published")["t"]
    for robot in ("R1", "R2", "R3"):
        stopped = first([e for e in events if e["t"] >= estop], source="emulate", robot=robot, event="stopped")
        assert stopped["t"] - estop <= 2 * T
        assert first([e for e in events if e["t"] > stopped["t"]], robot=robot, event="moving") is None


def test_twenty_percent_command_loss_still_converges_with_turtlesims_message_types(tmp_path):
    """Commands as geometry_msgs/Twist and poses as turtlesim/msg/Pose (no header: timed by arrival), as a
    turtlesim would speak them, with one command in five lost."""
    m, _ = live_run(
        tmp_path / "run",
        "--preset",
        "paper-4.3-live",
        "--t-final",
        "5",
        "--set",
        "command.loss_probability=0.2",
        "--set",
        "simulation.seed=4",
        "--set",
        "live.command_type=Twist",
        "--set",
        "live.pose_type=turtlesim/Pose",
        "--set",
        'live.robot_names=["turtle1", "turtle2", "turtle3"]',
    )
    dropped = m["live_commands_dropped_emulated"] / (3 * m["live_ticks"])
    assert 0.15 < dropped < 0.25  # 750 Bernoulli(0.2) draws: +-3.4 standard deviations
    assert m["final_formation_error"] < 0.03
    assert m["final_formation_error"] < 0.05 * m["max_formation_error"]


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--preset", "paper-4.3", "--fault", "kill:R9@1"], "robot 'R9' is not one of R1..R3"),
        (["run", "--preset", "paper-4.3", "--fault", "blackout:R2@2-1"], "0 <= FROM < TO"),
        (["run", "--preset", "paper-4.3", "--fault", "explode@1"], "--fault must be"),
        (["run", "--preset", "paper-4.3", "--set", "live.pose_topic=/x"], "every robot gets its own topic"),
        (["control", "--preset", "paper-4.3", "--robots", "R4"], "R1..R3"),
        (["score", "/nonexistent/bag", "--preset", "paper-4.3"], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_one_line_before_any_network(args, message, tmp_path, capsys):
    """These fail while validating, before a participant (a socket) is created, so no namespace is needed."""
    from unimarch.cli.main import main

    argv = ["live", *args] + (["--out", str(tmp_path / "o")] if args[0] == "run" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------------ no orphans
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_a_supervisor_stopped_mid_run_leaves_no_process_behind(sig, tmp_path):
    """SIGTERM: the supervisor stops its children and writes nothing. SIGKILL: it cannot clean up, and its
    children, which die with their parent (PR_SET_PDEATHSIG), stop by themselves."""
    import signal
    import time

    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "unimarch",
            "live",
            "run",
            "--private-network",
            "--preset",
            "paper-4.3",
            "--t-final",
            "30",
            "--out",
            str(out),
            "--no-plots",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 90
        while not list(tmp_path.glob(".run.tmp-*/live/start_time")):  # every process is up
            assert proc.poll() is None and time.monotonic() < end, proc.stderr.read() if proc.poll() else "slow"
            time.sleep(0.1)
        time.sleep(0.3)
        assert len(leftovers(str(tmp_path))) >= 4
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=30)
        end = time.monotonic() + 15
        while leftovers(str(tmp_path)) and time.monotonic() < end:
            time.sleep(0.1)
        assert not leftovers(str(tmp_path))
        assert not out.exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
