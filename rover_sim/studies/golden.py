"""The golden check (SPEC section 10): a small set of runs whose medians are committed, so
that a change of the code, the physics or the install that moves a result is seen.

The golden set is package data, ``rover_sim/golden/golden.toml`` (scenarios, controllers,
seeds, overrides for every run, the metrics compared, the tolerance and its reason), and
so is its reference, ``rover_sim/golden/reference.json``: per (scenario, controller,
metric) the median over the seeds with its 95 % bootstrap interval (a success rate: the
rate with Wilson's interval), the golden set it was measured on and the provenance of the
install that measured it. A reference is self-contained: a check reruns exactly the set
it records (:func:`run`, :func:`compare`), so it needs nothing but the reference file.

A measured median passes when it lies within the reference's interval widened by
``tolerance * max(|reference median|, floor)`` on each side (:meth:`Golden.band`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from rover_sim.analysis.stats import Interval, median_ci, proportion_ci
from rover_sim.scene import toml_file
from rover_sim.studies import interrupts, outputs, sweep
from rover_sim.studies.sweep import Study, StudyError, StudyResult

GOLDEN_DIR = Path(str(resources.files("rover_sim") / "golden"))
GOLDEN_FILE = GOLDEN_DIR / "golden.toml"
REFERENCE_FILE = GOLDEN_DIR / "reference.json"
FORMAT = "rover-sim golden reference 1"
KEYS = {"scenarios", "controllers", "seeds", "overrides", "tolerance", "metrics"}


class GoldenError(StudyError):
    """A golden set or reference that cannot be used; the message is one line."""


@dataclass(frozen=True)
class GoldenMetric:
    """A figure of the golden set: ``key`` in summary.json (dotted for a nested value),
    ``floor`` the size below which its changes are noise; ``rate``: a 0/1 outcome,
    estimated as a rate with Wilson's interval instead of a median."""

    name: str
    key: str
    unit: str
    floor: float
    rate: bool = False

    def value(self, summary: dict) -> float:
        """The metric of one run: NaN where the summary lacks it (null or absent), and a
        run that ended in a simulation error did not succeed."""
        if "error" in summary:
            return 0.0 if self.rate else math.nan
        value: Any = summary
        for part in self.key.split("."):
            if not isinstance(value, dict) or part not in value:
                return math.nan
            value = value[part]
        if value is None or isinstance(value, (dict, list, str)):
            return math.nan
        return float(value)

    def estimate(self, values: Sequence[float]) -> Interval:
        """The figure over the seeds' values: median [bootstrap CI], or rate [Wilson]."""
        if not self.rate:
            return median_ci(values)
        e = proportion_ci(values)  # clipped: Wilson's bounds at 0 and 1 carry rounding noise
        return dataclasses.replace(e, lo=min(max(e.lo, 0.0), 1.0), hi=min(max(e.hi, 0.0), 1.0))

    @property
    def heading(self) -> str:
        """The figure's name in a table, with its unit."""
        label = self.name.replace("_", " ")
        return f"{label} ({self.unit})" if self.unit else label


