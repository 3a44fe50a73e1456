"""The figures of a study: the paper's figures per (scenario, grid point) from the kept
first-seed runs, every seed's headline metrics and each controller's paired difference
against the baseline (:func:`run_figures`, for ``compare``, ``sweep --plot`` and the
reproduction report alike); every metric against each grid key (:func:`grid_figures`);
heatmaps over each pair of numeric grid keys and the success rate against each
(:func:`sweep_figures`).

A paper figure is drawn only from a run folder whose summary names the study's own row of
it (``run_id``) with status ``ok``: a run that failed, or an older run's folder, is never
drawn; the per-seed plot is drawn from the study's own rows. Each folder of figures is
written whole (staged, then renamed into place).
"""

from __future__ import annotations

import itertools
import math
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rover_sim.analysis import plots
from rover_sim.analysis.stats import median_ci, proportion_ci  # noqa: E402
from rover_sim.scene import scenario_file
from rover_sim.scene.config import Scenario
from rover_sim.studies import outputs
from rover_sim.studies.compare import (  # noqa: E402
    HEADLINE,
    LIMIT_LEVEL,
    METRICS,
    STALL_SPLIT_S,
    aggregate,
    key_heading,
    metric_value,
)
from rover_sim.studies.sweep import Job, StudyResult  # noqa: E402


def run_figures(
    result: StudyResult,
    dest: Path,
    belief_times: Mapping[str, Sequence[float]] | None = None,
) -> list[Path]:
    """Per (scenario, grid point), into ``dest/<scenario>[/<point>]/``: figures 5, 6, 7 and
    slip velocity with a line per controller, and figure 3 from the SMAC run, from the kept
    first-seed runs; ``seeds.png`` (:func:`seed_strips`) from every seed's row, and with
    more than one controller ``forest.png`` (:func:`forest`) against the study's first.

    ``belief_times``: scenario name -> times of figure 3 (s); None draws it for every
    scenario at evenly spread times, a mapping only for the scenarios it names.
    """
    groups: dict[str, list[Job]] = {}
    for job in result.jobs:
        groups.setdefault(job.group_folder, []).append(job)
    rows = {job.run_id: summary for job, summary in result.outcomes()}
    written = []
    for group, jobs in groups.items():
        first: dict[str, Job] = {}
        for job in jobs:
            if job.folder is not None:
                first.setdefault(job.controller, job)
        runs = {c: j for c, j in first.items() if result.kept_folder(j) is not None}
        summaries = [rows[j.run_id] for j in jobs if j.run_id in rows]
        target = dest / group
        if not runs and not summaries:
            shutil.rmtree(target, ignore_errors=True)  # no figure of an earlier study stays
            continue
        # (dest is the caller's: the study's own folder, or docs/figures for the paper's)
        with outputs.StagedDir(target, root=dest) as stage:
            names = _paper_figures(result, runs, belief_times, stage) if runs else []
            if summaries:
                names.append(seed_strips(summaries, jobs[0].label, stage / "seeds.png").name)
                baseline = result.study.controllers[0]
                if len({s["controller"] for s in summaries} - {baseline}) > 0:
                    path = stage / "forest.png"
                    names.append(forest(summaries, jobs[0].label, baseline, path).name)
        written += [target / n for n in names]
    return written


def _paper_figures(
    result: StudyResult,
    runs: Mapping[str, Job],
    belief_times: Mapping[str, Sequence[float]] | None,
    stage: Path,
) -> list[str]:
    """Figures 5, 6, 7, slip velocity and figure 3 of one group's kept runs into ``stage``;
    their file names."""
    logs = {c: outputs.read_log(result.out / j.folder) for c, j in runs.items()}
    first = next(iter(runs.values()))
    sides = _sides(scenario_file.load(result.out / first.folder / "scenario.toml"))
    names = [p.name for p in plots.comparison_figures(logs, first.label, stage, sides)]
    smac = runs.get("smac")
    wanted = belief_times is None or (smac is not None and smac.scenario in belief_times)
    if smac is not None and wanted and "belief_t" in logs["smac"]:
        scenario = scenario_file.load(result.out / smac.folder / "scenario.toml")
        times = (
            plots.default_belief_times(logs["smac"])
            if belief_times is None
            else belief_times[smac.scenario]
        )
        for side in sides:
            path = plots.figure_path(stage, "fig3_beliefs", side)
            names.append(plots.belief_sequence(logs["smac"], scenario, times, path, side).name)
    return names


