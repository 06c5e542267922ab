"""``unimarch live``: run the laws in real time over ROS 2's wire protocol (DDS), record and score runs.

Needs the optional ``[live]`` extra (cyclonedds, rosbags, mcap, mcap-ros2-support); without it every
subcommand exits 2 naming it. See ``docs/live.md``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import click

from ..errors import InputError
from .common import load_scenario_option

__all__ = ["live"]

_SCENARIO = click.argument("scenario_file", required=False, metavar="[SCENARIO.toml]")
_PRESET = click.option("--preset", help="A shipped preset instead of a file (see `unimarch presets`).")
_SET = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario field, e.g. --set live.command_type=Twist (repeatable).",
)
_DOMAIN = click.option(
    "--domain-id", type=int, default=None, help="DDS domain (default: live.domain_id, else ROS_DOMAIN_ID, else 0)."
)
_DDS = click.option(
    "--dds-config",
    default=None,
    metavar="ros|loopback|environment|FILE",
    help="Cyclone DDS configuration (default: live.dds_config, 'ros': as a ROS 2 node with "
    "rmw_cyclonedds; 'loopback' under --private-network).",
)
_START = click.option(
    "--start-at",
    type=float,
    default=None,
    metavar="EPOCH_S",
    help="Shared start time t0 of the path m(t), seconds since the epoch (all processes of a run must agree on it).",
)
_START_IN = click.option(
    "--start-in",
    type=float,
    default=2.0,
    show_default=True,
    metavar="S",
    help="Start this many seconds from now (when --start-at is not given).",
)
_PLANT = click.option(
    "--plant",
    type=click.Choice(["unicycle", "physics"]),
    default=None,
    help="The emulated robots: exact unicycles, or MuJoCo rigid bodies of the scenario's [robot] "
    "(pip install 'unimarch[physics]'; as --set simulation.method=physics, docs/physics.md). "
    "Default: physics when simulation.method = 'physics', else unicycle.",
)
_STATS = click.option("--stats", type=click.Path(dir_okay=False), default=None, hidden=True)
_READY = click.option("--ready-file", type=click.Path(dir_okay=False), default=None, hidden=True)
_START_FILE = click.option("--start-file", type=click.Path(dir_okay=False), default=None, hidden=True)


def _setup(scenario_file, preset, overrides, domain_id, dds_config, plant=None, emulated=False):
    from ..live.agents import require_no_avoidance, require_paper_law
    from ..live.settings import live_settings
    from ..live.transport import require_live

    require_live()
    scenario = load_scenario_option(scenario_file, preset, overrides)
    if emulated:  # the commands that emulate the robots: --plant
        scenario = _with_plant(scenario, plant)
    require_no_avoidance(scenario.controller)
    require_paper_law(scenario.controller)
    extra = {}
    if domain_id is not None:
        extra["domain_id"] = domain_id
    if dds_config is not None:
        extra["dds_config"] = dds_config
    return scenario, live_settings(scenario, overrides=extra)


def _with_plant(scenario, plant: str | None):
    """The scenario whose robots ``--plant`` asks for; MuJoCo checked before any process or socket starts."""
    from ..extras import require

    if plant == "unicycle" and scenario.physics is not None:
        return scenario.with_override("simulation.method", "sampled")
    if plant == "physics" and scenario.physics is None:
        require("mujoco", "--plant physics")
        try:
            return scenario.with_override("simulation.method", "physics")
        except InputError as exc:  # the [robot] table lacks what the rigid bodies need
            raise InputError(f"--plant physics: {exc}") from None
    if scenario.physics is not None:
        require("mujoco", "the physics plant (simulation.method = 'physics')")
    return scenario


def _estop_settings(scenario_file, preset, overrides, domain_id, dds_config):
    """The e-stop's ``[live]`` keys only (from the file or preset and ``--set live.*``): no scenario is built,
    nothing but cyclonedds is imported, so a cold ``live estop`` is fast and works with any scenario."""
    import tomllib

    from ..config.overrides import parse_overrides
    from ..config.presets import preset_text
    from ..live.settings import estop_settings
    from ..live.transport import require_live

    require_live(dds_only=True)
    if scenario_file and preset:
        raise InputError("give either a SCENARIO file or --preset, not both")
    live = {}
    if scenario_file or preset:
        try:
            text = preset_text(preset) if preset else Path(scenario_file).read_text(encoding="utf-8")
            live = tomllib.loads(text).get("live") or {}
        except OSError as exc:
            raise InputError(f"cannot read the scenario {scenario_file!r}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{scenario_file}: not valid TOML ({exc})") from None
        if not isinstance(live, dict):
            raise InputError(f"[live] must be a table; got {live!r}")
    extra = {key.removeprefix("live."): value for key, value in parse_overrides(overrides) if key.startswith("live.")}
    if domain_id is not None:
        extra["domain_id"] = domain_id
    if dds_config is not None:
        extra["dds_config"] = dds_config
    return estop_settings(live, overrides=extra)


def _start_ns(start_at, start_in, start_file=None) -> int | None:
    if start_file is not None:
        return None  # a supervisor writes it there once every process is ready
    if start_at is not None:
        return int(round(start_at * 1e9))
    if not start_in >= 0:
        raise InputError(f"--start-in must be >= 0 seconds; got {start_in!r}")
    return time.time_ns() + int(start_in * 1e9)


@click.group()
def live():
    """Run the laws in real time over ROS 2's DDS wire protocol: controllers, an emulator, bags, scores."""


