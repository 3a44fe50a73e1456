"""Provenance (SPEC section 10): what made a result, in every summary.json and store row;
the code hash; git never required; ``rover-sim --version``; the tables' mixed-version note."""

import datetime
import importlib.metadata
import json
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import cli_runner
import mujoco
import pytest

from rover_sim.sim import provenance
from rover_sim.studies import sweep
from rover_sim.studies.store import Store, mixed_versions, scalars

# A store's -wal and -shm files belong to the connections open on it (this test's readers,
# closed when collected): copying them races with their removal, and the closed writer
# left everything in the database file.
READERS_FILES = shutil.ignore_patterns("*-wal", "*-shm")
NONE = type(None)
# SPEC section 10's keys (and numba's target CPU) with their JSON types.
KEYS = {
    "package": str,
    "git_revision": (str, NONE),
    "git_dirty": (bool, NONE),
    "code_hash": str,
    "python": str,
    "platform": str,
    "cpu": str,
    "numba_cpu": str,
    "numpy_simd": str,
    "versions": dict,
    "command": str,
    "utc": str,
}
LIBRARIES = ("mujoco", "numpy", "scipy", "numba", "llvmlite", "dm_control", "opencv", "av")
STUDY = 'scenarios = ["step_carpet"]\ncontrollers = ["fixed"]\nseeds = 2\n'


