"""SMAC's slip-distance reduction against fixed speed as a function of the wheel drives'
bandwidth, one line per current limit, from a sweep of studies/drive_stiffness.toml.

    rover-sim sweep studies/drive_stiffness.toml --out out/drive_stiffness --jobs 2
    python scripts/drive_stiffness.py out/drive_stiffness [--csv FILE] [--png FILE]

Runs are grouped by their resolved drive (``[rover.drive]`` of the stored scenario) and
paired by seed. Per group: the drive's bandwidth, its torque limit at the wheel, both
controllers' median slip distance with bootstrap intervals, SMAC's reduction
1 - slip_smac / slip_fixed seed by seed (median and bootstrap interval), the paired
difference in metres with the Wilcoxon signed-rank p-value, and both success rates.

The bandwidth is the speed loop's crossover for a wheel in the air: its proportional gain
at the wheel over the wheel's inertia there (the rotor through the gear, and the wheel
itself, read from the compiled model), kv / (2 pi J), in Hz; the loop's integral corner
(20 /s by default) lies well below it. On the ground the rover's mass adds to J.

Writes the CSV (default docs/results/drive_stiffness.csv) and the figure (default
docs/figures/drive_stiffness.png).
"""

from __future__ import annotations

import argparse
import csv
import math
import tomllib
from collections import defaultdict
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import mujoco
import numpy as np

from rover_sim.analysis.stats import median_ci, paired_difference, proportion_ci
from rover_sim.scene import arena, names, scenario_file
from rover_sim.scene.config import DriveConfig, RoverConfig
from rover_sim.studies.store import Store

ROOT = Path(__file__).resolve().parents[1]
BASELINE, CONTROLLER = "fixed", "smac"
METRIC = "slip_distance_m"
DODGE = 1.03  # x factor between neighbouring lines in the figure


def wheel_inertia(drive: DriveConfig) -> float:
    """kg m^2: a wheel's inertia about its axle with this drive's armature, from the
    compiled rover (chassis held still)."""
    root = arena.load_rover(RoverConfig(drive=drive))
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    return float(model.dof_M0[model.joint(names.WHEEL_JOINTS[0]).dofadr[0]])


def bandwidth(drive: DriveConfig) -> float:
    """Hz: the free wheel's speed-loop crossover kv / (2 pi J)."""
    return drive.wheel_kp / (2.0 * math.pi * wheel_inertia(drive))


def grouped(store: Store) -> dict[tuple, dict[str, dict[int, dict]]]:
    """(scenario, drive) -> controller -> seed -> summary, for the finished runs."""
    out: dict[tuple, dict[str, dict[int, dict]]] = defaultdict(lambda: defaultdict(dict))
    for row in store.rows().values():
        if row["status"] != "ok":
            continue
        resolved = scenario_file.from_dict(tomllib.loads(row["resolved"]))
        key = (resolved.name, resolved.rover.drive)
        out[key][row["controller"]][row["seed"]] = row["summary"]
    return out


def table(groups: dict) -> list[dict]:
    rows = []
    for (name, drive), by_controller in groups.items():
        base, other = by_controller.get(BASELINE, {}), by_controller.get(CONTROLLER, {})
        seeds = sorted(set(base) & set(other))
        if not seeds:
            continue
        fixed = np.array([base[s][METRIC] for s in seeds], dtype=float)
        smac = np.array([other[s][METRIC] for s in seeds], dtype=float)
        reduction = median_ci(1.0 - smac / fixed)
        diff = paired_difference(smac, fixed)
        f_med, s_med = median_ci(fixed), median_ci(smac)
        f_ok = proportion_ci([base[s]["success"] for s in seeds])
        s_ok = proportion_ci([other[s]["success"] for s in seeds])
        rows.append(
            {
                "scenario": name,
                "speed_kp_A_s_per_rad": drive.speed_kp,
                "current_limit_A": drive.current_limit,
                "wheel_kp_N_m_s_per_rad": round(drive.wheel_kp, 4),
                "stall_torque_N_m": round(drive.stall_torque, 4),
                "bandwidth_Hz": round(bandwidth(drive), 2),
                "seeds": len(seeds),
                "fixed_slip_m": round(f_med.value, 4),
                "fixed_slip_lo": round(f_med.lo, 4),
                "fixed_slip_hi": round(f_med.hi, 4),
                "smac_slip_m": round(s_med.value, 4),
                "smac_slip_lo": round(s_med.lo, 4),
                "smac_slip_hi": round(s_med.hi, 4),
                "reduction": round(reduction.value, 4),
                "reduction_lo": round(reduction.lo, 4),
                "reduction_hi": round(reduction.hi, 4),
                "difference_m": round(diff.value, 4),
                "difference_lo": round(diff.lo, 4),
                "difference_hi": round(diff.hi, 4),
                "wilcoxon_p": round(diff.p, 5),
                "fixed_success": round(f_ok.value, 3),
                "smac_success": round(s_ok.value, 3),
            }
        )
    rows.sort(key=lambda r: (r["scenario"], r["current_limit_A"], r["speed_kp_A_s_per_rad"]))
    return rows


