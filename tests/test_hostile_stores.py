"""Hostile results stores and studies (issue 27): each is refused before any run with one
line on stderr and exit code 2, no traceback, and no -wal/-shm file left behind."""

import os
import sqlite3
import subprocess
from pathlib import Path

import cli_runner
import pytest

from rover_sim.studies import sweep
from rover_sim.studies.store import FILE, Store

ROOT = Path(__file__).resolve().parents[1]
STUDY = """
scenarios = ["step_carpet"]
controllers = ["fixed"]
seeds = 1
"""
# Root writes through any file mode, so the read-only cases cannot be made as root.
AS_ROOT = pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only files")


cli = cli_runner.run


def refused(p: subprocess.CompletedProcess, *words: str) -> str:
    """The one line of a refusal with exit code 2, which holds each of ``words``."""
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def no_sides(out: Path) -> None:
    assert not any(out.glob(f"{FILE}-*")), sorted(os.listdir(out))


def good_store(path: Path, rows: int = 200) -> None:
    """A real store with enough rows to span many pages, closed (so no side files)."""
    store = Store(path)
    for i in range(rows):
        row = {"run_id": f"r{i}", "scenario": "s", "controller": "c", "seed": i}
        store.add(row, {"energy_j": float(i), "note": "x" * 200})
    store.close()
    assert not any(path.parent.glob(f"{FILE}-*"))


def text_file(path: Path) -> None:
    path.write_text("not a database\n" * 100)


def truncated(path: Path) -> None:
    good_store(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def corrupt(path: Path) -> None:
    good_store(path)
    data = bytearray(path.read_bytes())
    data[4096:8192] = b"\xa5" * 4096  # a whole page past the header, overwritten
    path.write_bytes(bytes(data))


def other_schema(path: Path) -> None:
    with sqlite3.connect(path) as db:
        db.execute("PRAGMA user_version = 7")
    db.close()


def wrong_columns(path: Path) -> None:
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE runs (run_id TEXT, energy REAL)")
    db.close()


HOSTILE = {
    "text": (text_file, "not a usable results store"),
    "truncated": (truncated, "results store"),
    "corrupt": (corrupt, "results store"),
    "schema": (other_schema, "store schema 7"),
    "columns": (wrong_columns, "lacks the columns scenario"),
}


@pytest.fixture
def study_file(tmp_path) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


@pytest.mark.parametrize("case", HOSTILE)
def test_hostile_store_sweep(case, study_file, tmp_path):
    """sweep: the file named, what to do said, the file not changed, no side files."""
    out = tmp_path / "out"
    out.mkdir()
    make, words = HOSTILE[case]
    make(out / FILE)
    before = (out / FILE).read_bytes()
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "1")
    line = refused(p, str(out / FILE), words, "choose another --out")
    assert "--force" not in line  # --force does not start a store afresh
    assert (out / FILE).read_bytes() == before
    no_sides(out)
    assert not (out / "runs").exists()


