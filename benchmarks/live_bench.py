"""Benchmarks of `unimarch live`: compute per agent, pose-to-command latency, 100 robots in one process.

    python benchmarks/live_bench.py            # all rows, writes benchmarks/live_results.json
    python benchmarks/live_bench.py --quick    # shorter runs (a smoke test of the script)
    python benchmarks/live_bench.py --only stops   # one row (the others are kept from the file)

Every row has its baselines measured in the same run: the per-robot numpy reference (one
``RobotAgent.command`` per robot and tick) and the stacked numpy laws, against the compiled per-robot step
the live controller uses by default (``sim/kernels/agent.py``; ``UNIMARCH_LIVE_LAWS=stacked|each`` select
the others). Ratios are of medians (p50); the machine's load average is recorded before and after.
Rows that open DDS sockets run inside a private network namespace the script creates (``unshare --net``,
``lo`` only); without one they are skipped with the reason. The live runs use SCHED_FIFO priority 10
(``live.realtime_priority``) when the user may, as a lab would; the machine's load is recorded beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "live_results.json"
#: the sources before issue 18's e-stop path (the main branch when it was taken up): the cold e-stop's baseline
BASELINE_COMMIT = "310c3a5"


def _baseline_sources(tmp: str) -> str:
    """``src`` of :data:`BASELINE_COMMIT`, exported into ``tmp``; its path for PYTHONPATH."""
    archive = subprocess.run(["git", "-C", str(HERE.parent), "archive", BASELINE_COMMIT, "src"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
    return str(Path(tmp) / "src")


# ------------------------------------------------------------------------------------------ helpers
def _timed(fn, repeat: int) -> np.ndarray:
    for _ in range(max(10, repeat // 10)):
        fn()
    out = np.empty(repeat)
    for i in range(repeat):
        t = time.perf_counter_ns()
        fn()
        out[i] = time.perf_counter_ns() - t
    return out / 1e3   # microseconds


def _stats(us: np.ndarray) -> dict:
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99))}


def scenario_of(n: int, law: str = "eta2"):
    """paper-4.3's gains and path with ``n`` robots in a line 0.25 m apart, starting on their slots."""
    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario

    data = load_preset("paper-4.3").to_dict()
    data["controller"]["law"] = law
    if n != 3:
        data["formation"] = {"kind": "line", "spacing": 0.25}
        data["robots"] = [{"x": -0.25 * (n - 1 - k), "y": 0.0, "xi": 0.0, "theta": 0.0} for k in range(n)]
    return Scenario.from_dict(data)


