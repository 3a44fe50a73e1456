"""Run every shipped scenario once and print a Markdown table of its summary figures.

    python scripts/scenario_table.py [--controller fixed] [--seed 0] [--track] [SCENARIO ...]

Columns that a run did not compute are shown as "–". Sinkage is how far the middle wheels
sit below the true wheel-center path on the flat start (t = 1-3 s). ``--track`` renders
the side camera at its default resolution and adds the optical tracking error against the
simulator's truth and the paper-style profile error against the tracked path.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import numpy as np

from rover_sim.scene import scenario_file
from rover_sim.sim.runner import run
from rover_sim.studies import outputs

COLUMNS = [
    ("success", "success", "{}"),
    ("traverse_time_s", "traverse (s)", "{:.1f}"),
    ("slip_distance_m", "slip distance (m)", "{:.3f}"),
    ("slip_mean_abs_mps", "mean abs slip (mm/s)", "{:.2f}", 1000.0),
    ("energy_J", "energy (J)", "{:.2f}"),
    ("max_abs_pitch_rad", "max pitch (rad)", "{:.3f}"),
    ("profile_rmse_m", "profile RMSE (mm)", "{:.1f}", 1000.0),
    ("loc_rmse_m", "loc RMSE (mm)", "{:.1f}", 1000.0),
    ("real_time_factor", "real-time factor", "{:.0f}"),
]
TRACK_COLUMNS = [
    ("tracking_rmse_m", "tracking RMS (mm)", "{:.2f}", 1000.0),
    ("tracking_max_m", "tracking max (mm)", "{:.2f}", 1000.0),
    ("tracking_missing", "missing wheel-frames", "{}"),
    ("profile_rmse_tracked_m", "profile RMSE vs tracked (mm)", "{:.1f}", 1000.0),
]


def sinkage_mm(log: dict) -> float:
    t = log["t"]
    flat = (t > 1.0) & (t < 3.0)
    centers = log["wheel_center_true"][flat][:, [1, 4]]
    path = log["path_true"]
    true_z = np.interp(centers[..., 0], path[:, 0], path[:, 1])
    return float((true_z - centers[..., 1]).mean() * 1000.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*")
    parser.add_argument("--controller", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--track", action="store_true", help="add the optical tracking figures")
    args = parser.parse_args()
    columns = COLUMNS + (TRACK_COLUMNS if args.track else [])
    names = args.scenarios or scenario_file.shipped_names()
    header = ["scenario", *(c[1] for c in columns), "sinkage (mm)"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in names:
        overrides = [f"controller.type={args.controller}"] if args.controller else []
        scenario = scenario_file.load(name, overrides)
        result = run(scenario, seed=args.seed)
        if args.track:
            with tempfile.TemporaryDirectory() as tmp:
                result = outputs.add_optical(result, Path(tmp), video=False)
        cells = [name]
        for key, _, fmt, *scale in columns:
            value = result.summary.get(key)
            if value is None:
                cells.append("–")
            else:
                cells.append(fmt.format(value * scale[0] if scale else value))
        cells.append(f"{sinkage_mm(result.log):.1f}")
        print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
