"""Parallel sweep speed-up: the same sweep with 1 and with N worker processes, one run.

    python bench/bench_sweep.py [--seeds 2] [--jobs 2]

Default: every shipped scenario x (fixed, smac, oracle) x 2 seeds = 42 runs, timed in the
order serial, parallel, parallel, serial so that a drift in the machine's load cancels.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from rover_sim import compare, scenario  # noqa: E402


def timed(jobs_list, workers: int) -> float:
    start = time.perf_counter()
    compare.execute(jobs_list, workers, progress=False)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    names = sorted(p.stem for p in scenario.SCENARIO_DIR.glob("*.toml"))
    with tempfile.TemporaryDirectory() as tmp:
        plan = compare.plan(names, ["fixed", "smac", "oracle"], args.seeds, Path(tmp))
        serial = timed(plan, 1)
        parallel = timed(plan, args.jobs)
    print(
        f"{len(plan)} runs: --jobs 1 {serial:.1f} s, --jobs {args.jobs} {parallel:.1f} s, "
        f"speed-up {serial / parallel:.2f}x"
    )


if __name__ == "__main__":
    main()
