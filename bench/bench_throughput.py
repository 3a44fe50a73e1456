"""Closed-loop throughput as a share of the physics-only time of the same run.

The physics-only reference is MuJoCo stepping the same model over the same run and
nothing else: the run's own per-step inputs (the actuator setpoints the drives wrote and,
on soil, the wrenches the soil model applied) are recorded in a run of the Python loop
(a step hook; the same trajectory, bit for bit, tests/test_stepping.py), then replayed
open loop from the run's initial state by ``mujoco.rollout`` (C, one thread), settling
included. On rigid ground the replay must end in the run's own final state, bit for bit,
which the table confirms ("same run"); on soil the replay holds the soil's damping at
the model's (the run changes ``dof_damping`` every step, which a rollout cannot), so its
trajectory drifts from the run's, at the cost of a step of the same kind.

Columns, each the median over ``--repeats`` fresh processes (after a short warm-up run of
each kind there: numba loads its compiled code once per process), times in CPU seconds
of that process: ``fixed`` (estimator off), ``fixed + estimator`` (the default of a fixed
run: SMAC's estimator as an observer), ``smac``; for each, ``physics / closed``, the
share of the closed loop's time that physics-only stepping takes (goal: fixed >= 0.75,
SMAC >= 0.65, on soil >= 0.5), and the real-time factor. ``smac / fixed`` is SMAC's
throughput against the fixed run without an estimator (goal >= 0.85). ``in run`` is
``physics_time_s`` of the run's summary over its wall time: the same share measured inside
the run (MuJoCo's steps with the drives and soil compiled between them).

    python bench/bench_throughput.py [--repeats N] [--write MD] [SCENARIO ...]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import measured

ROOT = Path(__file__).resolve().parents[1]
RUNS = {  # column: (controller, estimator)
    "fixed": ("fixed", False),
    "fixed + estimator": ("fixed", True),
    "smac": ("smac", True),
}


def measure(name: str) -> dict[str, dict[str, float]]:
    """One repeat of every column, for the rover_sim on sys.path."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    from rover_sim.scene import scenario_file
    from rover_sim.sim import runner, simulation

    base = scenario_file.load(name)
    spec = mujoco.mjtState
    full = spec.mjSTATE_FULLPHYSICS
    inputs = spec.mjSTATE_CTRL | spec.mjSTATE_QFRC_APPLIED | spec.mjSTATE_XFRC_APPLIED

    def scenario(controller: str, estimator: bool, *extra: str):
        return scenario_file.replace(
            base,
            [
                f"controller.type={controller}",
                f"controller.estimator={str(estimator).lower()}",
                *extra,
            ],
        )

    def recorded(s) -> tuple[np.ndarray, np.ndarray, np.ndarray, mujoco.MjModel]:
        """The run's initial state, per-step inputs and final state (Python loop)."""
        build, record = simulation.Simulation.__init__, {}

        def init(self, *args, **kwargs):
            build(self, *args, **kwargs)
            m, d, rows = self.model, self.data, []
            record.update(model=m, data=d, rows=rows)

            def hook(sim):
                if not rows:
                    state = np.empty(mujoco.mj_stateSize(m, full))
                    mujoco.mj_getState(m, d, state, full)
                    record["initial"] = state
                row = np.empty(mujoco.mj_stateSize(m, inputs))
                mujoco.mj_getState(m, d, row, inputs)
                rows.append(row)

            self.step_hooks.append(hook)

        simulation.Simulation.__init__ = init
        try:
            runner.run(s)
        finally:
            simulation.Simulation.__init__ = build
        m, d = record["model"], record["data"]
        final = np.empty(mujoco.mj_stateSize(m, full))
        mujoco.mj_getState(m, d, final, full)
        return record["initial"], np.array(record["rows"]), final, m

    out = {}
    for key, (controller, estimator) in RUNS.items():
        runner.run(scenario(controller, estimator, "duration=1.0"))  # warm-up
        start = time.process_time()
        result = runner.run(scenario(controller, estimator))
        closed = time.process_time() - start
        initial, controls, final, model = recorded(scenario(controller, estimator))
        model.dof_damping[:] = simulation.Simulation(
            scenario(controller, estimator)
        ).model.dof_damping
        data = mujoco.MjData(model)
        start = time.process_time()
        states, _ = rollout.rollout(model, data, initial, controls[None], control_spec=inputs)
        physics = time.process_time() - start
        summary = result.summary
        out[key] = {
            "closed": closed,
            "physics": physics,
            "same": bool(np.array_equal(states[0, -1, 1:], final[1:])),  # (time is summed)
            "in_run": summary["physics_time_s"] / summary["wall_time_s"],
            "sim_time": summary["sim_time_s"],
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["step_carpet", "step_sand"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--write", metavar="MD", help="also write the table here")
    parser.add_argument("--measure", help=argparse.SUPPRESS)  # (the worker process)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure)))
        return
    load = os.getloadavg()[0]
    head = " | ".join(
        f"{k} (s) | physics (s) | physics / closed | in run | real-time factor" for k in RUNS
    )
    lines = [f"| scenario | {head} | smac / fixed | same run |"]
    lines.append("|---" * (2 + 5 * len(RUNS) + 1) + "|")
    for name in args.scenarios:
        repeats = []
        for _ in range(args.repeats):
            cmd = [sys.executable, __file__, "--measure", name]
            p = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
            repeats.append(json.loads(p.stdout))
        cells, closed = [], {}
        for key in RUNS:
            rows = [r[key] for r in repeats]
            c, ph, inside = (
                statistics.median(r[f] for r in rows) for f in ("closed", "physics", "in_run")
            )
            closed[key] = c
            rtf = rows[0]["sim_time"] / c
            cells.append(f"{c:.3f} | {ph:.3f} | {ph / c:.2f} | {inside:.2f} | {rtf:.0f}")
        same = all(r[k]["same"] for r in repeats for k in RUNS)
        lines.append(
            f"| {name} | {' | '.join(cells)} | {closed['fixed'] / closed['smac']:.2f} "
            f"| {'yes' if same else 'no (soil damping)'} |"
        )
    measured.write(args.write, "\n".join(lines) + "\n", load)


if __name__ == "__main__":
    main()
