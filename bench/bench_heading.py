"""How far the rover drifts sideways with and without the heading hold (issue 13).

For each controller, the scenario is run twice, with ``controller.heading_hold`` on and
off, and the true chassis pose gives the sideways drift (chassis y at the end minus at the
start, m, positive to the left) and the largest |yaw| (rad), beside success, slip and
energy. Unequal resistance comes from the scenario (a one-sided obstacle) or, with
``--unequal F``, from the drive: every command's left wheels turn F slower than asked (a
weaker left motor), before the heading hold corrects the command; the simulator, the
controller and the hold are the run's own otherwise.

Run: ``.venv/bin/python bench/bench_heading.py SCENARIO [--unequal F] [--set KEY=VALUE]
[--controllers fixed smac oracle]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rover_sim.scene import (
    config,  # noqa: E402
    scenario_file,
)
from rover_sim.sim.controllers import make_controller  # noqa: E402
from rover_sim.sim.runner import ClosedLoop, command  # noqa: E402
from rover_sim.sim.simulation import rpy_from_quat  # noqa: E402


def drift(scenario, unequal: float) -> dict:
    """One run's figures: sideways drift (m), max |yaw| (rad), success, slip, energy."""
    loop = ClosedLoop(scenario)
    controller = make_controller(scenario, loop.sim, loop.paths)
    weaker = np.repeat([1.0 - unequal, 1.0], 3)
    while not loop.done:
        meas, est = loop.observe()
        loop.advance(weaker * command(controller, meas, est))
    result = loop.result()
    q = result.log["qpos"][:, loop.sim.root_qpos : loop.sim.root_qpos + 7]
    yaw = rpy_from_quat(q[:, 3:])[:, 2]
    s = result.summary
    return {
        "drift_m": float(q[-1, 1] - q[0, 1]),
        "max_yaw_rad": float(np.abs(yaw - yaw[0]).max()),
        "yaw_est_error_rad": float(np.abs(result.log["yaw_est"] - (yaw - yaw[0])).max()),
        "success": s["success"],
        "slip_distance_m": s["slip_distance_m"],
        "energy_J": s["energy_J"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="a shipped scenario name or a TOML path")
    parser.add_argument("--unequal", type=float, default=0.0, help="left drive deficit, 0..1")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--controllers", nargs="+", default=["fixed", "smac", "oracle"])
    args = parser.parse_args()
    if not 0.0 <= args.unequal < 1.0:
        parser.error(f"--unequal: expected a value in [0, 1), got {args.unequal}")
    try:
        base = scenario_file.load(args.scenario, args.set)
    except config.ScenarioError as err:
        parser.error(str(err))
    print(
        f"{base.name}, left drive {100 * args.unequal:g} % weaker, {base.duration:g} s "
        f"(gain {base.controller.heading_gain:g} 1/s, deadband "
        f"{1e3 * base.controller.heading_deadband:g} mrad)"
    )
    print(
        "| controller | heading hold | drift (mm) | max abs yaw (mrad) | yaw estimate error "
        "(mrad) | success | slip (m) | energy (J) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in args.controllers:
        for hold in ("true", "false"):
            sets = [*args.set, f"controller.type={name}", f"controller.heading_hold={hold}"]
            r = drift(scenario_file.load(args.scenario, sets), args.unequal)
            print(
                f"| {name} | {'on' if hold == 'true' else 'off'} | {1e3 * r['drift_m']:+.1f} | "
                f"{1e3 * r['max_yaw_rad']:.1f} | {1e3 * r['yaw_est_error_rad']:.2f} | "
                f"{r['success']} | {r['slip_distance_m']:.4f} | {r['energy_J']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