def _load() -> dict:
    return {"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}


# ------------------------------------------------------------------------------------------ row 1: compute
def _fifo() -> bool:
    """Measure our code, not the neighbours': SCHED_FIFO priority 10 when allowed (the live runs use it too)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        return True
    except (PermissionError, OSError, AttributeError):
        return False


def _core_step(sc, state, path: str, repeat: int) -> np.ndarray:
    """One ControlCore.step per call (every robot marching, fresh poses), laws run as ``path``."""
    from unimarch.live.controller import ControlCore
    from unimarch.live.settings import live_settings

    saved = os.environ.get("UNIMARCH_LIVE_LAWS")
    os.environ["UNIMARCH_LIVE_LAWS"] = path
    try:
        core = ControlCore(sc, live_settings(sc), range(sc.controller.n))
    finally:
        if saved is None:
            del os.environ["UNIMARCH_LIVE_LAWS"]
        else:
            os.environ["UNIMARCH_LIVE_LAWS"] = saved
    assert core.laws_path == path, core.note
    period = 10_000
    core.prepare(period)   # what the controller does before the start: the path table, the compiled step
    stamp = 1_765_000_000 * 1_000_000_000
    for j in range(len(core.need)):
        core.receive_pose(j, stamp, *state[core.need[j], [0, 1, 3]], rx=0)
    ticks = iter(range(1, 10**9))

    def step():
        core.xi[:] = 0.5    # keep every robot marching, as in a tick of a running formation
        core.step(next(ticks) % period, stamp, 0)

    return _timed(step, repeat)


def _compute_row(n: int, repeat: int) -> dict:
    from unimarch.live.agents import HostedLaws, path_rows

    sc = scenario_of(n)
    ctrl = sc.controller
    rng = np.random.default_rng(1)
    state = rng.normal(size=(n, 4))
    state[:, 2] = 0.5
    mode = np.zeros(n, np.int8)
    table = path_rows(sc.path, [1.0], ctrl.commutation)
    m, dm, ddm = table[0, 0:2], table[0, 2:4], table[0, 4:6]
    laws = HostedLaws(ctrl, range(n))
    parent = ctrl.formation.parent_index()[laws.hosted]
    signals = (state, mode, np.ones(n, bool), state[parent, :2], np.full((n, 2), np.nan), np.full((n, 2), np.nan))
    slow = max(20, repeat // (n if n > 10 else 1))    # the per-robot reference costs ~0.2 ms per robot
    out = {"machine_before": _load()}
    per_agent = {
        "baseline_RobotAgent_command_per_agent": _timed(lambda: laws.evaluate_each(*signals, m, dm, ddm), slow),
        "stacked_laws_per_agent": _timed(lambda: laws.evaluate(*signals, m, dm, ddm), repeat),
        "compiled_step_per_agent": _timed(lambda: laws.evaluate_compiled(*signals, table, 0), repeat),
        "controller_core_step_per_agent": _core_step(sc, state, "compiled", repeat),
        "controller_core_step_stacked_per_agent": _core_step(sc, state, "stacked", repeat),
        "controller_core_step_each_per_agent": _core_step(sc, state, "each", slow),
    }
    for name, us in per_agent.items():
        out[name] = {key: v / n for key, v in _stats(us).items()} | {"samples": int(us.size)}
    p50 = {name: out[name]["p50_us"] for name in per_agent}
    out["ratios_p50"] = {
        "laws_RobotAgent_command_over_compiled": p50["baseline_RobotAgent_command_per_agent"]
        / p50["compiled_step_per_agent"],
        "laws_stacked_over_compiled": p50["stacked_laws_per_agent"] / p50["compiled_step_per_agent"],
        "core_step_each_over_compiled": p50["controller_core_step_each_per_agent"]
        / p50["controller_core_step_per_agent"],
        "core_step_stacked_over_compiled": p50["controller_core_step_stacked_per_agent"]
        / p50["controller_core_step_per_agent"],
    }
    out["machine_after"] = _load()
    return out


def bench_compute(quick: bool) -> dict:
    """Per-agent cost of one tick's law: RobotAgent.command per robot vs the stacked numpy laws vs the compiled
    step, and of the whole controller core (watchdog, rule 16, law, limits, integrator) with each of them.
    Tight loops, no DDS; the compiled step's first call (its compilation or cache load) is not timed."""
    from unimarch.model.agent import agents_for

    repeat = 200 if quick else 2000
    fifo = _fifo()
    rows = {"sched_fifo": fifo}
    try:
        for n in (3, 100):
            rows[f"{n}_robots"] = _compute_row(n, repeat)
        sc = scenario_of(3)
        m, dm, ddm = sc.path.evaluate(1.0)
        agent = agents_for(scenario_of(3).controller)[0]
        one = _timed(lambda: agent.command(np.array([0.1, 0.2, 0.5, 0.3]), 0, pred_position=(0.0, 0.0),
                                           pred_velocity=(0.1, 0.0), pred_acceleration=(0.0, 0.0),
                                           path_position=m, path_velocity=dm, path_acceleration=ddm), repeat)
    finally:
        if fifo:   # the live rows' processes choose their own scheduling
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    rows["RobotAgent_command_single_call"] = _stats(one)
    rows["goal_per_agent_us"] = 50.0
    return rows


# ------------------------------------------------------------------------------------------ row 2: latency
def bench_latency(quick: bool) -> dict:
    """Pose-to-command latency of 3 robots in a full `live run` (emulator, controller, recorder)."""
    from unimarch.live.netns import private_network_available

    ok, why = private_network_available()
    if not ok:
        return {"skipped": why}
    t_final = 3.0 if quick else 10.0
    out = {}
    for name, env in (("compiled", {"UNIMARCH_LIVE_LAWS": "compiled"}), ("stacked", {"UNIMARCH_LIVE_LAWS": "stacked"}),
                      ("baseline_RobotAgent_each", {"UNIMARCH_LIVE_LAWS": "each"})):
        with tempfile.TemporaryDirectory() as tmp:
            load = _load()
            cmd = [sys.executable, "-m", "unimarch", "live", "run", "--private-network", "--preset", "paper-4.3",
                   "--t-final", str(t_final), "--set", "live.realtime_priority=10", "--out", f"{tmp}/run",
                   "--no-plots", "--json"]
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env={**os.environ, **env})
            if done.returncode != 0:
                out[name] = {"failed": done.stderr[-2000:]}
                continue
            m = json.loads(done.stdout)
            out[name] = {key.removeprefix("live_"): m.get(key) for key in (
                "live_pose_to_command_p50_ms", "live_pose_to_command_p99_ms", "live_pose_to_command_max_ms",
                "live_pose_age_p50_ms", "live_pose_age_p99_ms", "live_pose_wait_p50_ms",
                "live_command_latency_p50_ms", "live_command_latency_p99_ms", "live_tick_lateness_p50_ms",
                "live_tick_lateness_p99_ms", "live_compute_per_tick_p50_us", "live_deadline_misses", "live_ticks",
                "live_messages_lost", "J_integral", "live_J_integral_simulated")} | {"machine": load}
    out["goal_pose_to_command_p99_ms"] = 5.0
    out["t_final_s"] = t_final
    return out