@live.command()
@_SCENARIO
@_PRESET
@_SET
@click.option(
    "--robots",
    default=None,
    metavar="R1,R2,...",
    help="Robots to host (paper numbers or live.robot_names; default all).",
)
@_START
@_START_IN
@click.option("--t-final", type=float, default=None, help="Run length in s (default simulation.t_final).")
@_DOMAIN
@_DDS
@_STATS
@_READY
@_START_FILE
def control(
    scenario_file,
    preset,
    overrides,
    robots,
    start_at,
    start_in,
    t_final,
    domain_id,
    dds_config,
    stats,
    ready_file,
    start_file,
):
    """Host the controllers of some or all robots at the control period (absolute deadlines).

    Reads poses on live.pose_topic, publishes commands on live.command_topic and each robot's shared
    signals (its z', and z'' under eta2) for its followers; holds a robot whose signals go stale; stops
    every robot on an e-stop, SIGINT or SIGTERM."""
    from ..live.controller import ControlPlan, run_controller

    scenario, settings = _setup(scenario_file, preset, overrides, domain_id, dds_config)
    hosted = (
        tuple(range(settings.n))
        if not robots
        else tuple(dict.fromkeys(settings.robot_index(r) for r in robots.split(",") if r.strip()))
    )
    t_final = scenario.simulation.t_final if t_final is None else t_final
    if not t_final > 0:
        raise InputError(f"--t-final must be > 0 seconds; got {t_final!r}")
    name = "control " + ("all" if len(hosted) == settings.n else ",".join(f"R{k + 1}" for k in sorted(hosted)))
    plan = ControlPlan(
        hosted=hosted,
        start_ns=_start_ns(start_at, start_in, start_file),
        t_final=t_final,
        start_file=Path(start_file) if start_file else None,
        stats=Path(stats) if stats else None,
        ready=Path(ready_file) if ready_file else None,
        name=name,
    )
    sys.exit(run_controller(scenario, settings, plan))


def _parse_blackout(text: str, settings) -> tuple[int, float, float]:
    robot, at, span = text.partition("@")
    start, dash, end = span.partition("-")
    try:
        t0, t1 = float(start), float(end)
    except ValueError:
        raise InputError(f"--blackout expects ROBOT@FROM-TO in seconds, e.g. R2@1.0-2.0; got {text!r}") from None
    if not (at and dash and 0 <= t0 < t1):
        raise InputError(f"--blackout expects ROBOT@FROM-TO with 0 <= FROM < TO; got {text!r}")
    return settings.robot_index(robot), t0, t1


