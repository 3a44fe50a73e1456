"""No result number in the docs is typed: every generated block of README.md, docs/ and
models/crabli/README.md is what scripts/generate_docs.py makes from the committed results
files, and the script finds a block that is not."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "generate_docs.py"


def _load():
    spec = importlib.util.spec_from_file_location("generate_docs", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generate_docs = _load()


@pytest.mark.slow
def test_every_generated_block_is_what_its_results_file_gives():
    stale = generate_docs.stale_blocks(ROOT)
    assert not stale, f"stale: {stale}; run python scripts/generate_docs.py"


def test_the_docs_use_every_generator():
    text = "".join(p.read_text() for p in generate_docs.documents(ROOT))
    unused = [n for n in generate_docs.GENERATORS if f"<!-- generated: {n} -->" not in text]
    assert not unused


def test_a_hand_edited_block_is_stale_and_regenerated(tmp_path):
    block = "<!-- generated: mu_min_variants -->\n{}<!-- /generated -->\n"
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "mu_min_variants.md").write_text("| h/r | mu |\n|---|---|\n")
    text = "intro\n" + block.format("| h/r | mu |\n|---|---|\n| 1 | 0.5 |\n") + "outro\n"
    filled, stale = generate_docs.fill(text, tmp_path, "doc.md")
    assert stale == ["mu_min_variants"]
    assert filled == "intro\n" + block.format("| h/r | mu |\n|---|---|\n") + "outro\n"
    assert generate_docs.fill(filled, tmp_path, "doc.md") == (filled, [])


def test_a_missing_results_file_says_what_writes_it(tmp_path):
    filled, _ = generate_docs.fill(
        "<!-- generated: mu_min -->\n<!-- /generated -->\n", tmp_path, "doc.md"
    )
    assert "Not generated yet" in filled and "studies/mu_min.toml" in filled


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("<!-- generated: no_such -->\n<!-- /generated -->\n", "unknown generated block"),
        ("<!-- generated: mu_min -->\nopen\n", "not closed"),
    ],
)
def test_a_bad_block_is_an_error(tmp_path, text, fragment):
    with pytest.raises(generate_docs.DocError, match=fragment):
        generate_docs.fill(text, tmp_path, "doc.md")


@pytest.mark.slow
def test_check_mode_exits_0_on_the_committed_docs():
    p = subprocess.run(
        [sys.executable, str(SCRIPT), "--check"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's package
        timeout=300,
    )
    assert p.returncode == 0, p.stdout + p.stderr


def _summary(scenario: str, controller: str, seed: int, slip: float) -> dict:
    return {
        "scenario": scenario,
        "controller": controller,
        "seed": seed,
        "slip_distance_m": slip + 0.001 * seed,
        "energy_J": 10 * slip + seed,
        "success": True,
    }


def _write(root: Path, name: str, summaries: list[dict]) -> None:
    (root / "docs" / "results").mkdir(parents=True, exist_ok=True)
    (root / "docs" / "results" / name).write_text(json.dumps(summaries))


def test_the_reproduction_headline_is_relative_to_fixed_speed(tmp_path):
    slips = {"fixed": 1.0, "smac": 0.5, "oracle": 0.1}
    _write(
        tmp_path,
        "reproduction_summaries.json",
        [_summary("step_carpet", c, k, slip) for c, slip in slips.items() for k in range(5)],
    )
    text = generate_docs.reproduction_headline(tmp_path)
    row = next(line for line in text.splitlines() if line.startswith("| step_carpet |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "5" and cells[2].startswith("1")
    assert cells[3].startswith("-50 %") and cells[5].startswith("-90 %")
    assert "| step_carpet | oracle | 5 |" in generate_docs.reproduction_comparison(tmp_path)


def test_the_claims_table_gives_each_verdict_its_number_and_criterion(tmp_path):
    verdict = {
        "claim": "Sand lag",
        "measure": "height rise against the truth's",
        "shown": "+0.16 [0.14, 0.18] s",
        "criterion": "later than 0.05 s",
        "verdict": "yes",
    }
    _write(tmp_path, "claims.json", {"claims": [verdict], "seeds": [0], "runs": {}})
    row = generate_docs.reproduction_claims(tmp_path).splitlines()[2]
    assert row == (
        "| Sand lag | height rise against the truth's | +0.16 [0.14, 0.18] s. Criterion: "
        "later than 0.05 s | yes |"
    )


def test_the_sensitivity_table_has_a_cell_per_grid_point(tmp_path):
    summaries = []
    for f, r in [(0.88, 0.7), (0.88, 1.0), (1.1, 0.7), (1.1, 1.0)]:
        label = f"step_carpet [ground.friction={f},ground.dampratio={r}]"
        summaries += [_summary(label, "fixed", k, 1.0) for k in range(3)]
        summaries += [_summary(label, "smac", k, 0.7) for k in range(3)]
    _write(tmp_path, "sensitivity_step_carpet.json", summaries)
    lines = generate_docs.sensitivity(tmp_path).splitlines()
    assert lines[0] == "| friction \\ dampratio | 0.7 | 1.0 |"
    assert lines[2].startswith("| 0.88 | -30 %") and lines[3].startswith("| 1.1 | -30 %")
    assert "3 seeds per point" in lines[-1]


def test_the_tutorial_prose_names_the_climb_controller_s_changes(tmp_path):
    summaries = [_summary("step_carpet", "fixed", k, 1.0) for k in range(5)]
    summaries += [_summary("step_carpet", "climb:make", k, 1.2) for k in range(5)]
    _write(tmp_path, "controllers_tutorial.json", summaries)
    text = generate_docs.controllers_tutorial(tmp_path)
    assert "total slip distance by +20 %" in text and "5 of 5 seeds crossed" in text


def test_the_controller_benchmark_gives_each_controller_against_fixed(tmp_path):
    summaries = [_summary("hill_wood", "fixed", k, 1.0) for k in range(5)]
    summaries += [_summary("hill_wood", "torque_dist", k, 0.5) for k in range(5)]
    for s in summaries:
        s |= {"traverse_time_s": 30.0, "mu_required_max": 0.7, "mu_required_p95": 0.2}
    _write(tmp_path, "controller_benchmark.json", summaries)
    text = generate_docs.controller_benchmark(tmp_path)
    row = next(line for line in text.splitlines() if line.startswith("| torque_dist |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "5 of 5"
    assert cells[2].startswith("0.502") and "<br>-50 %" in cells[2]  # slip against fixed
    assert cells[5].startswith("0.70")  # mu_required_max


def test_the_controller_steps_table_has_a_row_per_run(tmp_path):
    run = {"scenario": "hill_wood", "controller": "rtc", "mode": "torque"}
    run |= {"command_speed_mps": 0.03, "speed_median_mps": 0.0297, "speed_mean_mps": 0.031}
    run |= {"speed_max_mps": 0.06, "command_wall_ms_median": 1.5, "command_wall_ms_p99": 25.0}
    run |= {"command_cpu_ms_median": 1.4, "command_cpu_ms_p99": 2.3}
    _write(tmp_path, "controller_steps.json", {"meta": {}, "runs": [run]})
    lines = generate_docs.controller_steps(tmp_path).splitlines()
    assert lines[2] == (
        "| hill_wood | rtc | torque | 0.0297 / 0.0310 / 0.060 | 1.50 / 25.00 | 1.40 / 2.30 |"
    )
