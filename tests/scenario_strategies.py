"""Hypothesis strategies for scenario files and ``--set`` overrides, and the contract every
outcome must meet; shared by tests/test_scenario_fuzz.py and scripts/fuzz_scenarios.py.

A case is a scenario file's bytes and a list of ``--set`` overrides. The file is a shipped
scenario mutated (values replaced by valid, boundary or wild ones; keys and tables dropped,
added or nested; the terrain replaced, by side tables too, profiles of every shape up to
beyond the point limit, heightmap files good and bad; [randomize] tables and entries)
or, rarely, garbage. The contract: ``scenario_file.load`` returns a scenario whose resolved TOML
loads back to the same scenario, or raises a one-line printable ScenarioError that starts
with the file or ``--set``; the CLI exits 0 (or 1, an unstable simulation) or 2 with one
line. Nothing else.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import math
import re
import time
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from rover_sim import cli
from rover_sim.scene import config, scenario_file
from rover_sim.scene.config import ScenarioError
from rover_sim.scene.terrain import MAX_PROFILE_POINTS, MIN_X_GAP, TERRAINS


@dataclass(frozen=True)
class Raw:
    """TOML text written as is: values Python cannot hold or print (integers of more than
    4300 digits, nesting deeper than the recursion limit allows)."""

    text: str


def _fields(cls: type) -> list[tuple[str, typing.Any, typing.Mapping]]:
    hints = typing.get_type_hints(cls)
    return [(f.name, hints[f.name], f.metadata) for f in dataclasses.fields(cls)]


TOP = [
    ("name", str, config.TOP_LIMITS["name"]),
    ("description", str, config.TOP_LIMITS["description"]),
    ("duration", float, config.TOP_LIMITS["duration"]),
    ("seed", int, config.TOP_LIMITS["seed"]),
]
SECTIONS = {name: _fields(cls) for name, cls in config.SECTIONS.items()}
TERRAIN_FIELDS = {kind: _fields(cls) for kind, cls in TERRAINS.items()}
SHIPPED = [
    tomllib.loads(scenario_file.resolve_path(name).read_text())
    for name in scenario_file.shipped_names()
]

# ----------------------------------------------------------------------------- values
_NESTING = st.integers(1, 3000)
wild_scalars = st.one_of(
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.integers(-(10**1000), 10**1000),
    st.integers(4290, 4400).map(lambda n: Raw("9" * n)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e300, 1.7976931348623157e308]),
    st.text(st.characters(exclude_categories=("Cs",)), max_size=30),
    st.text(st.characters(max_codepoint=0x9F, exclude_categories=("Cs",)), max_size=10),
    st.sampled_from(["\x00", "\x1b[31mred", "a\nb", "\t", "\u202e", "\x7f", "..", "/tmp/x"]),
    st.integers(60, 1_100_000).map(lambda n: "x" * n),
    st.sampled_from([Raw("1979-05-27"), Raw("07:32:00"), Raw("1979-05-27T07:32:00Z")]),
    _NESTING.map(lambda d: Raw("[" * d + "]" * d)),
    _NESTING.map(lambda d: Raw("{a = " * d + "1" + "}" * d)),
)
wild_values = st.recursive(
    wild_scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(st.text(max_size=8), children, max_size=3),
    ),
    max_leaves=8,
)


def field_values(hint: typing.Any, meta: typing.Mapping) -> st.SearchStrategy:
    """Valid, boundary and wild values for one field."""
    lo, hi = meta.get("min"), meta.get("max")
    options = []
    if meta.get("choices"):
        options.append(st.sampled_from(meta["choices"]))
    elif hint is float:
        lo_f = -1e6 if lo is None else lo
        hi_f = 1e6 if hi is None else hi
        options.append(st.floats(lo_f, hi_f))
        edges = [v for v in (lo, hi) if v is not None]
        options.append(
            st.sampled_from(edges or [0.0]).flatmap(
                lambda v: st.sampled_from([v, math.nextafter(v, -1e9), math.nextafter(v, 1e9)])
            )
        )
    elif hint is int:
        step = meta.get("multiple", 1)
        options.append(
            st.integers(-(2**40) if lo is None else lo, 2**40 if hi is None else hi).map(
                lambda v: v - v % step
            )
        )
        options.append(st.sampled_from([v + d for v in (lo or 0, hi or 0) for d in (-1, 0, 1)]))
    elif hint is str:
        printable = st.characters(exclude_categories=("Cs", "Cc"))
        options.append(st.text(printable, min_size=1, max_size=20))
    elif hint is bool:
        options.append(st.booleans())
    options.append(wild_values)
    return st.one_of(options)


def _valid_profile(n: int, seed: int) -> list[list[float]]:
    """``n`` points over about 5 m from x = 0.4 m (clear of the rover's start), with walls
    (repeated x) and gaps from the smallest allowed up."""
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(MIN_X_GAP, 10.0 / max(n, 1), max(n - 1, 0))
    gaps[rng.random(gaps.size) < 0.05] = 0.0
    x = 0.4 + np.concatenate([[0.0], np.cumsum(gaps)])[:n]
    return np.column_stack([x, rng.uniform(-0.2, 0.2, n)]).tolist()


numbers = st.one_of(
    st.floats(-20, 120), st.integers(-20, 120), st.floats(allow_nan=True, allow_infinity=True)
)
profile_points = st.one_of(
    st.builds(_valid_profile, st.integers(0, 40), st.integers(0, 2**32 - 1)),
    st.builds(
        _valid_profile,
        st.integers(MAX_PROFILE_POINTS - 5, MAX_PROFILE_POINTS + 5),
        st.integers(0, 2**32 - 1),
    ),
    st.lists(st.lists(numbers, min_size=2, max_size=2), max_size=12),
    st.lists(st.lists(numbers | wild_scalars, max_size=4), max_size=6),
    st.lists(numbers, max_size=6),
    wild_values,
)


# Heightmap files: the shipped one (absolute, so valid from any folder), relative names
# that resolve against the case's folder (none there), and files that are not heightmaps.
heightmap_files = st.one_of(
    st.just(str(scenario_file.SCENARIO_DIR / "heightmap_demo.npy")),
    st.sampled_from(["heightmap_demo.npy", "missing.npy", "map.png", "", "~/x.npy"]),
    st.just(str(scenario_file.SCENARIO_DIR / "step_carpet.toml")),
    st.just(str(scenario_file.SCENARIO_DIR)),
    field_values(str, {}),
)


def terrain_value(name: str, hint: typing.Any, meta: typing.Mapping) -> st.SearchStrategy:
    if name == "points":
        return profile_points
    if name == "file":
        return heightmap_files
    return field_values(hint, meta)


@st.composite
def plain_terrains(draw) -> dict:
    kind = draw(st.sampled_from(sorted(TERRAINS)))
    table: dict[str, typing.Any] = {"type": kind}
    for name, hint, meta in TERRAIN_FIELDS[kind]:
        if draw(st.booleans()):
            table[name] = draw(terrain_value(name, hint, meta))
    return table


@st.composite
def terrains(draw) -> dict:
    """A ``[terrain]`` table, or side tables (sometimes one missing, or beside plain keys)."""
    if draw(st.integers(0, 2)):
        return draw(plain_terrains())
    table = {side: draw(plain_terrains()) for side in ("left", "right") if draw(st.integers(0, 5))}
    if draw(st.integers(0, 5)) == 0:
        table |= {k: v for k, v in draw(plain_terrains()).items() if k != "type"}
    return table


# ----------------------------------------------------------------------------- files
_KEYS = st.one_of(
    st.sampled_from(["colour", "x", "type", "terrain", "ground"]),
    st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=12),
)


@st.composite
def scenario_tables(draw) -> dict:
    """A shipped scenario with up to 6 mutations."""
    base = draw(st.sampled_from(SHIPPED))
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    tables = ["terrain", *SECTIONS]
    for _ in range(draw(st.sampled_from([0, 1, 1, 2, 2, 3, 4, 6]))):
        op = draw(
            st.sampled_from(["set", "set", "set", "terrain", "drop", "add", "retype", "randomize"])
        )
        if op == "set":
            section = draw(st.sampled_from(["", *SECTIONS]))
            name, hint, meta = draw(st.sampled_from(SECTIONS[section] if section else TOP))
            table = raw.setdefault(section, {}) if section else raw
            if isinstance(table, dict):
                table[name] = draw(field_values(hint, meta))
        elif op == "terrain":
            raw["terrain"] = draw(terrains())
        elif op == "drop":
            keys = sorted(raw)
            if keys:
                raw.pop(draw(st.sampled_from(keys)))
        elif op == "randomize":
            raw["randomize"] = draw(randomize_tables())
        elif op == "add":
            where = draw(st.sampled_from(["", *tables]))
            table = raw.setdefault(where, {}) if where else raw
            if isinstance(table, dict):
                table[draw(_KEYS)] = draw(wild_values)
        else:  # a table becomes a value, a value a table, or a table nests deeper
            key = draw(st.sampled_from([*tables, "name", "duration"]))
            raw[key] = draw(st.one_of(wild_scalars, st.builds(lambda v: {"inner": v}, wild_values)))
    return raw


_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if _BARE.fullmatch(key) else _string(key)


def toml_value(value: typing.Any) -> str:
    if isinstance(value, Raw):
        return value.text
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # inf, nan, 1e+300: all TOML
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def toml_document(raw: dict) -> str:
    lines = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for key, table in raw.items():
        if isinstance(table, dict):
            lines.append(f"[{_toml_key(key)}]")
            lines += [f"{_toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


_garbage = st.one_of(st.binary(max_size=100), st.text(max_size=100).map(str.encode))
_tables = scenario_tables().map(lambda raw: toml_document(raw).encode())
files = st.integers(0, 19).flatmap(lambda i: _garbage if i == 0 else _tables)

# ----------------------------------------------------------------------------- --set
_SET_FIELDS = (
    TOP
    + [(f"{s}.{n}", hint, meta) for s, fields in SECTIONS.items() for n, hint, meta in fields]
    + [
        (f"{table}.{n}", h, m)
        for table in ("terrain", "terrain.left", "terrain.right")
        for fields in TERRAIN_FIELDS.values()
        for n, h, m in fields
    ]
    + [
        (f"{table}.type", str, {"choices": tuple(TERRAINS)})
        for table in ("terrain", "terrain.left", "terrain.right")
    ]
)


# ----------------------------------------------------------------------------- [randomize]
RANDOM_KEYS = sorted({k for k, hint, _ in _SET_FIELDS if hint is float} | {"seed", "name"})
half_widths = st.one_of(
    st.floats(0.0, 0.05),
    st.integers(0, 2),
    st.floats(0.0, 30.0).map(lambda p: f"{p}%"),
    st.sampled_from(["5%", "0%", " 2.5 % ", "-5%", "%", "1e400%", "5", -0.01]),
    wild_scalars,
)


@st.composite
def randomize_tables(draw) -> dict:
    """A ``[randomize]`` table: the switch sometimes, and entries for scenario keys (valid or
    not here) or any keys, as quoted dotted keys or nested tables."""
    table: dict[str, typing.Any] = {}
    if draw(st.booleans()):
        table["enabled"] = draw(st.one_of(st.booleans(), wild_scalars))
    for _ in range(draw(st.integers(0, 4))):
        key = draw(st.one_of(st.sampled_from(RANDOM_KEYS), _KEYS))
        value = draw(half_widths)
        *path, name = key.split(".")
        sub = table
        if draw(st.booleans()):  # nested, as TOML reads an unquoted dotted key
            for part in path:
                if not isinstance(sub.get(part, {}), dict):
                    break  # a value on the path: quoted instead
                sub = sub.setdefault(part, {})
            else:
                sub[name] = value
                continue
        table[key] = value
    return table


@st.composite
def override(draw) -> str:
    """``key=value`` for a known key and one of its values, a ``[randomize]`` entry, or
    anything."""
    if draw(st.integers(0, 4)) == 0:
        return draw(st.one_of(st.text(max_size=30), wild_values.map(toml_value)))
    if draw(st.integers(0, 5)) == 0:
        key = draw(st.one_of(st.sampled_from([*RANDOM_KEYS, "enabled"]), _KEYS))
        value = draw(st.one_of(half_widths, st.booleans()))
        text = value if isinstance(value, str) and draw(st.booleans()) else toml_value(value)
        return f"randomize.{key}={text}"
    key, hint, meta = draw(st.sampled_from(_SET_FIELDS))
    value = draw(terrain_value(key.rpartition(".")[2], hint, meta))
    # A string may be given bare (the CLI takes what is not TOML as a string).
    text = value if isinstance(value, str) and draw(st.booleans()) else toml_value(value)
    return f"{key}{draw(st.sampled_from(['=', '=', ' = ', '']))}{text}"


overrides = st.one_of(st.just([]), st.lists(override(), min_size=1, max_size=3))


# ----------------------------------------------------------------------------- contract
def check_load(path: Path, sets: list[str]) -> tuple[str, float]:
    """Load a case and check the contract: (``"valid"`` or ``"error"``, s that
    ``scenario_file.load`` took)."""
    start = time.perf_counter()
    try:
        scenario = scenario_file.load(path, sets)
    except ScenarioError as err:
        seconds = time.perf_counter() - start
        check_message(str(err), path)
        return "error", seconds
    seconds = time.perf_counter() - start
    resolved = path.with_name("resolved.toml")
    resolved.write_text(scenario_file.dumps(scenario))
    again = scenario_file.load(resolved)
    assert scenario_file.to_dict(again) == scenario_file.to_dict(scenario)
    return "valid", seconds


def check_message(message: str, path: Path) -> None:
    assert "\n" not in message and message.isprintable(), repr(message[:200])
    assert message.startswith((f"{path}: ", "--set ")), repr(message[:200])
    assert len(message) <= 400, repr(message[:200])


def run_cli(path: Path, sets: list[str], out: Path) -> tuple[int, str]:
    """``rover_sim.cli.main(["run", ...])`` on a case: (exit code, stderr). A valid case is
    shortened by two more overrides (duration, settle time) so that it runs in a moment.
    NUL cannot be in a command line; ``--set=`` keeps a value that starts with a dash from
    being read as an option."""
    sets = [s.replace("\0", "") for s in sets]
    try:
        rate = scenario_file.load(path, sets).controller.rate
        sets = [*sets, f"duration={max(0.1, 1 / rate)!r}", "sim.settle_time=0.0"]
    except ScenarioError:
        pass
    argv = ["run", str(path), *(f"--set={s}" for s in sets), "--out", str(out)]
    err, logged = io.StringIO(), _Logged()
    logging.getLogger().addHandler(logged)  # absl's handler writes to the real stderr
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(argv)
    except SystemExit as exit_:  # argparse
        code = exit_.code
    finally:
        logging.getLogger().removeHandler(logged)
    return code, "".join(logged.lines) + err.getvalue()


class _Logged(logging.Handler):
    """Warnings logged through ``logging`` (as absl does MuJoCo's), as stderr lines."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"{record.levelname}:{record.name}:{record.getMessage()}\n")