@live.command()
@_SCENARIO
@_PRESET
@_SET
@_START
@_START_IN
@click.option(
    "--duration", type=float, default=None, help="Stop this many seconds after t0 (default: run until SIGINT/SIGTERM)."
)
@click.option(
    "--blackout",
    multiple=True,
    metavar="ROBOT@FROM-TO",
    help="Withhold ROBOT's camera frames from FROM to TO seconds after t0 (repeatable).",
)
@_PLANT
@_DOMAIN
@_DDS
@_STATS
@_READY
@_START_FILE
def emulate(
    scenario_file,
    preset,
    overrides,
    start_at,
    start_in,
    duration,
    blackout,
    plant,
    domain_id,
    dds_config,
    stats,
    ready_file,
    start_file,
):
    """Emulate the robots and the camera: unicycles (or, with --plant physics, MuJoCo bodies) driven by
    live.command_topic, poses on live.pose_topic.

    Uses [robot] (wheel limits; with --plant physics the rigid bodies), [measurement] (camera rate, noise,
    latency, dropped frames) and [command] (command loss, wheel lag) of the scenario; a robot without
    commands for live.command_timeout stops."""
    from ..live.emulator import EmulatorPlan, run_emulator

    scenario, settings = _setup(scenario_file, preset, overrides, domain_id, dds_config, plant, emulated=True)
    plan = EmulatorPlan(
        start_ns=_start_ns(start_at, start_in, start_file),
        t_final=scenario.simulation.t_final,
        start_file=Path(start_file) if start_file else None,
        duration=duration,
        blackouts=tuple(_parse_blackout(b, settings) for b in blackout),
        stats=Path(stats) if stats else None,
        ready=Path(ready_file) if ready_file else None,
    )
    sys.exit(run_emulator(scenario, settings, plan))


@live.command()
@_SCENARIO
@_PRESET
@_SET
@click.option(
    "--out",
    "bag_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="The rosbag2 directory to write (must not exist).",
)
@click.option("--duration", type=float, default=None, help="Stop after this many seconds (default: SIGINT).")
@_DOMAIN
@_DDS
@_STATS
@_READY
def record(scenario_file, preset, overrides, bag_dir, duration, domain_id, dds_config, stats, ready_file):
    """Record every topic of the scenario's live loop into a rosbag2 MCAP directory (closed on SIGINT)."""
    from ..live.recorder import RecordPlan, run_recorder

    scenario, settings = _setup(scenario_file, preset, overrides, domain_id, dds_config)
    if Path(bag_dir).exists():
        raise InputError(f"--out {bag_dir!r} exists; choose a new directory for the bag")
    plan = RecordPlan(
        bag=Path(bag_dir),
        duration=duration,
        stats=Path(stats) if stats else None,
        ready=Path(ready_file) if ready_file else None,
    )
    sys.exit(run_recorder(scenario, settings, plan))