def _sides(run: Scenario) -> tuple[str, ...]:
    """Both sides where the terrain differs between them (one-sided obstacles), else the
    left, which the camera sees."""
    left, right = run.side_terrains
    return plots.SIDES if left != right else ("left",)


def seed_strips(summaries: Sequence[dict], title: str, path: Path) -> Path:
    """One panel per headline metric (:data:`compare.HEADLINE`): per controller a dot per
    seed, the median with its 95 % bootstrap interval beside the dots (the table's
    figures), and each seed's dots joined across controllers by a faint line, since seeds
    are paired (the same sampled model, sensor noise and stones). A run without the value
    (failed, or no traverse time) has no dot.
    The stall panels mark the split report's threshold (:data:`compare.STALL_SPLIT_S`);
    the last slot of the grid holds the key."""
    controllers = list(dict.fromkeys(s["controller"] for s in summaries))
    seeds = sorted({s["seed"] for s in summaries})
    by_run = {(s["controller"], s["seed"]): s for s in summaries}
    metrics = [m for m in METRICS if m.key in HEADLINE]
    # One sideways offset per seed, the same for every controller, so that a seed's line
    # joins its own dots; shuffled (with a fixed generator) so that the offsets do not line
    # the seeds up in order.
    spread = np.linspace(-0.2, 0.2, len(seeds)) if len(seeds) > 1 else np.zeros(1)
    offset = np.random.default_rng(0).permutation(spread)
    cols = 3
    rows = math.ceil((len(metrics) + 1) / cols)
    width = max(2.8, 1.4 + 0.9 * len(controllers))
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, 3.2 * rows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics, strict=False):
        values = np.array(
            [
                [metric_value(by_run[c, k], metric) if (c, k) in by_run else np.nan for k in seeds]
                for c in controllers
            ]
        )
        _strip_panel(ax, metric, controllers, values.T * metric.scale, offset)
    key = axes.flat[len(metrics)]
    key.axis("off")
    key.text(
        0.0,
        0.95,
        f"{title}, {len(seeds)} seeds\n\n"
        "dot: one seed's run\n"
        "faint line: the same seed under each controller\n"
        "black bar: median over the seeds\n"
        "black line: its 95 % bootstrap interval\n"
        f"dashed: the split report's threshold ({STALL_SPLIT_S:g} s)\n"
        "n: the runs with a value (a run that failed has none,\n"
        "    one that did not cross no traverse time)",
        va="top",
        fontsize=9,
        transform=key.transAxes,
    )
    for ax in axes.flat[len(metrics) + 1 :]:
        ax.set_visible(False)
    fig.tight_layout()
    return plots.save(fig, path)