# ------------------------------------------------------------------------------------------ row 3: 100 robots
def bench_hundred(quick: bool) -> dict:
    """One controller process hosting 100 robots (eta2, a chain) at 50 Hz against the emulator."""
    from unimarch.live.netns import private_network_available, run_in_private_network

    ok, why = private_network_available()
    if not ok:
        return {"skipped": why}
    out = {}
    for name, env, seconds in (("compiled", {"UNIMARCH_LIVE_LAWS": "compiled"}, 5.0 if quick else 20.0),
                               ("stacked", {"UNIMARCH_LIVE_LAWS": "stacked"}, 5.0 if quick else 20.0),
                               ("baseline_RobotAgent_each", {"UNIMARCH_LIVE_LAWS": "each"}, 3.0 if quick else 5.0)):
        load = _load()
        done = run_in_private_network([sys.executable, __file__, "--inside-hundred", str(seconds)],
                                      capture_output=True, text=True, timeout=900, env={**os.environ, **env})
        if done.returncode != 0:
            out[name] = {"failed": done.stderr[-3000:]}
            continue
        out[name] = json.loads(done.stdout.strip().splitlines()[-1]) | {"machine": load}
    out["goal_deadline_miss_share"] = 0.001
    return out


def inside_hundred(seconds: float) -> None:
    import tomli_w

    from unimarch.live.session import LiveSession
    from unimarch.live.settings import live_settings

    sc = scenario_of(100).with_overrides([("simulation.t_final", seconds), ("live.realtime_priority", 10)])
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        file = work / "scenario.toml"
        file.write_text(tomli_w.dumps(sc.to_dict()), encoding="utf-8")
        record = LiveSession(file, sc, live_settings(sc), work, t_final=seconds, record=False).run()
        (stats,) = record.stats_of("control")
        with np.load(stats) as d:
            ticks, misses = int(d["tick"].size), int(d["deadline_misses"])
            late, compute = d["lateness_ns"] / 1e6, d["compute_ns"] / 1e6
            result = {"robots": int(d["robots"].size), "seconds": seconds, "ticks": ticks,
                      "deadline_misses": misses, "deadline_miss_share": misses / max(1, ticks + misses),
                      "lateness_p50_ms": float(np.percentile(late, 50)),
                      "lateness_p99_ms": float(np.percentile(late, 99)),
                      "lateness_max_ms": float(late.max()), "compute_p50_ms": float(np.percentile(compute, 50)),
                      "compute_p99_ms": float(np.percentile(compute, 99)), "compute_max_ms": float(compute.max()),
                      "held_robot_ticks": int((~d["active"]).sum())}
    print(json.dumps(result))


