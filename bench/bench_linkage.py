"""What the parallelogram linkages cost: closed-loop run time with ``suspension =
"parallel"`` against ``"hinge"`` on the same scenario, in one run (fixed controller,
estimator off). Repeats alternate to share the machine's noise; the ratio of medians is
the figure.

    python bench/bench_linkage.py [SCENARIO ...]   (default: step_carpet)
"""

from __future__ import annotations

import statistics
import sys
import time

from rover_sim.scene import scenario_file
from rover_sim.sim.runner import run

SUSPENSIONS = ("parallel", "hinge")


def wall_time(name: str, suspension: str) -> float:
    scenario = scenario_file.load(
        name,
        ["controller.type=fixed", "controller.estimator=false", f"rover.suspension={suspension}"],
    )
    start = time.perf_counter()
    run(scenario)
    return time.perf_counter() - start


def main(names: list[str], repeats: int = 3) -> None:
    print("| scenario | parallel (s) | hinge (s) | parallel / hinge |")
    print("|---|---|---|---|")
    for name in names:
        times: dict[str, list[float]] = {s: [] for s in SUSPENSIONS}
        for _ in range(repeats):
            for s in SUSPENSIONS:
                times[s].append(wall_time(name, s))
        med = {s: statistics.median(t) for s, t in times.items()}
        par, hin = med["parallel"], med["hinge"]
        print(f"| {name} | {par:.2f} | {hin:.2f} | {par / hin:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:] or ["step_carpet"])