@pytest.mark.parametrize("case", ["text", "schema"])
def test_hostile_store_compare(case, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    make, words = HOSTILE[case]
    make(out / FILE)
    p = cli("compare", "step_carpet", "--controllers", "fixed", "--seeds", "1", "--out", str(out))
    refused(p, str(out / FILE), words)
    no_sides(out)


@AS_ROOT
@pytest.mark.parametrize(
    "where, words",
    [
        ("file", (f"out/{FILE}: the store is read-only", "choose another --out")),
        # The sweep's lock file is the first write into the folder.
        ("folder", ("out: cannot write in it", "choose another --out")),
    ],
)
def test_read_only_store(where, words, study_file, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    good_store(out / FILE, rows=1)
    target = out / FILE if where == "file" else out
    target.chmod(0o444 if where == "file" else 0o555)
    try:
        p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "1")
        refused(p, *words)
        no_sides(out)
    finally:
        target.chmod(0o644 if where == "file" else 0o755)


def test_open_failure_removes_side_files_only_it_made(tmp_path):
    """A store opened over a foreign file removes the -wal/-shm it made, and keeps one that
    was there before (it is another process's, or holds rows)."""
    path = tmp_path / FILE
    other_schema(path)
    with pytest.raises(sweep.StudyError, match="store schema 7"):
        Store(path)
    no_sides(tmp_path)
    theirs = tmp_path / f"{FILE}-wal"
    theirs.write_bytes(b"")
    with pytest.raises(sweep.StudyError):
        Store(path)
    assert theirs.exists()


@AS_ROOT
def test_read_only_folder_store_opened_directly(tmp_path):
    """The store alone (as the export opens it) in a read-only folder: no side files."""
    good_store(tmp_path / FILE, rows=1)
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(sweep.StudyError, match="its folder is read-only"):
            Store(tmp_path / FILE)
        no_sides(tmp_path)
    finally:
        tmp_path.chmod(0o755)


@pytest.mark.parametrize(
    "seeds, words",
    [
        ("[-1]", "seeds from 0 to 2147483647"),
        ("[2147483648]", "seeds from 0 to 2147483647"),
        (f"[{2**64}]", "seeds from 0 to 2147483647"),
        ("[1.5]", "an array of integers"),
        ('["3"]', "an array of integers"),
        ("-2", "a count from 1 to 10000"),
    ],
)
def test_bad_seeds(seeds, words, tmp_path):
    """Refused when the study is read, before anything is planned or run."""
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace("seeds = 1", f"seeds = {seeds}"))
    out = tmp_path / "out"
    refused(cli("sweep", str(study), "--out", str(out), "--jobs", "1"), str(study), words)
    assert not out.exists()


def test_seed_count_past_the_largest_seed(tmp_path):
    """seeds = N from a scenario seed near the top would run seeds the worker refuses."""
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace("seeds = 1", "seeds = 2"))
    out = tmp_path / "out"
    p = cli("sweep", str(study), "--out", str(out), "--jobs", "1", "--set", "seed=2147483647")
    refused(p, "go past the largest seed, 2147483647")
    assert not out.exists()


def test_huge_grid_counted_before_planning(tmp_path):
    """A 10^9-point grid is refused from its axes' lengths, with the cap in the line,
    without building its points (which would take gigabytes)."""
    axes = {
        "terrain.height": [0.01 + i * 1e-5 for i in range(1000)],
        "rover.start_x": [-0.5 + i * 1e-4 for i in range(1000)],
        "duration": [5.0 + i * 1e-3 for i in range(1000)],
    }
    grid = "".join(f'"{k}" = [{", ".join(map(repr, v))}]\n' for k, v in axes.items())
    study = tmp_path / "study.toml"
    study.write_text(STUDY + "[grid]\n" + grid)
    out = tmp_path / "out"
    p = cli("sweep", str(study), "--out", str(out), "--jobs", "1")
    refused(p, "1000000000 runs", f"at most {sweep.MAX_RUNS}")
    assert not out.exists()


def test_grid_keys_that_differ_only_in_spaces_are_one_key(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(STUDY + '[grid]\n"terrain.height" = [0.04]\n" terrain.height" = [0.06]\n')
    refused(cli("sweep", str(study), "--out", str(tmp_path / "out")), "are the same key")
    loaded = sweep.load_study(_write(tmp_path, STUDY + '[grid]\n" terrain . height" = [0.04]\n'))
    assert loaded.grid_keys == ("terrain.height",)


def _write(folder, text):
    path = folder / "spaced.toml"
    path.write_text(text)
    return path


def test_planning_is_a_few_microseconds_a_seed_and_ids_follow_the_seed():
    """10^4 runs (one scenario, 10^4 seeds) plan in well under the 30 s they took when
    every seed was resolved and checked anew; each seed's resolved text is the writer's."""
    import dataclasses
    import time

    from rover_sim.scene import scenario_file

    study = sweep.Study(("step_carpet",), ("fixed",), 10_000)
    start = time.perf_counter()
    jobs = sweep.plan(study)
    assert time.perf_counter() - start < 3.0  # 0.13 s on a loaded 2-core machine
    assert len({j.run_id for j in jobs}) == 10_000
    base = scenario_file.load("step_carpet")
    for job in (jobs[1], jobs[4321], jobs[-1]):
        assert job.resolved == scenario_file.dumps(dataclasses.replace(base, seed=job.seed))
