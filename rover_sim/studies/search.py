"""A study's ``[search]``: the smallest value of one scenario key from which the runs
succeed, per scenario, grid point and controller (a *line*), found by bisection on a grid
of ``resolution`` (rover_sim.studies.sweep runs it; studies/README.md)::

    [search]
    key = "ground.friction"
    low = 0.05           # the bracket's lower end
    high = 1.1           # its upper end, first tried
    ceiling = 3.0        # raised by raise_by until a value succeeds, at most to ceiling
    raise_by = 0.1
    resolution = 0.01
    checks = [1, 2, 3]   # grid steps above a bisection's result that must succeed too
    criterion = "success"

A value succeeds when every seed's run at it succeeds (a failed run does not). Near a
threshold success need not be monotone in the value, so each bisection's result is
checked at ``checks`` grid steps above it and at ``high``, and the bisection restarts above
any that fails: the limit is the lowest grid value from which every tested value
succeeded, the grid value below it failed.

:func:`decide` is the protocol as a pure function of the outcomes known so far: it says
which values to run next, or the line's result. Replaying it over stored outcomes gives
the same decisions, so a resumed search runs only what is missing.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from rover_sim.studies.store import StudyError

# Grid steps above a bisection's result that must succeed too: every step up to ten (a
# threshold that is not monotone flips within a few steps), then farther out.
CHECKS = (*range(1, 11), 20, 30)
CRITERIA = ("success",)
MAX_STEPS = 1_000_000  # grid values between low and ceiling


@dataclass(frozen=True)
class Search:
    """A checked ``[search]`` table; ``low``, ``high`` and ``ceiling`` count as their
    nearest grid values (multiples of ``resolution``)."""

    key: str
    low: float
    high: float
    resolution: float
    ceiling: float
    raise_by: float
    checks: tuple[int, ...] = CHECKS
    criterion: str = "success"

    def index(self, value: float) -> int:
        return round(value / self.resolution)

    def value(self, k: int) -> float:
        """Grid value ``k`` (rounded: 57 x 0.01 is 0.57, not 0.5700000000000001)."""
        return round(k * self.resolution, 10)


KEYS = ("key", "low", "high", "resolution", "ceiling", "raise_by", "checks", "criterion")


def from_table(table: Any, where: str) -> Search:
    """The ``[search]`` table checked; ``where`` names the study file in errors."""

    def fail(key: str, expected: str, got: Any) -> None:
        raise StudyError(f"{where}: search.{key}: expected {expected}, got {got!r}")

    if not isinstance(table, dict):
        raise StudyError(f"{where}: search: expected a table (key, low, high, resolution)")
    for key in table:
        if key not in KEYS:
            raise StudyError(f"{where}: search.{key}: unknown key; allowed: {', '.join(KEYS)}")
    for key in ("key", "low", "high", "resolution"):
        if key not in table:
            raise StudyError(f"{where}: search.{key}: missing")
    key = table["key"]
    if not isinstance(key, str) or not key.strip():
        fail("key", "a dotted scenario key", key)
    numbers = {}
    for name in ("low", "high", "resolution", "ceiling", "raise_by"):
        value = table.get(name, {"ceiling": table["high"], "raise_by": 0.1}.get(name))
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            fail(name, "a number", value)
        if not math.isfinite(value):
            fail(name, "a finite number", value)
        numbers[name] = float(value)
    for name in ("resolution", "raise_by"):
        if numbers[name] <= 0:
            fail(name, "a number above 0", numbers[name])
    if not numbers["low"] < numbers["high"] <= numbers["ceiling"]:
        raise StudyError(
            f"{where}: search: expected low < high <= ceiling, got {numbers['low']:g}, "
            f"{numbers['high']:g}, {numbers['ceiling']:g}"
        )
    if (numbers["ceiling"] - numbers["low"]) / numbers["resolution"] > MAX_STEPS:
        fail(
            "resolution",
            f"at most {MAX_STEPS} grid values from low to ceiling",
            numbers["resolution"],
        )
    checks = table.get("checks", list(CHECKS))
    if not (
        isinstance(checks, list)
        and all(isinstance(c, int) and not isinstance(c, bool) and c > 0 for c in checks)
        and len(set(checks)) == len(checks)
    ):
        fail("checks", "an array of distinct grid steps above 0", checks)
    criterion = table.get("criterion", "success")
    if criterion not in CRITERIA:
        fail("criterion", " or ".join(repr(c) for c in CRITERIA), criterion)
    key = ".".join(part.strip() for part in key.split("."))
    return Search(key, **numbers, checks=tuple(checks), criterion=criterion)


class Pending(NamedTuple):
    """Grid values (indices) to run before the protocol can go on."""

    values: tuple[int, ...]


class Found(NamedTuple):
    """A line's result: ``limit`` the lowest grid value from which every tested value
    succeeded (None: not even ``ceiling`` did); ``tested`` every grid value the protocol
    ran, with its outcome, in the order it asked for them."""

    limit: int | None
    tested: dict[int, bool]

    @property
    def below(self) -> int | None:
        """The largest failed value under the limit: with the limit, the bracket."""
        if self.limit is None:
            return None
        failed = [k for k, ok in self.tested.items() if not ok and k < self.limit]
        return max(failed) if failed else None

    @property
    def lowest_success(self) -> int | None:
        ok = [k for k, ok in self.tested.items() if ok]
        return min(ok) if ok else None


class _Need(Exception):
    def __init__(self, values: tuple[int, ...]):
        self.values = values


def decide(search: Search, known: Mapping[int, bool]) -> Pending | Found:
    """The next grid values to run, or the result, given the outcomes ``known`` (grid
    index -> succeeded). Only the outcomes the protocol asks for count, in its order, so
    extra known values (another study's) do not change its path."""
    asked: dict[int, bool] = {}

    def test(*ks: int) -> list[bool]:
        missing = tuple(k for k in ks if k not in known)
        if missing:
            raise _Need(missing)
        for k in ks:
            asked[k] = known[k]
        return [known[k] for k in ks]

    try:
        return Found(_protocol(search, test, asked), asked)
    except _Need as need:
        return Pending(need.values)


def _protocol(search: Search, test: Callable[..., list[bool]], asked: dict[int, bool]):
    lo, top = search.index(search.low), search.index(search.ceiling)
    start = hi = search.index(search.high)
    step = max(1, search.index(search.raise_by))
    # The bracket's upper end rises only until a value succeeds, so that every run lies
    # where it says something about values like ``high``.
    while not test(hi)[0] and hi < top:
        hi = min(hi + step, top)
    if not asked[hi]:
        return None
    if test(lo)[0]:
        return lo
    lo = max(k for k, ok in asked.items() if not ok and k < hi)
    while True:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if test(mid)[0] else (mid, hi)
        checks = sorted(k for k in {hi + c for c in search.checks} | {start} if hi < k <= top)
        failed = [k for k, ok in zip(checks, test(*checks)) if not ok]
        if not failed:
            return hi
        lo = max(failed)
        above = [k for k, ok in asked.items() if ok and k > lo]
        if not above:  # every success lies below a failure: no value holds up to ceiling
            return None
        hi = min(above)


def run_line(search: Search, succeeds: Callable[[float], bool]) -> Found:
    """The protocol run in this process, one value at a time: ``succeeds(value)`` runs it
    (for studies outside the sweep engine, such as model variants)."""
    known: dict[int, bool] = {}
    while isinstance(step := decide(search, known), Pending):
        for k in step.values:
            known[k] = succeeds(search.value(k))
    return step


def limits(spec: Search, found: Sequence[tuple[Any, Found | None]]) -> list[dict]:
    """One row per line (``found``: a study's lines, each with a ``scenario`` name, a grid
    ``point`` and a ``controller``, and its result): the limit (None: none up to ceiling),
    the failed value under it, the lowest value that succeeded, the number of values run,
    and every value run by outcome. A line without a result (a run crashed) has no
    limit and ``runs`` None."""
    rows = []
    for line, result in found:
        row = {"scenario": line.scenario, **dict(line.point), "controller": line.controller}
        tested = {} if result is None else result.tested

        def value(k: int | None) -> float | None:
            return None if k is None else spec.value(k)

        row |= {
            "limit": None if result is None else value(result.limit),
            "failed_below": None if result is None else value(result.below),
            "lowest_success": None if result is None else value(result.lowest_success),
            "runs": None if result is None else len(tested),
            "succeeded": " ".join(f"{spec.value(k):g}" for k in sorted(tested) if tested[k]),
            "failed": " ".join(f"{spec.value(k):g}" for k in sorted(tested) if not tested[k]),
        }
        rows.append(row)
    return rows


def limits_markdown(spec: Search, rows: Sequence[dict], grid_keys: Sequence[str]) -> str:
    """The limits table (limits.md): per scenario, grid point and controller, the limit and
    the tested values that bracket it."""

    def cell(v: float | None) -> str:
        return "–" if v is None else f"{v:g}"

    lines = [
        f"Smallest {spec.key} from which every run succeeds ({spec.criterion}), bisected to "
        f"{spec.resolution:g} between {spec.low:g} and {spec.high:g} (raised to at most "
        f"{spec.ceiling:g}) and checked at {len(spec.checks)} values above; bracket: the "
        "failed value under it and the limit:",
        "",
        "| scenario | "
        + "".join(f"{k} | " for k in grid_keys)
        + "controller | limit | bracket | lowest success | runs |",
        "|---" * (len(grid_keys) + 6) + "|",
    ]
    for row in rows:
        if row["runs"] is None:
            limit, bracket = "– (a run crashed)", "–"
        elif row["limit"] is None:
            limit, bracket = f"> {spec.ceiling:g} (none)", "–"
        else:
            limit = f"{row['limit']:g}"
            bracket = f"({cell(row['failed_below'])}, {limit}]"
        cells = [row["scenario"], *(str(row[k]) for k in grid_keys), row["controller"]]
        cells += [limit, bracket, cell(row["lowest_success"]), cell(row["runs"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def limits_csv(rows: Sequence[dict]) -> bytes:
    """limits.csv: the rows of :func:`limits`, empty cells for None."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in rows)
    return buf.getvalue().encode()
