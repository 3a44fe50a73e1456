"""The comparison tables of a study, and ``compare`` as a study without a grid.

Every metric of :data:`METRICS` is tabulated per (scenario, controller) as median [95 % bootstrap
CI] (success rates: mean with Wilson's interval), with paired differences against the
baseline controller (median [bootstrap CI], Wilcoxon signed-rank test):
seeds are paired across controllers (same sensor noise, same stones), so differences
against the baseline are paired differences. Under the tables, :func:`split_report` says
where a result splits into groups, which a median and its interval do not show. A study
with a grid names its rows ``scenario [key=value,...]``. The runs themselves go through
:mod:`rover_sim.studies.sweep`, which keeps every result in the sweep directory's store.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rover_sim.analysis.stats import Interval, median_ci, paired_difference, proportion_ci, relative
from rover_sim.scene import scenario_file
from rover_sim.scene.terrain import TERRAINS
from rover_sim.studies import outputs
from rover_sim.studies.sweep import Study, StudyResult
from smac.measurement import POSITIONS


@dataclass(frozen=True)
class Metric:
    """A summary figure: ``get`` reads it (SI ``unit``) from a run's summary; the Markdown
    table shows it times ``scale`` in ``shown`` units (the CSV stays SI)."""

    key: str
    label: str
    unit: str
    get: Callable[[dict], float | None]
    fmt: str = "{:.3g}"
    scale: float = 1.0
    shown: str | None = None
    proportion: bool = False  # a 0/1 outcome: rate and Wilson interval, not a median

    @property
    def shown_unit(self) -> str:
        """The unit its tables and figures show ("" for a ratio)."""
        return self.shown if self.shown is not None else self.unit

    @property
    def heading(self) -> str:
        return f"{self.label} ({self.shown_unit})" if self.shown_unit else self.label


def _by_position(position: str) -> Callable[[dict], float]:
    return lambda s: s["slip_mean_abs_by_position_mps"][position]


def _stall(s: dict) -> dict[str, float]:
    return s["stall_time_by_position_s"]


_MM = {"scale": 1000.0}
METRICS = (
    Metric("slip_front", "mean abs slip, front", "m/s", _by_position("front"), **_MM, shown="mm/s"),
    Metric(
        "slip_middle", "mean abs slip, middle", "m/s", _by_position("middle"), **_MM, shown="mm/s"
    ),
    Metric("slip_back", "mean abs slip, back", "m/s", _by_position("back"), **_MM, shown="mm/s"),
    Metric(
        "slip_all",
        "mean abs slip, all",
        "m/s",
        lambda s: s["slip_mean_abs_mps"],
        **_MM,
        shown="mm/s",
    ),
    Metric("slip_distance", "slip distance", "m", lambda s: s["slip_distance_m"]),
    Metric("energy", "energy", "J", lambda s: s["energy_J"]),
    Metric("traverse_time", "traverse time", "s", lambda s: s["traverse_time_s"]),
    Metric("stall_back", "stall time, back", "s", lambda s: _stall(s)["back"]),
    Metric("stall_max", "stall time, max over positions", "s", lambda s: max(_stall(s).values())),
    Metric(
        "mu_required_max", "peak required friction", "", lambda s: s["mu_required_max"], "{:.2f}"
    ),
    Metric(
        "mu_required_p95",
        "required friction, 95th percentile",
        "",
        lambda s: s["mu_required_p95"],
        "{:.2f}",
    ),
    Metric("success", "success rate", "", lambda s: float(s["success"]), "{:.2f}", proportion=True),
    Metric("profile_rmse", "profile RMSE", "m", lambda s: s["profile_rmse_m"], **_MM, shown="mm"),
    Metric("loc_rmse", "localization RMSE", "m", lambda s: s["loc_rmse_m"], **_MM, shown="mm"),
)

# The figures a comparison is judged by: the per-seed plot shows them, and the report says
# when one of them falls into groups (:func:`split_report`).
HEADLINE = (
    "slip_distance",
    "energy",
    "traverse_time",
    "stall_back",
    "stall_max",
    "mu_required_max",
    "mu_required_p95",
)
# A seed counts as stalling in the split report when a position's stall time exceeds this.
# Every step_carpet run stalls its middle and back wheels about 0.6 s while the front wheel
# is pushed up the face; when the back wheels reach theirs, the front and middle wheels
# stall again while the back ones creep up it. At 8ec2880, seeds 0 to 9, the middle wheels
# stalled 1.8 to 5.6 s in every fixed run; in the smac runs 0.8 to 1.2 s in the six that
# slipped least (seeds 2 to 4, measured: back wheels 0.9 to 1.1 s at the face) and 1.5 to
# 2.3 s in the other four (seeds 0 and 1: back wheels 2.1 and 2.5 s at the face). 1.5 s lies
# in the gap; seeds 5 and 6 (1.52 and 1.64 s) sit close above it, so the groups are not
# sharp, and the count near the threshold is the figure to read with care.
STALL_SPLIT_S = 1.5
# The generic test for a headline metric in two groups (:func:`two_groups`): each group
# holds at least a fifth of the seeds and at least this many.
GROUP_MIN = 3


def metric_value(summary: dict, metric: Metric) -> float:
    """The metric of one run; NaN where not computed (null or absent: summaries of other
    code versions differ), and a failed run did not succeed."""
    if "error" in summary:  # an unstable run: no figures, but it did not succeed
        return 0.0 if metric.key == "success" else float("nan")
    try:
        value = metric.get(summary)
    except KeyError:
        return float("nan")
    return float("nan") if value is None else float(value)


def aggregate(summaries: Iterable[dict], baseline: str = "fixed"):
    """Per (scenario, controller): metric -> Interval; and paired differences against the
    baseline controller per (scenario, controller != baseline)."""
    groups: dict[tuple[str, str], dict[int, dict]] = {}
    for s in summaries:
        groups.setdefault((s["scenario"], s["controller"]), {})[s["seed"]] = s
    table, diffs = {}, {}
    for (name, controller), by_seed in groups.items():
        table[name, controller] = {
            m.key: (proportion_ci if m.proportion else median_ci)(
                [metric_value(s, m) for s in by_seed.values()]
            )
            for m in METRICS
        }
        base = groups.get((name, baseline))
        if controller == baseline or base is None:
            continue
        seeds = sorted(set(by_seed) & set(base))
        diffs[name, controller] = {
            m.key: paired_difference(
                [metric_value(by_seed[k], m) for k in seeds],
                [metric_value(base[k], m) for k in seeds],
            )
            for m in METRICS
        }
    return table, diffs


def two_groups(values: Sequence[float]) -> tuple[np.ndarray, np.ndarray] | None:
    """The finite values as two groups (low, high) when they fall into two, else None.

    They do when, sorted, some gap between neighbours is wider than the range of the
    values on either side of it, and each side holds at least a fifth of the values and at
    least GROUP_MIN (so never under 2 * GROUP_MIN values). Simulated (4000 draws each), 20
    values from one normal, lognormal (sigma 1), exponential or uniform distribution pass
    it at most 0.4 % of the time, 10 values 3 to 9 % (uniform the most); 14 and 6 values
    from two normal distributions 6, 8 and 10 standard deviations apart 36, 86 and 99 %.
    """
    x = np.sort(np.asarray(values, dtype=float))
    x = x[np.isfinite(x)]
    least = max(GROUP_MIN, -(-len(x) // 5))
    for j in range(least - 1, len(x) - least):  # low group x[: j + 1], high x[j + 1 :]
        if x[j + 1] - x[j] > max(x[j] - x[0], x[-1] - x[j + 1]):
            return x[: j + 1], x[j + 1 :]
    return None


def split_report(summaries: Iterable[dict]) -> str:
    """Markdown: per (scenario, controller), how many seeds stall longer than
    STALL_SPLIT_S at each wheel position, where at some position some seeds do and some do
    not, and each headline metric whose seeds fall into two groups (:func:`two_groups`)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for s in summaries:
        groups.setdefault((s["scenario"], s["controller"]), []).append(s)
    lines = []
    headline = [m for m in METRICS if m.key in HEADLINE]
    for (name, controller), runs in groups.items():
        counts = []  # per position: seeds stalling longer than the threshold, seeds
        for position in POSITIONS:
            times = np.array([stall_time(s, position) for s in runs])
            times = times[np.isfinite(times)]
            counts.append((position, int((times > STALL_SPLIT_S).sum()), len(times)))
        if any(0 < k < n for _, k, n in counts):
            stalls = [f"{k}/{n} at the {position} wheels" for position, k, n in counts if k]
            lines.append(
                f"- {name}, {controller}: seeds that stall > {STALL_SPLIT_S:g} s: "
                + ", ".join(stalls)
            )
        for m in headline:
            split = two_groups([metric_value(s, m) for s in runs])
            if split is None:
                continue
            parts = [
                f"{len(g)} seeds {m.fmt.format(g[0] * m.scale)} to {m.fmt.format(g[-1] * m.scale)}"
                for g in split
            ]
            unit = m.shown if m.shown is not None else m.unit
            lines.append(
                f"- {name}, {controller}: {m.label} in two groups, {' and '.join(parts)} {unit}"
            )
    head = [
        "Results that split into groups: per scenario and controller, the seeds that stall "
        f"longer than {STALL_SPLIT_S:g} s at each wheel position (where at some position "
        "some do and some do not), and the headline metrics whose seeds fall into two "
        "groups separated by a gap wider than either group's range, each group at least a "
        f"fifth of the seeds and at least {GROUP_MIN}:",
        "",
    ]
    return "\n".join(head + (lines or ["- none"])) + "\n"