@live.command()
@_SCENARIO
@_PRESET
@_SET
@click.option(
    "--at",
    "at",
    type=float,
    default=None,
    metavar="EPOCH_S",
    help="Publish at this time, seconds since the epoch (default: now).",
)
@click.option(
    "--duration",
    type=float,
    default=None,
    help="Exit this many seconds after publishing (default: stay until SIGINT, so that controllers "
    "started later are stopped too).",
)
@_DOMAIN
@_DDS
@_READY
@_START_FILE
@click.option("--after-start", type=float, default=None, hidden=True)
@click.option("--stamp-file", type=click.Path(dir_okay=False), default=None, hidden=True)
def estop(
    scenario_file,
    preset,
    overrides,
    at,
    duration,
    domain_id,
    dds_config,
    ready_file,
    start_file,
    after_start,
    stamp_file,
):
    """Emergency stop: every controller of the scenario's loop stops its robots and stays stopped."""
    from ..live.estop import EstopPlan, run_estop

    settings = _estop_settings(scenario_file, preset, overrides, domain_id, dds_config)
    if after_start is not None and start_file is None:
        raise InputError("--after-start needs --start-file")
    plan = EstopPlan(
        at_ns=None if at is None else int(at * 1e9),
        after_start=after_start,
        start_file=Path(start_file) if start_file else None,
        duration=duration,
        ready=Path(ready_file) if ready_file else None,
        stats=Path(stamp_file) if stamp_file else None,
    )
    sys.exit(run_estop(settings, plan))


def _finish(target_dir: Path, scenario, result, metrics, *, plots: bool, as_json: bool, note: str) -> None:
    from ..live.score import LIVE_METRIC_DESCRIPTIONS
    from ..sim.metrics import METRIC_DESCRIPTIONS
    from ..study.output import save_run
    from ..study.render import render_run
    from ..viz.report import write_run_report
    from .common import quiet, status

    save_run(target_dir, scenario.to_dict(), result, metrics, timeseries=True)
    render_run(target_dir, result, scenario.robot, plots=plots, say=quiet if as_json else status)
    # the report's table describes the live_* rows too
    write_run_report(target_dir, note=note, descriptions={**METRIC_DESCRIPTIONS, **LIVE_METRIC_DESCRIPTIONS})


def _summary(metrics: dict, target: Path) -> None:
    from .common import proximity_warning

    contact = proximity_warning(metrics.get("proximity", {}))
    if contact:
        click.echo(f"warning: {contact}", err=True)

    def fmt(key, unit="", digits=3):
        value = metrics.get(key)
        return "n/a" if value is None else f"{value:.{digits}g}{unit}"

    click.echo(
        f"J_integral = {fmt('J_integral', '', 4)} (sampled-data simulation "
        f"{fmt('live_J_integral_simulated', '', 4)})   final error = {fmt('final_formation_error', ' m')}"
    )
    if "live_ticks" in metrics:
        click.echo(
            f"ticks {metrics['live_ticks']}, deadline misses {metrics['live_deadline_misses']}, lateness "
            f"p50/p99/max {fmt('live_tick_lateness_p50_ms')}/{fmt('live_tick_lateness_p99_ms')}/"
            f"{fmt('live_tick_lateness_max_ms')} ms, pose-to-command p50/p99 "
            f"{fmt('live_pose_to_command_p50_ms')}/{fmt('live_pose_to_command_p99_ms')} ms, "
            f"messages lost {metrics.get('live_messages_lost', 'n/a')}, "
            f"events {metrics['live_watchdog_events']}"
        )
    if metrics.get("live_commands_saturated"):
        click.echo(
            f"wheel limit: {metrics['live_commands_saturated']} commands scaled down to the robots' "
            "max_wheel_speed (curvature kept)"
        )
    click.echo(f"wrote {target}/")


def _reexec_private(ctx) -> None:
    """Re-run this ``unimarch live run`` command inside a fresh private network namespace."""
    from ..live.netns import exec_in_private_network

    argv = [sys.executable, "-m", "unimarch", "live", "run"]
    for param in ctx.command.params:
        value = ctx.params.get(param.name)
        if param.name == "private_network" or value is None or value is False or value == ():
            continue
        if isinstance(param, click.Argument):
            argv.append(str(value))
            continue
        flag = param.opts[0]
        if param.is_flag:
            argv.append(flag)
        elif param.multiple:
            for item in value:
                argv += [flag, str(item)]
        else:
            argv += [flag, str(value)]
    exec_in_private_network(argv)


