"""The generic scenario validator: raw tables (as parsed from TOML) checked against the
fields of ``rover_sim.scene.config``'s dataclasses, and the checks across fields that
need no model.

Unknown keys, wrong types, out-of-range values and unknown names raise ScenarioError
with one line naming the file, the key and what is allowed, the bad value shortened and
escaped; an error in a key that a ``--set`` override gave names ``--set KEY`` instead of
the file. The message helpers are shared with the ``[randomize]`` table's checks.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import reprlib
import typing
from collections.abc import Collection
from pathlib import Path
from typing import Any

from rover_sim.scene.config import Scenario, ScenarioError
from rover_sim.scene.terrain import TERRAINS, HeightmapTerrain, Sides, Terrain
from rover_sim.scene.toml_file import BARE_KEY
from smac.measurement import SIDES


class _BoundedRepr(reprlib.Repr):
    """reprlib's repr (bounded nesting, items and string lengths; control characters
    escaped by ``repr``), also for integers too long for ``repr``."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxstring, self.maxother = 3, 40, 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<an integer of about {round(x.bit_length() * math.log10(2))} digits>"
        return super().repr_int(x, level)


_REPR = _BoundedRepr()


def show(value: Any, limit: int = 60) -> str:
    """A value for a message: at most ``limit`` characters, printable."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def show_key(key: Any) -> str:
    """A key for a message: as written if it is a plain TOML bare key, else shown escaped."""
    return key if isinstance(key, str) and BARE_KEY.fullmatch(key) else show(key)


def allowed_keys(names, key: Any) -> str:
    """The allowed key names for a message about ``key``: all of them where they fit in
    a line, else the five nearest to ``key`` and how many more there are."""
    names = list(names)
    text = ", ".join(names) or "none"
    if len(text) <= 240:
        return text
    near = difflib.get_close_matches(str(key), names, n=5, cutoff=0.0)
    return f"{', '.join(near)} and {len(names) - len(near)} more"


def show_path(path: str | Path) -> str:
    text = str(path)
    return text if text.isprintable() and len(text) <= 200 else show(text)


SET = "--set"


def source_of(where: str, sets: Collection[str], *keys: str) -> str:
    """``--set`` if an override set one of the dotted ``keys``, a table holding it or a key
    inside it; else ``where`` (the file)."""
    for s in sets:
        for k in keys:
            if s == k or s.startswith(k + ".") or k.startswith(s + "."):
                return SET
    return where


def at(where: str, key: str) -> str:
    """Where a message points: ``file: key``, or ``--set key``."""
    return f"{SET} {key}" if where == SET else f"{where}: {key}"


def _num(v: float) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def check_value(where: str, key: str, value: Any, hint: Any, meta: typing.Mapping) -> Any:
    """Type- and range-check one value; return it converted (int -> float, list -> tuple)."""

    def fail(expected: str) -> typing.NoReturn:
        raise ScenarioError(f"{at(where, key)}: expected {expected}, got {show(value)}")

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            fail("an array of numbers")
        try:
            return float(v)
        except OverflowError:
            fail("an array of finite numbers")

    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a number")
        if isinstance(value, float) and not math.isfinite(value):
            fail("a finite number")
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        multiple = meta.get("multiple", 1)
        if value % multiple:
            fail("an even number" if multiple == 2 else f"a multiple of {multiple}")
    elif hint is str:
        if not isinstance(value, str):
            fail("a string")
        shortest, longest = meta.get("min_length", 0), meta.get("max_length", 200)
        if not shortest <= len(value) <= longest:
            fail(f"{shortest} to {longest} characters")
        multiline = meta.get("multiline", False)
        if not (value.replace("\n", "").replace("\t", "") if multiline else value).isprintable():
            fail("printable characters" + (", newlines and tabs" if multiline else ""))
    elif hint is bool:
        if not isinstance(value, bool):
            fail("true or false")
    else:  # tuples of numbers or of pairs
        if not isinstance(value, (list, tuple)):
            fail("an array")
        return tuple(
            tuple(number(v) for v in item) if isinstance(item, (list, tuple)) else number(item)
            for item in value
        )
    lo, hi, choices = meta.get("min"), meta.get("max"), meta.get("choices")
    if choices is not None and value not in choices:
        shown = ", ".join(repr(c) for c in choices if c != "") or "none"
        fail(f"one of {shown}")
    # Compared before any conversion: an integer too large for a float is out of range.
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        lo_s = "-inf" if lo is None else _num(lo)
        hi_s = "inf" if hi is None else _num(hi)
        fail(f"a value in [{lo_s}, {hi_s}]")
    if hint is float:
        try:
            return float(value)
        except OverflowError:
            fail("a finite number")
    return value


def build_section(
    cls: type,
    table: Any,
    where: str,
    section: str,
    skip: tuple[str, ...] = (),
    sets: Collection[str] = (),
) -> Any:
    if not isinstance(table, dict):
        raise ScenarioError(
            f"{at(source_of(where, sets, section), section)}: expected a table, got {show(table)}"
        )
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in skip}
    kwargs = {}
    for key, value in table.items():
        if key in skip:
            continue
        dotted = f"{section}.{key}"
        if key not in fields:
            allowed = allowed_keys(fields, key)
            raise ScenarioError(
                f"{at(source_of(where, sets, dotted), f'{section}.{show_key(key)}')}: unknown key; "
                f"allowed: {allowed}"
            )
        if dataclasses.is_dataclass(hints[key]):  # a nested table, e.g. [ground.soil]
            kwargs[key] = build_section(hints[key], value, where, dotted, sets=sets)
            continue
        kwargs[key] = check_value(
            source_of(where, sets, dotted), dotted, value, hints[key], fields[key].metadata
        )
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        key, sep, rest = str(err).partition(": ")
        if sep and key in fields:  # the dataclass named the field at fault
            dotted = f"{section}.{key}"
            raise ScenarioError(f"{at(source_of(where, sets, dotted), dotted)}: {rest}") from None
        raise ScenarioError(f"{at(source_of(where, sets, section), section)}: {err}") from None


def build_terrain(table: Any, where: str, sets: Collection[str] = ()) -> Terrain | Sides:
    """``[terrain]``, or its two side tables ``[terrain.left]`` and ``[terrain.right]``."""
    if isinstance(table, dict) and any(side in table for side in SIDES):
        plain = sorted(k for k in table if k not in SIDES)
        if plain:
            key = f"terrain.{show_key(plain[0])}"
            source = source_of(where, sets, key, *(f"terrain.{side}" for side in SIDES))
            raise ScenarioError(
                f"{at(source, key)}: a terrain with side tables "
                "[terrain.left] and [terrain.right] takes no keys of its own; give either "
                "[terrain] keys (both sides) or the two side tables"
            )
        missing = [side for side in SIDES if side not in table]
        if missing:
            key = f"terrain.{missing[0]}"
            raise ScenarioError(
                f"{at(source_of(where, sets, key), key)}: missing; give both [terrain.left] "
                'and [terrain.right] (type = "flat" for flat ground)'
            )
        left, right = (
            _build_one_terrain(table[side], where, f"terrain.{side}", sets) for side in SIDES
        )
        for side, terrain in zip(SIDES, (left, right)):
            # A side's strip takes the map's rows on its side of y = 0 (scene.arena).
            if isinstance(terrain, HeightmapTerrain) and terrain.heights().shape[0] % 2 == 0:
                key = f"terrain.{side}.file"
                raise ScenarioError(
                    f"{at(source_of(where, sets, key), key)}: a heightmap in a side table needs "
                    f"an odd number of rows (one at y = 0, where the sides meet), got "
                    f"{terrain.heights().shape[0]}"
                )
        return Sides(left, right)
    return _build_one_terrain(table, where, "terrain", sets)


def _build_one_terrain(table: Any, where: str, section: str, sets: Collection[str]) -> Terrain:
    if not isinstance(table, dict):
        raise ScenarioError(
            f"{at(source_of(where, sets, section), section)}: expected a table, got {show(table)}"
        )
    allowed = ", ".join(TERRAINS)
    key = f"{section}.type"
    if table and "type" not in table:
        raise ScenarioError(f"{at(source_of(where, sets, key), key)}: missing; allowed: {allowed}")
    kind = table.get("type", "flat")
    if not isinstance(kind, str) or kind not in TERRAINS:
        raise ScenarioError(
            f"{at(source_of(where, sets, key), key)}: unknown terrain {show(kind)}; "
            f"allowed: {allowed}"
        )
    return build_section(TERRAINS[kind], table, where, section, skip=("type",), sets=sets)


def check_fields(scenario: Scenario, where: str, sets: Collection[str] = ()) -> None:
    """The checks across fields that need no model: the control period against the physics
    step, the drive's stability, a heightmap on soil, the ground's contact softness, the
    camera's shape."""
    ratio = scenario.control_dt / scenario.sim.timestep
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ScenarioError(
            f"{at(source_of(where, sets, 'controller.rate', 'sim.timestep'), 'controller.rate')}: "
            f"the control period 1/rate = {scenario.control_dt:g} s must be a whole multiple of "
            f"sim.timestep = {scenario.sim.timestep:g} s"
        )
    check_drive(scenario, where, sets)
    surface = scenario.ground.surface()
    soil = surface.soil is not None or scenario.ground.obstacle_surface().soil is not None
    heightmaps = [isinstance(t, HeightmapTerrain) for t in scenario.side_terrains]
    if soil and any(heightmaps):
        key = (
            "terrain.type"
            if not isinstance(scenario.terrain, Sides)
            else (f"terrain.{SIDES[heightmaps.index(True)]}.type")
        )
        raise ScenarioError(
            f"{at(source_of(where, sets, key, 'ground'), key)}: a heightmap is rigid ground, "
            f"but ground.material {scenario.ground.material!r} (or the obstacle's) is soil; "
            "give a rigid material (carpet, wood, brick, stone)"
        )
    if surface.dmin > surface.dmax:  # MuJoCo would make the ground softer the deeper a wheel is
        raise ScenarioError(
            f"{at(source_of(where, sets, 'ground'), 'ground.dmin')}: expected at most "
            f"ground.dmax = {surface.dmax:g}, got {surface.dmin:g}"
        )
    camera = scenario.camera
    if camera.width < camera.height:
        raise ScenarioError(
            f"{at(source_of(where, sets, 'camera.width', 'camera.height'), 'camera.width')}: "
            f"expected at least camera.height = {camera.height} px, got {camera.width}"
        )


