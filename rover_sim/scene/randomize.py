"""Model uncertainty per seed: a scenario's ``[randomize]`` table (SPEC section 10).

What a real experiment cannot pin down (the friction of one patch of carpet, where the
batteries sit, where a step was put down, one motor's gains, the soil of the day) is
drawn per seed, uniformly within a half-width around the scenario's value, so that seeds
spread as repeated real runs do::

    [randomize]
    enabled = true              # the default when the table is given; false: no draws
    "ground.friction" = "5%"    # relative: 5 % of the resolved value (here the preset's)
    "terrain.x" = 0.02          # absolute, in the key's own units (m)
    ground.soil.kphi = "20%"    # unquoted, TOML nests the dotted key: the same entry

A key is the dotted scenario key of any real-valued field of the resolved scenario:
``terrain.*`` (``terrain.left.*`` and ``terrain.right.*`` with side tables), ``ground.*``
and ``ground.soil.*`` (on a soil ground), ``rover.*``, ``sensors.*``, ``controller.*``,
``estimator.*``, ``camera.*``, ``sim.settle_time``; not those in :data:`EXCLUDED`, nor
integers, strings or switches. At load (:func:`from_table`), an unknown key, a field that
cannot be randomized, a malformed or negative half-width, or one that could carry the
value outside its field's limits is a ScenarioError naming the file (or ``--set``) and
what is allowed; in a disabled table (``enabled = false``) the limits are not checked, so
that a ``--set`` may take a value to its limit with randomization off. An entry whose field
a ``--set`` (or a sweep's grid) took away is left out: a step's height once
``terrain.type=flat``, a soil modulus once ``ground.material=carpet``.

``rover_sim.scene.scenario_file.sample`` draws for the scenario's seed (:func:`draw`).
Each key has its own generator, seeded by the run seed, :data:`STREAM` and a hash of the
key: the draws are bitwise reproducible, independent of the run's own streams (sensor
noise and start jitter, ``rover_sim.sim.noise``), and adding, removing or reordering entries leaves
the other entries' values as they were. No table, or ``enabled = false``, draws nothing:
the run is the unrandomized one bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import re
import typing
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np

from rover_sim.scene import validation
from rover_sim.scene.config import (
    SECTIONS,
    TOP_LIMITS,
    Randomize,
    Scenario,
    ScenarioError,
    SoilConfig,
    Spread,
)
from rover_sim.scene.terrain import TERRAINS
from smac.measurement import SIDES

# Sets these draws apart from every other stream seeded by the run seed ("rand" in ASCII).
STREAM = 0x72616E64

# Real-valued fields that a draw makes no sense for, and why.
EXCLUDED = {
    "duration": "the run's length is chosen, not uncertain",
    "controller.rate": "the control rate is set exactly (and 1/rate must stay a whole "
    "multiple of sim.timestep)",
    "sim.timestep": "a numerical setting, not a property of the world (the control period "
    "must stay a whole multiple of it)",
    "sim.stop_when_stalled": "when a run may end is chosen, not uncertain",
    "camera.fps": "the frame rate the camera is set to",
    "sensors.ground_speed_fps": "the frame rate the sensor is set to",
}
EXCLUDED_SECTIONS = {"reward": "the reward weights score a run, they are not part of the world"}

_PART = re.compile(r"[A-Za-z0-9_]{1,40}")  # one part of a dotted scenario key
# "5%", " 2.5 % ", "1e1%": a relative half-width, in percent of the resolved value.
_PERCENT = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*%\s*")


def _flatten(table: Mapping) -> list[tuple[tuple[Any, ...], Any]]:
    """(key parts, value) of every leaf of a nested table, each dotted key split at its
    dots, in no particular order: ``{"ground": {"friction": v}}`` and
    ``{"ground.friction": v}`` give the same parts. Iterative: a table nested deeply is
    refused as an unknown key, not a crash."""
    out = []
    stack: list[tuple[tuple[Any, ...], Mapping]] = [((), table)]
    while stack:
        prefix, sub = stack.pop()
        for key, value in sub.items():
            parts = (*prefix, *key.split(".")) if isinstance(key, str) else (*prefix, key)
            if isinstance(value, Mapping):
                stack.append((parts, value))
            else:
                out.append((parts, value))
    return out


def without(table: Mapping, parts: typing.Sequence[str]) -> dict:
    """A copy of a raw ``[randomize]`` table without the entry whose dotted key is
    ``parts`` joined, however it is spelled (``--set`` then gives it afresh)."""
    target = tuple(".".join(parts).split("."))

    def prune(sub: Mapping, prefix: tuple) -> dict:
        out = {}
        for key, value in sub.items():
            full = (*prefix, *key.split(".")) if isinstance(key, str) else (*prefix, key)
            if isinstance(value, Mapping) and full == target[: len(full)]:
                out[key] = prune(value, full)
            elif full != target:
                out[key] = value
        return out

    return prune(table, ())


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def fields(scenario: Scenario) -> dict[str, tuple[Any, Any, Mapping]]:
    """Every field of the resolved scenario as dotted key -> (value, type, metadata):
    the presets' and the model's values filled in, as the resolved file writes them."""
    out: dict[str, tuple[Any, Any, Mapping]] = {}
    top = {"name": str, "description": str, "duration": float, "seed": int}
    for key, hint in top.items():
        out[key] = (getattr(scenario, key), hint, TOP_LIMITS[key])

    def walk(prefix: str, obj: Any) -> None:
        hints = _hints(type(obj))
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(f"{prefix}{f.name}.", value)
            else:
                out[prefix + f.name] = (value, hints[f.name], f.metadata)

    walk("terrain.", scenario.terrain)
    for name in SECTIONS:
        section = getattr(scenario, name)
        walk(f"{name}.", section.resolved() if hasattr(section, "resolved") else section)
    return out


def _refusal(key: str, target: tuple[Any, Any, Mapping] | None, scenario: Scenario) -> str:
    """Why ``key`` cannot be randomized in ``scenario`` ("" if it can)."""
    section = key.partition(".")[0]
    if key in EXCLUDED or section in EXCLUDED_SECTIONS:
        return f"cannot be randomized: {EXCLUDED.get(key) or EXCLUDED_SECTIONS[section]}"
    if target is None:
        return ""
    value, hint, _ = target
    if hint is int:
        return "an integer field, which cannot be randomized (counts and sizes are exact)"
    if hint is not float:
        kind = {bool: "a switch", str: "a string"}.get(hint, "an array")
        return f"not a number ({kind}); only real-valued fields can be randomized"
    if math.isnan(value):
        return (
            f"has no value in this scenario: ground.material {scenario.ground.material!r} "
            "has no soil model"
        )
    return ""


# --set keys that change which fields a scenario has: a terrain's type (or its tables), the
# ground's material (soil or not).
_RESHAPING = {
    "terrain": {
        "terrain",
        "terrain.type",
        *(f"terrain.{side}{end}" for side in SIDES for end in ("", ".type")),
    },
    "ground": {"ground", "ground.material"},
}
_TERRAIN_FIELDS = {f.name for cls in TERRAINS.values() for f in dataclasses.fields(cls)}
_SOIL_FIELDS = {f.name for f in dataclasses.fields(SoilConfig)}


def _left_out(
    parts: tuple[str, ...], target: tuple[Any, Any, Mapping] | None, sets: Collection[str]
) -> bool:
    """Whether a file's entry is left out because a ``--set`` (or a sweep's grid) changed
    the terrain type or the ground material so that its field is gone: a step's height
    once ``terrain.type=flat``, a soil modulus once ``ground.material=carpet``. An entry
    that ``--set`` gives itself, or one the file's own scenario lacks, stays an error."""
    if target is not None and not (target[1] is float and math.isnan(target[0])):
        return False
    if f"randomize.{'.'.join(parts)}" in sets:
        return False
    sided = len(parts) == 3 and parts[1] in SIDES
    if parts[0] == "terrain" and (len(parts) == 2 or sided) and parts[-1] in _TERRAIN_FIELDS:
        table = "terrain"
    elif len(parts) == 3 and parts[:2] == ("ground", "soil") and parts[2] in _SOIL_FIELDS:
        table = "ground"
    else:
        return False
    return bool(_RESHAPING[table] & set(sets))


