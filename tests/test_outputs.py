"""Outputs stay inside --out, are written whole, and survive SIGINT and SIGTERM."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import cli_runner
import pytest

from rover_sim.studies import outputs

EXE = str(Path(sys.executable).with_name("rover-sim"))
SHORT = ["--set", "duration=1"]


cli = cli_runner.run


def one_line_exit_2(p) -> str:
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    return p.stderr


@pytest.mark.parametrize("name", ["../../x", "/tmp/x", "a\0b", ".", "..", "-rf", "x" * 300, ""])
def test_slug_is_one_safe_path_component(name):
    s = outputs.slug(name)
    assert s and "/" not in s and "\0" not in s and not s.startswith((".", "-"))
    assert len(s) <= outputs.SLUG_MAX + 9
    assert Path(s).name == s


def test_slug_keeps_safe_names_and_distinct_names_distinct():
    assert outputs.slug("step_carpet") == "step_carpet"
    assert outputs.slug("terrain.height=0.04") == "terrain.height=0.04"
    names = ["a/b", "a_b", "a b", "a\\b", "x" * 300, "x" * 301]
    assert len({outputs.slug(n) for n in names}) == len(names)


def test_staged_dir_replaces_whole_or_leaves_the_old_folder(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "video.mp4").write_text("old")
    with outputs.StagedDir(target) as stage:
        (stage / "summary.json").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["summary.json"]
    with pytest.raises(RuntimeError), outputs.StagedDir(target) as stage:
        (stage / "summary.json").write_text("half")
        raise RuntimeError
    assert (target / "summary.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary sibling left


def test_run_name_cannot_escape_the_runs_folder(tmp_path):
    p = cli("run", "step_carpet", *SHORT, "--set", 'name="../../escaped"', cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    written = [q for q in tmp_path.rglob("*") if q.is_file()]
    assert written and all(q.relative_to(tmp_path).parts[0] == "runs" for q in written)
    (folder,) = (tmp_path / "runs").iterdir()
    assert json.loads((folder / "summary.json").read_text())["scenario"] == "../../escaped"


def test_out_must_not_hold_another_run_unless_forced(tmp_path):
    out = tmp_path / "run"
    assert cli("run", "step_carpet", *SHORT, "--out", str(out)).returncode == 0
    (out / "video.mp4").write_text("stale video of an earlier run")
    before = (out / "summary.json").read_text()
    assert "--force" in one_line_exit_2(cli("run", "step_carpet", *SHORT, "--out", str(out)))
    assert (out / "summary.json").read_text() == before
    p = cli("run", "step_carpet", *SHORT, "--seed", "4", "--out", str(out), "--force")
    assert p.returncode == 0, p.stderr
    assert not (out / "video.mp4").exists()  # replaced whole: nothing stale beside it
    assert json.loads((out / "summary.json").read_text())["seed"] == 4
    assert sorted(q.name for q in tmp_path.iterdir()) == ["run"]


@pytest.mark.slow
def test_out_holding_other_files_or_empty_is_refused(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for out in (mine, ""):
        one_line_exit_2(cli("run", "step_carpet", *SHORT, "--out", str(out), "--force"))
        one_line_exit_2(cli("compare", "step_carpet", "--seeds", "1", *SHORT, "--out", str(out)))
    assert (mine / "notes.txt").read_text() == "keep me"


@pytest.mark.slow
def test_out_that_is_the_current_folder_or_too_long_is_refused_before_running(tmp_path):
    # Each once ran the whole run and then lost it in a traceback: the current folder
    # cannot be renamed over, and a staged name past 255 bytes cannot be created.
    (tmp_path / "sub").mkdir()
    for out in (".", "sub/..", str(tmp_path.parent)):
        err = one_line_exit_2(cli("run", "step_carpet", *SHORT, "--out", out, cwd=tmp_path))
        assert "current folder" in err
    err = one_line_exit_2(cli("run", "step_carpet", *SHORT, "--out", "x" * 250, cwd=tmp_path))
    assert "at most" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sub"]


def test_compare_confines_names_and_refuses_two_scenarios_with_one_name(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    for path in (a, b):
        path.write_text('name = "/tmp/../same"\nduration = 1.0\n')
    out = tmp_path / "out"
    err = one_line_exit_2(cli("compare", str(a), str(b), "--seeds", "1", "--out", str(out)))
    assert "both have the name" in err and not out.exists()
    p = cli("compare", str(a), "--controllers", "fixed", "--seeds", "1", "--out", str(out))
    assert p.returncode == 0, p.stderr
    files = [q for q in tmp_path.rglob("*") if q.is_file()]
    assert all(q.is_relative_to(out) or q in (a, b) for q in files)
    assert (out / "runs" / outputs.slug("/tmp/../same") / "fixed_seed0" / "log.npz").is_file()


def _group(pgid: int) -> list[int]:
    """PIDs of the live (not zombie) processes of a process group."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table in /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_compare_keeps_finished_runs_and_leaves_no_process(tmp_path, signum):
    out = tmp_path / "out"
    args = ["compare", "step_carpet", "--controllers", "fixed", "--seeds", "40", "--jobs", "2"]
    proc = subprocess.Popen(
        [EXE, *args, "--set", "duration=4", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell job
    )
    store = out / "results.sqlite"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with sqlite3.connect(store) as db:
                if db.execute("SELECT count(*) FROM runs").fetchone()[0] >= 1:
                    break
        except sqlite3.OperationalError:  # not made yet
            pass
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert proc.poll() is None and len(workers) == 2, "the sweep ended before the signal"
    proc.send_signal(signum)  # to the parent only: it must end its workers itself
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"rover-sim: interrupted by {signum.name}: kept the ")
    assert "Traceback" not in stderr
    time.sleep(0.2)  # let the kernel finish reaping
    assert _group(proc.pid) == []  # no worker outlived it
    with sqlite3.connect(store) as db:
        rows = db.execute("SELECT run_id, status, summary_json FROM runs").fetchall()
    assert 1 <= len(rows) < 40 and all(s == "ok" and json.loads(j) for _, s, j in rows)
    assert f"kept the {len(rows)} runs" in stderr
    assert not (out / "comparison.md").exists()
    assert not [p for p in out.rglob(".*") if p.name != ".lock"]  # nothing half-written
    for folder in out.glob("runs/*/*"):  # only whole run folders
        files = {p.name for p in folder.iterdir()}
        assert files == {"summary.json", "log.npz", "log_schema.json", "scenario.toml"}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_run_and_writes_nothing(tmp_path, signum):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [EXE, "run", "step_carpet", "--set", "duration=600", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".run.tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.02)  # the staged folder exists once the checks passed: it is simulating
    time.sleep(0.5)
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum
    assert stderr.strip().splitlines()[-1] == (
        f"rover-sim: interrupted by {signum.name}: nothing of the interrupted work was written"
    )
    assert list(tmp_path.iterdir()) == []  # neither the run folder nor its staged sibling


@pytest.mark.slow
def test_signal_during_the_first_jit_compilation_is_an_interrupt(tmp_path):
    """With an empty numba cache the run compiles its kernels when it first calls them; a
    signal then used to cut numba's compiler and end in a traceback (exit 1)."""
    out = tmp_path / "run"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    proc = subprocess.Popen(
        [EXE, "run", "step_carpet", "--set", "duration=600", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".run.tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)  # (the first physics steps: the wheel drives' kernel is compiling)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert stderr.strip().splitlines()[-1].startswith("rover-sim: interrupted by SIGTERM")
    assert not out.exists()