@live.command()
@_SCENARIO
@_PRESET
@_SET
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="Output directory (default: results/live-<name>-<time>).",
)
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--t-final", type=float, default=None, help="Run length in s (default simulation.t_final).")
@click.option("--split", is_flag=True, help="One controller process per robot (default: one for all).")
@click.option(
    "--fault",
    "faults",
    multiple=True,
    metavar="SPEC",
    help="Inject a fault: kill:R2@1.5 (SIGKILL R2's controller at 1.5 s), blackout:R2@1.0-2.0 (no "
    "camera frames of R2), estop@2.0 (emergency stop). Repeatable.",
)
@click.option(
    "--private-network",
    is_flag=True,
    help="Run everything in a fresh network namespace with only loopback (unshare --net; needs root "
    "or user namespaces): for demos and CI, never touches the host network.",
)
@click.option("--no-plots", is_flag=True, help="Skip the figures (report.html is still written).")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
@_PLANT
@_DOMAIN
@_DDS
@click.pass_context
def run(
    ctx,
    scenario_file,
    preset,
    overrides,
    out,
    force,
    t_final,
    split,
    faults,
    private_network,
    no_plots,
    as_json,
    plant,
    domain_id,
    dds_config,
):
    """Run emulator, controllers and recorder as processes for t_final; write the bag and score it.

    The output directory holds the bag (bag/), the processes' logs and records (live/), and the same
    scenario.toml, metrics.json (with live_* statistics), figures and report.html as `unimarch run`."""
    from ..live.netns import MARKER
    from ..live.score import read_run
    from ..live.session import LiveSession, parse_fault
    from ..study.output import atomic_directory, check_target, default_directory, dumps
    from ..study.run import live_run

    if private_network and os.environ.get(MARKER) != "1":
        _reexec_private(ctx)
    if os.environ.get(MARKER) == "1" and dds_config is None:
        # inside a private namespace nothing else can be reached: the shipped loopback configuration,
        # unless the scenario names one
        sc_live = load_scenario_option(scenario_file, preset, overrides).to_dict().get("live") or {}
        dds_config = sc_live.get("dds_config", "loopback")
    scenario, settings = _setup(scenario_file, preset, overrides, domain_id, dds_config, plant, emulated=True)
    if t_final is not None:
        if not t_final > 0:
            raise InputError(f"--t-final must be > 0 seconds; got {t_final!r}")
        scenario = scenario.with_override("simulation.t_final", t_final)
    t_final = scenario.simulation.t_final
    fault_list = [parse_fault(f, settings) for f in faults]
    target = Path(out) if out else default_directory(f"live-{scenario.name}")
    check_target(target, force)
    options = []
    if domain_id is not None:
        options += ["--domain-id", str(domain_id)]
    if dds_config is not None:
        options += ["--dds-config", dds_config]
    with atomic_directory(target, force=force) as tmp:
        import tomli_w

        scenario_file_path = tmp / "scenario.toml"
        scenario_file_path.write_text(tomli_w.dumps(scenario.to_dict()), encoding="utf-8")
        if not as_json:
            click.echo(
                f"  live run of {scenario.name}: {settings.n} robots, {t_final:g} s"
                + (f", faults: {', '.join(f.describe() for f in fault_list)}" if fault_list else "")
                + " ...",
                err=True,
            )
        session = LiveSession(
            scenario_file_path,
            scenario,
            settings,
            tmp,
            t_final=t_final,
            split=split,
            faults=fault_list,
            cli_options=options,
        )
        record = session.run()
        extra = list(record.events)
        stamp_file = tmp / "live" / "estop_time"
        if stamp_file.exists():
            stamp = int(stamp_file.read_text().split()[0])
            extra.append(
                {
                    "t": (stamp - record.start_ns) / 1e9,
                    "stamp_ns": stamp,
                    "source": "estop",
                    "robot": "",
                    "event": "estop published",
                    "reason": "",
                }
            )
        result, stats, events = read_run(
            tmp / "bag",
            scenario,
            settings,
            start_ns=record.start_ns,
            t_final=t_final,
            controller_stats=record.stats_of("control"),
            emulator_stats=(record.stats_of("emulate") or [None])[0],
            extra_events=extra,
        )
        metrics = live_run(scenario, result, stats).metrics
        (tmp / "live" / "events.json").write_text(json.dumps(events, indent=1) + "\n", encoding="utf-8")
        note = (
            "A live run over DDS (ROS 2's wire protocol) in real time: emulated robots and camera, the laws in "
            "controller processes. The trajectories are the emulator's ground truth from `bag/`; "
            "the `live_*` metrics are the run's timing and message statistics."
        )
        _finish(tmp, scenario, result, metrics, plots=not no_plots, as_json=as_json, note=note)
    if as_json:
        click.echo(dumps(metrics), nl=False)
    else:
        _summary(metrics, target)