def _half_width(value: Any) -> tuple[float, bool] | str:
    """(half-width, relative) of an entry's value, or what is wrong with it."""
    expected = (
        "expected a half-width: a number >= 0 in the key's own units, or a percentage of "
        f'its value such as "5%", got {validation.show(value)}'
    )
    if isinstance(value, bool):
        return expected
    if isinstance(value, (int, float)):
        relative, number = False, value
    elif isinstance(value, str) and (match := _PERCENT.fullmatch(value)):
        relative, number = True, match.group(1)
    else:
        return expected
    try:
        width = float(number)
    except OverflowError:
        return expected
    if not math.isfinite(width):
        return expected
    if width < 0:
        return f"a half-width must be >= 0, got {validation.show(value)}"
    return width, relative


def _bounds_problem(spread: Spread, key: str, base: float, meta: Mapping) -> str:
    """What is wrong with ``spread`` around ``base`` given the field's limits ("" if
    nothing)."""
    width = spread.width(base)
    lo, hi = meta.get("min", -math.inf), meta.get("max", math.inf)
    if lo <= base - width and base + width <= hi:
        return ""
    room = max(min(base - lo, hi - base), 0.0)
    most = f"{100.0 * room / abs(base):g}%" if spread.relative else f"{room:g}"
    return (
        f"{base:g} +- {width:g} can leave {key}'s limits [{lo:g}, {hi:g}]; allowed: a "
        f"half-width up to {most}"
    )


