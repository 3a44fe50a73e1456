"""Report sections of a study: what a study file's ``[report.NAME]`` tables ask for,
measured from the study's rows and kept runs, written by one function (:func:`write`).

A section is a function of the study's result and its settings (the ``[report.NAME]``
table) that returns a :class:`Section`: the Markdown that report.html shows under its
heading, and the results files it is measured into (``OUT/results/``; with
``rover-sim sweep --results DIR``, also into ``DIR``: the committed ``docs/results/``,
from which ``scripts/generate_docs.py`` fills the docs' generated blocks). A new section
is a function and a line in :data:`SECTIONS`.

- ``reproduction``: the paper's claims (:mod:`rover_sim.analysis.verdicts`) measured on
  every kept log of the claims scenarios' SMAC runs (``keep_every_seed``), into
  ``claims.json``, and every run's summary into ``reproduction_summaries.json``.
- ``slip_sensing``: the paper's outlook, does slip sensing turn "no significant gain on
  sand" into one, judged by the criterion stated before the numbers, from the variants the
  settings name; into ``slip_sensing.md`` and ``slip_sensing_summaries.json``.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rover_sim.analysis import claims, verdicts
from rover_sim.analysis.stats import Interval, median_ci, paired_difference
from rover_sim.scene import scenario_file
from rover_sim.scene.config import Scenario
from rover_sim.scene.geometry import rover_geometry
from rover_sim.studies import compare, outputs
from rover_sim.studies.store import StudyError
from rover_sim.studies.sweep import Study, StudyResult

RESULTS = "results"  # the sections' results files, in the study's folder


@dataclass(frozen=True)
class Section:
    """``markdown`` under ``heading`` in report.html (also ``OUT/<name>.md``); ``files``:
    results file name -> bytes."""

    name: str
    heading: str
    markdown: str
    files: dict[str, bytes]


def _settings(name: str, given: Mapping, allowed: Mapping[str, type], where: str) -> dict:
    """A section's settings checked against ``allowed`` (key -> type): one line if not."""
    for key, value in given.items():
        if key not in allowed:
            raise StudyError(
                f"{where}: report.{name}.{key}: unknown key; allowed: {', '.join(allowed)}"
            )
        if not isinstance(value, allowed[key]):
            raise StudyError(
                f"{where}: report.{name}.{key}: expected {allowed[key].__name__}, got {value!r}"
            )
    return dict(given)


def _json(obj: Any) -> bytes:
    return (json.dumps(obj, indent=1) + "\n").encode()


def _summaries_json(summaries: list[dict]) -> bytes:
    """Every run's summary, one a line, so that a rerun's diff shows which runs changed."""
    lines = ",\n".join(json.dumps(s, sort_keys=True) for s in summaries)
    return f"[\n{lines}\n]\n".encode()


# --- reproduction -------------------------------------------------------------------

REPRODUCTION = {"controller": str}


def measure_runs(
    result: StudyResult, controller: str
) -> tuple[dict[str, list[dict]], list[int], list[Scenario]]:
    """Per claims scenario, every kept ``controller`` run's :func:`claims.measure` (with
    its seed); the seeds measured; each scenario's first measured run (resolved). Runs
    without a log (failed, or not kept) are left out, with a line saying so."""
    per: dict[str, list[dict]] = {}
    seeds, missing, first = set(), [], {}
    for job in result.jobs:
        if job.controller != controller or job.scenario not in verdicts.CLAIM_SCENARIOS:
            continue
        folder = result.kept_folder(job)
        if folder is None:
            missing.append(f"{job.scenario} seed {job.seed}")
            continue
        run = scenario_file.load(folder / "scenario.toml")
        log = outputs.read_log(folder)
        step = claims.Step.from_ground(log["ground"])
        numbers = claims.measure(log, step, rover_geometry(run.rover), run.rover.speed)
        per.setdefault(job.scenario, []).append(numbers | {"seed": job.seed})
        first.setdefault(job.scenario, run)
        seeds.add(job.seed)
    if missing:
        print(
            f"claims: no log for {len(missing)} {controller} runs ({', '.join(missing)}); left out"
        )
    return per, sorted(seeds), list(first.values())