@dataclass(frozen=True)
class Golden:
    """A golden set: what runs (``overrides`` apply to every run) and how its figures
    are judged."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    metrics: tuple[GoldenMetric, ...]
    tolerance: float
    reason: str
    overrides: tuple[str, ...] = ()

    def band(self, metric: GoldenMetric, reference: Interval) -> tuple[float, float]:
        """The range a measured median must lie in: the reference interval (the median
        itself where there is none) widened by ``tolerance * max(|median|, floor)``."""
        lo, hi = reference.lo, reference.hi
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo = hi = reference.value
        widen = self.tolerance * max(abs(reference.value), metric.floor)
        return lo - widen, hi + widen

    def reduced(
        self,
        scenarios: Sequence[str] | None = None,
        controllers: Sequence[str] | None = None,
        seeds: int | None = None,
    ) -> Golden:
        """The set restricted to some of its scenarios and controllers, and to its first
        ``seeds`` seeds."""

        def subset(key: str, chosen: Sequence[str] | None, have: tuple[str, ...]):
            if chosen is None:
                return have
            unknown = [c for c in chosen if c not in have]
            if unknown or not chosen:
                raise GoldenError(f"--{key}: {unknown or 'none'} not in the golden set {have}")
            return tuple(c for c in have if c in chosen)

        if seeds is not None and not 1 <= seeds <= len(self.seeds):
            raise GoldenError(f"--seeds: expected 1 to {len(self.seeds)}, got {seeds}")
        return dataclasses.replace(
            self,
            scenarios=subset("scenarios", scenarios, self.scenarios),
            controllers=subset("controllers", controllers, self.controllers),
            seeds=self.seeds if seeds is None else self.seeds[:seeds],
        )

    def study(self, extra: Sequence[str] = ()) -> Study:
        """The sweep of the set, ``extra`` (``--set``) applied to every run last."""
        return sweep.check_study(
            Study(
                self.scenarios,
                self.controllers,
                self.seeds,
                keep="none",
                overrides=(*self.overrides, *extra),
                source="golden set",
            )
        )

    def to_dict(self) -> dict:
        """The set as a reference records it (:meth:`from_dict` reads it back)."""
        return {
            "scenarios": list(self.scenarios),
            "controllers": list(self.controllers),
            "seeds": list(self.seeds),
            "overrides": list(self.overrides),
            "tolerance": {"relative": self.tolerance, "reason": self.reason},
            "metrics": {
                m.name: {"key": m.key, "unit": m.unit, "floor": m.floor, "rate": m.rate}
                for m in self.metrics
            },
        }

    @classmethod
    def from_dict(cls, raw: Any, where: str) -> Golden:
        """A golden set from golden.toml's tables or a reference's ``golden`` object;
        anything malformed is a :class:`GoldenError` naming ``where`` and the key."""

        def fail(key: str, expected: str) -> None:
            raise GoldenError(f"{where}: {key}: expected {expected}")

        def strings(value: Any, key: str) -> tuple[str, ...]:
            if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
                fail(key, "an array of non-empty strings")
            return tuple(value)

        def number(value: Any, key: str) -> float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
                fail(key, "a non-negative number")
            return float(value)

        if not isinstance(raw, dict):
            fail("golden set", "a table")
        unknown = sorted(set(raw) - KEYS)
        if unknown:
            fail(unknown[0], f"one of {', '.join(sorted(KEYS))} (an unknown key)")
        seeds = raw.get("seeds")
        if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1:
            seeds = list(range(seeds))
        if not (
            isinstance(seeds, list)
            and seeds
            and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
        ):
            fail("seeds", "a count or a non-empty array of integers")
        tolerance = raw.get("tolerance")
        if not isinstance(tolerance, dict) or not isinstance(tolerance.get("reason"), str):
            fail("tolerance", "a table with relative and reason")
        metrics = raw.get("metrics")
        if not isinstance(metrics, dict) or not metrics:
            fail("metrics", "a table of metrics")
        parsed = []
        for name, m in metrics.items():
            if not isinstance(m, dict) or not isinstance(m.get("key"), str):
                fail(f"metrics.{name}", "a table with key, unit and floor")
            unit, rate = m.get("unit", ""), m.get("rate", False)
            if not isinstance(unit, str) or not isinstance(rate, bool):
                fail(f"metrics.{name}", "unit a string and rate true or false")
            floor = number(m.get("floor"), f"metrics.{name}.floor")
            parsed.append(GoldenMetric(name, m["key"], unit, floor, rate))
        return cls(
            scenarios=strings(raw.get("scenarios"), "scenarios"),
            controllers=strings(raw.get("controllers"), "controllers"),
            seeds=tuple(seeds),
            metrics=tuple(parsed),
            tolerance=number(tolerance.get("relative"), "tolerance.relative"),
            reason=tolerance["reason"],
            overrides=strings(raw.get("overrides", []), "overrides"),
        )


def load_golden(path: Path = GOLDEN_FILE) -> Golden:
    """The golden set of a golden.toml."""
    raw = toml_file.read(path, str(path), GoldenError)
    raw.pop("description", None)
    return Golden.from_dict(raw, str(path))


Key = tuple[str, str, str]  # (scenario, controller, metric name)


@dataclass(frozen=True)
class Reference:
    """A golden reference: the set it was measured on, its figures and provenance."""

    golden: Golden
    figures: dict[Key, Interval]
    provenance: dict

    def to_dict(self) -> dict:
        """The reference file's content (:func:`read_reference` reads it back)."""

        def number(x: float) -> float | None:
            return x if math.isfinite(x) else None  # JSON has no NaN

        return {
            "format": FORMAT,
            "golden": self.golden.to_dict(),
            "provenance": self.provenance,
            "figures": [
                {
                    "scenario": s,
                    "controller": c,
                    "metric": m,
                    "median": number(e.value),
                    "lo": number(e.lo),
                    "hi": number(e.hi),
                    "n": e.n,
                }
                for (s, c, m), e in self.figures.items()
            ],
        }


