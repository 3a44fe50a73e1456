"""Fill the docs' generated blocks from committed results files: no result number is typed.

    python scripts/generate_docs.py           # rewrite every block that is stale
    python scripts/generate_docs.py --check   # write nothing; exit 1 listing the stale blocks

A generated block in README.md, docs/**/*.md or models/crabli/README.md is::

    <!-- generated: NAME -->
    (Markdown written by the generator NAME; never edit it by hand)
    <!-- /generated -->

NAME is a key of :data:`GENERATORS`: a function of the checkout's root that reads one
committed results file (under docs/results/, or the golden reference) and returns Markdown.
Where that file is not committed yet, the block says which command writes it, so a block is
always what its file gives, and a file that appears, changes or goes makes the block stale.
The results files, and what writes each:

- ``rover_sim/golden/reference.json``: ``rover-sim reproduce --update``;
- ``docs/results/reproduction_summaries.json`` and ``claims.json``: the report section of
  ``rover-sim sweep studies/reproduction.toml --results docs/results`` (the study's
  summaries; each claim with its measured text);
- ``docs/results/slip_sensing.md``: the report section of ``rover-sim sweep
  studies/slip_sensing.toml --results docs/results``, verbatim;
- ``docs/results/sensitivity_step_carpet.json``: the ``summaries.json`` that
  ``rover-sim sweep studies/sensitivity_step_carpet.toml --out DIR`` writes, copied;
- ``docs/results/drive_stiffness.csv``: ``scripts/drive_stiffness.py`` on the sweep of
  ``studies/drive_stiffness.toml``;
- ``docs/results/controllers_tutorial.json``: the ``summaries.json`` of the compare in
  docs/CONTROLLERS.md (``rover-sim compare step_carpet --controllers fixed,smac,climb:make
  --seeds 20 --out DIR``, run beside the tutorial's climb.py), copied;
- ``docs/results/mu_min.csv`` and ``mu_min_controllers.csv``: the limits.csv of
  ``rover-sim sweep studies/mu_min.toml`` and ``studies/mu_min_controllers.toml``, copied;
  ``docs/results/mu_min_variants.md``: ``scripts/linkage_variants.py``, verbatim;
- ``docs/results/throughput.md``, ``study_speed.md`` and ``numerics.md``:
  ``bench/bench_throughput.py``, ``bench_study.py`` and ``bench_numerics.py`` with
  ``--write``, verbatim;
- ``docs/results/controller_benchmark.json``: the ``summaries.json`` that
  ``rover-sim sweep studies/controller_benchmark.toml --out DIR`` writes, copied;
- ``docs/results/controller_steps.json``: ``scripts/controller_steps.py``.
- ``docs/results/architecture.md``: ``scripts/architecture.py --write``, verbatim.

An unknown NAME, or a block that is not closed, is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

from rover_sim.analysis.stats import Interval
from rover_sim.studies import compare, golden, sections
from smac.measurement import POSITIONS

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path("docs") / "results"
BLOCK = re.compile(r"<!-- generated: (?P<name>\S+) -->\n(?P<body>.*?)<!-- /generated -->", re.S)
OPENING = re.compile(r"<!-- generated: (\S+) -->")


class DocError(ValueError):
    """A document whose blocks cannot be filled; the message is one line."""


def _missing(path: Path, writer: str) -> str:
    return f"*Not generated yet: `{path}` is written by {writer}.*\n"


def _summaries(root: Path, name: str) -> list[dict] | None:
    path = root / RESULTS / name
    return json.loads(path.read_text()) if path.is_file() else None


def _relative(diff: Interval, base: Interval) -> str:
    """A paired difference relative to the baseline's median: -54 % [-63, -44]*."""
    if not (math.isfinite(diff.value) and math.isfinite(base.value)) or base.value == 0:
        return "–"
    scale = 100 / abs(base.value)
    star = "*" if diff.significant else ""
    if not math.isfinite(diff.lo):
        return f"{scale * diff.value:+.0f} %{star}"
    return f"{scale * diff.value:+.0f} % [{scale * diff.lo:+.0f}, {scale * diff.hi:+.0f}]{star}"


REPRODUCTION = "`rover-sim sweep studies/reproduction.toml --results docs/results`"