def claims_markdown(found: list[dict]) -> str:
    """The claims' table: the claim, what is measured, the deciding number and its
    criterion, the verdict (docs/REPRODUCTION.md's generated block is this)."""
    lines = [
        "| claim of the paper | what the testbed measures | deciding number and criterion "
        "| reproduced |",
        "|---|---|---|---|",
    ]
    for v in found:
        lines.append(
            f"| {v['claim']} | {v['measure']} | {v['shown']}. Criterion: {v['criterion']} "
            f"| {v['verdict']} |"
        )
    return "\n".join(lines) + "\n"


def reproduction(result: StudyResult, settings: dict) -> Section:
    controller = settings.get("controller", "smac")
    per, seeds, timed = measure_runs(result, controller)
    summaries = result.summaries()
    _, diffs = compare.aggregate(summaries, result.study.controllers[0])
    found = verdicts.all_claims(per, diffs, timed)

    def finite(run: dict) -> dict:
        return {k: v if math.isfinite(v) else None for k, v in run.items()}

    data = {
        "generated_by": f"rover-sim sweep {result.study.source}",
        "seeds": seeds,
        "claims": found,
        "runs": {name: [finite(run) for run in runs] for name, runs in per.items()},
    }
    files = {"claims.json": _json(data), "reproduction_summaries.json": _summaries_json(summaries)}
    seed_text = f"{len(seeds)} seeds ({seeds[0]} to {seeds[-1]})" if seeds else "no seeds"
    head = (
        f"Measured on the {controller} runs of {', '.join(per) or 'no scenario'} over "
        f"{seed_text}, both sides, each against the criterion stated beside it.\n\n"
    )
    return Section("reproduction", "The paper's claims", head + claims_markdown(found), files)


# --- slip sensing -------------------------------------------------------------------

SLIP_SENSING = {
    "plain": str,
    "sensing": list,
    "failures": list,
    "failure_base": str,
    "targets_mm": dict,
    "failure_targets_mm": dict,
}
SLIP = next(m for m in compare.METRICS if m.key == "slip_distance")
LOC = next(m for m in compare.METRICS if m.key == "loc_rmse")
LOC_ALIGNED = compare.Metric(
    "loc_rmse_aligned",
    "localization RMSE, aligned",
    "m",
    lambda s: sum(s["loc_rmse_aligned_m"]) / len(s["loc_rmse_aligned_m"]),
    scale=1000.0,
)
Groups = dict[tuple[str, str], dict[int, dict]]  # (scenario, controller) -> seed -> summary


def _estimate(runs: dict[int, dict], metric: compare.Metric) -> Interval:
    return median_ci([compare.metric_value(s, metric) for s in runs.values()]).scaled(metric.scale)


def _difference(runs: dict[int, dict], base: dict[int, dict], metric: compare.Metric) -> Interval:
    seeds = sorted(set(runs) & set(base))
    a = [compare.metric_value(runs[k], metric) for k in seeds]
    b = [compare.metric_value(base[k], metric) for k in seeds]
    return paired_difference(a, b).scaled(metric.scale)


def _cell(e: Interval) -> str:
    return e.format("{:.3g}") + ("*" if e.significant else "")


def _meets(e: Interval, target_mm: float) -> str:
    """The target judged on the interval's upper end (one seed gives no interval)."""
    if not math.isfinite(e.hi):
        return "not judged (no interval)"
    return "met" if e.hi <= target_mm else "MISSED"


