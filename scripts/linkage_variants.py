"""How much friction does the fixed-speed parallelogram rover need at the paper's 8 cm carpet
step under other plausible model choices? (issues 17 and 21, models/crabli/README.md "Mass
distribution and climbing").

    python scripts/linkage_variants.py [--variants base,com_x0.0] [--out docs/results]

Each variant changes the shipped model (its MJCF in memory) or the run's scenario (ground
contact, speed, chassis center of mass) and gets studies/mu_min.toml's search (its
bisection and checks on a 0.01 grid, rover_sim.studies.search, and its short runs,
studies/mu_min_step.toml) with the fixed controller at the paper's 8 cm step. The runs go
one at a time in this process: the MJCF edits live in it.
Variants, changes joined by "+" (e.g. motors_on_carriers+speed0.01):

- base: the shipped model;
- motors_on_carriers: the drive's gearmotors (0.324 kg each) on the wheel carriers, at the
  wheel axles, instead of inside the chassis mass;
- com_x<d>: the chassis center of mass d m ahead of the middle wheel axle (base: 0.04;
  0 is the box center), keeping the chassis mass and inertia;
- com_z<d>: the chassis center of mass d m above the chassis origin (base: 0.03, the box
  center; the origin is 0.05 m above the axles);
- pivot<x>: the side bogies' pivot (bar and upper link) at chassis x (base: 0.12, midway
  between the middle wheel at 0 and the front wheel at 0.24);
- width<w>: the wheels' collision cylinders w m wide (base: 0.05, SPEC section 3);
- timeconst<t>, dampratio<z>: the carpet's contact solref (base: 0.005 s, 1);
- speed<v>: the commanded speed (base: step_carpet's 0.03 m/s).

Writes OUT/mu_min_variants.json (every variant's row; a run with --variants replaces those
variants' rows and keeps the others) and OUT/mu_min_variants.md, the Markdown table that
the docs' ``mu_min_variants`` generated blocks hold.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from rover_sim.scene import arena, scenario_file
from rover_sim.scene.materials import MATERIALS
from rover_sim.sim.runner import run
from rover_sim.sim.simulation import SimulationError
from rover_sim.studies import search, sweep

ROOT = Path(__file__).resolve().parents[1]
STEP = ROOT / "studies" / "mu_min_step.toml"
SEARCH = sweep.load_study(ROOT / "studies" / "mu_min.toml").search
TRAVEL = 1.8  # m of commanded travel a run may take (mu_min_step.toml's 60 s at 0.03 m/s)
CARPET_MU = MATERIALS["carpet"].friction

_load_rover = arena.load_rover
VARIANTS = (
    "base",
    "speed0.01",
    "motors_on_carriers",
    "motors_on_carriers+speed0.01",
    "com_x0.0",
    "com_x0.0+motors_on_carriers",
    "com_z0.0",
    "pivot0.08",
    "pivot0.16",
    "width0.07",
    "timeconst0.01",
    "timeconst0.02",
    "dampratio2",
)
DESCRIPTION = {
    "base": "shipped model",
    "motors_on_carriers": "the gearmotors' mass on the wheel carriers, not in the chassis",
    "com_x": "chassis center of mass {} m ahead of the middle axles (shipped: 0.04)",
    "com_z": "chassis center of mass {} m above the chassis origin (shipped: 0.03)",
    "pivot": "side bogie pivot at x = {} m (shipped: 0.12, midway)",
    "width": "wheel collision cylinders {} m wide (shipped: 0.05)",
    "timeconst": "carpet contact time constant {} s (shipped: 0.005)",
    "dampratio": "carpet contact damping ratio {} (shipped: 1)",
    "speed": "commanded speed {} m/s (step_carpet: 0.03)",
}
GROUND_KEYS = ("timeconst", "dampratio")
# The drive's gearmotor ([rover.drive]: maxon RE 25 with a GP 32 C 111:1 gearhead): the RE
# 25's 130 g and the three-stage GP 32 C's 194 g (maxon catalogue data), on the wheel's
# axle in its hub, 1.5 cm inboard of the wheel plane.
GEARMOTOR_MASS = 0.324  # kg
GEARMOTOR_Y = 0.015  # m inboard
CARRIERS = [f"carrier_{p}_{s}" for p in ("front", "middle", "back") for s in ("left", "right")]


def _changes(variant: str) -> list[tuple[str, float | None]]:
    """The variant's changes, joined by '+', as (kind, value)."""
    changes = []
    for part in variant.split("+"):
        match = re.fullmatch(r"([a-z_]+?)(-?[0-9.]+)?", part)
        if match is None or match.group(1) not in DESCRIPTION:
            raise SystemExit(f"unknown variant {part!r}")
        changes.append((match.group(1), None if match.group(2) is None else float(match.group(2))))
    return changes