def plot(rows: list[dict], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    scenarios = sorted({r["scenario"] for r in rows})
    lines = [
        (name, limit)
        for name in scenarios
        for limit in sorted({r["current_limit_A"] for r in rows if r["scenario"] == name})
    ]
    for k, (name, limit) in enumerate(lines):
        line = [r for r in rows if r["scenario"] == name and r["current_limit_A"] == limit]
        # the lines share their x values: each is moved by a few per cent to show them all
        dodge = DODGE ** (k - (len(lines) - 1) / 2)
        x = dodge * np.array([r["bandwidth_Hz"] for r in line])
        y = 100.0 * np.array([r["reduction"] for r in line])
        lo = 100.0 * np.array([r["reduction_lo"] for r in line])
        hi = 100.0 * np.array([r["reduction_hi"] for r in line])
        torque = line[0]["stall_torque_N_m"]
        label = f"{limit:g} A ({torque:.2f} N m at the wheel)"
        if len(scenarios) > 1:
            label = f"{name}: {label}"
        err = np.nan_to_num(np.vstack([y - lo, hi - y]))
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=label)
    n = min(r["seeds"] for r in rows)
    ax.set_xscale("log")
    ticks = sorted({r["bandwidth_Hz"] for r in rows})
    ax.set_xticks(ticks, [f"{t:.0f}" for t in ticks])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("drive bandwidth, free wheel: kv / (2 pi J) (Hz; lines moved apart by 3 %)")
    ax.set_ylabel("SMAC's slip-distance reduction vs fixed (%)")
    ax.set_title(f"{', '.join(scenarios)}: paired median over {n} seeds, 95 % bootstrap CI")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.legend(title="current limit", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="the sweep directory (results.sqlite)")
    parser.add_argument("--csv", type=Path, default=ROOT / "docs/results/drive_stiffness.csv")
    parser.add_argument("--png", type=Path, default=ROOT / "docs/figures/drive_stiffness.png")
    args = parser.parse_args()
    store_path = args.sweep / "results.sqlite"
    if not store_path.is_file():
        parser.error(f"{store_path}: no such store; run the sweep first")
    store = Store(store_path)
    try:
        rows = table(grouped(store))
    finally:
        store.close()
    if not rows:
        parser.error(f"{store_path}: no finished {BASELINE} and {CONTROLLER} runs to pair")
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    with args.csv.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.png)
    for r in rows:
        print(
            f"{r['scenario']}: kp {r['speed_kp_A_s_per_rad']:g} A s/rad "
            f"({r['bandwidth_Hz']:.0f} Hz), {r['current_limit_A']:g} A: fixed "
            f"{r['fixed_slip_m']:.3f} m, smac {r['smac_slip_m']:.3f} m, reduction "
            f"{100 * r['reduction']:.0f} % [{100 * r['reduction_lo']:.0f}, "
            f"{100 * r['reduction_hi']:.0f}] over {r['seeds']} seeds"
        )
    print(f"wrote {args.csv} and {args.png}")


if __name__ == "__main__":
    main()
