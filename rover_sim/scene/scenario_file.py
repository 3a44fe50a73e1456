"""Scenario files (TOML, SPEC section 6): read, overridden, validated and written back.

Overrides (``--set section.key=value``) are applied to the raw tables before validation,
so they are checked exactly like the file; their errors name ``--set KEY``. A table is
validated field by field (``rover_sim.scene.validation``), then across fields, then
against the built model (``rover_sim.scene.model_checks``), so a scenario that loads can
run. Whatever the input, the outcome is a scenario or a ScenarioError
(tests/test_scenario_fuzz.py). The resolved scenario written back (:func:`dumps`) reruns
to the same result.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Collection
from importlib import resources
from pathlib import Path
from typing import Any

from rover_sim.scene import model_checks, randomize, toml_file, validation
from rover_sim.scene.config import SECTIONS, TOP_LIMITS, Scenario, ScenarioError
from rover_sim.scene.terrain import TERRAINS, Sides, Terrain
from rover_sim.scene.validation import (
    at,
    build_section,
    build_terrain,
    check_value,
    show,
    show_key,
    show_path,
    source_of,
)
from smac.measurement import SIDES

# Package data (``rover_sim/scenarios``; the checkout's top-level ``scenarios/`` links to it).
# pip unpacks wheels, so this is a directory on disk for every install, editable or not.
SCENARIO_DIR = Path(str(resources.files("rover_sim") / "scenarios"))


def shipped_names() -> list[str]:
    """Names of the shipped scenarios (``step_carpet``, ...), sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def from_dict(raw: dict, where: str = "<scenario>", sets: Collection[str] = ()) -> Scenario:
    """Validate a raw table (as parsed from TOML) into a runnable :class:`Scenario`.

    ``where`` names the file in messages; errors in a key that ``sets`` (the dotted keys
    given by ``--set``) holds name ``--set`` instead.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a table of scenario keys, got {show(raw)}")
    known = set(TOP_LIMITS) | set(SECTIONS) | {"terrain", "randomize"}
    for key in raw:
        if key not in known:
            raise ScenarioError(
                f"{at(source_of(where, sets, key), show_key(key))}: unknown key; "
                f"allowed: {', '.join(sorted(known))}"
            )
    top = {}
    hints = {"name": str, "description": str, "duration": float, "seed": int}
    defaults = {"name": Path(where).stem, "description": "", "duration": 30.0, "seed": 0}
    for key, hint in hints.items():
        value = raw.get(key, defaults[key])
        top[key] = check_value(source_of(where, sets, key), key, value, hint, TOP_LIMITS[key])
    sections = {
        name: build_section(cls, raw.get(name, {}), where, name, sets=sets)
        for name, cls in SECTIONS.items()
    }
    terrain = build_terrain(raw.get("terrain", {}), where, sets)
    scenario = Scenario(terrain=terrain, **top, **sections)
    validation.check_fields(scenario, where, sets)
    model_checks.check_work(scenario, where, sets)
    model_checks.check_start(
        scenario, source_of(where, sets, "terrain", "rover.start_x", "rover.start_jitter")
    )
    if "randomize" in raw:
        table = randomize.from_table(raw["randomize"], scenario, where, sets)
        scenario = dataclasses.replace(scenario, randomize=table)
    return scenario


def resolve_path(name_or_path: str | Path) -> Path:
    """A scenario file path, or the name of a shipped scenario (``step_carpet``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    if path.is_dir():
        raise ScenarioError(f"{show_path(path)}: is a directory, not a scenario file")
    if str(name_or_path) in shipped_names():
        return SCENARIO_DIR / f"{name_or_path}.toml"
    raise ScenarioError(
        f"{show_path(name_or_path)}: no such scenario file or shipped scenario; "
        f"shipped: {', '.join(shipped_names())}"
    )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``section.key=value`` -> (["section", "key"], value); value parsed as TOML or a string."""
    key, sep, value = text.partition("=")
    keys = [k.strip() for k in key.split(".")]
    if not sep or not all(keys):
        raise ScenarioError(
            f"--set {show(text)}: expected key=value, for example terrain.height=0.1"
        )
    shown = ".".join(show_key(k) for k in keys)
    try:
        doc = tomllib.loads(f"v = {value}")
    except tomllib.TOMLDecodeError:
        return keys, value
    except RecursionError:
        raise ScenarioError(f"--set {shown}: the value is nested too deeply") from None
    except ValueError:  # Python refuses integers of more than 4300 digits
        raise ScenarioError(f"--set {shown}: {show(value)}: too many digits") from None
    # "1\nother = 2" would parse; only a value alone is one.
    return keys, doc["v"] if doc.keys() == {"v"} else value


def apply_overrides(raw: dict, overrides: typing.Iterable[str]) -> dict:
    """A copy of ``raw`` with the ``--set`` overrides applied (tables on their paths copied).
    A new ``type`` for a terrain table (``terrain.type``, ``terrain.left.type``) drops
    the keys the old type had and the new one lacks."""
    raw = dict(raw)
    for text in overrides:
        keys, value = parse_override(text)
        if keys[0] == "randomize" and isinstance(raw.get("randomize"), dict):
            # The file may spell this entry as one quoted dotted key: that one goes.
            raw["randomize"] = randomize.without(raw["randomize"], keys[1:])
        table = raw
        for i, k in enumerate(keys[:-1]):
            sub = table.get(k, {})
            if not isinstance(sub, dict):
                shown = ".".join(show_key(k) for k in keys[: i + 1])
                raise ScenarioError(f"--set {shown}: is a value, not a table")
            table[k] = table = dict(sub)
        terrain_type = keys[-1] == "type" and keys[:-1] in (
            ["terrain"],
            *[["terrain", s] for s in SIDES],
        )
        if terrain_type and isinstance(value, str) and value in TERRAINS:
            if table.get("type") != value:  # a new terrain type: the old one's keys go
                names = {f.name for f in dataclasses.fields(TERRAINS[value])}
                for k in [k for k in table if k not in names]:
                    del table[k]
        table[keys[-1]] = value
    return raw


def override_keys(overrides: typing.Iterable[str]) -> frozenset[str]:
    """The dotted keys that ``--set`` overrides give."""
    return frozenset(".".join(parse_override(text)[0]) for text in overrides)


def load(name_or_path: str | Path, overrides: typing.Iterable[str] = ()) -> Scenario:
    """Read, override and validate a scenario file."""
    overrides = list(overrides)
    path = resolve_path(name_or_path)
    where = show_path(path)
    raw = toml_file.read(path, where, ScenarioError)
    _resolve_files(raw, path.parent)
    raw = apply_overrides(raw, overrides)
    raw.setdefault("name", path.stem)
    return from_dict(raw, where, override_keys(overrides))


def _resolve_files(raw: dict, folder: Path) -> None:
    """In place: a relative heightmap ``file`` in the scenario file's terrain tables becomes
    absolute, relative to the file's ``folder`` (``--set`` values stay relative to the
    working directory)."""
    terrain = raw.get("terrain")
    if not isinstance(terrain, dict):
        return
    tables = [terrain] + [terrain[s] for s in SIDES if isinstance(terrain.get(s), dict)]
    for table in tables:
        file = table.get("file")
        if isinstance(file, str) and file and file.isprintable():
            table["file"] = str(folder.absolute() / Path(file).expanduser())


def replace(scenario: Scenario, overrides: typing.Iterable[str]) -> Scenario:
    """A new scenario with ``--set``-style overrides, validated like a file."""
    overrides = list(overrides)
    raw = apply_overrides(to_dict(scenario), overrides)
    return from_dict(raw, show_path(scenario.name), override_keys(overrides))


def to_dict(scenario: Scenario) -> dict:
    """The fully resolved scenario as TOML-ready tables (round-trips through from_dict)."""
    out: dict[str, Any] = {
        "name": scenario.name,
        "description": scenario.description,
        "duration": scenario.duration,
        "seed": scenario.seed,
    }

    def terrain_table(t: Terrain) -> dict:
        return {"type": t.type} | dataclasses.asdict(t)

    if isinstance(scenario.terrain, Sides):
        out["terrain"] = {side: terrain_table(getattr(scenario.terrain, side)) for side in SIDES}
    else:
        out["terrain"] = terrain_table(scenario.terrain)
    for name in SECTIONS:
        value = getattr(scenario, name)
        if name in ("ground", "rover"):
            value = value.resolved()
        out[name] = dataclasses.asdict(value)
    # Unset (NaN) soil values are not written: a ground without soil has an empty table.
    out["ground"]["soil"] = {k: v for k, v in out["ground"]["soil"].items() if not math.isnan(v)}
    if scenario.randomize is not None:
        out["randomize"] = scenario.randomize.table()
    return out


def dumps(scenario: Scenario) -> str:
    """TOML text of the resolved scenario."""
    return toml_file.dumps(to_dict(scenario))


def sample(scenario: Scenario) -> tuple[Scenario, dict[str, float]]:
    """The scenario this seed runs and the values it drew (dotted key -> value, in the
    key's units, sorted by key). Each value is the resolved value plus its half-width
    times ``randomize.draw``; the values go in as ``--set`` overrides do, so the result is
    validated like a file (a ScenarioError naming the seed if a combination of draws
    breaks a check across fields) and has no ``[randomize]`` table. Without a table, or
    with ``enabled = false``, the scenario itself and no values."""
    table = scenario.randomize
    if table is None or not table.enabled or not table.spreads:
        return scenario, {}
    targets = randomize.fields(scenario)
    where = f"{scenario.name} [randomize, seed {scenario.seed}]"
    values = {}
    for spread in table.spreads:
        if spread.key not in targets:  # a scenario changed in code after its table was checked
            raise ScenarioError(f"{where}: randomize.{spread.key}: not a field of this scenario")
        base = targets[spread.key][0]
        values[spread.key] = base + randomize.draw(scenario.seed, spread.key) * spread.width(base)
    raw = to_dict(scenario)
    del raw["randomize"]
    for key, value in values.items():
        *path, name = key.split(".")
        sub = raw
        for part in path:
            sub = sub[part]
        sub[name] = value
    return from_dict(raw, where), values
