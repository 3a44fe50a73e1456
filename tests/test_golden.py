"""The golden check (`rover-sim reproduce`, SPEC section 10) can pass and can fail: a
reference written by --update passes a --check that reruns it, a change of the physics
fails it naming what moved, and a bad reference or --set is one line and exit code 2.

The reduced set (one scenario, two controllers, three seeds, the step brought near and
5 s of simulated time) keeps the test to a few seconds per command."""

import json
import math
import subprocess
from pathlib import Path

import cli_runner
import pytest

from rover_sim.analysis.stats import Interval
from rover_sim.studies import golden

ROOT = Path(__file__).resolve().parents[1]
# Near the start, so that the front wheel is at the face within the 5 s.
TINY = ["--set", "duration=5", "--set", "terrain.x=0.36"]


def reproduce(*args: str) -> subprocess.CompletedProcess:
    return cli_runner.run("reproduce", *args, cwd=ROOT)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("golden") / "reference.json"
    p = reproduce(
        "--update",
        "--reference",
        str(path),
        "--scenarios",
        "step_carpet",
        "--controllers",
        "fixed,smac",
        "--seeds",
        "3",
        *TINY,
    )
    assert p.returncode == 0, p.stderr
    return path


@pytest.mark.slow
def test_update_writes_every_figure_with_its_provenance(reference):
    raw = json.loads(reference.read_text())
    assert raw["format"] == golden.FORMAT
    assert raw["golden"]["seeds"] == [0, 1, 2]
    assert raw["golden"]["overrides"] == ["duration=5", "terrain.x=0.36"]
    metrics = raw["golden"]["metrics"]
    assert len(raw["figures"]) == 2 * len(metrics)
    slip = {f["controller"]: f for f in raw["figures"] if f["metric"] == "slip_distance"}
    assert slip.keys() == {"fixed", "smac"}
    assert slip["fixed"]["lo"] <= slip["fixed"]["median"] <= slip["fixed"]["hi"]
    assert slip["fixed"]["n"] == 3
    assert raw["provenance"]["versions"]["mujoco"]


def test_check_against_its_own_reference_passes(reference):
    p = reproduce("--check", "--reference", str(reference))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "| step_carpet | fixed | slip distance (m) |" in p.stdout
    assert "MOVED" not in p.stdout


def test_a_change_of_the_physics_fails_naming_what_moved(reference):
    p = reproduce("--check", "--reference", str(reference), "--set", "ground.friction=0.2")
    assert p.returncode == 1, p.stdout + p.stderr
    moved = [line for line in p.stdout.splitlines() if "**MOVED**" in line]
    assert any(line.startswith("| step_carpet | fixed | slip distance (m) |") for line in moved)
    assert "outside: " in p.stdout and "step_carpet fixed slip_distance" in p.stdout


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (None, "no such reference"),
        ("{not json", "not a golden reference (not JSON)"),
        ('{"format": "something else"}', "not a golden reference of format"),
    ],
)
def test_a_bad_reference_is_one_line_exit_2(tmp_path, content, fragment):
    path = tmp_path / "reference.json"
    if content is not None:
        path.write_text(content)
    p = reproduce("--check", "--reference", str(path))
    assert p.returncode == 2
    assert fragment in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--set", "ground.grip=1"], "ground.grip"),
        (["--scenarios", "hill_wood"], "not in the golden set"),
        (["--seeds", "2"], "--seeds: only with --update"),
    ],
)
def test_bad_options_are_one_line_exit_2(reference, args, fragment):
    p = reproduce("--check", "--reference", str(reference), *args)
    assert p.returncode == 2
    assert fragment in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_the_band_of_a_figure_near_zero_is_set_by_its_floor():
    gset = golden.load_golden()
    slip = next(m for m in gset.metrics if m.name == "slip_distance")
    tol = gset.tolerance
    # A near-zero slip (the oracle on wood) widens by tol * floor, not by tol * median.
    lo, hi = gset.band(slip, Interval(0.001, 0.0009, 0.0011, 10))
    assert math.isclose(lo, 0.0009 - tol * slip.floor)
    assert math.isclose(hi, 0.0011 + tol * slip.floor)
    # A large one by tol * |median|; a single sample has no interval: the median alone.
    lo, hi = gset.band(slip, Interval(1.0, math.nan, math.nan, 1))
    assert math.isclose(lo, 1.0 - tol) and math.isclose(hi, 1.0 + tol)


def test_a_figure_absent_from_the_summaries_is_nan():
    stall = golden.GoldenMetric("back_stall", "stall_time_by_position_s.back", "s", 2.0)
    assert math.isnan(stall.value({"slip_distance_m": 0.1}))
    assert stall.value({"stall_time_by_position_s": {"back": 1.5}}) == 1.5
    success = golden.GoldenMetric("success", "success", "", 1.0, rate=True)
    assert success.value({"error": "unstable"}) == 0.0


def test_the_packaged_reference_was_measured_on_the_packaged_golden_set():
    packaged = golden.load_golden()
    assert set(packaged.controllers) == {"fixed", "smac", "oracle"}
    assert len(packaged.seeds) >= 10 and 0 < packaged.tolerance < 1 and packaged.reason
    assert golden.read_reference(golden.REFERENCE_FILE).golden == packaged
