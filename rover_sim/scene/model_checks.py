"""The scenario checks that need the built rover model: the work a run will do (memory
and time that grow with a product of fields, which per-field limits cannot keep small) and
the flat ground under the rover's start. A scenario that loads can run."""

from __future__ import annotations

import math
import typing
from collections.abc import Collection

import numpy as np

from rover_sim.scene import arena
from rover_sim.scene.config import SNAPSHOT_DT, Scenario, ScenarioError
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.validation import at, source_of

# Bounds on products of fields (check_work).
MAX_CONTROL_STEPS = 200_000  # an hour at 50 Hz; the log keeps about 1 kB per step
MAX_TRACK_LENGTH = 200.0  # m of ground; the true wheel-center path has a point every mm
MAX_BELIEF_CELLS = 20_001  # a side; an estimator update costs about 50 ns per cell
# EstimateLog) grow with duration x profile length.
MAX_SNAPSHOT_BYTES = 1 << 30


def check_work(scenario: Scenario, where: str, sets: Collection[str] = ()) -> None:
    """Bound a run's memory and time where they grow with a product of fields."""

    def fail(keys: tuple[str, ...], text: str) -> typing.NoReturn:
        raise ScenarioError(f"{at(source_of(where, sets, *keys), keys[0])}: {text}")

    steps = scenario.n_control_steps
    if not 1 <= steps <= MAX_CONTROL_STEPS:
        fail(
            ("duration", "controller.rate"),
            f"{scenario.duration:g} s at controller.rate = {scenario.controller.rate:g} Hz "
            f"makes {steps} control steps; allowed: 1 to {MAX_CONTROL_STEPS}",
        )
    x0, x1 = arena.track_extent(scenario)
    if x1 - x0 > MAX_TRACK_LENGTH:
        fail(
            ("duration", "rover", "terrain"),
            f"the track would be {x1 - x0:.0f} m long (to the obstacle's end, or as far as "
            f"1.5 x rover.speed x duration goes); at most {MAX_TRACK_LENGTH:g} m",
        )
    if not scenario.runs_estimator:
        return
    est = scenario.estimator
    cells = est.window_factor * rover_geometry().length / est.resolution
    if cells > MAX_BELIEF_CELLS:
        fail(
            ("estimator.window_factor", "estimator.resolution", "controller"),
            f"the belief window would hold {cells:.0f} cells a side "
            f"(window_factor x rover length / resolution); at most {MAX_BELIEF_CELLS}",
        )
    snapshots = math.floor(scenario.duration / SNAPSHOT_DT) + 1
    size = snapshots * 2 * (2 * cells + (x1 - x0) / est.profile_resolution) * 8
    if size > MAX_SNAPSHOT_BYTES:
        fail(
            ("duration", "estimator", "controller", "rover", "terrain"),
            f"the estimator's snapshots (belief and profile every {SNAPSHOT_DT:g} s) could "
            f"take {size / 2**30:.1f} GiB; at most {MAX_SNAPSHOT_BYTES / 2**30:g} GiB: shorten "
            "duration, coarsen estimator.profile_resolution or set controller.estimator = false",
        )


def check_start(scenario: Scenario, where: str = "<scenario>") -> None:
    """Raise ScenarioError unless the ground under every wheel is flat wherever the start
    jitter may put the rover, at one height on both sides: a rover put down on (or in)
    the obstacle is an impossible scenario, not a simulation. ``where`` names the file in
    the message."""
    geometry = rover_geometry()
    x0, r, jitter = scenario.rover.start_x, geometry.wheel_radius, scenario.rover.start_jitter
    lo = x0 + geometry.rear_pivot[0] - geometry.middle[0] - r - jitter
    hi = x0 + geometry.front[0] - geometry.middle[0] + r + jitter
    levels = []
    for ground in arena.build_track(scenario).grounds:
        inside = (ground[:, 0] > lo) & (ground[:, 0] < hi)
        z = np.concatenate([np.interp([lo, hi], *ground.T), ground[inside, 1]])
        levels.append(z)
        if np.ptp(z) > 1e-9:
            raise ScenarioError(
                f"{at(where, 'terrain')}: the ground under the rover at its start (wheels "
                f"from x = {lo:.3f} to {hi:.3f} m, start jitter included) is not flat; start "
                f"the obstacle beyond x = {hi:.3f} m (terrain.x, or the profile's points) or "
                "move rover.start_x back"
            )
    if abs(levels[0][0] - levels[1][0]) > 1e-9:
        raise ScenarioError(
            f"{at(where, 'terrain')}: the left and right grounds under the rover at its "
            f"start lie at different heights ({levels[0][0]:g} and {levels[1][0]:g} m); "
            "start both sides at one height"
        )