def stall_time(summary: dict, position: str) -> float:
    """A run's stall time at one position, s; NaN for a failed run or an older summary."""
    try:
        return float(_stall(summary)[position])
    except KeyError:
        return float("nan")


def _relative(diff: Interval, base: Interval) -> str:
    r = relative(diff, base)
    return f" ({100 * r:+.0f} %)" if np.isfinite(r) else ""


def markdown(table: dict, diffs: dict, baseline: str = "fixed") -> str:
    """Two tables: every metric as median [95 % CI]; differences against the baseline."""
    head = [m.heading for m in METRICS]
    lines = [
        "| scenario | controller | n | " + " | ".join(head) + " |",
        "|" + "---|" * (len(head) + 3),
    ]
    for (name, controller), est in table.items():
        n = max(e.n for e in est.values())
        cells = [est[m.key].scaled(m.scale).format(m.fmt) for m in METRICS]
        lines.append(f"| {name} | {controller} | {n} | " + " | ".join(cells) + " |")
    if diffs:
        lines += [
            "",
            f"Paired differences against `{baseline}`, seed by seed (median [95 % bootstrap CI]; "
            "* = Wilcoxon signed-rank p < 0.05; change relative to the baseline's median in "
            "brackets):",
            "",
            "| scenario | controller | " + " | ".join(head) + " |",
            "|" + "---|" * (len(head) + 2),
        ]
        for (name, controller), est in diffs.items():
            base = table[name, baseline]
            cells = [
                est[m.key].scaled(m.scale).format(m.fmt)
                + ("*" if est[m.key].significant else "")
                + _relative(est[m.key], base[m.key])
                for m in METRICS
            ]
            lines.append(f"| {name} | {controller} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_text(table: dict, diffs: dict, points: Mapping[str, tuple[str, dict]] | None = None) -> str:
    """One row per (kind, scenario, grid point, controller, metric): mean, lo, hi, n.
    ``points`` maps a row label to its scenario name and grid point, whose axes get a
    column each (named by the dotted key) after ``scenario``, which is then the name.
    Rows come in the order of the tables: the study's scenarios, grid points and
    controllers as it lists them."""
    points = points or {}
    axes = list(dict.fromkeys(k for _, point in points.values() for k in point))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        ["kind", "scenario", *axes, "controller", "metric", "unit", "mean", "ci_lo", "ci_hi", "n"]
    )
    for kind, rows in (("value", table), ("diff_vs_baseline", diffs)):
        for (label, controller), est in rows.items():
            name, point = points.get(label, (label, {}))
            where = [name, *(point.get(k, "") for k in axes)]
            for m in METRICS:
                e = est[m.key]
                w.writerow([kind, *where, controller, m.key, m.unit, e.value, e.lo, e.hi, e.n])
    return buf.getvalue()


