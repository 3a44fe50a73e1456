"""How much numpy's SIMD code for the CPU changes numbers and results (rover_sim/__init__.py).

1. Per function: the share of 200,000 inputs on which numpy, with its SIMD dispatch as
   it picks it for this CPU, rounds otherwise than the C library (``math``), and the same
   with the dispatch off as rover_sim sets it.
2. One SMAC run (step_carpet, seed 0): its slip distance with the dispatch on and off.
   Each case runs in a fresh process, since the dispatch is fixed at numpy's import.

    python bench/bench_numerics.py [--write docs/results/numerics.md]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import measured

import rover_sim

ROOT = Path(__file__).resolve().parents[1]
FUNCTIONS = ("sin", "cos", "exp", "expm1", "log", "arctan", "arctan2", "arccos", "tan", "power")


def differing() -> dict[str, float]:
    """Share of inputs where numpy and the C library differ, in this process."""
    import math

    import numpy as np

    rng = np.random.default_rng(1)
    x, y = rng.uniform(-4.0, 4.0, 200_000), rng.uniform(0.1, 4.0, 200_000)
    cases = {
        "sin": (np.sin(x), [math.sin(v) for v in x]),
        "cos": (np.cos(x), [math.cos(v) for v in x]),
        "exp": (np.exp(x), [math.exp(v) for v in x]),
        "expm1": (np.expm1(x), [math.expm1(v) for v in x]),
        "log": (np.log(y), [math.log(v) for v in y]),
        "arctan": (np.arctan(x), [math.atan(v) for v in x]),
        "arctan2": (np.arctan2(x, y), [math.atan2(a, b) for a, b in zip(x, y)]),
        "arccos": (np.arccos(x / 4), [math.acos(v / 4) for v in x]),
        "tan": (np.tan(x), [math.tan(v) for v in x]),
        "power": (y**0.7, [v**0.7 for v in y]),
    }
    return {name: float(np.mean(a != np.array(b))) for name, (a, b) in cases.items()}


def slip() -> float:
    from rover_sim.scene import scenario_file
    from rover_sim.sim import runner

    scenario = scenario_file.replace(scenario_file.load("step_carpet"), ["controller.type=smac"])
    return runner.run(scenario).summary["slip_distance_m"]


def child(what: str, dispatch: bool) -> object:
    # Empty: nothing disabled (rover_sim keeps a value that is set); else rover_sim's own.
    off = "" if dispatch else rover_sim.NUMPY_SIMD_OFF
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=off)
    cmd = [sys.executable, __file__, "--child", what]
    p = subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True)
    return json.loads(p.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", metavar="MD", help="also write the table here")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(differing() if args.child == "functions" else slip()))
        return
    load = os.getloadavg()[0]
    on, off = child("functions", True), child("functions", False)
    lines = ["| numpy function | inputs rounded otherwise than libm, dispatch on | off |"]
    lines.append("|---|---|---|")
    lines += [f"| {f} | {100 * on[f]:.2f} % | {100 * off[f]:.2f} % |" for f in FUNCTIONS]
    lines.append("")
    lines.append(
        f"SMAC on step_carpet, seed 0: slip distance {child('slip', True):.4f} m with numpy's "
        f"SIMD dispatch on, {child('slip', False):.4f} m with it off (rover_sim's setting)."
    )
    measured.write(args.write, "\n".join(lines) + "\n", load)


if __name__ == "__main__":
    main()