cli = cli_runner.run


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A two-run sweep through the command line: its directory."""
    tmp = tmp_path_factory.mktemp("swept")
    (tmp / "study.toml").write_text(STUDY)
    p = cli("sweep", str(tmp / "study.toml"), "--out", str(tmp / "out"), "--set", "duration=1")
    assert p.returncode == 0, p.stderr
    return tmp / "out"


def _rows(out: Path) -> list[dict]:
    with sqlite3.connect(out / "results.sqlite") as db:
        cursor = db.execute("SELECT * FROM runs ORDER BY seed")
        names = [d[0] for d in cursor.description]
        return [dict(zip(names, values)) for values in cursor]


def test_summary_json_has_every_key_of_spec(swept):
    (path,) = swept.glob("runs/*/*/summary.json")  # the first seed's kept folder
    made = json.loads(path.read_text())["provenance"]
    assert made.keys() == KEYS.keys()
    for key, kind in KEYS.items():
        assert isinstance(made[key], kind), key
    assert made["package"] == importlib.metadata.version("smac-rover-testbed")
    assert made["code_hash"] == provenance.code_hash() and re.fullmatch(
        "[0-9a-f]{64}", made["code_hash"]
    )
    assert made["versions"]["mujoco"] == mujoco.__version__
    assert all(isinstance(made["versions"][lib], str) for lib in LIBRARIES)
    assert made["python"] == f"{sys.version_info.major}.{sys.version_info.minor}." + str(
        sys.version_info.micro
    )
    assert made["cpu"] and made["numba_cpu"]
    assert " sweep " in made["command"] and "duration=1" in made["command"]
    utc = datetime.datetime.fromisoformat(made["utc"])
    assert utc.utcoffset() == datetime.timedelta(0)
    assert abs(datetime.datetime.now(datetime.UTC) - utc) < datetime.timedelta(minutes=30)
    if (provenance.BASE / ".git").exists():  # this tree is a checkout (or a worktree)
        assert re.fullmatch("[0-9a-f]{40}", made["git_revision"])
        assert isinstance(made["git_dirty"], bool)


def test_store_rows_hold_the_provenance_and_code_version_is_its_hash(swept):
    rows = _rows(swept)
    assert len(rows) == 2
    for row in rows:
        made = json.loads(row["summary_json"])["provenance"]
        for name, value in scalars(made, "provenance."):
            assert row[name] == value, name
        assert row["code_version"] == row["provenance.code_hash"] == provenance.code_hash()
    assert "Rows from" not in (swept / "comparison.md").read_text()


def test_a_row_keeps_the_provenance_of_the_worker_that_made_it(tmp_path):
    study = sweep.check_study(sweep.Study(("step_carpet",), ("fixed",), 1, keep="none"))
    (job,) = sweep.plan(study)
    worker = provenance.provenance() | {"code_hash": "f" * 64, "cpu": "another CPU"}
    result = sweep.StudyResult(study, tmp_path, [job])
    store = Store(tmp_path / "results.sqlite")
    try:
        summary = {"slip_distance_m": 0.5, "provenance": worker}
        sweep._record(tmp_path, store, job, sweep.Outcome("ok", None, summary, worker), result)
        row = store.rows()[job.run_id]
    finally:
        store.close()
    assert row["code_version"] == row["provenance.code_hash"] == "f" * 64
    assert row["provenance.cpu"] == "another CPU"


def test_run_id_never_depends_on_the_provenance(monkeypatch):
    study = sweep.check_study(sweep.Study(("step_carpet",), ("fixed", "smac"), 2))
    before = [job.run_id for job in sweep.plan(study)]
    other = provenance.provenance() | {"code_hash": "0" * 64, "versions": {"mujoco": "0.0"}}
    monkeypatch.setattr(provenance, "_process", lambda: other)
    monkeypatch.setattr(sys, "argv", ["elsewhere", "--other"])
    after = sweep.plan(study)
    assert [job.run_id for job in after] == before
    assert all(provenance.code_hash() not in job.resolved for job in after)


def _tiny_tree(base: Path) -> Path:
    """A tree laid out like the package: sources, a model folder, shipped scenarios."""
    files = {
        "rover_sim/__init__.py": "",
        "rover_sim/cli.py": "print('cli')\n",
        "rover_sim/sim/runner.py": "X = 1\n",
        "rover_sim/models/crabli/crabli.xml": "<mujoco/>\n",
        "rover_sim/models/crabli/README.md": "the model\n",
        "rover_sim/scenarios/step.toml": 'name = "step"\n',
        "smac/control.py": "GAIN = 2.0\n",
    }
    for name, text in files.items():
        (base / name).parent.mkdir(parents=True, exist_ok=True)
        (base / name).write_text(text)
    return base


def test_code_hash_follows_the_files_that_decide_a_result(tmp_path):
    tree = _tiny_tree(tmp_path / "a")
    reference = provenance.code_hash(tree)
    assert provenance.result_files(tree) == [
        "rover_sim/__init__.py",
        "rover_sim/models/crabli/crabli.xml",
        "rover_sim/scenarios/step.toml",
        "rover_sim/sim/runner.py",
        "smac/control.py",
    ]
    # The same files elsewhere (a wheel in site-packages) hash alike; clutter does not count.
    moved = Path(shutil.copytree(tree, tmp_path / "b"))
    (moved / "rover_sim/sim/__pycache__").mkdir()
    (moved / "rover_sim/sim/__pycache__/runner.cpython-311.pyc").write_bytes(b"\0")
    (moved / "rover_sim/sim/.runner.py.swp").write_bytes(b"\0")
    (moved / "rover_sim/models/crabli/README.md").write_text("the model, better said\n")
    (moved / "rover_sim/cli.py").write_text("print('a new flag')\n")  # in NOT_RESULTS
    assert provenance.code_hash(moved) == reference
    for name, text in [
        ("smac/control.py", "GAIN = 2.5\n"),
        ("rover_sim/models/crabli/crabli.xml", "<mujoco model='b'/>\n"),
        ("rover_sim/scenarios/step.toml", 'name = "step2"\n'),
        ("rover_sim/sim/new_module.py", ""),
    ]:
        changed = Path(shutil.copytree(tree, tmp_path / f"c{len(name)}"))
        (changed / name).write_text(text)
        assert provenance.code_hash(changed) != reference, name
    # A file moved into another one's name is another tree (paths are in the hash).
    renamed = Path(shutil.copytree(tree, tmp_path / "d"))
    (renamed / "rover_sim/sim/runner.py").rename(renamed / "rover_sim/sim/loop.py")
    assert provenance.code_hash(renamed) != reference


def _git(root: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs a git binary")
def test_git_state_of_a_checkout_and_never_of_anything_else(tmp_path, monkeypatch):
    repo = _tiny_tree(tmp_path / "repo")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    revision, dirty = provenance.git_state(repo)
    assert re.fullmatch("[0-9a-f]{40}", revision) and dirty is False
    (repo / "smac/control.py").write_text("GAIN = 3.0\n")
    assert provenance.git_state(repo) == (revision, True)
    # A package inside some checkout (a venv in the working tree) is not that checkout.
    assert provenance.git_state(repo / "rover_sim") == (None, None)
    assert provenance.git_state(tmp_path / "no_repo_here") == (None, None)
    # Another repository named by the environment (as inside a git hook) is not read.
    monkeypatch.setenv("GIT_DIR", str(tmp_path / "elsewhere"))
    assert provenance.git_state(repo) == (revision, True)
    monkeypatch.setenv("PATH", str(tmp_path / "no_git_on_this_path"))
    assert provenance.git_state(repo) == (None, None)


def test_version_names_the_package_and_mujoco():
    p = cli("--version")
    assert p.returncode == 0, p.stderr
    assert importlib.metadata.version("smac-rover-testbed") in p.stdout
    assert f"MuJoCo {mujoco.__version__}" in p.stdout


def test_mixed_versions_name_each_version_and_its_rows():
    made = {"code_version": "a" * 64, "provenance.numba_cpu": "znver3"}
    made |= {"provenance.versions.mujoco": "4.2.0", "provenance.versions.numpy": "2.4.6"}
    assert mixed_versions([made] * 3) == ""
    other_mujoco = made | {"provenance.versions.mujoco": "3.2.0"}
    other_code = made | {"code_version": "b" * 64}
    old = {"code_version": "0.1.0+0123456789ab"}  # a row from before provenance
    note = mixed_versions([made] * 3 + [other_mujoco, other_code] * 2 + [old])
    assert note == (
        "Rows from 4 versions: 3 rows code aaaaaaaaaaaa (mujoco 4.2.0), 2 rows code "
        "aaaaaaaaaaaa (mujoco 3.2.0), 2 rows code bbbbbbbbbbbb (mujoco 4.2.0), 1 row code "
        "0.1.0+012345 (from before provenance).\n"
    )
    # numpy's SIMD code on (numpy imported before rover_sim) is another version.
    simd = made | {"provenance.numpy_simd": "X86_V3 X86_V4"}
    assert "numpy_simd X86_V3 X86_V4" in mixed_versions([made, simd])


def test_a_table_says_when_its_rows_come_from_another_version(swept, tmp_path):
    out = Path(shutil.copytree(swept, tmp_path / "out", ignore=READERS_FILES))
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute("UPDATE runs SET \"provenance.versions.mujoco\" = '3.2.0' WHERE seed = 1")
    (tmp_path / "study.toml").write_text(STUDY)
    p = cli("sweep", str(tmp_path / "study.toml"), "--out", str(out), "--set", "duration=1")
    assert p.returncode == 0 and "0 ran now" in p.stdout, p.stderr
    code = provenance.code_hash()[:12]
    assert (
        f"Rows from 2 versions: 1 row code {code} (mujoco 3.2.0), "
        f"1 row code {code} (mujoco {mujoco.__version__})."
    ) in (out / "comparison.md").read_text()