def _edit(rover, kind: str, value: float | None) -> None:
    chassis = rover.find("body", "chassis").inertial
    if kind == "motors_on_carriers":
        # Out of the chassis box, which keeps its shape: its inertia scales with its mass.
        lighter = chassis.mass - len(CARRIERS) * GEARMOTOR_MASS
        chassis.diaginertia = [i * lighter / chassis.mass for i in chassis.diaginertia]
        chassis.mass = lighter
        for name in CARRIERS:
            inboard = -GEARMOTOR_Y if name.endswith("left") else GEARMOTOR_Y
            rover.find("body", name).add(
                "geom",
                type="cylinder",
                size=[0.016, 0.035],
                zaxis=[0, 1, 0],
                pos=[0, inboard, 0],
                mass=GEARMOTOR_MASS,
                contype=0,
                conaffinity=0,
                group=2,
            )
    elif kind == "com_z":
        chassis.pos[2] = value
    elif kind == "pivot":
        front, middle = 0.24, 0.0  # wheel x in the chassis frame
        for side in ("left", "right"):
            bar, link = rover.find("body", f"bogie_{side}"), rover.find("body", f"link_{side}")
            for body in (bar, link):
                body.pos[0] = value
                body.geom[0].fromto[[0, 3]] = middle - value, front - value
            rover.find("body", f"carrier_front_{side}").pos[0] = front - value
            rover.find("body", f"carrier_middle_{side}").pos[0] = middle - value
            rover.find("site", f"hinge_{side}").pos[0] = 0.0
    elif kind == "width":
        rover.find("default", "wheel").geom.size[1] = value / 2


def _overrides(changes: list[tuple[str, float | None]]) -> list[str]:
    """The scenario keys that the variant's changes set, as --set overrides; a slower
    rover gets the same commanded travel (the duration scales with it)."""
    sets = []
    for kind, value in changes:
        if kind in GROUND_KEYS:
            sets.append(f"ground.{kind}={value!r}")
        elif kind == "speed":
            sets += [f"rover.speed={value!r}", f"duration={TRAVEL / value!r}"]
        elif kind == "com_x":
            sets.append(f"rover.chassis_com_x={value!r}")
    return sets


def _climbs(sets: list[str]) -> bool:
    """One run: does the rover climb? An unstable simulation counts as no."""
    try:
        return bool(run(scenario_file.load(STEP, sets)).summary["success"])
    except SimulationError:
        return False


def mu_min(variant: str) -> dict:
    changes = _changes(variant)

    def load_rover(rover_config=None):
        rover = _load_rover(rover_config)
        for kind, value in changes:
            _edit(rover, kind, value)
        return rover

    arena.load_rover = load_rover
    sets = _overrides(changes)
    found = search.run_line(SEARCH, lambda mu: _climbs([*sets, f"ground.friction={mu!r}"]))
    text = "; ".join(DESCRIPTION[kind].format(value) for kind, value in changes)
    tested = found.tested
    mu = None if found.limit is None else SEARCH.value(found.limit)
    low = found.lowest_success
    return {
        "variant": variant,
        "description": text,
        "mu_min": mu,
        "margin": 0.0 if mu is None else round(CARPET_MU / mu, 4),
        "mu_lowest_success": None if mu is None or low is None else SEARCH.value(low),
        "runs": len(tested),
        "climbed": [SEARCH.value(k) for k in sorted(tested) if tested[k]],
        "failed": [SEARCH.value(k) for k in sorted(tested) if not tested[k]],
    }


def _cells(row: dict) -> str:
    """The table cells µ_min | margin | lowest µ that climbed."""
    if row["mu_min"] is None:
        return f"> {SEARCH.ceiling:g} (not climbed) | 0 | –"
    return " | ".join(f"{row[k]:.2f}" for k in ("mu_min", "margin", "mu_lowest_success"))


def table(rows: list[dict]) -> str:
    lines = [
        "Fixed controller, parallelogram rover, the paper's 8 cm carpet step: µ_min bisected "
        "to 0.01 as in studies/mu_min.toml, each row's changes against the shipped model "
        "(`python scripts/linkage_variants.py`):",
        "",
        "| variant | µ_min | µ_carpet / µ_min | lowest µ that climbed |",
        "|---|---|---|---|",
    ]
    for row in rows:
        lines.append(f"| {row['description']} | {_cells(row)} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results")
    args = ap.parse_args()
    path = args.out / "mu_min_variants.json"
    rows = {r["variant"]: r for r in json.loads(path.read_text())} if path.exists() else {}
    for variant in args.variants.split(","):
        rows[variant] = row = mu_min(variant)
        print(f"{variant:18s} mu_min={row['mu_min']} margin={row['margin']}", flush=True)
    order = [v for v in VARIANTS if v in rows] + sorted(set(rows) - set(VARIANTS))
    ordered = [rows[v] for v in order]
    args.out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(ordered, indent=1) + "\n")
    (args.out / "mu_min_variants.md").write_text(table(ordered))
    print(f"wrote {path} and {args.out / 'mu_min_variants.md'}")


if __name__ == "__main__":
    main()
