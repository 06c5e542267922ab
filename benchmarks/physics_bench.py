"""Benchmarks of ``simulation.method = "physics"`` (MuJoCo robots): how many times faster than real time.

    python benchmarks/physics_bench.py           # all rows, writes benchmarks/physics_results.json
    python benchmarks/physics_bench.py --quick   # shorter runs (a smoke test of the script)

Rows (each timed ``repeats`` times, the median reported; the machine's load average before and after):

* ``paper-4.3 physics``: the preset on the assumed YSR-A, 3 robots, 20 s, 500 Hz, the whole loop (camera,
  law, link, plant), against the kinematic sampled run of the same scenario measured in the same session
  (the baseline: the same loop with exact robots); the plant's own share is timed separately; and the
  same run with ``simulation.engine = "numpy"`` (the numpy law instead of the compiled step).
* ``100 robots physics``: a line of 100 robots (benchmarks/run.py's workload) on the YSR-A, 500 Hz, the
  whole loop, and the plant alone under constant set-points (what a 100-robot live emulation steps; its
  laws run in other processes).

"x real time" is simulated seconds per wall-clock second.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
RESULTS = HERE / "physics_results.json"

PHYSICS = [("simulation.method", "physics"), ("robot.preset", "ysr-a-assumed"), ("simulation.physics_rate", 500)]


CPU = {}   # the median CPU seconds of the last _median_wall, by function


def _median_wall(fn, repeats: int) -> float:
    """Median wall seconds of ``fn``; its median CPU seconds (this process) go to ``CPU[fn]``.

    On this shared 2-core machine the load average is often far above 2: then the wall time is mostly
    waiting, and the CPU time is the better measure of the work (both are reported).
    """
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU[fn] = statistics.median(cpu)
    return statistics.median(times)


def _plant_share(scenario) -> float:
    """Seconds spent inside the plant (``PhysicsPlant.propagate``) during one run of ``scenario``."""
    from unimarch.sim.physics import plant as plant_module

    spent = [0.0]
    original = plant_module.PhysicsPlant.propagate

    def timed(self, *args, **kw):
        t0 = time.perf_counter()
        try:
            return original(self, *args, **kw)
        finally:
            spent[0] += time.perf_counter() - t0

    plant_module.PhysicsPlant.propagate = timed
    try:
        scenario.run()
    finally:
        plant_module.PhysicsPlant.propagate = original
    return spent[0]


def bench_paper_43(rows: list, t_final: float, repeats: int) -> None:
    from unimarch.config.presets import load_preset

    sc = load_preset("paper-4.3").with_overrides([*PHYSICS, ("simulation.t_final", t_final)])
    kinematic = sc.with_override("simulation.method", "sampled")
    sc.run()   # warm-up: imports, MuJoCo's first model
    wall = _median_wall(sc.run, repeats)
    cpu = CPU[sc.run]
    wall_kin = _median_wall(kinematic.run, repeats)
    cpu_kin = CPU[kinematic.run]
    plant = _plant_share(sc)
    numpy_law = sc.with_override("simulation.engine", "numpy")
    wall_np = _median_wall(numpy_law.run, repeats)
    rows.append({"row": "paper-4.3 physics (3 robots, 500 Hz)", "simulated_s": t_final, "wall_s": wall,
                 "x_real_time": t_final / wall, "cpu_s": cpu, "x_real_time_cpu": t_final / cpu,
                 "plant_wall_s": plant, "plant_x_real_time": t_final / plant,
                 "baseline": "kinematic sampled run of the same scenario", "baseline_wall_s": wall_kin,
                 "baseline_cpu_s": cpu_kin, "ratio_to_baseline": wall / wall_kin,
                 "cpu_ratio_to_baseline": cpu / cpu_kin})
    rows.append({"row": "paper-4.3 physics, numpy law (simulation.engine = numpy)", "simulated_s": t_final,
                 "wall_s": wall_np, "x_real_time": t_final / wall_np, "cpu_s": CPU[numpy_law.run],
                 "x_real_time_cpu": t_final / CPU[numpy_law.run]})


def bench_hundred(rows: list, t_final: float, repeats: int) -> None:
    from run import _scenario

    from unimarch.sim.physics.plant import PhysicsPlant
    from unimarch.sim.physics.robot import physical_robot
    from unimarch.sim.testbed_loop import Ramp

    n = 100
    sc = _scenario(n).with_overrides([*PHYSICS, ("simulation.t_final", t_final)])
    sc.run()
    wall = _median_wall(sc.run, repeats)
    cpu = CPU[sc.run]
    kinematic = sc.with_override("simulation.method", "sampled")
    wall_kin = _median_wall(kinematic.run, repeats)
    cpu_kin = CPU[kinematic.run]
    rows.append({"row": "100 robots physics, whole loop (500 Hz)", "simulated_s": t_final, "wall_s": wall,
                 "x_real_time": t_final / wall, "cpu_s": cpu, "x_real_time_cpu": t_final / cpu,
                 "baseline": "kinematic sampled run of the same scenario", "baseline_wall_s": wall_kin,
                 "baseline_cpu_s": cpu_kin, "ratio_to_baseline": wall / wall_kin,
                 "cpu_ratio_to_baseline": cpu / cpu_kin})

    robot = physical_robot({"preset": "ysr-a-assumed"})
    x0 = sc.initial_state.copy()
    ramp = Ramp(np.full(n, 0.2), np.zeros(n), np.full(n, 0.3))
    periods = int(round(t_final / 0.02))

    def plant_only():
        plant = PhysicsPlant(robot, x0, 500)
        for _ in range(periods):
            plant.propagate(ramp, 0.02, np.array([0.0]), np.array([0.0]), np.array([]))

    wall_plant = _median_wall(plant_only, repeats)
    rows.append({"row": "100 robots, the plant alone (500 Hz, constant set-points)", "simulated_s": t_final,
                 "wall_s": wall_plant, "x_real_time": t_final / wall_plant, "cpu_s": CPU[plant_only],
                 "x_real_time_cpu": t_final / CPU[plant_only]})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, one repeat")
    args = parser.parse_args(argv)
    import mujoco

    repeats = 1 if args.quick else 3
    load_before = os.getloadavg()
    rows: list = []
    bench_paper_43(rows, 2.0 if args.quick else 20.0, repeats)
    bench_hundred(rows, 0.2 if args.quick else 2.0, repeats)
    out = {"mujoco": mujoco.__version__, "load_average_before": load_before, "load_average_after": os.getloadavg(),
           "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "quick": args.quick, "rows": rows}
    target = RESULTS if not args.quick else RESULTS.with_name("physics_results_quick.json")
    tmp = target.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    tmp.replace(target)
    for r in rows:
        extra = f", {r['ratio_to_baseline']:.2f}x the kinematic run's wall time" if "ratio_to_baseline" in r else ""
        print(f"{r['row']}: {r['wall_s']:.3f} s for {r['simulated_s']:g} s = {r['x_real_time']:.1f}x real time "
              f"(CPU {r['cpu_s']:.3f} s = {r['x_real_time_cpu']:.1f}x){extra}")
    print(f"load average before {load_before}, after {out['load_average_after']}; wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