def _points(summaries: Iterable[dict]) -> dict[str, tuple[str, dict]]:
    """Row label -> (scenario name, grid point), from summaries that carry ``grid``."""
    out = {}
    for s in summaries:
        point = s.get("grid") or {}
        suffix = " [" + ",".join(f"{k}={v}" for k, v in point.items()) + "]"
        out[s["scenario"]] = (s["scenario"].removesuffix(suffix) if point else s["scenario"], point)
    return out


def write_tables(
    summaries: list[dict], out: Path, baseline: str = "fixed", note: str = ""
) -> dict[str, Path]:
    """comparison.md (with ``note`` under its tables), comparison.csv and summaries.json
    (the study's summaries, as :meth:`StudyResult.summaries` gives them) into ``out``."""
    table, diffs = aggregate(summaries, baseline)
    paths = {
        "markdown": out / "comparison.md",
        "csv": out / "comparison.csv",
        "summaries": out / "summaries.json",
    }
    text = markdown(table, diffs, baseline) + "\n" + split_report(summaries)
    text += f"\n{note}" if note else ""
    outputs.write_atomic(paths["markdown"], text.encode())
    outputs.write_atomic(paths["csv"], csv_text(table, diffs, _points(summaries)).encode())
    outputs.write_atomic(paths["summaries"], (json.dumps(summaries, indent=1) + "\n").encode())
    return paths


