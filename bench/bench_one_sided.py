"""Issue 13's figures: a 6 cm step under the left wheels only, as a polyline side table
(``step_left_carpet`` with ``--set terrain.left.height=0.06``) and as a heightmap of the
same step, for the fixed, smac and oracle controllers (the estimator runs beside fixed
and oracle as an observer).

    python bench/bench_one_sided.py [--height 0.06] [--duration 35]

Per run: the largest |roll|; the left profile's RMSE against the left true path (goal
<= 1.5 cm); the right profile's 95th percentile of |profiled - true| where the true path
is flat (goal <= 5 mm); success. The heightmap's summary success also counts the map's
far end (a wall down at x = 2 m, out of reach) as an obstacle, so ``crossed`` is the
figure both versions share: both back wheels a wheel radius past the step face, neither
pitch nor roll beyond metrics.FLIP_PITCH. Then the heightmap version's difference from the
polyline one (goal: within 2 mm), and the closed-loop real-time factors of the two,
measured in this run after a warm-up (the estimator's JIT).

The heightmap: x from 0.4 to 2.0 m every 2 mm (the step face is one 2 mm column, the
polyline's is vertical), y from -0.5 to 0.5 m every 2 cm, the step on the rows from
y = 0.02 m up (the left wheels' footprints are 0.155 to 0.205 m).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import numpy as np

from rover_sim.scene import scenario_file
from rover_sim.sim import metrics
from rover_sim.sim.runner import run

STEP_X = 0.5
CONTROLLERS = ("fixed", "smac", "oracle")


def step_heightmap(path: Path, height: float) -> list[str]:
    """Write the step as a heightmap; the overrides that put it under the rover."""
    x = np.linspace(0.4, 2.0, 801)
    y = np.linspace(-0.5, 0.5, 51)
    heights = np.where((y >= 0.02)[:, None] & (x >= STEP_X - 1e-9)[None, :], height, 0.0)
    np.save(path, heights)
    return [
        "terrain.type=heightmap",
        f"terrain.file={path}",
        "terrain.x0=0.4",
        "terrain.length=1.6",
        "terrain.width=1.0",
        f"terrain.x={STEP_X}",
    ]


def figures(result) -> dict:
    s, log = result.summary, result.log
    r = float(log["wheel_radius"])
    back = log["wheel_center_true"][:, [2, 5], 0].min(axis=1)
    tilt = np.abs(log["chassis_rpy"][:, :2]).max()
    return {
        "max roll (rad)": s["max_abs_roll_rad"],
        "left RMSE (mm)": 1000 * s["profile_rmse_by_side_m"][0],
        "right p95 (mm)": 1000 * s["profile_abs_p95_by_side_m"][1],
        "success": s["success"],
        "crossed": bool(back.max() >= STEP_X + r and tilt < metrics.FLIP_PITCH),
        "RTF": s["real_time_factor"],
    }


def left_profile_difference(a, b) -> float | None:
    """RMS difference (m) of two runs' left profiles over the cells both measured."""
    za, zb = (res.log["profile_z"][0] for res in (a, b))
    n = min(len(za), len(zb))
    xa, xb = a.log["profile_x"][0][:n], b.log["profile_x"][0][:n]
    assert np.allclose(xa, xb), "the two profiles are on different grids"
    both = np.isfinite(za[:n]) & np.isfinite(zb[:n])
    both &= a.log["profile_measured"][0][:n] & b.log["profile_measured"][0][:n]
    return metrics.rms(za[:n][both] - zb[:n][both])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=float, default=0.06)
    parser.add_argument("--duration", type=float, default=35.0)
    args = parser.parse_args()
    base = [f"terrain.left.height={args.height}", f"duration={args.duration}"]
    with tempfile.TemporaryDirectory() as tmp:
        heightmap = step_heightmap(Path(tmp) / "step.npy", args.height)
        # The side tables give way to one heightmap table for both sides.
        variants = {
            "polyline": scenario_file.load("step_left_carpet", base),
            "heightmap": scenario_file.load("step_left_carpet", [*base, *heightmap]),
        }
        run(scenario_file.replace(variants["polyline"], ["duration=1", "controller.type=smac"]))
        rows = []
        for controller in CONTROLLERS:
            results = {
                k: run(scenario_file.replace(scenario, [f"controller.type={controller}"]))
                for k, scenario in variants.items()
            }
            rows.append((controller, results))
    keys = list(figures(rows[0][1]["polyline"]))
    print(f"# One-sided {100 * args.height:g} cm step (left wheels), {args.duration:g} s\n")
    print("| controller | ground | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 2) + "|")
    for controller, results in rows:
        for ground, result in results.items():
            cells = [_cell(v) for v in figures(result).values()]
            print(f"| {controller} | {ground} | " + " | ".join(cells) + " |")
    print("\n| controller | d left RMSE (mm) | d right p95 (mm) | left profiles RMS diff (mm) |")
    print("|---|---|---|---|")
    for controller, results in rows:
        a, b = (figures(results[k]) for k in ("polyline", "heightmap"))
        diff = left_profile_difference(results["polyline"], results["heightmap"])
        print(
            f"| {controller} | {b['left RMSE (mm)'] - a['left RMSE (mm)']:+.2f} | "
            f"{b['right p95 (mm)'] - a['right p95 (mm)']:+.2f} | {_cell(1000 * diff)} |"
        )
    ratios = [figures(r["heightmap"])["RTF"] / figures(r["polyline"])["RTF"] for _, r in rows]
    print(f"\nreal-time factor, heightmap / polyline: {', '.join(f'{q:.2f}' for q in ratios)}")


def _cell(v) -> str:
    if isinstance(v, bool):
        return str(v)
    return "-" if v is None else f"{v:.3f}" if abs(v) < 1 else f"{v:.2f}"


if __name__ == "__main__":
    main()