def reproduction_claims(root: Path) -> str:
    """The paper's claims of section 3.4: what the testbed measures, the number that
    decides it against its stated criterion, and the verdict."""
    path = root / RESULTS / "claims.json"
    if not path.is_file():
        return _missing(RESULTS / "claims.json", REPRODUCTION)
    return sections.claims_markdown(json.loads(path.read_text())["claims"])


def reproduction_comparison(root: Path) -> str:
    """Every metric per scenario and controller, the paired differences against fixed, and
    the results that split into groups (seeds that stall, two-group metrics)."""
    summaries = _summaries(root, "reproduction_summaries.json")
    if summaries is None:
        return _missing(RESULTS / "reproduction_summaries.json", REPRODUCTION)
    splits = compare.split_report(summaries)
    return compare.markdown(*compare.aggregate(summaries)) + (f"\n{splits}" if splits else "")


def reproduction_headline(root: Path) -> str:
    """Per scenario: fixed speed's slip distance, SMAC's and the oracle's slip and energy
    relative to it, seed by seed, and the share of fixed and SMAC seeds in which a wheel
    position stalls longer than compare.STALL_SPLIT_S."""
    summaries = _summaries(root, "reproduction_summaries.json")
    if summaries is None:
        return _missing(RESULTS / "reproduction_summaries.json", REPRODUCTION)
    table, diffs = compare.aggregate(summaries)
    lines = [
        "| scenario | n | fixed slip distance (m) | SMAC slip distance | SMAC energy "
        "| oracle slip distance | oracle energy "
        f"| seeds stalling > {compare.STALL_SPLIT_S:g} s (fixed, SMAC) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    stalls: dict[tuple[str, str], list[bool]] = {}
    for summary in summaries:
        times = [t for p in POSITIONS if math.isfinite(t := compare.stall_time(summary, p))]
        key = (summary["scenario"], summary["controller"])
        stalls.setdefault(key, []).append(max(times, default=0.0) > compare.STALL_SPLIT_S)
    for name in sorted({s for s, _ in table}):
        base = table.get((name, "fixed"))
        if base is None:
            continue
        cells = [str(base["slip_distance"].n), base["slip_distance"].format()]
        for controller in ("smac", "oracle"):
            d = diffs.get((name, controller))
            for metric in ("slip_distance", "energy"):
                cells.append("–" if d is None else _relative(d[metric], base[metric]))
        shares = [stalls.get((name, c), []) for c in ("fixed", "smac")]
        cells.append(", ".join(f"{sum(x)}/{len(x)}" if x else "–" for x in shares))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Paired differences against fixed speed, relative to its median, median [95 % "
        "bootstrap interval]; * = Wilcoxon signed-rank p < 0.05.",
    ]
    return "\n".join(lines) + "\n"


GRID = re.compile(r"^(?P<scenario>\S+) \[(?P<point>.*)\]$")


def sensitivity(root: Path) -> str:
    """SMAC against fixed speed on step_carpet per (friction, dampratio) grid point: the
    paired difference of slip distance relative to fixed speed."""
    name = "sensitivity_step_carpet.json"
    summaries = _summaries(root, name)
    if summaries is None:
        return _missing(
            RESULTS / name,
            "`rover-sim sweep studies/sensitivity_step_carpet.toml --out DIR` (its "
            "summaries.json, copied)",
        )
    table, diffs = compare.aggregate(summaries)
    cells: dict[tuple[str, str], str] = {}
    for label, controller in diffs:
        if controller != "smac":
            continue
        point = dict(kv.split("=", 1) for kv in GRID.match(label)["point"].split(","))
        d = diffs[label, controller]["slip_distance"]
        base = table[label, "fixed"]["slip_distance"]
        cells[point["ground.friction"], point["ground.dampratio"]] = _relative(d, base)
    frictions = sorted({f for f, _ in cells}, key=float)
    ratios = sorted({r for _, r in cells}, key=float)
    n = max(e["slip_distance"].n for e in table.values())
    lines = [
        "| friction \\ dampratio | " + " | ".join(ratios) + " |",
        "|---" * (len(ratios) + 1) + "|",
    ]
    for f in frictions:
        lines.append(f"| {f} | " + " | ".join(cells.get((f, r), "–") for r in ratios) + " |")
    lines += [
        "",
        f"SMAC minus fixed slip distance, {n} seeds per point, relative to fixed speed's "
        "median, median [95 % bootstrap interval]; * = Wilcoxon signed-rank p < 0.05.",
    ]
    return "\n".join(lines) + "\n"


def drive_stiffness(root: Path) -> str:
    """SMAC's slip reduction against fixed speed per drive stiffness and current limit."""
    path = root / RESULTS / "drive_stiffness.csv"
    if not path.is_file():
        return _missing(
            RESULTS / "drive_stiffness.csv",
            "`rover-sim sweep studies/drive_stiffness.toml` and `scripts/drive_stiffness.py`",
        )
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    lines = [
        "| current limit (A) | stall torque (N m) | speed-loop bandwidth (Hz) | seeds "
        "| fixed slip (m) | SMAC slip (m) | SMAC's reduction | Wilcoxon p | fixed, SMAC success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    key = lambda r: (float(r["current_limit_A"]), float(r["bandwidth_Hz"]))  # noqa: E731
    for r in sorted(rows, key=key):
        f = {k: float(v) for k, v in r.items() if k != "scenario"}
        lines.append(
            f"| {f['current_limit_A']:.2f} | {f['stall_torque_N_m']:.2f} "
            f"| {f['bandwidth_Hz']:.0f} | {int(f['seeds'])} "
            f"| {f['fixed_slip_m']:.3f} [{f['fixed_slip_lo']:.3f}, {f['fixed_slip_hi']:.3f}] "
            f"| {f['smac_slip_m']:.3f} [{f['smac_slip_lo']:.3f}, {f['smac_slip_hi']:.3f}] "
            f"| {100 * f['reduction']:.0f} % [{100 * f['reduction_lo']:.0f}, "
            f"{100 * f['reduction_hi']:.0f}] | {f['wilcoxon_p']:.2g} "
            f"| {f['fixed_success']:.2f}, {f['smac_success']:.2f} |"
        )
    lines += [
        "",
        "Medians over the seeds [95 % bootstrap interval]; SMAC's reduction is the median "
        "over seeds of 1 - SMAC's slip distance / fixed's, seed by seed; p: Wilcoxon's "
        "signed-rank test of the paired differences.",
    ]
    return "\n".join(lines) + "\n"


def controllers_tutorial(root: Path) -> str:
    """What the tutorial's compare gives: the climb controller against fixed speed."""
    name = "controllers_tutorial.json"
    summaries = _summaries(root, name)
    if summaries is None:
        return _missing(RESULTS / name, "the compare of docs/CONTROLLERS.md (its summaries.json)")
    table, diffs = compare.aggregate(summaries)
    climb = next(c for s, c in diffs if c not in ("fixed", "smac"))
    d, base = diffs["step_carpet", climb], table["step_carpet", "fixed"]

    def change(metric: str) -> str:
        e = d[metric]
        verdict = "significant" if e.significant else "not significant"
        return f"{_relative(e, base[metric])} ({verdict})"

    success = table["step_carpet", climb]["success"]
    crossed = round(success.value * success.n)
    return (
        f"When this tutorial's results were last generated, over {success.n} seeds against "
        f"fixed speed, seed by seed, the climb controller changed the front wheels' mean "
        f"slip by {change('slip_front')}, the middle wheels' by {change('slip_middle')}, the "
        f"back wheels' by {change('slip_back')} and the total slip distance by "
        f"{change('slip_distance')}, relative to fixed speed's median, median [95 % "
        f"bootstrap interval]; {crossed} of {success.n} seeds crossed the step.\n"
    )


def golden_reference(root: Path) -> str:
    """The committed golden reference, as a table."""
    path = root / "rover_sim" / "golden" / "reference.json"
    if not path.is_file():
        return _missing(path.relative_to(root), "`rover-sim reproduce --update`")
    return golden.reference_markdown(golden.read_reference(path))


def _verbatim(root: Path, name: str, writer: str) -> str:
    """docs/results/NAME.md as WRITER writes it."""
    path = root / RESULTS / f"{name}.md"
    if not path.is_file():
        return _missing(RESULTS / f"{name}.md", writer)
    return path.read_text().strip("\n") + "\n"


MU_MIN_SEARCH = "`rover-sim sweep studies/mu_min.toml --out DIR`, whose limits.csv it is"
MU_MIN_CONTROLLERS = (
    "`rover-sim sweep studies/mu_min_controllers.toml --out DIR`, whose limits.csv it is"
)


def _limits(root: Path, name: str) -> list[dict] | None:
    """A search study's limits.csv, committed as docs/results/NAME.csv: numbers as floats,
    empty cells as None, h/r from the step height and the model's wheel radius."""
    from rover_sim.scene.geometry import rover_geometry

    path = root / RESULTS / f"{name}.csv"
    if not path.is_file():
        return None
    r = rover_geometry().wheel_radius
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            for key in ("terrain.height", "limit", "failed_below", "lowest_success", "runs"):
                row[key] = float(row[key]) if row[key] else None
            row["h_over_r"] = round(row["terrain.height"] / r, 2)
            rows.append(row)
    return rows


def _mu(row: dict) -> str:
    """A limit's cell: µ_min, or that no friction up to the search's ceiling climbed."""
    if row["runs"] is None:
        return "– (a run crashed)"
    return "not climbed" if row["limit"] is None else f"{row['limit']:.2f}"


def mu_min(root: Path) -> str:
    """The minimum-friction search at the paper's 8 cm step, with the climbing margins
    against the carpet preset."""
    from rover_sim.scene.materials import MATERIALS

    rows = _limits(root, "mu_min")
    if rows is None:
        return _missing(RESULTS / "mu_min.csv", MU_MIN_SEARCH)
    carpet = MATERIALS["carpet"].friction
    lines = [
        f"µ_min to climb the paper's 8 cm step (h/r = 1.23), bisected to 0.01 and checked "
        f"above (`studies/mu_min.toml`, every tested µ in docs/results/mu_min.csv); margin = "
        f"µ_carpet / µ_min with the carpet preset µ_carpet = {carpet:.2f}; bracket: the "
        "failed µ under µ_min and µ_min:",
        "",
        "| suspension | controller | µ_min | µ_carpet / µ_min | bracket | lowest µ that climbed "
        "| runs |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row["terrain.height"] != 0.08:
            continue
        climbed = row["limit"] is not None
        margin = f"{carpet / row['limit']:.2f}" if climbed else "0"
        below = "–" if row["failed_below"] is None else f"{row['failed_below']:.2f}"
        bracket = f"({below}, {row['limit']:.2f}]" if climbed else "–"
        low = "–" if row["lowest_success"] is None else f"{row['lowest_success']:.2f}"
        runs = "–" if row["runs"] is None else f"{row['runs']:.0f}"
        lines.append(
            f"| {row['rover.suspension']} | {row['controller']} | {_mu(row)} | {margin} | "
            f"{bracket} | {low} | {runs} |"
        )
    return "\n".join(lines) + "\n"


def _mu_min_grid(rows: list[dict], columns: list[tuple[str, str]], title: str) -> str:
    """µ_min per h/r (rows) and (suspension, controller) (columns)."""
    by = {(r["rover.suspension"], r["controller"], r["h_over_r"]): r for r in rows}
    lines = [
        title,
        "",
        "| h/r | " + " | ".join(f"{s}, {c}" for s, c in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for q in sorted({r["h_over_r"] for r in rows}):
        cells = [_mu(by[s, c, q]) if (s, c, q) in by else "–" for s, c in columns]
        lines.append(f"| {q:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pairs(rows: list[dict]) -> list[tuple[str, str]]:
    """(suspension, controller) in the study's order."""
    return list(dict.fromkeys((r["rover.suspension"], r["controller"]) for r in rows))


def mu_min_sweep(root: Path) -> str:
    """The minimum friction against step height, fixed speed and SMAC."""
    rows = _limits(root, "mu_min")
    if rows is None:
        return _missing(RESULTS / "mu_min.csv", MU_MIN_SEARCH)
    title = (
        "µ_min against step height, bisected to 0.01 (`studies/mu_min.toml`, every tested µ "
        "in docs/results/mu_min.csv; not climbed: no µ up to 3):"
    )
    return _mu_min_grid(rows, _pairs(rows), title)


def mu_min_controllers(root: Path) -> str:
    """The minimum friction of every shipped controller at h/r = 1.0, 1.23 and 2.0: a row
    per controller, a column per suspension and h/r."""
    rows = _limits(root, "mu_min_controllers")
    if rows is None:
        return _missing(RESULTS / "mu_min_controllers.csv", MU_MIN_CONTROLLERS)
    by = {(r["controller"], r["rover.suspension"], r["h_over_r"]): r for r in rows}
    columns = list(dict.fromkeys((r["rover.suspension"], r["h_over_r"]) for r in rows))
    lines = [
        "µ_min of every controller, bisected to 0.01 on studies/mu_min.toml's runs with five "
        "checks above each result (`studies/mu_min_controllers.toml`, every tested µ in "
        "docs/results/mu_min_controllers.csv; not climbed: neither at the carpet preset 1.1 "
        "nor at 3):",
        "",
        "| controller | " + " | ".join(f"{s}, h/r {q:.2f}" for s, q in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for controller in dict.fromkeys(r["controller"] for r in rows):
        cells = [_mu(by[controller, s, q]) if (controller, s, q) in by else "–" for s, q in columns]
        lines.append(f"| {controller} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def mu_min_variants(root: Path) -> str:
    """The same bisection for the fixed parallelogram rover under other model choices."""
    return _verbatim(root, "mu_min_variants", "`scripts/linkage_variants.py`")


def slip_sensing(root: Path) -> str:
    """The slip-sensing study's answer, the issue's figures and every table."""
    return _verbatim(
        root,
        "slip_sensing",
        "`rover-sim sweep studies/slip_sensing.toml --results docs/results`",
    )


def throughput(root: Path) -> str:
    """The closed loop's time against physics-only stepping of the same runs."""
    return _verbatim(root, "throughput", "`bench/bench_throughput.py --write`")


def study_speed(root: Path) -> str:
    """A study's wall time beside the physics time of its runs."""
    return _verbatim(root, "study_speed", "`bench/bench_study.py --write`")


def numerics(root: Path) -> str:
    """How numpy's SIMD code for the CPU changes its functions' last bits and a run."""
    return _verbatim(root, "numerics", "`bench/bench_numerics.py --write`")


BENCHMARK = (
    "`rover-sim sweep studies/controller_benchmark.toml --out DIR` (its summaries.json, copied)"
)
# The benchmark's figures per controller: (metric key, how its cell is formatted).
BENCHMARK_METRICS = (
    ("slip_distance", "{:.3f}"),
    ("energy", "{:.1f}"),
    ("traverse_time", "{:.1f}"),
    ("mu_required_max", "{:.2f}"),
    ("mu_required_p95", "{:.2f}"),
)


def controller_benchmark(root: Path) -> str:
    """Per scenario, every controller of the benchmark: seeds that crossed, and each
    figure's median [95 % interval] with its paired difference against fixed speed."""
    name = "controller_benchmark.json"
    summaries = _summaries(root, name)
    if summaries is None:
        return _missing(RESULTS / name, BENCHMARK)
    table, diffs = compare.aggregate(summaries)
    metrics = {m.key: m for m in compare.METRICS}
    seeds = max(e["success"].n for e in table.values())
    head = [metrics[k].heading for k, _ in BENCHMARK_METRICS]
    lines = [
        f"{seeds} randomized seeds per scenario and controller, paired by seed. Each cell: "
        "the median over the seeds [95 % bootstrap interval]; under it, for every "
        "controller but fixed, the paired difference against fixed speed relative to "
        "fixed's median, median [95 % bootstrap interval], * = Wilcoxon signed-rank "
        "p < 0.05. Traverse times are over the seeds that crossed.",
        "",
    ]
    for scenario in dict.fromkeys(s for s, _ in table):
        lines += [
            f"**{scenario}**",
            "",
            "| controller | crossed | " + " | ".join(head) + " |",
            "|---" * (len(head) + 2) + "|",
        ]
        base = table[scenario, "fixed"]
        for (s, controller), est in table.items():
            if s != scenario:
                continue
            success = est["success"]
            cells = [f"{round(success.value * success.n)} of {success.n}"]
            d = diffs.get((scenario, controller))
            for key, fmt in BENCHMARK_METRICS:
                cell = est[key].format(fmt)
                if d is not None:
                    cell += f"<br>{_relative(d[key], base[key])}"
                cells.append(cell)
            lines.append(f"| {controller} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def controller_steps(root: Path) -> str:
    """Per scenario and controller (seed 0): the chassis speed against the command and the
    time command() took per control step."""
    path = root / RESULTS / "controller_steps.json"
    if not path.is_file():
        return _missing(RESULTS / "controller_steps.json", "`scripts/controller_steps.py`")
    runs = json.loads(path.read_text())["runs"]
    lines = [
        "| scenario | controller | mode | chassis speed: median / mean / peak (m/s) "
        "| command() wall: median / p99 (ms) | command() CPU: median / p99 (ms) |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        note = " (ended: " + r["error"] + ")" if "error" in r else ""
        lines.append(
            f"| {r['scenario']} | {r['controller']} | {r['mode']} "
            f"| {r['speed_median_mps']:.4f} / {r['speed_mean_mps']:.4f} / "
            f"{r['speed_max_mps']:.3f}{note} "
            f"| {r['command_wall_ms_median']:.2f} / {r['command_wall_ms_p99']:.2f} "
            f"| {r['command_cpu_ms_median']:.2f} / {r['command_cpu_ms_p99']:.2f} |"
        )
    speeds = sorted({r["command_speed_mps"] for r in runs})
    lines += [
        "",
        f"Commanded speed {', '.join(f'{v:g}' for v in speeds)} m/s. The median chassis "
        "speed is over the control steps after the first second; the mean is the distance "
        "over the run's time; the peak, the largest over one control step.",
    ]
    return "\n".join(lines) + "\n"


def architecture(root: Path) -> str:
    """The size figures and how many files everyday changes touch."""
    return _verbatim(root, "architecture", "`scripts/architecture.py --write`")


GENERATORS: dict[str, Callable[[Path], str]] = {
    "reproduction_claims": reproduction_claims,
    "drive_stiffness": drive_stiffness,
    "reproduction_comparison": reproduction_comparison,
    "reproduction_headline": reproduction_headline,
    "sensitivity": sensitivity,
    "controllers_tutorial": controllers_tutorial,
    "golden_reference": golden_reference,
    "mu_min": mu_min,
    "mu_min_variants": mu_min_variants,
    "mu_min_sweep": mu_min_sweep,
    "mu_min_controllers": mu_min_controllers,
    "slip_sensing": slip_sensing,
    "throughput": throughput,
    "study_speed": study_speed,
    "numerics": numerics,
    "controller_benchmark": controller_benchmark,
    "controller_steps": controller_steps,
    "architecture": architecture,
}


def documents(root: Path) -> list[Path]:
    """Every document that may hold generated blocks (docs/results/ holds their sources)."""
    docs = [p for p in sorted((root / "docs").rglob("*.md")) if root / RESULTS not in p.parents]
    return [root / "README.md", *docs, root / "models" / "crabli" / "README.md"]


def fill(text: str, root: Path, where: str) -> tuple[str, list[str]]:
    """``text`` with every block regenerated, and the names of those that changed."""
    opened = OPENING.findall(text)
    blocks = list(BLOCK.finditer(text))
    if len(opened) != len(blocks) or text.count("<!-- /generated -->") != len(blocks):
        raise DocError(f"{where}: a generated block is not closed by <!-- /generated -->")
    unknown = sorted({m["name"] for m in blocks} - set(GENERATORS))
    if unknown:
        raise DocError(
            f"{where}: unknown generated block {unknown}; known: {', '.join(GENERATORS)}"
        )
    stale, cache, out, last = [], {}, [], 0
    for m in blocks:
        name = m["name"]
        if name not in cache:
            cache[name] = GENERATORS[name](root)
        if m["body"] != cache[name]:
            stale.append(name)
        out += [text[last : m.start("body")], cache[name]]
        last = m.end("body")
    out.append(text[last:])
    return "".join(out), stale


def stale_blocks(root: Path = ROOT, write: bool = False) -> list[str]:
    """``FILE: NAME`` for every stale block of the checkout at ``root``; with ``write``,
    the documents are rewritten with every block filled, once every block could be."""
    found, changed = [], {}
    for path in documents(root):
        text = path.read_text()
        new, stale = fill(text, root, str(path.relative_to(root)))
        found += [f"{path.relative_to(root)}: {name}" for name in stale]
        if new != text:
            changed[path] = new
    for path, new in changed.items() if write else ():
        path.write_text(new)
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    args = parser.parse_args()
    try:
        stale = stale_blocks(ROOT, write=not args.check)
    except (DocError, golden.GoldenError, json.JSONDecodeError, OSError, KeyError) as err:
        print(f"generate_docs: error: {err}", file=sys.stderr)
        return 2
    for line in stale:
        print(f"{'stale' if args.check else 'rewrote'}: {line}")
    if args.check and stale:
        print("run python scripts/generate_docs.py to regenerate them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