# ------------------------------------------------------------------------------------------ row 4: stops
def bench_stops(quick: bool) -> dict:
    """Command-to-stop of an e-stop: a cold `unimarch live estop` (process start, imports, discovery) and a
    pre-started one (`live estop --at`, set up beforehand), against a running controller and emulator."""
    from unimarch.live.netns import private_network_available, run_in_private_network

    ok, why = private_network_available()
    if not ok:
        return {"skipped": why}
    load = _load()
    done = run_in_private_network([sys.executable, __file__, "--inside-stops", "1" if quick else "3"],
                                  capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        return {"failed": done.stderr[-3000:]}
    rows = json.loads(done.stdout.strip().splitlines()[-1])
    rows["settings_and_imports"] = _estop_imports(3 if quick else 10)
    return rows | {"machine_before": load, "machine_after": _load()}


def _estop_imports(trials: int) -> dict:
    """What a cold e-stop pays before it opens DDS: a fresh interpreter resolving its settings and importing
    what publishing needs, these sources against :data:`BASELINE_COMMIT`'s, interleaved."""
    code = {"this": ("from unimarch.cli.live import _estop_settings; import unimarch.live.estop, "
                     "unimarch.live.transport; _estop_settings(None, 'paper-4.3', (), None, None)"),
            "baseline": ("from unimarch.cli.live import _setup; import unimarch.live.estop, "
                              "unimarch.live.transport; _setup(None, 'paper-4.3', (), None, None)")}
    times = {k: [] for k in code}
    with tempfile.TemporaryDirectory() as base:
        paths = {"this": str(HERE.parent / "src"), "baseline": _baseline_sources(base)}
        for _ in range(trials):
            for k in code:
                t = time.perf_counter()
                subprocess.run([sys.executable, "-c", code[k]], check=True,
                               env={**os.environ, "PYTHONPATH": paths[k]})
                times[k].append((time.perf_counter() - t) * 1e3)
    out = {k: {"p50_ms": float(np.median(v)), "min_ms": float(min(v))} for k, v in times.items()}
    out["ratio_p50"] = out["this"]["p50_ms"] / out["baseline"]["p50_ms"]
    return out | {"trials": trials}


def _estop_trial(work: Path, kind: str, baseline: str) -> dict:
    """Emulator + controller (paper-4.3, SCHED_FIFO 10) moving; then one e-stop; times in ms.

    ``cold``: ``unimarch live estop`` started at the command time; ``cold_baseline``: the same command from
    :data:`BASELINE_COMMIT`'s sources (the scenario loaded whole, every extra imported), the baseline of the
    same run; ``prestarted``: a ``live estop`` set up beforehand, told to publish by a file.
    Every process uses ``dds_config = "environment"``, which both versions know.
    """
    base = [sys.executable, "-m", "unimarch", "live"]
    common = ["--preset", "paper-4.3", "--set", "live.realtime_priority=10", "--dds-config", "environment"]
    start = time.time_ns() + 4_000_000_000
    procs = {}
    for role, extra in (("emulate", []), ("control", ["--t-final", "60"])):
        procs[role] = subprocess.Popen([*base, role, *common, "--start-at", f"{start / 1e9:.6f}", *extra,
                                        "--stats", str(work / f"{role}.npz"), "--ready-file", str(work / role)],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    stamp_file, go = work / "published", work / "go"
    env = dict(os.environ)
    if kind == "cold_baseline":
        env["PYTHONPATH"] = baseline
    estop = None
    if kind == "prestarted":
        estop = subprocess.Popen([*base, "estop", *common, "--start-file", str(go), "--after-start", "0",
                                  "--duration", "1", "--stamp-file", str(stamp_file), "--ready-file",
                                  str(work / "estop")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not (work / "estop").exists():
            time.sleep(0.01)
    while time.time_ns() < start + 1_500_000_000 or not all((work / r).exists() for r in procs):
        time.sleep(0.01)                              # moving for 1.5 s
    t_cmd = time.time_ns()
    if kind == "prestarted":
        (work / "go.tmp").write_text(f"{t_cmd}\n")
        os.replace(work / "go.tmp", go)
    else:
        estop = subprocess.Popen([*base, "estop", *common, "--duration", "1", "--stamp-file", str(stamp_file)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    estop.wait(120)
    time.sleep(0.5)
    for proc in procs.values():
        proc.terminate()
    for proc in procs.values():
        proc.wait(30)
    published = int(stamp_file.read_text().split()[0])

    def first_estop(role):
        with np.load(work / f"{role}.npz") as d:
            events = json.loads(str(d["events"]))
        hits = [e["stamp_ns"] for e in events if e["event"] == "estop"]
        stops = [e["stamp_ns"] for e in events if e["event"] in ("stopped", "stop") and e["stamp_ns"] >= t_cmd]
        return hits[0] if hits else (min(stops) if stops and role == "emulate" else None)

    out = {"command_to_published_ms": (published - t_cmd) / 1e6}
    for role in ("control", "emulate"):
        got = first_estop(role)
        out[f"command_to_{role}_stop_ms"] = None if got is None else (got - t_cmd) / 1e6
        out[f"published_to_{role}_stop_ms"] = None if got is None else (got - published) / 1e6
    for f in work.iterdir():
        f.unlink()
    return out


def inside_stops(trials: int) -> None:
    rows = {}
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as base:
        baseline = _baseline_sources(base)
        kinds = ("cold", "cold_baseline", "prestarted")
        runs = {kind: [] for kind in kinds}
        for _ in range(trials):          # interleaved, so a changing load hits every kind alike
            for kind in kinds:
                runs[kind].append(_estop_trial(Path(tmp), kind, baseline))
        for kind in kinds:
            got = runs[kind]
            row = {"trials": trials}
            for key in got[0]:
                vals = [g[key] for g in got if g[key] is not None]
                row[key] = {"p50": float(np.percentile(vals, 50)), "max": float(max(vals)),
                            "missed": trials - len(vals)} if vals else {"missed": trials}
            rows[kind] = row
    rows["cold_over_baseline_command_to_published_p50"] = (rows["cold"]["command_to_published_ms"]["p50"]
                                                          / rows["cold_baseline"]["command_to_published_ms"]["p50"])
    print(json.dumps(rows))


# ------------------------------------------------------------------------------------------ main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--only", choices=("compute", "latency", "hundred", "stops"), default=None)
    parser.add_argument("--inside-hundred", type=float, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--inside-stops", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside_hundred is not None:
        inside_hundred(args.inside_hundred)
        return
    if args.inside_stops is not None:
        inside_stops(args.inside_stops)
        return
    rows = {"compute": bench_compute, "latency": bench_latency, "hundred": bench_hundred, "stops": bench_stops}
    results = {"when": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "quick": args.quick, "machine": _load()}
    if args.out.exists() and args.only:
        results = json.loads(args.out.read_text()) | {"when": results["when"]}
    for name, fn in rows.items():
        if args.only and name != args.only:
            continue
        print(f"== {name}", file=sys.stderr, flush=True)
        results[name] = fn(args.quick)
        print(json.dumps(results[name], indent=1), file=sys.stderr, flush=True)
    fd, tmp = tempfile.mkstemp(prefix=".live_results.", dir=args.out.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(results, indent=2) + "\n")
    os.replace(tmp, args.out)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
