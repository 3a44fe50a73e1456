"""Cost of a long ``profile`` terrain: validation and the true wheel-center path, against the
path of an earlier commit (default: the one before the vectorized path), in one run.

python bench/bench_profile_path.py [--before REV] [--timeout 300]

Profiles of 1,000, 3,000 and 10,000 points, one per millimetre from x = 0.5 m, rough (a
random walk of 0.5 mm steps: most corners turn) and smooth (two sines). The earlier
commit's terrain.py is read with ``git show`` and timed in a child process, stopped after
``--timeout`` seconds. Prints Markdown; also checks that both paths agree.
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import numpy as np

from rover_sim.scene import arena, scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.terrain import WheelCenterPath

ROOT = Path(__file__).resolve().parents[1]
SIZES = (1_000, 3_000, 10_000)


def profile(n: int, shape: str) -> list[list[float]]:
    x = 0.5 + 0.001 * np.arange(n)
    if shape == "rough":
        z = np.cumsum(np.random.default_rng(0).choice([-5e-4, 5e-4], n))
    else:
        z = 0.03 * np.sin(2 * np.pi * (x - 0.5) / 0.7) ** 2 + 0.01 * np.sin(2 * np.pi * x / 0.13)
    return np.column_stack([x, z - z[0]]).tolist()


def load_module(rev: str, tmp: str):
    source = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:rover_sim/scene/terrain.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tmp) / "terrain_before.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("terrain_before", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def time_before(rev: str, ground: np.ndarray, radius: float, conn) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        module = load_module(rev, tmp)
        t = time.perf_counter()
        path = module.WheelCenterPath(ground, radius)
        conn.send((time.perf_counter() - t, path.height(CHECK_X)))


CHECK_X = np.linspace(0.0, 11.0, 20001)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="d6e2994", help="git revision of the old path")
    parser.add_argument("--timeout", type=float, default=300.0, help="s per old path build")
    args = parser.parse_args()
    radius = rover_geometry().wheel_radius
    ctx = multiprocessing.get_context("fork")
    print(
        "| profile | points | validation (s) | path before (s) | path after (s) | speed-up "
        "| path points | max height difference (m) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for shape in ("rough", "smooth"):
        for n in SIZES:
            raw = {"duration": 5.0, "terrain": {"type": "profile", "points": profile(n, shape)}}
            t = time.perf_counter()
            scenario = scenario_file.from_dict(raw)
            validation = time.perf_counter() - t
            ground = arena.build_track(scenario).grounds[0]
            t = time.perf_counter()
            path = WheelCenterPath(ground, radius)
            after = time.perf_counter() - t
            conn, child_conn = ctx.Pipe(duplex=False)
            child = ctx.Process(target=time_before, args=(args.before, ground, radius, child_conn))
            child.start()
            child_conn.close()
            result = None
            if conn.poll(args.timeout):  # data, or the child's end closed
                try:
                    result = conn.recv()
                except EOFError:
                    raise SystemExit(f"the path of {args.before} failed") from None
            child.terminate()
            child.join()
            if result is None:
                before, diff, ratio = f"> {args.timeout:.0f} (stopped)", "", ""
            else:
                seconds, heights = result
                before = f"{seconds:.2f}"
                diff = f"{np.max(np.abs(heights - path.height(CHECK_X))):.1e}"
                ratio = f"{seconds / after:.0f}x"
            print(
                f"| {shape} | {n} | {validation:.3f} | {before} | {after:.3f} | {ratio} "
                f"| {len(path.points)} | {diff} |",
                flush=True,
            )


if __name__ == "__main__":
    sys.exit(main())
