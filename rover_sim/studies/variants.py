"""Named controller variants of a study: a controller type with scenario overrides, run
and stored under its own name.

A study file names its variants in ``controllers`` beside the plain types and defines
each in a table of its own::

    controllers = ["fixed", "smac", "smac_gs"]
    [variants.smac_gs]
    controller = "smac"                              # the type it runs
    set = { "sensors.ground_speed" = true }          # dotted scenario keys -> values
    scenarios = ["step_carpet"]                      # optional: only these scenarios
    description = "SMAC with the ground-speed sensor in its estimator"

The variant's overrides apply after the study's ``--set`` and before the grid. Its runs'
rows, run folders, tables, figures and report entries carry the variant's name where a
plain run carries its type; a variant without overrides would repeat the plain runs of
its type, which the plan refuses as it refuses any repeated run.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rover_sim.scene import config
from rover_sim.studies.store import StudyError

KEYS = ("controller", "set", "scenarios", "description")
# A variant's name becomes a folder name and a table label: a plain word.
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
# Keys a variant may not set: the study's own lists choose them.
NOT_SET = ("seed", "controller.type")


@dataclass(frozen=True)
class Variant:
    """``controller`` (a type) run with ``overrides`` (``key=value`` texts), under
    ``name``; only on ``scenarios`` (scenario names) when that is not empty."""

    name: str
    controller: str
    overrides: tuple[str, ...] = ()
    scenarios: tuple[str, ...] = ()
    description: str = ""

    def runs_on(self, scenario_name: str) -> bool:
        return not self.scenarios or scenario_name in self.scenarios


def literal(value: Any) -> str:
    """A TOML value as the text of a ``--set`` override."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def parse(raw: Any, where: str) -> tuple[Variant, ...]:
    """The ``[variants]`` table of a study file, checked: one line naming what is wrong."""
    if not isinstance(raw, Mapping):
        raise StudyError(f"{where}: variants: expected a table of variant tables")
    out = []
    for name, table in raw.items():
        at = f"{where}: variants.{name}"
        if not NAME.fullmatch(name):
            raise StudyError(f"{at}: a name of letters, digits, _ and - (a letter first)")
        if config.is_controller_type(name):
            raise StudyError(f"{at}: the name of a controller type; give the variant its own")
        if not isinstance(table, Mapping):
            raise StudyError(f"{at}: expected a table (controller, set, scenarios)")
        unknown = sorted(set(table) - set(KEYS))
        if unknown:
            raise StudyError(f"{at}: {unknown[0]}: unknown key; allowed: {', '.join(KEYS)}")
        controller = table.get("controller")
        if not (isinstance(controller, str) and config.is_controller_type(controller)):
            shipped = ", ".join(config.SHIPPED_CONTROLLERS)
            raise StudyError(
                f"{at}: controller: expected one of {shipped} or MODULE:FACTORY, got {controller!r}"
            )
        sets = table.get("set", {})
        if not isinstance(sets, Mapping):
            raise StudyError(f"{at}: set: expected a table of dotted keys and values")
        overrides = []
        for key, value in sets.items():
            if key.strip() in NOT_SET:
                raise StudyError(f"{at}: set.{key}: chosen by the study, not by a variant")
            if not isinstance(value, (bool, int, float, str)):
                raise StudyError(f"{at}: set.{key}: expected a number, string or boolean")
            overrides.append(f"{key.strip()}={literal(value)}")
        names = table.get("scenarios", [])
        if not (isinstance(names, list) and all(isinstance(s, str) and s for s in names)):
            raise StudyError(f"{at}: scenarios: expected an array of scenario names")
        description = table.get("description", "")
        if not isinstance(description, str):
            raise StudyError(f"{at}: description: expected a string")
        out.append(Variant(name, controller, tuple(overrides), tuple(names), description))
    return tuple(out)


def check(controllers: tuple[str, ...], variants: tuple[Variant, ...], where: str) -> None:
    """Every variant named in ``controllers`` and every name there a type or a variant."""
    defined = {v.name for v in variants}
    unused = [v.name for v in variants if v.name not in controllers]
    if unused:
        raise StudyError(
            f"{where}: variants.{unused[0]}: defined but not in controllers; list it there"
        )
    unknown = [c for c in controllers if c not in defined and not config.is_controller_type(c)]
    if unknown:
        shipped = ", ".join(config.SHIPPED_CONTROLLERS)
        raise StudyError(
            f"{where}: controllers: {unknown[0]!r} is neither a controller type ({shipped} "
            "or MODULE:FACTORY) nor a variant of [variants]"
        )


def resolve(name: str, variants: tuple[Variant, ...]) -> Variant:
    """The variant a name in ``controllers`` stands for: its own, or a plain type's."""
    return next((v for v in variants if v.name == name), Variant(name, name))