def forest(summaries: Sequence[dict], title: str, baseline: str, path: Path) -> Path:
    """One panel per headline metric: each controller's paired difference against the
    baseline, seed by seed (median with its 95 % bootstrap interval, the tables' figures),
    against the zero line; filled where the signed-rank test finds a difference."""
    _, diffs = aggregate(summaries, baseline)
    controllers = [c for (_, c) in diffs]
    metrics = [m for m in METRICS if m.key in HEADLINE]
    fig, axes = plt.subplots(
        1,
        len(metrics),
        figsize=(2.6 * len(metrics), 0.9 + 0.45 * max(1, len(controllers))),
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    y = np.arange(len(controllers))
    for ax, metric in zip(axes[0], metrics, strict=True):
        ax.axvline(0.0, color="0.4", lw=0.8)
        for i, key in enumerate(diffs):
            est = diffs[key][metric.key].scaled(metric.scale)
            if not np.isfinite(est.value):
                continue
            lo, hi = (est.lo, est.hi) if np.isfinite(est.lo) else (est.value, est.value)
            colour = plots.COLOURS.get(key[1], f"C{i + 1}")  # the strips' order: after the baseline
            ax.errorbar(
                est.value,
                y[i],
                xerr=[[est.value - lo], [hi - est.value]],
                fmt="o",
                ms=6,
                capsize=3,
                color=colour,
                mfc=colour if est.significant else "white",
            )
        unit = f"\n({metric.shown_unit})" if metric.shown_unit else ""
        ax.set_xlabel(f"{metric.label}{unit}", fontsize=8)
        ax.grid(axis="x", lw=0.4, alpha=0.5)
    axes[0, 0].set_yticks(y, [f"{c} − {baseline}" for c in controllers])
    axes[0, 0].set_ylim(-0.6, len(controllers) - 0.4)
    fig.suptitle(
        f"{title}: paired difference against {baseline}, median and 95 % bootstrap interval "
        "(filled: Wilcoxon p < 0.05)",
        fontsize=9,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _strip_panel(ax, metric, controllers: Sequence[str], values: np.ndarray, offset) -> None:
    """One metric of :func:`seed_strips`: ``values`` (seeds, controllers) in shown units."""
    x = np.arange(len(controllers), dtype=float)
    for k in range(len(values)):
        ax.plot(x + offset[k], values[k], color="0.55", lw=0.6, alpha=0.5, zorder=1)
    counts = []
    for i, c in enumerate(controllers):
        colour = plots.COLOURS.get(c, f"C{i}")
        ax.scatter(x[i] + offset, values[:, i], s=14, color=colour, alpha=0.8, zorder=2)
        est = median_ci(values[:, i])
        counts.append(est.n)
        if not np.isfinite(est.value):
            continue
        lo, hi = (est.lo, est.hi) if np.isfinite(est.lo) else (est.value, est.value)
        # The median a wide bar, its interval a thin line with short caps.
        ax.errorbar(
            x[i] + 0.36,
            est.value,
            yerr=[[est.value - lo], [hi - est.value]],
            fmt="_",
            ms=20,
            mew=2.5,
            elinewidth=1.2,
            capsize=3,
            color="black",
            zorder=3,
        )
    if metric.key.startswith("stall"):
        ax.axhline(STALL_SPLIT_S, color="0.3", ls="--", lw=0.8, zorder=0)
    ax.set_xticks(x, [f"{c}\n(n = {n})" for c, n in zip(controllers, counts, strict=True)])
    ax.set_xlim(-0.5, len(controllers) - 0.3)
    ax.set_ylabel(metric.heading)
    ax.grid(axis="y", lw=0.4, alpha=0.5)


def grid_figures(result: StudyResult, dest: Path) -> list[Path]:
    """For every grid key, scenario and combination of the other keys' values: each metric
    against the key, a line per controller, median with its 95 % bootstrap interval over
    seeds (Wilson for the success rate). Into ``dest/<scenario>/<key>[__<rest>].png``."""
    study = result.study
    runs: dict[tuple, list[dict]] = {}
    for job, summary in result.outcomes():
        runs.setdefault((job.scenario, job.point, job.controller), []).append(summary)
    names = list(dict.fromkeys(job.scenario for job in result.jobs))
    written = []
    for k, (key, values) in enumerate(study.grid):
        others = study.grid[:k] + study.grid[k + 1 :]
        for name, rest in itertools.product(names, itertools.product(*(v for _, v in others))):
            fixed = dict(zip((kk for kk, _ in others), rest, strict=True))
            where = ",".join(f"{kk}={vv}" for kk, vv in fixed.items())
            series = {
                controller: [
                    runs.get((name, _point(study, fixed, key, v), controller), []) for v in values
                ]
                for controller in study.controllers
            }
            stem = key + (f"__{where}" if where else "")
            path = dest / outputs.slug(name) / f"{outputs.slug(stem)}.png"
            title = name + (f" ({where})" if where else "")
            written.append(_metric_panels(series, key, values, title, path))
    return written


def _point(study, fixed: dict, key: str, value) -> tuple:
    return tuple((kk, value if kk == key else fixed[kk]) for kk, _ in study.grid)


def _metric_panels(
    series: Mapping[str, list[list[dict]]], key: str, values: Sequence, title: str, path: Path
) -> Path:
    """One panel per metric: per controller, the metric over the runs at each value."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    x = np.array(values, float) if numeric else np.arange(len(values), dtype=float)
    step = float(np.min(np.diff(np.sort(x)))) if len(x) > 1 else 1.0
    cols = 2
    rows = math.ceil(len(METRICS) / cols)
    # Constrained layout: the title sits on the panels, with no band under it.
    fig, axes = plt.subplots(
        rows, cols, figsize=(10, 2.3 * rows), sharex=True, squeeze=False, layout="constrained"
    )
    for c, (controller, at_values) in enumerate(series.items()):
        # Controllers side by side around each value, so that their intervals stay apart.
        shift = (c - (len(series) - 1) / 2) * 0.08 * step
        for ax, metric in zip(axes.flat, METRICS, strict=False):
            ci = proportion_ci if metric.proportion else median_ci
            est = [
                ci([metric_value(s, metric) for s in runs]).scaled(metric.scale)
                for runs in at_values
            ]
            mean = np.array([e.value for e in est])
            err = np.array([[e.value - e.lo for e in est], [e.hi - e.value for e in est]])
            ax.errorbar(
                x + shift,
                mean,
                yerr=np.where(np.isfinite(err), err, 0.0),
                marker="o",
                ms=3,
                capsize=2,
                color=plots.COLOURS.get(controller),
                label=controller,
            )
            ax.set_ylabel(metric.heading, fontsize=8)
    for ax in axes.flat[len(METRICS) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(key_heading(key))
        if not numeric:
            ax.set_xticks(x, [str(v) for v in values])
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"{title}: mean and 95 % interval over seeds (success: Wilson)", fontsize=10)
    return plots.save(fig, path, dpi=100)


def _numeric(values: Sequence) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def sweep_figures(result: StudyResult, dest: Path) -> list[Path]:
    """For a study with numeric grid keys, into ``dest/<scenario>/``: per pair of them (and
    each combination of the other keys' values) ``heatmap_<a>__<b>[__<rest>].png``, the
    median of every headline metric per controller over the two keys, hatched where fewer
    than :data:`compare.LIMIT_LEVEL` of the seeds crossed; per key ``limit_<key>.png``,
    the success rate against it with Wilson's interval, a line per controller and
    combination of the other keys (the climbing-limit curves)."""
    study = result.study
    numeric = [(k, v) for k, v in study.grid if _numeric(v)]
    by_point: dict[tuple, list[dict]] = {}
    for job, summary in result.outcomes():
        by_point.setdefault((job.scenario, job.point, job.controller), []).append(summary)
    names = list(dict.fromkeys(job.scenario for job in result.jobs))
    written = []
    for name in names:
        folder = dest / outputs.slug(name)
        for (a, va), (b, vb) in itertools.combinations(numeric, 2):
            others = [(k, v) for k, v in study.grid if k not in (a, b)]
            for rest in itertools.product(*(v for _, v in others)):
                fixed = dict(zip((k for k, _ in others), rest, strict=True))
                where = ",".join(f"{k}={v}" for k, v in fixed.items())
                stem = f"heatmap_{a}__{b}" + (f"__{where}" if where else "")
                cells = {
                    c: [
                        [by_point.get((name, _at(study, fixed | {a: x, b: y}), c), []) for x in va]
                        for y in vb
                    ]
                    for c in study.controllers
                }
                title = name + (f" ({where})" if where else "")
                path = folder / f"{outputs.slug(stem)}.png"
                written.append(_heatmap(cells, (a, va), (b, vb), title, path))
        for key, values in numeric:
            others = [(k, v) for k, v in study.grid if k != key]
            curves = {}
            for c in study.controllers:
                for rest in itertools.product(*(v for _, v in others)):
                    fixed = dict(zip((k for k, _ in others), rest, strict=True))
                    label = c + "".join(f", {k}={v}" for k, v in fixed.items())
                    curves[c, label] = [
                        by_point.get((name, _at(study, fixed | {key: v}), c), []) for v in values
                    ]
            path = folder / f"{outputs.slug('limit_' + key)}.png"
            written.append(_limit_curves(curves, key, values, name, path))
    return written


def _at(study, values: Mapping) -> tuple:
    """The grid point (as :attr:`Job.point`) with these key values."""
    return tuple((k, values[k]) for k, _ in study.grid)


def _success_rate(runs: Sequence[dict]) -> float:
    success = next(m for m in METRICS if m.key == "success")
    return proportion_ci([metric_value(s, success) for s in runs]).value


def _heatmap(cells, xaxis, yaxis, title: str, path: Path) -> Path:
    """Rows: controllers; columns: headline metrics; each panel a heatmap of the median."""
    (a, va), (b, vb) = xaxis, yaxis
    metrics = [m for m in METRICS if m.key in HEADLINE]
    controllers = list(cells)
    fig, axes = plt.subplots(
        len(controllers),
        len(metrics),
        figsize=(2.9 * len(metrics), 0.9 + 2.3 * len(controllers)),
        squeeze=False,
        layout="constrained",
    )
    for r, c in enumerate(controllers):
        grid = cells[c]
        crossed = np.array([[_success_rate(runs) for runs in row] for row in grid])
        for ax, metric in zip(axes[r], metrics, strict=True):
            values = (
                np.array(
                    [
                        [median_ci([metric_value(s, metric) for s in runs]).value for runs in row]
                        for row in grid
                    ]
                )
                * metric.scale
            )
            image = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
            fig.colorbar(image, ax=ax, shrink=0.9).set_label(metric.heading, fontsize=7)
            for (i, j), v in np.ndenumerate(values):
                if np.isfinite(v):
                    ink = "k" if image.norm(v) > 0.6 else "w"  # legible on viridis' yellows
                    ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=6, color=ink)
                if not crossed[i, j] >= LIMIT_LEVEL:  # NaN (no run) hatched too
                    ax.add_patch(
                        plt.Rectangle(
                            (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", color="tab:red", lw=0
                        )
                    )
            ax.set_xticks(range(len(va)), [f"{v:g}" for v in va], fontsize=7)
            ax.set_yticks(range(len(vb)), [f"{v:g}" for v in vb], fontsize=7)
            ax.set_xlabel(key_heading(a), fontsize=7)
            ax.set_ylabel(key_heading(b), fontsize=7)
            ax.set_title(f"{c}: {metric.label}", fontsize=8)
    fig.suptitle(
        f"{title}: median over seeds; hatched: fewer than {100 * LIMIT_LEVEL:.0f} % of the "
        "seeds crossed",
        fontsize=9,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _limit_curves(curves, key: str, values: Sequence, title: str, path: Path) -> Path:
    """Success rate with Wilson's interval against ``key``, a line per (controller, rest)."""
    x = np.array(values, float)
    step = float(np.min(np.diff(np.sort(x)))) if len(x) > 1 else 1.0
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    styles = itertools.cycle(["-", "--", ":", "-."])
    style_of: dict[str, str] = {}
    success = next(m for m in METRICS if m.key == "success")
    for n, ((controller, label), at_values) in enumerate(curves.items()):
        rest = label[len(controller) :]
        ls = style_of.setdefault(rest, next(styles))
        est = [proportion_ci([metric_value(s, success) for s in runs]) for runs in at_values]
        rate = np.array([e.value for e in est])
        err = np.array([[e.value - e.lo for e in est], [e.hi - e.value for e in est]])
        shift = (n - (len(curves) - 1) / 2) * 0.04 * step  # intervals side by side
        ax.errorbar(
            x + shift,
            rate,
            yerr=np.where(np.isfinite(err), err, 0.0),
            marker="o",
            ms=3,
            capsize=2,
            ls=ls,
            color=plots.COLOURS.get(controller),
            label=label,
        )
    ax.axhline(LIMIT_LEVEL, color="0.4", lw=0.8, ls="--")
    ax.set_xlabel(key_heading(key))
    ax.set_ylabel("success rate (–)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    ax.set_title(
        f"{title}: success rate and Wilson 95 % interval; dashed: the limits' "
        f"{100 * LIMIT_LEVEL:.0f} %",
        fontsize=9,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def single_wheel_bound(h_over_r: np.ndarray) -> np.ndarray:
    """The friction a lone driven wheel needs to climb an edge of height h < r (NaN for
    h >= r): touching only the edge, with no push from the rest of the rover, its contact
    force must be vertical, so the friction angle must reach the angle of the edge normal
    from the vertical: mu >= tan(acos((r - h) / r)) = sqrt(2 r h - h^2) / (r - h)."""
    q = np.asarray(h_over_r, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(q < 1.0, np.sqrt(2 * q - q * q) / (1.0 - q), np.nan)


def search_figures(result: StudyResult, dest: Path) -> list[Path]:
    """A search study's limits against each numeric grid key, per scenario: a line per
    controller and combination of the other keys' values; bars down to the lowest value
    that succeeded where it lies under the limit (success not monotone there); open
    triangles at the ceiling where no limit was found. A friction searched against
    ``terrain.height`` is drawn against h/r (r the rover model's wheel radius) beside the
    lone wheel's bound (:func:`single_wheel_bound`). Into
    ``dest/<scenario>/limit_<key>.png``."""
    from rover_sim.scene.geometry import rover_geometry
    from rover_sim.studies import search

    study, spec = result.study, result.study.search
    rows = search.limits(spec, result.found)
    written = []
    for key, values in study.grid:
        if not _numeric(values):
            continue
        step_height = key == "terrain.height" and spec.key == "ground.friction"
        scale = rover_geometry().wheel_radius if step_height else 1.0
        for name in dict.fromkeys(row["scenario"] for row in rows):
            fig, ax = plt.subplots(figsize=(7.0, 4.6))
            if step_height:
                q = np.linspace(0.3, 0.97, 200)
                ax.plot(
                    q,
                    single_wheel_bound(q),
                    "k-.",
                    lw=1,
                    label=r"lone wheel, $\sqrt{2rh-h^2}/(r-h)$",
                )
            curves: dict[str, list[dict]] = {}
            for row in rows:
                if row["scenario"] == name:
                    rest = [str(row[kk]) for kk, _ in study.grid if kk != key]
                    curves.setdefault(", ".join([*rest, row["controller"]]), []).append(row)
            styles = itertools.cycle(["o-", "s--", "^:", "D-.", "v-", "P--"])
            for label, group in curves.items():
                group.sort(key=lambda r: r[key])
                x = np.array([r[key] for r in group], float) / scale
                y = np.array([np.nan if r["limit"] is None else r["limit"] for r in group])
                (line,) = ax.plot(x, y, next(styles), ms=4, label=label)
                low = np.array(
                    [np.nan if r["lowest_success"] is None else r["lowest_success"] for r in group]
                )
                band = np.isfinite(y) & (low < y)
                ax.vlines(x[band], low[band], y[band], color=line.get_color(), lw=3, alpha=0.3)
                none = np.array([r["runs"] is not None and r["limit"] is None for r in group])
                ax.plot(
                    x[none],
                    np.full(none.sum(), spec.ceiling),
                    "^",
                    color=line.get_color(),
                    mfc="none",
                )
            ax.axhline(spec.high, color="0.6", lw=0.8)
            ax.set_ylim(0, spec.ceiling + 0.05 * (spec.ceiling - spec.low))
            ax.set_xlabel("step height / wheel radius  h/r" if step_height else key_heading(key))
            ax.set_ylabel(f"smallest {spec.key} that succeeds")
            ax.set_title(
                f"{name}: bisected to {spec.resolution:g}; grey line: the bracket's first "
                f"upper end ({spec.high:g}); bars: a lower value also succeeded; open "
                f"triangles: none up to {spec.ceiling:g}",
                fontsize=8,
            )
            ax.legend(fontsize=7, loc="upper center", ncol=2)
            ax.grid(alpha=0.3)
            path = dest / outputs.slug(name) / f"limit_{outputs.slug(key)}.png"
            written.append(plots.save(fig, path, dpi=120))
    return written
