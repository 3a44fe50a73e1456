"""User controllers (``--controller MODULE:FACTORY``) through the one registry: run and
compare, the import paths, and every error one line naming the controller."""

import json
import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import numpy as np
import pytest

from rover_sim import cli
from rover_sim.scene import config, scenario_file
from rover_sim.sim import controllers
from rover_sim.sim.runner import ClosedLoop, run
from rover_sim.sim.simulation import SimulationError

QUICK = ["--set", "controller.estimator=false", "--set", "duration=2"]

FIXED = """
import numpy as np

class Fixed:
    def __init__(self, scenario, geometry):
        self.cmd = np.full(6, scenario.rover.speed / geometry.wheel_radius)
        self.resets = 0

    def command(self, meas):
        return self.cmd

    def reset(self):
        self.resets += 1

def make(scenario, geometry):
    return Fixed(scenario, geometry)
"""


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A working directory for user modules (named uniquely); sys.path restored after."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))
    return tmp_path


def module(where: Path, body: str) -> str:
    """Write a module with a unique name into ``where``; return its name."""
    name = f"ctl_{uuid.uuid4().hex[:8]}"
    (where / f"{name}.py").write_text(textwrap.dedent(body))
    return name


def test_user_controller_runs_like_the_shipped_one_it_copies(workdir, capsys):
    name = module(workdir, FIXED)
    out = workdir / "out"
    code = cli.main(
        ["run", "step_carpet", "--controller", f"{name}:make", "--out", str(out), *QUICK]
    )
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == f"{name}:make"
    ref = run(
        scenario_file.load("step_carpet", ["controller.estimator=false", "duration=2"])
    ).summary
    assert summary["slip_distance_m"] == ref["slip_distance_m"]
    assert summary["energy_J"] == ref["energy_J"]


def test_registry_wraps_every_controller_and_forwards_reset(workdir):
    assert tuple(controllers.CONTROLLERS) == config.SHIPPED_CONTROLLERS
    name = module(workdir, FIXED)
    for kind in ("fixed", "oracle", f"{name}:make"):  # (smac: tests/test_controllers.py)
        scenario = scenario_file.load("step_carpet", [f"controller.type={kind}", "duration=0.1"])
        loop = ClosedLoop(scenario, estimator=False)
        c = controllers.make_controller(scenario, loop.sim, loop.paths)
        assert isinstance(c, controllers.Checked) and c.name == kind
    c.reset()
    assert c.controller.resets == 1


def test_controller_with_needs_estimate_gets_the_runs_estimate(workdir):
    body = (
        FIXED.replace("class Fixed:", "class Fixed:\n    needs_estimate = True")
        .replace(
            "def command(self, meas):",
            "def command(self, meas, estimate):\n        self.estimates.append(estimate)",
        )
        .replace("self.resets = 0", "self.resets = 0\n        self.estimates = []")
    )
    name = module(workdir, body)
    scenario = scenario_file.load("step_carpet", [f"controller.type={name}:make", "duration=0.5"])
    controllers.check_controller(scenario)
    loop = ClosedLoop(scenario)
    c = controllers.make_controller(scenario, loop.sim, loop.paths)
    while not loop.done:
        meas, est = loop.observe()
        loop.advance(c.command(meas, est))
        assert c.controller.estimates[-1] is est and est.t == meas.t
    assert len(c.controller.estimates) == scenario.n_control_steps


def test_compare_runs_a_user_controller_beside_fixed(workdir, capsys):
    name = module(workdir, FIXED)
    out = workdir / "cmp"
    args = ["compare", "step_carpet", "--controllers", f"fixed,{name}:make", "--seeds", "2"]
    code = cli.main([*args, "--jobs", "2", "--out", str(out), *QUICK])
    assert code == 0, capsys.readouterr().err
    table = (out / "comparison.md").read_text()
    assert f"| step_carpet | {name}:make | 2 |" in table
    summaries = json.loads((out / "summaries.json").read_text())
    slip = {(s["controller"], s["seed"]): s["slip_distance_m"] for s in summaries}
    for seed in (0, 1):  # the copy of fixed slips exactly as fixed on every paired seed
        assert slip[f"{name}:make", seed] == slip["fixed", seed]