def _answer(groups: Groups, sand: list[str], baseline: str, plain: str, sensing) -> list[str]:
    lines = [
        "## The conjecture",
        "",
        "The paper blames its missing control gain on sand on the absence of slip sensing. "
        "Criterion, fixed before the numbers: slip sensing gives a significant gain on a "
        f"sand scenario when the paired 95 % interval of its slip distance minus plain "
        f'{plain}\'s lies below zero; and it turns "no significant gain" into one where '
        f"plain {plain}'s difference against {baseline} is not significant but slip "
        "sensing's is.",
        "",
    ]
    sand = [s for s in sand if (s, plain) in groups and (s, baseline) in groups]
    judged: dict[str, dict[str, list[str]]] = {}
    gains, turned = [], {label: [] for label in sensing}
    for name in sand:
        smac, fixed = groups[name, plain], groups[name, baseline]
        base = _difference(smac, fixed, SLIP)
        gained = base.significant and base.value < 0
        if gained:
            gains.append(name)
        parts = [f"{plain} - {baseline} {_cell(base)} m"]
        for label in sensing:
            runs = groups.get((name, label))
            if not runs:
                continue
            d, f = _difference(runs, smac, SLIP), _difference(runs, fixed, SLIP)
            rel = f" ({100 * d.value / _estimate(smac, SLIP).value:+.0f} %)"
            if d.significant:
                gain = "significant gain" if d.value < 0 else "significantly worse"
            else:
                gain = "no significant change"
            judged.setdefault(label, {}).setdefault(gain, []).append(name)
            if f.significant and f.value < 0 and not gained:
                gain += f", and turns the gain over {baseline} significant"
                turned[label].append(name)
            parts.append(f"{label} - {plain} {_cell(d)} m{rel}: {gain}")
        lines.append(f"- {name}: " + "; ".join(parts) + ".")
    no_gain = [s for s in sand if s not in gains]
    head = (
        f'Answer: the paper\'s "no significant gain" reproduces on {len(no_gain)} of the '
        f"{len(sand)} sand scenarios here"
    )
    if no_gain:
        others = f"; plain {plain}'s gain over {baseline} is significant on the others"
        head += (
            f" ({', '.join(no_gain)}{others if gains else ''}). Slip sensing turns it into a "
            f"significant gain over {baseline} on: "
            + "; ".join(f"{label}: {', '.join(turned[label]) or 'none'}" for label in sensing)
            + f". What it adds on top of {plain}:"
        )
    else:
        head += (
            f": plain {plain}'s slip gain over {baseline} is already significant on every "
            f"one, so there is nothing for slip sensing to turn. What it adds on top of {plain}:"
        )
    lines += ["", head]
    for label, by in judged.items():
        text = "; ".join(f"{k} on {', '.join(v)}" for k, v in sorted(by.items()))
        lines.append(f"- {label}: {text}.")
    return lines


def _figures(groups: Groups, result: StudyResult, settings: dict, names: list[str]) -> list[str]:
    plain, base_label = settings["plain"], settings["failure_base"]
    targets = settings.get("targets_mm", {})
    lines = ["## Figures the issue asks for", ""]
    for name in names:
        runs, without = groups.get((name, base_label)), groups.get((name, plain))
        if not (runs and without):
            continue
        e = _estimate(runs, LOC)
        verdict = (
            f"; target <= {targets[name]:g} mm: {_meets(e, targets[name])}"
            if name in targets
            else ""
        )
        lines.append(
            f"- {name}: absolute localization RMSE with the sensor ({base_label}) "
            f"{e.format('{:.3g}')} mm ({plain} without it: "
            f"{_estimate(without, LOC).format('{:.3g}')} mm){verdict}."
        )
    failures = settings.get("failures", [])
    described = {v.name: v for v in result.study.variants}
    failure_targets = settings.get("failure_targets_mm", {})
    for label in failures:
        variant = described[label]
        for name in variant.scenarios or names:
            runs, base = groups.get((name, label)), groups.get((name, base_label))
            if not (runs and base):
                continue
            e, d = _estimate(runs, LOC), _difference(runs, base, LOC)
            a = _estimate(runs, LOC_ALIGNED)
            target = failure_targets.get(label)
            judged = f" (target <= {target:g} mm: {_meets(e, target)})" if target else ""
            lines.append(
                f"- failure mode {label} on {name} ({variant.description or label}): absolute "
                f"{e.format('{:.3g}')} mm, {_cell(d)} mm against {base_label}; aligned "
                f"{a.format('{:.3g}')} mm{judged}."
            )
    return lines


