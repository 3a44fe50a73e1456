"""Every controller in closed loop on every shipped scenario, and the comparison command."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rover_sim.scene import scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.sim.runner import run

SCENARIOS = scenario_file.shipped_names()


@pytest.mark.parametrize("controller", ["smac", "oracle"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_controller_completes_scenario_without_warnings(name, controller):
    result = run(scenario_file.load(name, [f"controller.type={controller}"]))  # raises on warnings
    s, log, scenario = result.summary, result.log, result.scenario
    assert np.isfinite([s["slip_distance_m"], s["energy_J"]]).all()
    assert s["distance_m"] > 0.5
    # Every command within the controller's clip, [0, max_factor * speed / r], before the
    # heading hold's correction (+ on the left wheels, - on the right ones).
    correction = np.outer(log["heading_correction"], np.repeat([1.0, -1.0], 3))
    cmd = log["wheel_speed_cmd"] - correction
    limit = scenario.controller.max_factor * scenario.rover.speed / rover_geometry().wheel_radius
    assert np.isfinite(cmd).all() and cmd.min() >= -1e-9 and cmd.max() <= limit + 1e-9
    if scenario.runs_estimator:  # the estimator's errors are measured
        assert np.isfinite([s["profile_rmse_m"], s["loc_rmse_m"]]).all()


@pytest.fixture(scope="module")
def carpet():
    return {
        c: run(scenario_file.load("step_carpet", [f"controller.type={c}"])).summary
        for c in ("fixed", "smac", "oracle")
    }


def test_every_controller_crosses_the_carpet_step(carpet):
    assert all(s["success"] for s in carpet.values())


def test_oracle_slips_less_than_fixed_speed_on_the_carpet_step(carpet):
    assert carpet["oracle"]["slip_distance_m"] < carpet["fixed"]["slip_distance_m"]


@pytest.mark.slow
def test_compare_command_writes_table_and_figures(tmp_path):
    exe = str(Path(sys.executable).with_name("rover-sim"))
    out = tmp_path / "cmp"
    p = subprocess.run(
        [
            exe,
            "compare",
            "step_carpet",
            "--set",
            "duration=9",
            "--seeds",
            "2",
            "--jobs",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    table = (out / "comparison.md").read_text()
    for controller in ("fixed", "smac", "oracle"):
        assert f"| step_carpet | {controller} | 2 |" in table
    assert "Paired differences against `fixed`" in table
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[0].startswith("kind,scenario,controller,metric")
    assert any(r.startswith("diff_vs_baseline,step_carpet,smac,slip_distance") for r in rows)
    figures = {p.name for p in (out / "figures" / "step_carpet").glob("*.png")}
    assert {
        "fig3_beliefs.png",
        "fig5_profile.png",
        "fig6_front_wheel.png",
        "fig7_wheel_speeds.png",
        "slip_velocity.png",
    } <= figures
    summaries = json.loads((out / "summaries.json").read_text())
    assert len(summaries) == 6 and {s["seed"] for s in summaries} == {0, 1}


def test_compare_rejects_unknown_controller(tmp_path):
    exe = str(Path(sys.executable).with_name("rover-sim"))
    p = subprocess.run(
        [exe, "compare", "step_carpet", "--controllers", "fixed,pid", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "unknown ['pid']" in p.stderr and "Traceback" not in p.stderr
