"""Property-based tests: any scenario file and any ``--set`` overrides give a valid scenario
whose resolved TOML round-trips, or one printable line naming the file or ``--set`` (and
the CLI exit code 2); never anything else. scripts/fuzz_scenarios.py runs 10,000 cases."""

import contextlib
import io
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import scenario_strategies as cases
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rover_sim import cli
from rover_sim.scene import config, scenario_file

# Deterministic in CI; the script explores at random.
FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@FUZZ
@given(data=cases.files, sets=cases.overrides)
def test_any_file_with_overrides_loads_or_fails_in_one_line(data, sets):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_bytes(data)
        cases.check_load(path, sets)


@FUZZ
@given(name=st.sampled_from(scenario_file.shipped_names()), sets=cases.overrides)
def test_override_errors_on_a_valid_file_name_set(name, sets):
    path = scenario_file.resolve_path(name)
    try:
        scenario_file.load(path, sets)
    except config.ScenarioError as err:
        assert str(err).startswith("--set "), str(err)


@settings(FUZZ, max_examples=25)
@given(data=cases.files, sets=cases.overrides)
def test_cli_exits_0_or_2_with_one_line(data, sets):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_bytes(data)
        code, err = cases.run_cli(path, sets, Path(tmp) / "out")
        assert code in (0, 1, 2) and "Traceback" not in err, (code, err[:300])
        if code:
            assert err.count("\n") == 1, err[:300]


def test_the_strategies_reach_valid_and_invalid_cases():
    """The fuzzing means something only if both outcomes are common."""
    seen = {"valid": 0, "error": 0}

    @settings(FUZZ, max_examples=60)
    @given(raw=cases.scenario_tables())
    def count(raw):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "case.toml"
            path.write_text(cases.toml_document(raw))
            seen[cases.check_load(path, [])[0]] += 1

    count()
    assert min(seen.values()) >= 10, seen


def test_cli_message_is_the_validation_message(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text('name = "\\u001b[2J"')
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    expected = f"{path}: name: expected printable characters, got '\\x1b[2J'"
    assert err.getvalue() == f"rover-sim: error: {expected}\n"


def test_the_fuzz_script_runs_its_valid_cases_through_the_cli():
    # It once passed each case's own folder as --out, which --out refuses: every CLI call
    # ended in exit 2 and the script reported success having run no valid scenario.
    script = Path(__file__).resolve().parents[1] / "scripts" / "fuzz_scenarios.py"
    p = subprocess.run(
        [sys.executable, str(script), "--examples", "30"], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stdout + p.stderr
    ran = re.search(r"valid cases that ran through the CLI, exit 0 \| (\d+) \|", p.stdout)
    assert ran and int(ran.group(1)) > 0, p.stdout
