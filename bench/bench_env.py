"""Control steps per second through ``env.step`` against ``runner.run``, in one run.

Both sides run the same closed loop (same scenario, seed and steps; the env's policy
commands what the fixed controller commands), from building the scene to the last step:
the env adds the observation dict, the reward terms and the episode-end checks per step.
The duration stops before the back wheels clear the step, so neither ends early. Rates
are per second of this process's CPU time (the machine is shared: wall time would count
other processes' work), repeats alternate, and the ratio (issue 14's figure, goal >= 0.9)
is of the medians.

    python bench/bench_env.py [SCENARIO] [--duration S] [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import numpy as np

from rover_sim import env as rover_env
from rover_sim.scene import config, scenario_file
from rover_sim.sim.runner import run


def runner_rate(scenario: config.Scenario) -> float:
    start = time.process_time()
    result = run(scenario)
    return len(result.log["t"]) / (time.process_time() - start)


def env_rate(scenario: config.Scenario) -> float:
    start = time.process_time()
    env = rover_env.load(scenario)
    cmd = np.full(6, scenario.rover.speed / env.geometry.wheel_radius)
    timestep, steps = env.reset(), 0
    while not timestep.last():
        timestep = env.step(cmd)
        steps += 1
    return steps / (time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="step_carpet")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print("| estimator | runner (steps/s) | env.step (steps/s) | ratio |")
    print("|---|---|---|---|")
    for estimator in ("false", "true"):
        scenario = scenario_file.load(
            args.scenario,
            [
                f"duration={args.duration}",
                "controller.type=fixed",
                f"controller.estimator={estimator}",
            ],
        )
        rates = {"runner": [], "env": []}
        for _ in range(args.repeats):
            rates["runner"].append(runner_rate(scenario))
            rates["env"].append(env_rate(scenario))
        r, e = (statistics.median(rates[k]) for k in ("runner", "env"))
        print(f"| {estimator} | {r:.0f} | {e:.0f} | {e / r:.3f} |")


if __name__ == "__main__":
    main()
