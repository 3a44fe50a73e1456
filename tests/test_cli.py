"""The command line as a user calls it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXE = str(Path(sys.executable).with_name("rover-sim"))


def cli(*args, cwd=None):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def test_run_writes_spec_outputs(tmp_path):
    out = tmp_path / "run"
    p = cli("run", "step_carpet", "--seed", "3", "--set", "duration=2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["controller"] == "fixed"
    with np.load(out / "log.npz") as log:
        assert log["wheel_center_true"].shape == (100, 6, 2)
    resolved = (out / "scenario.toml").read_text()
    assert "duration = 2.0" in resolved and "seed = 3" in resolved
    # The resolved scenario reruns to the same summary.
    again = tmp_path / "again"
    assert cli("run", str(out / "scenario.toml"), "--out", str(again)).returncode == 0
    summary2 = json.loads((again / "summary.json").read_text())
    assert summary2["slip_distance_m"] == summary["slip_distance_m"]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["run", "no_such_scenario"], "no such scenario"),
        (["run", "step_carpet", "--set", "terrain.type=lava"], "unknown terrain 'lava'"),
        (["run", "step_carpet", "--set", "rover.speed=-1"], "rover.speed: expected a value in"),
        (["run", "step_carpet", "--controller", "pid"], "controller.type: expected one of"),
        (["run", "step_carpet", "--set", "bogus"], "expected key=value"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, fragment):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("previous")
    p = cli(*args, "--out", str(out))
    assert p.returncode == 2
    assert fragment in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert (out / "summary.json").read_text() == "previous"


def test_rover_put_down_on_the_obstacle_is_bad_input(tmp_path):
    p = cli("run", "step_carpet", "--set", "terrain.x=0.2", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "is not flat" in p.stderr and "terrain.x" in p.stderr
    assert not (tmp_path / "o").exists()


def _one_line_exit_2(p):
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    return p.stderr


def test_unreadable_inputs_are_one_line_exit_2(tmp_path):
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00 not toml")
    assert "not a text (UTF-8) file" in _one_line_exit_2(cli("run", str(binary)))
    assert "is a directory" in _one_line_exit_2(cli("run", str(tmp_path)))
    untyped = tmp_path / "untyped.toml"
    untyped.write_text("[terrain]\nx = 0.5\n")
    assert "terrain.type: missing" in _one_line_exit_2(cli("run", str(untyped)))
    a_file = tmp_path / "taken"
    a_file.write_text("")
    assert "--out" in _one_line_exit_2(cli("run", "step_carpet", "--out", str(a_file)))
    video, calibration = tmp_path / "v.mp4", tmp_path / "c.json"
    video.write_text("not a video")
    calibration.write_text("[1]")
    assert "not a calibration file" in _one_line_exit_2(
        cli("track", str(video), "--calibration", str(calibration))
    )
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.toml").write_text('name = "x"\n')
    (run / "log.npz").write_text("truncated")
    assert "log.npz: unreadable" in _one_line_exit_2(cli("plot", "run", str(run)))


def test_set_terrain_type_replaces_the_terrain():
    from rover_sim import scenario

    s = scenario.load("step_carpet", ["terrain.type=hill", "terrain.length=0.3", "terrain.x=0.6"])
    assert (s.terrain.type, s.terrain.length, s.terrain.x) == ("hill", 0.3, 0.6)
