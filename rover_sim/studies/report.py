"""``report.html``: one page that ties a study's output folder together (compare, sweep,
reproduce), written from the Jinja2 template ``templates/report.html.j2``.

The page is self-contained: every figure and video is linked by its path relative to the
folder, so the folder can be zipped and opened anywhere, and nothing is fetched from the
network. It holds the provenance of the page and of the study's rows; per scenario (and
grid point) the table of medians with their intervals and the paired differences, the
forest plot and per-seed strips (``figures.run_figures``), the run figures as thumbnails
that open full size, and the first seed's video of each controller; per sweep the
heatmaps, climbing-limit curves and grid figures (``figures.sweep_figures``,
``figures.grid_figures``) and the limits table; and every failed run with its one-line
error. Only files that exist are shown: a study draws what it has.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

import jinja2

from rover_sim.sim import provenance
from rover_sim.studies import outputs
from rover_sim.studies.compare import METRICS, aggregate
from rover_sim.studies.sweep import Job, StudyResult

TEMPLATE = "report.html.j2"
REPORT = "report.html"
# The paper's figures in the order the page shows them, with their captions; a one-sided
# terrain adds each figure's right-side twin (``_right``).
RUN_FIGURES = (
    ("fig3_beliefs", "Figure 3: beliefs of the SMAC run"),
    ("fig5_profile", "Figure 5: profiled against true wheel-center paths"),
    ("fig6_front_wheel", "Figure 6: front wheel x and z against time"),
    ("fig7_wheel_speeds", "Figure 7: commanded, ideal no-slip and actual wheel speeds"),
    ("slip_velocity", "Slip velocity against time"),
)
PROVENANCE_KEYS = ("package", "git_revision", "git_dirty", "code_hash", "python", "platform")
PROVENANCE_KEYS += ("cpu", "numba_cpu", "command", "utc")


def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("rover_sim.studies", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _href(out: Path, path: Path) -> str:
    """The URL of a file in the folder, relative to report.html."""
    return quote(path.relative_to(out).as_posix())


def _figure(out: Path, path: Path, caption: str) -> dict | None:
    return {"src": _href(out, path), "caption": caption} if path.is_file() else None


def _video(result: StudyResult, job: Job) -> dict | None:
    """The job's kept video, if its own successful row made it."""
    folder = result.kept_folder(job)
    path = None if folder is None else folder / "video.mp4"
    if path is None or not path.is_file():
        return None
    summary = result.rows[job.run_id]["summary"]
    return {
        "src": _href(result.out, path),
        "controller": job.controller,
        "seed": job.seed,
        "duration": float(summary["sim_time_s"]),
        "folder": quote(job.folder),
    }


def _tables(summaries: list[dict], baseline: str) -> dict:
    """The group's rows of the comparison table and of its paired differences."""
    table, diffs = aggregate(summaries, baseline)
    values = [
        {
            "controller": controller,
            "n": max(e.n for e in est.values()),
            "cells": [est[m.key].scaled(m.scale).format(m.fmt) for m in METRICS],
        }
        for (_, controller), est in table.items()
    ]
    differences = [
        {
            "controller": controller,
            "cells": [
                (est[m.key].scaled(m.scale).format(m.fmt), est[m.key].significant) for m in METRICS
            ],
        }
        for (_, controller), est in diffs.items()
    ]
    return {"values": values, "diffs": differences}


def _groups(result: StudyResult) -> list[dict]:
    by_group: dict[str, list[Job]] = collections.defaultdict(list)
    for job in result.jobs:
        by_group[job.group_folder].append(job)
    rows = {job.run_id: summary for job, summary in result.outcomes()}
    baseline = result.study.controllers[0]
    out = result.out
    groups = []
    for folder, jobs in by_group.items():
        figures = out / "figures" / folder
        summaries = [rows[j.run_id] for j in jobs if j.run_id in rows]
        first: dict[str, Job] = {}
        for job in jobs:
            if job.folder is not None:
                first.setdefault(job.controller, job)
        thumbs = [
            _figure(out, figures / f"{name}{suffix}.png", caption + note)
            for name, caption in RUN_FIGURES
            for suffix, note in (("", ""), ("_right", " (right side)"))
        ]
        groups.append(
            {
                "label": jobs[0].label,
                "anchor": outputs.slug(folder),
                "tables": _tables(summaries, baseline) if summaries else None,
                "forest": _figure(out, figures / "forest.png", "Paired differences"),
                "seeds": _figure(out, figures / "seeds.png", "Every seed"),
                "thumbs": [t for t in thumbs if t],
                "videos": [v for v in (_video(result, j) for j in first.values()) if v],
            }
        )
    return groups


def _sweep_figures(result: StudyResult) -> list[dict]:
    """Per scenario: its heatmaps, climbing-limit curves and metric-against-key figures."""
    out = result.out
    if not result.study.grid:
        return []
    names = dict.fromkeys(job.scenario for job in result.jobs)
    found = []
    for name in names:
        folder = out / "figures" / outputs.slug(name)
        pngs = sorted(folder.glob("*.png")) if folder.is_dir() else []
        # (file name prefix, heading, drawn at full width rather than as thumbnails)
        kinds = [
            ("heatmap_", "Heatmaps over two grid keys", True),
            ("limit_", "Climbing limit: success rate against a grid key", False),
            ("", "Every metric against a grid key", False),
        ]
        sections = []
        taken: set[Path] = set()
        for prefix, heading, wide in kinds:
            picked = [p for p in pngs if p.name.startswith(prefix) and p not in taken]
            taken.update(picked)
            if picked:
                figures = [_figure(out, p, p.stem) for p in picked]
                sections.append({"heading": heading, "figures": figures, "wide": wide})
        if sections:
            found.append({"scenario": name, "sections": sections})
    return found


def _row_provenance(result: StudyResult) -> list[dict]:
    """The code versions that made the study's rows: code hash, revision and row count."""
    counts: collections.Counter = collections.Counter()
    for row in result.rows.values():
        made = (row.get("summary") or {}).get("provenance") or {}
        counts[row.get("code_version"), made.get("git_revision"), made.get("package")] += 1
    return [
        {"code_hash": code, "git_revision": rev, "package": pkg, "rows": n}
        for (code, rev, pkg), n in counts.most_common()
    ]


def write(
    result: StudyResult,
    title: str,
    tables: Sequence[tuple[str, str]] = (),
) -> Path:
    """Write ``report.html`` into the study's folder; ``tables``: (heading, Markdown or
    text file name in the folder) shown verbatim, as limits.md or check.md."""
    out = result.out
    made = provenance.provenance()
    extra = [
        {"heading": heading, "name": name, "text": (out / name).read_text()}
        for heading, name in tables
        if (out / name).is_file()
    ]
    links = [
        name
        for name in ("comparison.md", "comparison.csv", "summaries.json", "results.sqlite")
        if (out / name).is_file()
    ]
    html = (
        _environment()
        .get_template(TEMPLATE)
        .render(
            title=title,
            study=result.study,
            provenance=[(k, made.get(k)) for k in PROVENANCE_KEYS],
            versions=sorted(made["versions"].items()),
            row_versions=_row_provenance(result),
            headings=[m.heading for m in METRICS],
            baseline=result.study.controllers[0],
            groups=_groups(result),
            sweep=_sweep_figures(result),
            extra=extra,
            links=links,
            failures=result.failures(),
            runs=len(result.rows),
        )
    )
    path = out / REPORT
    outputs.write_atomic(path, html.encode())
    return path
