"""Hostile user controllers (issue 27): each failure is one line and the documented exit
code, a run that hangs is ended by its time limit, and a factory cannot take SIGINT or
SIGTERM away from the process that checks it."""

import signal
import sys
import textwrap
import uuid

import pytest

from rover_sim import cli
from rover_sim.scene import scenario_file
from rover_sim.sim import controllers
from rover_sim.studies import interrupts, sweep

QUICK = ["--set", "controller.estimator=false", "--set", "duration=1"]

MODULE = """
import signal, sys, time
import numpy as np

class Base:
    def __init__(self, scenario, geometry):
        self.cmd = np.full(6, scenario.rover.speed / geometry.wheel_radius)

    def command(self, meas):
        return self.cmd if meas.t < 0.1 else self.late(meas)

class Weird:
    def __array__(self, *args, **kwargs):
        raise RuntimeError("no array")

class Exits(Base):
    def late(self, meas):
        sys.exit(0)

class Unconvertible(Base):
    def late(self, meas):
        return Weird()

class BigInt(Base):
    def late(self, meas):
        return [1.0] * 5 + [10**400]

class Sleeps(Base):
    def late(self, meas):
        time.sleep(10**6)

def exits(s, g): return Exits(s, g)
def unconvertible(s, g): return Unconvertible(s, g)
def bigint(s, g): return BigInt(s, g)
def sleeps(s, g): return Sleeps(s, g)

def interrupts_itself(s, g):
    raise KeyboardInterrupt

def exits_in_factory(s, g):
    sys.exit(3)

def takes_the_signals(s, g):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    return Base(s, g)
"""


@pytest.fixture
def hostile(tmp_path, monkeypatch):
    """The module above under a unique name, importable from the working directory."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    name = f"hostile_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(MODULE))
    return name


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    "factory, code, words",
    [
        ("exits", 1, ["t = 0.100 s", "command() raised SystemExit"]),
        ("unconvertible", 1, ["t = 0.100 s", "Weird object", "expected 6 real"]),
        ("bigint", 1, ["t = 0.100 s", "expected 6 real"]),
        ("interrupts_itself", 2, ["the factory raised KeyboardInterrupt"]),
        ("exits_in_factory", 2, ["the factory raised SystemExit: 3"]),
    ],
)
def test_a_hostile_controller_is_one_line_and_writes_nothing(
    hostile, tmp_path, capsys, factory, code, words
):
    out = tmp_path / "out"
    argv = ["run", "step_carpet", "--controller", f"{hostile}:{factory}", "--out", str(out)]
    assert cli.main([*argv, *QUICK]) == code
    line = one_line(capsys)
    assert all(w in line for w in words), line
    assert not out.exists()  # a sys.exit() is a failure, not a silent success


def test_a_run_that_hangs_ends_at_its_time_limit(hostile, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", "step_carpet", "--controller", f"{hostile}:sleeps", "--out", str(out)]
    assert cli.main([*argv, *QUICK, "--run-timeout", "1.5"]) == 1
    assert one_line(capsys).endswith("longer than --run-timeout 1.5 s of wall-clock time")
    assert not out.exists()


def test_a_sweep_run_that_hangs_is_one_failed_row_naming_the_limit(hostile, tmp_path):
    study = sweep.Study(
        ("step_carpet",),
        ("fixed", f"{hostile}:sleeps"),
        1,
        overrides=("duration=0.5", "controller.estimator=false"),
    )
    result = sweep.run_study(study, tmp_path / "s", jobs=2, progress=False, run_timeout=3)
    failures = result.failures()
    assert len(failures) == 1 and f"{hostile}:sleeps" in failures[0], failures
    assert failures[0].endswith("longer than --run-timeout 3 s of wall-clock time")
    assert sorted(r["status"] for r in result.rows.values()) == ["ok", "sim_error"]


def test_a_factory_cannot_take_the_signals_away(hostile):
    scenario = scenario_file.load("step_carpet", [f"controller.type={hostile}:takes_the_signals"])
    with interrupts.as_exception():
        handler = signal.getsignal(signal.SIGTERM)
        controllers.check_controller(scenario)
        assert signal.getsignal(signal.SIGTERM) is handler
        assert signal.getsignal(signal.SIGINT) is handler
        assert signal.pthread_sigmask(signal.SIG_BLOCK, ()) == set()


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "inf"])
def test_a_run_timeout_that_is_not_a_duration_is_refused(bad, capsys):
    assert cli.main(["run", "step_carpet", "--run-timeout", bad, "--out", "x"]) == 2
    assert "--run-timeout" in one_line(capsys)