def read_reference(path: Path) -> Reference:
    """A reference file, checked: missing, not JSON or of another format is one line."""
    try:
        raw = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise GoldenError(f"{path}: no such reference; write one with --update") from None
    except OSError as err:
        raise GoldenError(f"{path}: cannot read: {err.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise GoldenError(f"{path}: not a golden reference (not JSON)") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        found = raw.get("format") if isinstance(raw, dict) else None
        raise GoldenError(f"{path}: not a golden reference of format {FORMAT!r} (found {found!r})")
    golden = Golden.from_dict(raw.get("golden"), f"{path}: golden")
    names = {m.name for m in golden.metrics}
    figures = {}
    rows = raw.get("figures")
    if not isinstance(rows, list):
        raise GoldenError(f"{path}: figures: expected an array")
    for i, row in enumerate(rows):
        try:
            key = (row["scenario"], row["controller"], row["metric"])
            if not all(isinstance(k, str) for k in key) or key[2] not in names:
                raise TypeError
            values = [math.nan if row[k] is None else float(row[k]) for k in ("median", "lo", "hi")]
            n = row["n"]
            if isinstance(n, bool) or not isinstance(n, int):
                raise TypeError
        except (KeyError, TypeError, ValueError):
            raise GoldenError(f"{path}: figures[{i}]: not a figure of the golden set") from None
        figures[key] = Interval(*values, n)
    provenance = raw.get("provenance")
    return Reference(golden, figures, provenance if isinstance(provenance, dict) else {})


def run(golden: Golden, extra: Sequence[str], out: str | Path | None, jobs: int) -> StudyResult:
    """Run the golden set (``extra`` overrides last) into ``out``, or a temporary store.
    Rows of another code version in ``out`` are run again: a check measures this code."""
    if out is not None:
        return sweep.run_study(golden.study(extra), out, jobs=jobs, force=True)
    with tempfile.TemporaryDirectory(prefix="rover-sim-golden-") as tmp:
        try:
            return sweep.run_study(golden.study(extra), tmp, jobs=jobs, force=True)
        except interrupts.Interrupted as err:  # the store it names is about to go
            err.kept = "the runs were in a temporary store, now removed (--out DIR keeps them)"
            raise


def measure(golden: Golden, result: StudyResult) -> dict[Key, Interval]:
    """Per (scenario, controller, metric) of the golden set: its estimate over the seeds."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for job, summary in result.outcomes():
        groups.setdefault((job.scenario, job.controller), []).append(summary)
    return {
        (scenario, controller, m.name): m.estimate([m.value(s) for s in summaries])
        for (scenario, controller), summaries in groups.items()
        for m in golden.metrics
    }


def write_reference(reference: Reference, path: Path) -> None:
    """Write ``reference`` to ``path`` whole or not at all."""
    outputs.write_atomic(path, (json.dumps(reference.to_dict(), indent=1) + "\n").encode())


def _fmt(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else "–"


def _interval(e: Interval) -> str:
    return e.format("{:.4g}")


def reference_markdown(reference: Reference) -> str:
    """The reference as a Markdown table, one row per (scenario, controller), and a line
    saying what made it."""
    golden = reference.golden
    metrics = golden.metrics
    lines = [
        "| scenario | controller | " + " | ".join(m.heading for m in metrics) + " |",
        "|" + "---|" * (len(metrics) + 2),
    ]
    pairs = dict.fromkeys((s, c) for s, c, _ in reference.figures)
    for s, c in pairs:
        cells = [_interval(reference.figures.get((s, c, m.name), _NONE)) for m in metrics]
        lines.append(f"| {s} | {c} | " + " | ".join(cells) + " |")
    p = reference.provenance
    versions = ", ".join(f"{k} {v}" for k, v in p.get("versions", {}).items() if v)
    seeds = golden.seeds
    lines += [
        "",
        f"Medians over seeds {seeds[0]} to {seeds[-1]} [95 % bootstrap interval] (success: "
        f"rate [Wilson interval]); tolerance {100 * golden.tolerance:g} % of max(|median|, "
        "floor) beyond the interval. Made by code "
        f"{p.get('code_hash', '?')[:12]} with Python {p.get('python', '?')}, {versions}, on "
        f"{p.get('cpu', '?')} ({p.get('platform', '?')}).",
    ]
    return "\n".join(lines) + "\n"


_NONE = Interval(math.nan, math.nan, math.nan, 0)


@dataclass(frozen=True)
class Row:
    """One compared figure of a check."""

    scenario: str
    controller: str
    metric: GoldenMetric
    reference: Interval
    measured: Interval
    band: tuple[float, float] | None  # None: the reference has no value for it

    @property
    def verdict(self) -> str:
        if self.band is None:
            return "not in the reference"
        if not math.isfinite(self.measured.value):
            return "missing"
        lo, hi = self.band
        return "ok" if lo <= self.measured.value <= hi else "moved"

    @property
    def failed(self) -> bool:
        return self.verdict in ("missing", "moved")

    def cells(self) -> list[str]:
        band = "–" if self.band is None else f"[{_fmt(self.band[0])}, {_fmt(self.band[1])}]"
        verdict = self.verdict
        if verdict == "moved":
            scale = max(abs(self.reference.value), self.metric.floor)
            change = (self.measured.value - self.reference.value) / scale
            verdict = f"**MOVED** ({100 * change:+.0f} % of scale)"
        elif verdict == "missing":
            verdict = "**MISSING**"
        return [
            self.scenario,
            self.controller,
            self.metric.heading,
            _interval(self.reference),
            band,
            _interval(self.measured),
            verdict,
        ]


def compare(reference: Reference, golden: Golden, result: StudyResult) -> list[Row]:
    """Every figure of ``golden`` (the reference's set or part of it) measured by
    ``result``, against the reference; a scenario whose runs all crashed is missing."""
    measured = measure(golden, result)
    names = dict.fromkeys(job.scenario for job in result.jobs)
    rows = []
    for s, c, m in ((s, c, m) for s in names for c in golden.controllers for m in golden.metrics):
        ref = reference.figures.get((s, c, m.name), _NONE)
        band = golden.band(m, ref) if math.isfinite(ref.value) else None
        rows.append(Row(s, c, m, ref, measured.get((s, c, m.name), _NONE), band))
    return rows


def check_markdown(rows: Sequence[Row], golden: Golden) -> str:
    """The check's table, every compared figure, and a line naming what moved."""
    head = ["scenario", "controller", "metric", "reference", "band", "measured", "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row.cells()) + " |" for row in rows]
    failed = [r for r in rows if r.failed]
    compared = [r for r in rows if r.band is not None]
    summary = (
        f"{len(compared) - len(failed)} of {len(compared)} figures within their band (the "
        f"reference interval widened by {100 * golden.tolerance:g} % of max(|median|, floor))"
    )
    if len(compared) < len(rows):
        summary += f"; {len(rows) - len(compared)} not in the reference"
    if failed:
        summary += "; outside: " + ", ".join(
            f"{r.scenario} {r.controller} {r.metric.name}" for r in failed
        )
    return "\n".join([*lines, "", summary + "."]) + "\n"


def provenance_changes(made: dict, now: dict) -> list[str]:
    """What differs between the install that made a reference and this one."""
    changes = []
    for key in ("code_hash", "python", "cpu", "numba_cpu", "platform"):
        if made.get(key) != now.get(key):
            changes.append(f"{key} {made.get(key)} -> {now.get(key)}")
    old, new = made.get("versions", {}), now.get("versions", {})
    for name in sorted(set(old) | set(new)):
        if old.get(name) != new.get(name):
            changes.append(f"{name} {old.get(name)} -> {new.get(name)}")
    return changes