# Units of the scenario keys whose fields do not state one in their doc ("": none).
UNDOCUMENTED_UNITS = {
    "friction": "",
    "dampratio": "",
    "dmin": "",
    "dmax": "",
    "rolling": "m",
    "timeconst": "s",
    "width": "m",
    "duration": "s",
    "mass": "kg",
}
# Grid keys a lower value of which is harder to cross: the limit is the smallest crossed.
HARDER_WHEN_LOWER = ("friction",)


def key_unit(key: str) -> str | None:
    """The unit of a dotted scenario key: the last comma-separated part of its field's doc
    (a terrain key: of the terrain type that has it), else :data:`UNDOCUMENTED_UNITS`;
    "" for none, None if unknown."""
    *path, leaf = key.split(".")
    if path[:1] == ["terrain"]:
        holders = list(TERRAINS.values())
    else:
        obj = scenario_file.from_dict({})
        for part in path:
            obj = getattr(obj, part, None)
        holders = [obj] if dataclasses.is_dataclass(obj) else []
    for holder in holders:
        for f in dataclasses.fields(holder):
            if f.name == leaf and "doc" in f.metadata:
                # "what it is, UNIT", or "UNIT, a condition" (camera.width: "px, >= height").
                parts = f.metadata["doc"].split(", ")
                return parts[0] if any(c in parts[-1] for c in "<>=") else parts[-1]
    return UNDOCUMENTED_UNITS.get(leaf)


def key_heading(key: str) -> str:
    """A grid key as an axis label: ``terrain.height (m)``, ``ground.friction (–)``."""
    unit = key_unit(key)
    return key if unit is None else f"{key} ({unit or '–'})"


LIMIT_LEVEL = 0.8  # the share of seeds that must cross for a grid value to count as crossed


def success_limits(result: StudyResult, level: float = LIMIT_LEVEL) -> str:
    """Markdown: per numeric grid key, scenario, other keys' values and controller, the
    hardest value at which at least ``level`` of the seeds succeed (a failed run counts
    as no success): the largest, or for :data:`HARDER_WHEN_LOWER` keys (friction) the
    smallest; with the success rate at each value; "" for a study with no numeric grid
    key."""
    success = next(m for m in METRICS if m.key == "success")
    rates: dict[tuple, list[float]] = {}
    for job, summary in result.outcomes():
        rates.setdefault((job.scenario, job.point, job.controller), []).append(
            metric_value(summary, success)
        )
    lines = []
    for k, (key, values) in enumerate(result.study.grid):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            continue
        lower = key.rsplit(".", 1)[-1] in HARDER_WHEN_LOWER
        word = "smallest" if lower else "largest"
        lines += [
            f"{word.capitalize()} {key_heading(key)} crossed by at least {100 * level:.0f} % of "
            "the seeds, and the success rate at each value:",
            "",
            f"| scenario | controller | {word} | " + " | ".join(f"{v:g}" for v in values) + " |",
            "|" + "---|" * (len(values) + 3),
        ]
        groups = {}
        for (name, point, controller), outcomes in rates.items():
            rest = tuple(kv for i, kv in enumerate(point) if i != k)
            groups.setdefault((name, rest, controller), {})[point[k][1]] = float(np.mean(outcomes))
        for (name, rest, controller), by_value in groups.items():
            ok = [v for v in values if by_value.get(v, 0.0) >= level]
            where = name + "".join(f", {kk}={vv}" for kk, vv in rest)
            cells = [f"{by_value[v]:.2f}" if v in by_value else "–" for v in values]
            limit = f"{(min if lower else max)(ok):g}" if ok else "none"
            lines.append(f"| {where} | {controller} | {limit} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def study(
    scenarios: Sequence[str],
    controllers: Sequence[str],
    seeds: int,
    overrides: Sequence[str] = (),
    video: bool = False,
) -> Study:
    """A comparison as a study: no grid, the first seed of each (scenario, controller)
    kept (with ``video``, also rendered and tracked), which keeps a 10-seed comparison of
    every scenario to a few tens of megabytes."""
    from rover_sim.studies.sweep import check_study

    return check_study(
        Study(
            tuple(scenarios),
            tuple(controllers),
            seeds,
            overrides=tuple(overrides),
            video=video,
            source="compare",
        )
    )
