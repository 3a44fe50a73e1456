"""Per control step, what a run's summary does not hold: each controller's command()
time and the chassis speed it drove at. Every (scenario, controller) runs once (seed 0)
in this one process, pinned to one core, one run after another; writes
docs/results/controller_steps.json (one record per run), which scripts/generate_docs.py
turns into the tables of docs/CONTROLLER_BENCHMARK.md.

    python scripts/controller_steps.py [--scenarios step_carpet hill_wood ...]

The command time is the wall time of the controller's command() per 20 ms control step
(the SMAC estimator, which the loop runs for every controller, not included), and the
same step's CPU time (this thread's): on a shared machine the wall time's tail is other
processes taking the core, the CPU time's the controller's own work.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rover_sim.scene import scenario_file  # noqa: E402
from rover_sim.sim import provenance  # noqa: E402
from rover_sim.sim.controllers import make_controller  # noqa: E402
from rover_sim.sim.runner import ClosedLoop, command  # noqa: E402
from rover_sim.sim.simulation import SimulationError  # noqa: E402

CONTROLLERS = ("fixed", "smac", "torque_dist", "torque_dist_smac", "rtc", "oracle")
SCENARIOS = ("step_carpet", "hill_wood", "smooth_step_wood")
OUT = ROOT / "docs" / "results" / "controller_steps.json"
SETTLE_S = 1.0  # the chassis speed is taken after the start's first second


def one_run(name: str, controller: str) -> dict:
    """One run's command() times (ms: wall and CPU, median and p99) and its chassis speed
    (m/s: the median of the chassis' forward speed over the control steps after
    :data:`SETTLE_S`, and distance over time), beside the commanded speed."""
    loop = ClosedLoop(scenario_file.load(name, [f"controller.type={controller}"]))
    ctl = make_controller(loop.scenario, loop.sim, loop.paths)
    loop.mode = ctl.mode
    wall, cpu = [], []
    record = {"scenario": name, "controller": controller, "mode": ctl.mode}
    try:
        while not loop.done:
            meas, est = loop.observe()
            start, start_cpu = time.perf_counter(), time.thread_time()
            cmd = command(ctl, meas, est)
            wall.append(time.perf_counter() - start)
            cpu.append(time.thread_time() - start_cpu)
            loop.advance(cmd)
    except SimulationError as err:
        record["error"] = str(err)
    result = loop.result()
    t, x = result.log["t"], result.log["chassis_pose"][:, 0]
    speed = np.diff(x) / np.diff(t)
    ms = {"wall": 1000.0 * np.array(wall), "cpu": 1000.0 * np.array(cpu)}
    return record | {
        "command_speed_mps": loop.scenario.rover.speed,
        "speed_median_mps": float(np.median(speed[t[1:] > SETTLE_S])),
        "speed_mean_mps": float((x[-1] - x[0]) / (t[-1] - t[0])),
        "speed_max_mps": float(speed.max()),
        **{f"command_{k}_ms_median": float(np.median(v)) for k, v in ms.items()},
        **{f"command_{k}_ms_p99": float(np.percentile(v, 99)) for k, v in ms.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    # One core: the first this process may use, so that the runs do not migrate.
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    records = []
    for name in args.scenarios:
        for controller in CONTROLLERS:
            records.append(one_run(name, controller))
            print(json.dumps(records[-1]), flush=True)
    meta = {"provenance": provenance.provenance(), "settle_s": SETTLE_S}
    OUT.write_text(json.dumps({"meta": meta, "runs": records}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