def check_drive(scenario: Scenario, where: str, sets: Collection[str] = ()) -> None:
    """The drive's torque at a physics step is taken at the step's start, with the speed
    loop's proportional gain kv at the wheel acting implicitly in it (rover_sim.sim.motors).
    Where the torque's true slope against the wheel rate is steeper, the rest is explicit:
    the back-EMF's b = eta N^2 k_t^2 / R where the supply limits the current, and either
    slope times 1 / eta^2 while a ``loss`` gear is back-driven. The step stays stable while
    (slope - 2 kv) dt < 2 J, J the rotor's inertia at the wheel (the wheel's own only helps)."""
    drive, dt = scenario.rover.drive, scenario.sim.timestep
    emf_slope = drive.torque_per_amp * drive.gear_ratio * drive.torque_constant / drive.resistance
    slope = max(emf_slope, drive.wheel_kp) * drive.backdriven_torque_per_amp / drive.torque_per_amp
    if (slope - 2.0 * drive.wheel_kp) * dt >= 2.0 * drive.reflected_inertia:
        keys = ("rover.drive.rotor_inertia", "rover.drive", "sim.timestep")
        raise ScenarioError(
            f"{at(source_of(where, sets, *keys), keys[0])}: the physics step is unstable: the "
            f"drive's torque falls with the wheel rate at up to {slope:.3g} N m s/rad (the "
            f"back-EMF's {emf_slope:.3g} or the loop's kv = {drive.wheel_kp:.3g}, "
            f"back-driven: over efficiency^2), and (that - 2 kv) dt with dt = {dt:g} s must "
            f"stay below 2 N^2 J = {2 * drive.reflected_inertia:.3g} kg m^2; raise "
            "rotor_inertia, efficiency or speed_kp, or lower sim.timestep"
        )
