"""Study files with named controller variants, logs kept for named runs, and the report
sections written from the store (rover_sim.studies.variants, sections)."""

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from rover_sim import cli
from rover_sim.studies import sweep

VARIANTS = """
scenarios = ["step_sand"]
controllers = ["fixed", "smac", "smac_gs"]
seeds = 2
keep = "first_seed"
keep_every_seed = { scenarios = ["step_sand"], controllers = ["smac"] }
[variants.smac_gs]
controller = "smac"
set = { "sensors.ground_speed" = true }
description = "SMAC with the sensor in its estimator"
[report.reproduction]
controller = "smac"
[report.slip_sensing]
plain = "smac"
sensing = ["smac_gs"]
failure_base = "smac_gs"
targets_mm = { step_sand = 20 }
"""


def _study(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_a_variant_is_its_type_with_its_overrides_under_its_own_name(tmp_path):
    study = sweep.load_study(_study(tmp_path, VARIANTS))
    (variant,) = study.variants
    assert (variant.name, variant.controller) == ("smac_gs", "smac")
    assert variant.overrides == ("sensors.ground_speed=true",)
    jobs = sweep.plan(study)
    by = {(j.controller, j.seed): j for j in jobs}
    assert sorted(by) == [(c, s) for c in ("fixed", "smac", "smac_gs") for s in (0, 1)]
    gs, plain = by["smac_gs", 0], by["smac", 0]
    assert 'type = "smac"' in gs.resolved and "ground_speed = true" in gs.resolved
    assert "ground_speed = true" not in plain.resolved
    assert gs.folder == "runs/step_sand/smac_gs_seed0"
    assert by["smac_gs", 1].folder is None  # first_seed
    assert by["smac", 1].folder == "runs/step_sand/smac_seed1"  # keep_every_seed


def test_a_variant_restricted_to_scenarios_runs_only_there(tmp_path):
    two = '["step_sand", "step_carpet"]\ncontrollers'
    text = VARIANTS.replace('["step_sand"]\ncontrollers', two)
    text = text.replace('description = "SMAC', 'scenarios = ["step_carpet"]\ndescription = "SMAC')
    jobs = sweep.plan(sweep.load_study(_study(tmp_path, text)))
    assert {j.scenario for j in jobs if j.controller == "smac_gs"} == {"step_carpet"}
    assert {j.scenario for j in jobs if j.controller == "smac"} == {"step_carpet", "step_sand"}


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ("[variants.smac_gs]", "[variants.smac]", "variants.smac: the name of a controller type"),
        ('controller = "smac"\nset', 'controller = "smack"\nset', "controller: expected one of"),
        ("set = {", "sett = {", "sett: unknown key"),
        ('"sensors.ground_speed" = true', "seed = 3", "set.seed: chosen by the study"),
        ('"smac_gs"]\nseeds', '"smac_gs", "smac_xy"]\nseeds', "'smac_xy' is neither"),
        (', "smac_gs"]\nseeds', "]\nseeds", "variants.smac_gs: defined but not in controllers"),
        ('description = "SMAC', 'scenarios = ["step_carpet"]\ndescription = "SMAC', "is not a sc"),
        ('"sensors.ground_speed" = true', '"sensors.ground_sped" = true', "variants.smac_gs"),
        ('sensing = ["smac_gs"]', 'sensing = ["smac_gs"]\nbogus = 1', "slip_sensing.bogus: unk"),
        ("[report.reproduction]", "[report.reproductio]", "report.reproductio: unknown section"),
        ('plain = "smac"', 'plain = "oracle"', "'oracle' is not among controllers"),
        ("seeds = 2", 'seeds = 2\nbelief_times = { step_sand = ["5"] }', "belief_times: expected"),
        ("keep_every_seed = {", "keep_every_seed = { bogus = 1, ", "keep_every_seed: expected"),
    ],
)
def test_a_bad_variant_or_section_is_one_line_and_exit_2(tmp_path, capsys, old, new, fragment):
    assert old in VARIANTS
    study = _study(tmp_path, VARIANTS.replace(old, new, 1))
    code = cli.main(["sweep", str(study), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # refused before anything ran or was written


def _store_slip(out: Path) -> dict[tuple[str, int], float]:
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute("SELECT controller, seed, slip_distance_m FROM runs").fetchall()
    return {(c, s): v for c, s, v in rows}


def test_a_tiny_variant_study_and_its_report_sections(tmp_path, capsys):
    study, out, docs = _study(tmp_path, VARIANTS), tmp_path / "out", tmp_path / "docs"
    argv = ["sweep", str(study), "--out", str(out), "--set", "duration=1", "--jobs", "2"]
    assert cli.main([*argv, "--results", str(docs)]) == 0
    capsys.readouterr()
    slip = _store_slip(out)
    assert sorted(slip) == [(c, s) for c in ("fixed", "smac", "smac_gs") for s in (0, 1)]
    # The variant's rows, folders, tables and report carry its name.
    assert (out / "runs/step_sand/smac_gs_seed0/log.npz").is_file()
    assert "| step_sand | smac_gs |" in (out / "comparison.md").read_text()
    html = (out / "report.html").read_text()
    assert "smac_gs" in html and "The paper&#39;s claims" in html and "Slip sensing" in html
    # Every results file in the study's folder and in --results alike.
    for name in ("claims.json", "reproduction_summaries.json", "slip_sensing.md"):
        assert (out / "results" / name).read_bytes() == (docs / name).read_bytes()
    claims = json.loads((docs / "claims.json").read_text())
    assert claims["seeds"] == [0, 1] and [r["seed"] for r in claims["runs"]["step_sand"]] == [0, 1]
    summaries = json.loads((docs / "reproduction_summaries.json").read_text())
    assert len(summaries) == 6
    # The answer's SMAC - fixed slip: the median of the seeds' differences, from the store.
    text = (docs / "slip_sensing.md").read_text()
    expected = np.median([slip["smac", s] - slip["fixed", s] for s in (0, 1)])
    assert f"- step_sand: smac - fixed {expected:.3g} [" in text
    assert "target <= 20 mm" in text
    # --from-store runs nothing and writes the same sections.
    assert cli.main([*argv, "--from-store"]) == 0
    assert "0 ran now, 6 already in" in capsys.readouterr().out
    assert (out / "results" / "slip_sensing.md").read_text() == text