def from_table(table: Any, scenario: Scenario, where: str, sets: Collection[str] = ()) -> Randomize:
    """Validate a raw ``[randomize]`` table against the (unrandomized) ``scenario`` it
    belongs to. ``where`` names the file and ``sets`` the ``--set`` keys, as in
    ``scenario_file.from_dict``."""
    at, source = validation.at, validation.source_of

    def fail(parts: tuple[Any, ...], text: str) -> typing.NoReturn:
        dotted = ".".join(str(p) for p in ("randomize", *parts))
        # A --set of the key itself or of anything on its path (ground.material) is the cause.
        prefixes = [".".join(str(p) for p in parts[: i + 1]) for i in range(len(parts))]
        shown = ".".join(validation.show_key(p) for p in ("randomize", *parts))
        shown = shown if len(shown) <= 80 else shown[:77] + "..."  # a table nested deeply
        raise ScenarioError(f"{at(source(where, sets, dotted, *prefixes), shown)}: {text}")

    if not isinstance(table, dict):
        fail((), f"expected a table, got {validation.show(table)}")
    entries = _flatten(table)
    enabled = True
    for parts, value in entries:
        if parts == ("enabled",):
            if not isinstance(value, bool):
                fail(parts, f"expected true or false, got {validation.show(value)}")
            enabled = value
    targets = fields(scenario)
    real = [k for k, t in targets.items() if not _refusal(k, t, scenario)]
    spreads: dict[str, Spread] = {}
    for parts, value in entries:
        if parts == ("enabled",):
            continue
        key = ".".join(str(p) for p in parts)
        target = targets.get(key)
        if not all(isinstance(p, str) and _PART.fullmatch(p) for p in parts):
            target = None  # not a scenario key's spelling, whatever it joins to
        elif _left_out(parts, target, sets):
            continue
        elif refusal := _refusal(key, target, scenario):
            fail(parts, refusal)
        if target is None:
            fail(parts, f"unknown key; allowed: {validation.allowed_keys(real, key)}")
        if key in spreads:
            fail(parts, "given twice (as a dotted key and as a nested table)")
        width = _half_width(value)
        if isinstance(width, str):
            fail(parts, width)
        spreads[key] = spread = Spread(key, *width)
        # Off, the bounds do not matter: a --set may take a value to its limit.
        if enabled and (problem := _bounds_problem(spread, key, target[0], target[2])):
            fail(parts, problem)
    return Randomize(enabled, tuple(spreads[k] for k in sorted(spreads)))


def draw(seed: int, key: str) -> float:
    """The uniform draw in [-1, 1) of ``key`` for run ``seed``: from a generator of its
    own, seeded by the seed, :data:`STREAM` and the key's hash."""
    digest = int.from_bytes(hashlib.sha256(key.encode()).digest()[:16], "little")
    return float(np.random.default_rng([STREAM, seed, digest]).uniform(-1.0, 1.0))