def _soil_scenarios(result: StudyResult) -> list[str]:
    """The study's scenarios whose ground is a soil, in plan order."""
    found = {}
    for job in result.jobs:
        if job.scenario not in found:
            run = scenario_file.from_dict(tomllib.loads(job.resolved), job.label)
            found[job.scenario] = run.ground.surface().soil is not None
    return [name for name, soil in found.items() if soil]


def slip_sensing(result: StudyResult, settings: dict) -> Section:
    summaries = result.summaries()
    groups: Groups = {}
    for s in summaries:
        groups.setdefault((s["scenario"], s["controller"]), {})[s["seed"]] = s
    names = list(dict.fromkeys(job.scenario for job in result.jobs))
    sand = _soil_scenarios(result)
    baseline = result.study.controllers[0]
    text = [
        f"Sand scenarios (ground a soil): {', '.join(sand) or 'none'}.",
        "",
        *_answer(groups, sand, baseline, settings["plain"], settings["sensing"]),
        "",
        *_figures(groups, result, settings, names),
        "",
        "## All figures",
        "",
        compare.markdown(*compare.aggregate(summaries, baseline), baseline),
    ]
    markdown = "\n".join(text)
    files = {
        "slip_sensing.md": markdown.encode(),
        "slip_sensing_summaries.json": _summaries_json(summaries),
    }
    return Section("slip_sensing", "Slip sensing: the paper's outlook", markdown, files)


def _check_slip_sensing(study: Study, settings: dict) -> None:
    for key in ("plain", "sensing", "failure_base"):
        if key not in settings:
            raise StudyError(f"{study.source}: report.slip_sensing.{key}: missing")
    named = [settings["plain"], settings["failure_base"], *settings["sensing"]]
    named += settings.get("failures", [])
    variants = {v.name for v in study.variants}
    for label in named:
        if label not in study.controllers:
            raise StudyError(
                f"{study.source}: report.slip_sensing: {label!r} is not among controllers"
            )
    for label in settings.get("failures", []):
        if label not in variants:
            raise StudyError(
                f"{study.source}: report.slip_sensing.failures: {label!r} is not a variant"
            )
    for key in ("targets_mm", "failure_targets_mm"):
        for name, mm in settings.get(key, {}).items():
            if not isinstance(mm, (int, float)) or isinstance(mm, bool) or not mm > 0:
                raise StudyError(
                    f"{study.source}: report.slip_sensing.{key}.{name}: expected mm above 0"
                )


# name -> (the section, its settings' keys and types, a check of the settings against the study)
SECTIONS: dict[str, tuple[Callable[[StudyResult, dict], Section], dict, Callable | None]] = {
    "reproduction": (reproduction, REPRODUCTION, None),
    "slip_sensing": (slip_sensing, SLIP_SENSING, _check_slip_sensing),
}


def check(study: Study) -> None:
    """Every section the study asks for known and its settings valid, before any run."""
    for name, settings in study.report:
        if name not in SECTIONS:
            raise StudyError(
                f"{study.source}: report.{name}: unknown section; known: {', '.join(SECTIONS)}"
            )
        _, allowed, more = SECTIONS[name]
        _settings(name, settings, allowed, study.source)
        if more is not None:
            more(study, settings)


def write(result: StudyResult, results: Path | None = None) -> list[tuple[str, str]]:
    """Every section of the study into its folder (``<name>.md``, ``results/``) and, with
    ``results``, its results files there too; (heading, Markdown file name) per section,
    for report.html."""
    shown = []
    for name, settings in result.study.report:
        section = SECTIONS[name][0](result, settings)
        for folder in (result.out / RESULTS, *([results] if results else [])):
            for file, data in section.files.items():
                outputs.write_atomic(folder / file, data)
        outputs.write_atomic(result.out / f"{name}.md", section.markdown.encode())
        shown.append((section.heading, f"{name}.md"))
    return shown
