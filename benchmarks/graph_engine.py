"""Formation graphs on the compiled engine against the numpy reference (issue 19, item 5).

Before, every graph ran on the numpy reference; now rk4 and sampled graphs run on the compiled scalar graph
kernels. Both engines run the same scenarios in this invocation (after a warm-up that compiles the kernels,
not timed), alternately, each a median of ``--repeats``: graph-5 (eta2, 5 robots, two followers with two
weighted neighbours) with rk4 at 1 ms and sampled at 20 ms over ``--t-final`` seconds. Written to
``benchmarks/graph_results.json`` (atomically); read the ratios (numpy / numba), not the absolute times, on
a shared machine.

    python benchmarks/graph_engine.py [--t-final 20] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "graph_results.json"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()

    from unimarch.config.presets import load_preset

    base = load_preset("graph-5")
    cases = {"graph-5 rk4 1 ms": [("simulation.method", "rk4")],
             "graph-5 sampled 20 ms": [("simulation.method", "sampled")]}
    out = {"t_final": args.t_final, "repeats": args.repeats, "cases": {}}
    for name, over in cases.items():
        sc = base.with_overrides(over + [("simulation.t_final", args.t_final)])
        sc.with_overrides([("simulation.engine", "numba"), ("simulation.t_final", 0.1)]).run()   # compile
        times = {"numpy": [], "numba": []}
        for _ in range(args.repeats):
            for engine in ("numba", "numpy"):
                t0 = time.perf_counter()
                sc.with_override("simulation.engine", engine).run()
                times[engine].append(time.perf_counter() - t0)
        med = {k: statistics.median(v) for k, v in times.items()}
        out["cases"][name] = {"numpy_s": med["numpy"], "numba_s": med["numba"],
                              "ratio_numpy_over_numba": med["numpy"] / med["numba"]}
        print(f"{name}: numpy {med['numpy']:.2f} s, numba {med['numba']:.3f} s, "
              f"{med['numpy'] / med['numba']:.0f}x", flush=True)
    fd, tmp = tempfile.mkstemp(dir=OUT.parent, prefix=".graph_results-")
    with os.fdopen(fd, "w") as fh:
        json.dump(out, fh, indent=2)
    os.replace(tmp, OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
