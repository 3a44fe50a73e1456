"""The ``rover-sim`` command line.

Bad input (a malformed scenario, an unknown name, a missing file) is reported as one line
on stderr with exit code 2; an unstable simulation as one line with exit code 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# Off-screen rendering on the CPU unless the user chose a backend.
os.environ.setdefault("MUJOCO_GL", "egl")


class UsageError(Exception):
    """Bad input from the user: one line, exit code 2."""


def _load(args: argparse.Namespace):
    from rover_sim import scenario

    overrides = list(args.set)
    if getattr(args, "controller", None):
        overrides.append(f"controller.type={args.controller}")
    if getattr(args, "seed", None) is not None:
        overrides.append(f"seed={args.seed}")
    return scenario.load(args.scenario, overrides)


def cmd_run(args: argparse.Namespace) -> int:
    from rover_sim import outputs
    from rover_sim.runner import run

    scn = _load(args)
    out = Path(args.out or Path("runs") / f"{scn.name}_{scn.controller.type}_seed{scn.seed}")
    result = run(scn, progress=True)
    outputs.write_run(result, out)
    s = result.summary
    print(
        f"{scn.name} [{scn.controller.type}, seed {scn.seed}]: success={s['success']} "
        f"slip_distance={s['slip_distance_m']:.3f} m energy={s['energy_J']:.2f} J "
        f"({s['real_time_factor']:.0f}x real time)"
    )
    print(f"wrote {out}/summary.json, log.npz, scenario.toml")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rover-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run one scenario in closed loop and write its outputs")
    p.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    p.add_argument("--controller", help="controller type (overrides controller.type)")
    p.add_argument("--seed", type=int, help="run seed (sensor noise, stones)")
    p.add_argument("--out", help="output directory (default runs/<name>_<controller>_seed<seed>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, e.g. terrain.height=0.1 (repeatable)")
    p.set_defaults(func=cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from rover_sim.scenario import ScenarioError
    from rover_sim.simulation import SimulationError

    try:
        return args.func(args)
    except (ScenarioError, UsageError) as err:
        print(f"rover-sim: error: {err}", file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"rover-sim: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
