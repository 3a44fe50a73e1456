"""The torque controllers beside the rate controllers: every (scenario, controller, seed)
run once, its summary figures and the time its controller's command() took per control
step; writes docs/results/controller_benchmark.json (one record per run) and
docs/results/controller_benchmark.md (the table docs/CONTROLLER_BENCHMARK.md shows,
through scripts/generate_docs.py).

    python scripts/controller_benchmark.py [--seeds 1] [--scenarios step_carpet ...]

Runs one after another in this process (the command times are per control step on one
core, so parallel runs would only blur them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rover_sim.scene import scenario as scenario_mod  # noqa: E402
from rover_sim.sim import provenance  # noqa: E402
from rover_sim.sim.controllers import make_controller  # noqa: E402
from rover_sim.sim.runner import ClosedLoop, command, with_seed  # noqa: E402
from rover_sim.sim.simulation import SimulationError  # noqa: E402

CONTROLLERS = ("fixed", "smac", "oracle", "torque_dist", "torque_dist_smac", "rtc")
SCENARIOS = ("step_carpet", "hill_wood", "smooth_step_wood")
FIGURES = ("success", "traverse_time_s", "slip_distance_m", "energy_J", "mu_required_max")
OUT = ROOT / "docs" / "results"


def one_run(name: str, controller: str, seed: int) -> dict:
    """One run's figures and its controller's command() times (ms): median and p99."""
    scn = with_seed(scenario_mod.load(name, [f"controller.type={controller}"]), seed)
    loop = ClosedLoop(scn)
    ctl = make_controller(loop.scenario, loop.sim, loop.paths)
    loop.mode = ctl.mode
    times = []
    record = {"scenario": name, "controller": controller, "seed": seed, "mode": ctl.mode}
    try:
        while not loop.done:
            meas, est = loop.observe()
            start = time.perf_counter()
            cmd = command(ctl, meas, est)
            times.append(time.perf_counter() - start)
            loop.advance(cmd)
    except SimulationError as err:
        return record | {"error": str(err)}
    summary = loop.result().summary
    ms = 1000.0 * np.array(times)
    return (
        record
        | {key: summary[key] for key in FIGURES}
        | {
            "command_ms_median": float(np.median(ms)),
            "command_ms_p99": float(np.percentile(ms, 99)),
        }
    )


def _cell(value, fmt: str) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return fmt.format(value)


def table(records: list[dict], seeds: int) -> str:
    """The Markdown table: per scenario and controller, the median over the seeds."""
    head = (
        f"Over {seeds} seed{'s' if seeds > 1 else ''} per scenario and controller (the "
        "median where more than one), one run each, `scripts/controller_benchmark.py`.\n\n"
        "| scenario | controller | mode | success | traverse time (s) | slip distance (m) "
        "| energy (J) | mu_required_max | command() median / p99 (ms) |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for name in dict.fromkeys(r["scenario"] for r in records):
        for controller in CONTROLLERS:
            runs = [r for r in records if r["scenario"] == name and r["controller"] == controller]
            if not runs:
                continue
            ok = [r for r in runs if "error" not in r]
            if not ok:
                rows.append(f"| {name} | {controller} | - | unstable | - | - | - | - | - |")
                continue

            def median(key, ok=ok):
                values = [r[key] for r in ok if r[key] is not None]
                return float(np.median(values)) if values else None

            success = f"{sum(r['success'] for r in ok)} of {len(runs)}"
            rows.append(
                f"| {name} | {controller} | {ok[0]['mode']} | {success} "
                f"| {_cell(median('traverse_time_s'), '{:.1f}')} "
                f"| {_cell(median('slip_distance_m'), '{:.3f}')} "
                f"| {_cell(median('energy_J'), '{:.1f}')} "
                f"| {_cell(median('mu_required_max'), '{:.2f}')} "
                f"| {median('command_ms_median'):.2f} / {median('command_ms_p99'):.2f} |"
            )
    return head + "\n".join(rows) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    records = []
    for name in args.scenarios:
        for controller in CONTROLLERS:
            for seed in range(args.seeds):
                records.append(one_run(name, controller, seed))
                print(json.dumps(records[-1]), flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    meta = {"seeds": args.seeds, "provenance": provenance.provenance()}
    (OUT / "controller_benchmark.json").write_text(
        json.dumps({"meta": meta, "runs": records}, indent=1) + "\n"
    )
    (OUT / "controller_benchmark.md").write_text(table(records, args.seeds))
    print(table(records, args.seeds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