def test_console_script_imports_from_the_working_directory_and_pythonpath(tmp_path):
    here, elsewhere = tmp_path / "here", tmp_path / "lib"
    here.mkdir()
    elsewhere.mkdir()
    local, on_path = module(here, FIXED), module(elsewhere, FIXED)
    exe = str(Path(sys.executable).with_name("rover-sim"))
    pythonpath = os.pathsep.join([str(elsewhere), os.environ.get("PYTHONPATH", "")])
    for name in (local, on_path):
        p = subprocess.run(
            [exe, "run", "step_carpet", "--controller", f"{name}:make", *QUICK],
            cwd=here,
            env=dict(os.environ, PYTHONPATH=pythonpath),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert p.returncode == 0, p.stderr
        assert f"[{name}:make, seed 0]" in p.stdout


def commanding(line: str, needs_estimate: bool = False) -> str:
    """A controller module whose ``command`` runs ``line``."""
    args = "m, e" if needs_estimate else "m"
    return (
        f"import numpy as np\nclass C:\n    needs_estimate = {needs_estimate}\n"
        f"    def command(self, {args}):\n        {line}\ndef make(s, g):\n    return C()\n"
    )


BAD_BEFORE_THE_RUN = {
    "missing module": ("", "nosuchmodule_xyz:make", "no module 'nosuchmodule_xyz'"),
    "missing factory": (FIXED, "{m}:nope", "has no 'nope'"),
    "factory not callable": ("make = 3\n", "{m}:make", "non-callable 'make'"),
    "import fails": ("import nosuchdependency_xyz\n", "{m}:make", "No module named"),
    "syntax error": ("def make(:\n", "{m}:make", "SyntaxError"),
    "factory raises": ("def make(s, g):\n    return 1 / 0\n", "{m}:make", "ZeroDivisionError"),
    "no command method": ("def make(s, g):\n    return 3\n", "{m}:make", "no command() method"),
    "wrong shape": (commanding("return np.ones(5)"), "{m}:make", "shape (5,)"),
    "not numbers": (commanding("return None"), "{m}:make", "returned None"),
    "nan command": (commanding("return np.full(6, np.nan)"), "{m}:make", "non-finite"),
    "command raises": (commanding("raise RuntimeError('bad')"), "{m}:make", "RuntimeError: bad"),
    "needs an estimate it cannot have": (
        commanding("return np.zeros(6)", needs_estimate=True),
        "{m}:make",
        "controller.estimator = false",
    ),
    "not MODULE:FACTORY": ("", "not-a-controller", "MODULE:FACTORY"),
}


@pytest.mark.parametrize("case", list(BAD_BEFORE_THE_RUN))
def test_bad_controller_is_one_line_exit_2_before_the_run(case, workdir, capsys):
    body, spec, fragment = BAD_BEFORE_THE_RUN[case]
    spec = spec.format(m=module(workdir, body))
    out = workdir / "out"
    code = cli.main(["run", "step_carpet", "--controller", spec, "--out", str(out), *QUICK])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and fragment in err and spec in err, err
    assert not out.exists()  # nothing written


MID_RUN = {
    "wrong shape": "return np.ones(5) if m.t > 1.01 else np.zeros(6)",
    "nan": "return np.full(6, np.nan) if m.t > 1.01 else np.zeros(6)",
    "raises": "return np.zeros(6) if m.t <= 1.01 else 1 / 0",
}


@pytest.mark.parametrize("case", list(MID_RUN))
def test_controller_failing_mid_run_is_one_line_exit_1_naming_the_time(case, workdir, capsys):
    spec = f"{module(workdir, commanding(MID_RUN[case]))}:make"
    code = cli.main(["run", "step_carpet", "--controller", spec, "--out", "o", *QUICK])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and spec in err and "at t = 1.020 s" in err, err


def test_controller_errors_are_simulation_errors_for_sweeps(workdir):
    spec = f"{module(workdir, FIXED)}:make"
    scenario = scenario_file.load("step_carpet", [f"controller.type={spec}", "duration=0.1"])
    loop = ClosedLoop(scenario, estimator=False)
    c = controllers.make_controller(scenario, loop.sim, loop.paths)
    c.controller.cmd = np.ones(4)
    with pytest.raises(SimulationError, match="shape \\(4,\\)"):
        c.command(controllers.at_rest())


def test_compare_reports_a_run_failing_mid_way_and_keeps_the_others(workdir, capsys):
    spec = f"{module(workdir, commanding(MID_RUN['nan']))}:make"
    out = workdir / "cmp"
    args = ["compare", "step_carpet", "--controllers", f"fixed,{spec}", "--seeds", "1"]
    code = cli.main([*args, "--jobs", "1", "--out", str(out), *QUICK])
    printed = capsys.readouterr().out
    assert code == 1
    failed = [line for line in printed.splitlines() if line.startswith("run failed:")]
    assert len(failed) == 1 and spec in failed[0] and "at t = 1.020 s" in failed[0], printed
    assert "| step_carpet | fixed | 1 |" in (out / "comparison.md").read_text()