@live.command()
@click.argument("bag_dir", metavar="BAG_DIR")
@click.option(
    "--scenario",
    "scenario_file",
    default=None,
    metavar="SCENARIO.toml",
    help="The scenario that ran (default: scenario.toml beside the bag, as `live run` writes it).",
)
@_PRESET
@_SET
@click.option(
    "--start-at",
    type=float,
    default=None,
    metavar="EPOCH_S",
    help="Start time of the path m(t), if the bag has no live.start_topic message.",
)
@click.option("--t-final", type=float, default=None, help="Score this many seconds (default simulation.t_final).")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="Output directory (default: BAG_DIR-score beside the bag).",
)
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--no-simulation", is_flag=True, help="Do not run the sampled-data simulation for comparison.")
@click.option("--no-plots", is_flag=True, help="Skip the figures (report.html is still written).")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
def score(bag_dir, scenario_file, preset, overrides, start_at, t_final, out, force, no_simulation, no_plots, as_json):
    """Score a bag recorded elsewhere (e.g. from real robots with the scenario's topic names) like a run.

    BAG_DIR is a rosbag2 directory in MCAP storage, or the output directory of `unimarch live run` (then its
    scenario and the processes' records are used too)."""
    from ..live.score import read_run
    from ..live.settings import live_settings
    from ..live.transport import require_live
    from ..study.output import atomic_directory, check_target, dumps
    from ..study.run import live_run

    require_live()
    path = Path(bag_dir)
    run_dir = path if (path / "bag").is_dir() else None
    bag = run_dir / "bag" if run_dir else path
    if scenario_file is None and preset is None:
        beside = (run_dir or path.parent) / "scenario.toml"
        if not beside.exists():
            raise InputError(
                f"no scenario.toml beside {bag_dir!r}; give the scenario that ran with --scenario FILE or --preset NAME"
            )
        scenario_file = str(beside)
    scenario = load_scenario_option(scenario_file, preset, overrides)
    settings = live_settings(scenario)
    ctrl = sorted((run_dir / "live").glob("controller*.npz")) if run_dir else []
    emu = (run_dir / "live" / "emulator.npz") if run_dir else None
    target = Path(out) if out else path.parent / f"{path.name}-score"
    check_target(target, force)
    result, stats, _ = read_run(
        bag,
        scenario,
        settings,
        start_ns=None if start_at is None else int(start_at * 1e9),
        t_final=t_final,
        controller_stats=ctrl,
        emulator_stats=emu if emu is not None and emu.exists() else None,
    )
    metrics = live_run(scenario, result, stats, simulate=not no_simulation).metrics
    with atomic_directory(target, force=force) as tmp:
        _finish(
            tmp,
            scenario,
            result,
            metrics,
            plots=not no_plots,
            as_json=as_json,
            note=f"Scored from the bag `{bag}`; the `live_*` metrics describe the recording.",
        )
    if as_json:
        click.echo(dumps(metrics), nl=False)
    else:
        _summary(metrics, target)
