"""Time one SmacEstimator.update (both sides) at default settings, and against a belief
grid covering a whole 10 m track at the same resolution (same code, wider window).

Run: ``.venv/bin/python bench/bench_estimator.py``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from smac.estimator import EstimatorParams, SmacEstimator
from smac.geometry import RoverGeometry
from smac.measurement import Measurement

GEOM = RoverGeometry(0.065, (0.12, -0.03), (0.24, -0.05), (0.0, -0.05), (-0.24, 0.0), 0.18, -0.05)
RATE = 50.0
SPEED = 0.03


def measurements(n: int, speed: float = SPEED) -> list[Measurement]:
    """A rover rolling at ``speed`` over gentle bumps (angles from a smooth made-up
    signal)."""
    out = []
    for i in range(n):
        t = i / RATE
        a = 0.05 * np.sin(0.5 * t)
        ang = np.full(6, speed * t / GEOM.wheel_radius)
        out.append(Measurement(t, a, np.array([0.5 * a, 0.5 * a, 0.0]), ang, np.zeros(6)))
    return out


def median_update_us(params: EstimatorParams, n: int = 1500, warmup: int = 200) -> float:
    est = SmacEstimator(GEOM, params)
    times = []
    for i, m in enumerate(measurements(n)):
        t0 = time.perf_counter()
        est.update(m)
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def travel_us(distance: float = 10.0, speed: float = 0.15, n: int = 1000) -> tuple[float, float]:
    """Median update (us) over the first ``n`` updates after a warm-up, and over ``n``
    updates after the rover has driven ``distance`` m (at ``speed`` m/s, 3 mm per update:
    well below max_step), same terrain signal; the profile then has ~distance/5 mm more
    vertices, which the per-update cost must not depend on."""
    est = SmacEstimator(GEOM)
    steps = round(distance / speed * RATE)
    warm = 200
    starts = {"start": warm, "travelled": steps}
    times = {k: [] for k in starts}
    for i, m in enumerate(measurements(steps + n, speed)):
        t0 = time.perf_counter()
        est.update(m)
        dt = time.perf_counter() - t0
        for k, s in starts.items():
            if s <= i < s + n:
                times[k].append(dt)
    assert est.profiles[0].x_last > distance, "the rover did not get there"
    return tuple(1e6 * statistics.median(times[k]) for k in starts)


def main() -> None:
    base = EstimatorParams()
    full = dataclasses.replace(base, window_factor=10.0 / GEOM.length)
    t_win = median_update_us(base)
    t_full = median_update_us(full, n=600, warmup=50)
    cells = round(base.window_factor * GEOM.length / base.resolution)
    print(f"window {cells} cells: median update (both sides) {t_win:.1f} us")
    print(f"full 10 m track grid: {t_full:.1f} us  -> window is {t_full / t_win:.1f}x faster")
    n_win, n_full = SmacEstimator(GEOM, base).beliefs[0].values.size, round(10.0 / base.resolution)
    per_cell = (t_full - t_win) / (n_full - n_win)
    fixed = t_win - per_cell * n_win
    print(
        f"(two-point fit: {fixed:.1f} us fixed + {1e3 * per_cell:.1f} ns/cell; "
        f"ratio bound with no fixed cost {n_full / n_win:.1f}x)"
    )
    t_start, t_far = travel_us()
    print(
        f"after 10 m of travel: {t_far:.1f} us vs {t_start:.1f} us at the start "
        f"(ratio {t_far / t_start:.2f})"
    )


if __name__ == "__main__":
    main()
