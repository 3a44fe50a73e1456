"""rover-sim sweep: validation before any run, the results store, resuming after SIGINT,
SIGTERM and SIGKILL, keep modes, code versions, Dask, exports and figures."""

import json
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import cli_runner
import pytest

from rover_sim.sim import provenance
from rover_sim.studies import compare, figures, sweep
from rover_sim.studies.store import Store, scalars

EXE = str(Path(sys.executable).with_name("rover-sim"))
STUDY = """
scenarios = ["step_carpet"]
controllers = ["fixed", "smac"]
seeds = 2
[grid]
"terrain.height" = [0.04, 0.06]
"""
RUNS = 8
# A store's -wal and -shm files belong to the connections open on it (this test's readers,
# closed when collected): copying them races with their removal, and the closed writer
# left everything in the database file.
READERS_FILES = shutil.ignore_patterns("*-wal", "*-shm")
SHORT = ["--set", "duration=5"]
TIMING = {
    "wall_time_s",
    "physics_time_s",
    "real_time_factor",
    "finished_at",
}  # differ from run to run
WHEN = {"utc", "command"}  # of the provenance: when, and by which command, a run was made


cli = cli_runner.run


def rows(out: Path) -> dict[str, dict]:
    """The store's rows by run_id, without the columns that time the run."""
    with sqlite3.connect(out / "results.sqlite") as db:
        cursor = db.execute("SELECT * FROM runs")
        names = [d[0] for d in cursor.description]
        found = [dict(zip(names, values)) for values in cursor]
    by_id = {}
    for row in found:
        summary = row.pop("summary_json")
        row["summary"] = summary and {
            k: v for k, v in json.loads(summary).items() if k not in TIMING
        }
        if row["summary"]:
            made = row["summary"]["provenance"]
            row["summary"]["provenance"] = {k: v for k, v in made.items() if k not in WHEN}
        when = TIMING | {f"provenance.{k}" for k in WHEN}
        by_id[row["run_id"]] = {k: v for k, v in row.items() if k not in when}
    assert len(by_id) == len(found)  # no duplicate
    return by_id


def same_rows(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for run_id, row in a.items():
        other = b[run_id]
        # Columns that only one side has are null on the other (a column made by any row).
        keys = {k for k in row.keys() | other.keys() if row.get(k) is not None}
        keys |= {k for k in other if other.get(k) is not None}
        assert {k: row.get(k) for k in keys} == {k: other.get(k) for k in keys}, run_id


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("study") / "study.toml"
    path.write_text(STUDY)
    return path


@pytest.fixture(scope="module")
def reference(study_file, tmp_path_factory) -> Path:
    """The uninterrupted sweep on the local pool."""
    out = tmp_path_factory.mktemp("reference") / "out"
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "2", *SHORT)
    assert p.returncode == 0, p.stderr
    assert len(rows(out)) == RUNS
    return out


def test_rows_hold_every_summary_scalar_and_the_grid(reference):
    found = rows(reference)
    heights = sorted({r["terrain.height"] for r in found.values()})
    assert heights == [0.04, 0.06]
    for row in found.values():
        assert row["status"] == "ok" and row["error"] is None
        assert row["code_version"] == provenance.provenance()["code_hash"]
        for name, value in scalars(row["summary"]):
            assert row[name] == value, name
        assert f"height = {row['terrain.height']}" in row["resolved"]
    # The first seed of each (point, controller) keeps its folder, which names its row.
    kept = {r["folder"] for r in found.values()} - {None}
    assert len(kept) == 4
    for folder in kept:
        summary = json.loads((reference / folder / "summary.json").read_text())
        assert found[summary["run_id"]]["folder"] == folder
    assert (reference / "comparison.md").read_text().count("step_carpet [terrain.height=") == 6


def test_rerun_runs_nothing_and_a_changed_study_only_adds(reference, study_file, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference, out, ignore=READERS_FILES)
    before = rows(out)
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "2", *SHORT)
    assert p.returncode == 0 and f"0 ran now, {RUNS} already in" in p.stdout, p.stderr
    bigger = tmp_path / "bigger.toml"
    bigger.write_text(STUDY.replace("[0.04, 0.06]", "[0.04, 0.06, 0.08]"))
    p = cli("sweep", str(bigger), "--out", str(out), "--jobs", "2", *SHORT)
    assert p.returncode == 0 and f"4 ran now, {RUNS} already in" in p.stdout, p.stderr
    after = rows(out)
    assert len(after) == RUNS + 4
    same_rows(before, {k: v for k, v in after.items() if k in before})


def _wait_for_a_row(proc, out: Path) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with sqlite3.connect(out / "results.sqlite") as db:
                if db.execute("SELECT count(*) FROM runs").fetchone()[0]:
                    return
        except sqlite3.OperationalError:
            pass
        time.sleep(0.02)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_killed_sweep_rerun_gives_exactly_the_uninterrupted_rows(
    reference, study_file, tmp_path, signum
):
    out = tmp_path / "out"
    args = ["sweep", str(study_file), "--out", str(out), "--jobs", "2", *SHORT]
    proc = subprocess.Popen(
        [EXE, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    _wait_for_a_row(proc, out)
    assert proc.poll() is None, "the sweep ended before the signal"
    proc.send_signal(signum)
    proc.communicate(timeout=60)
    assert proc.returncode in (128 + signum, -signum)
    partial = rows(out)
    assert 1 <= len(partial) < RUNS
    p = cli(*args)
    assert p.returncode == 0, p.stderr
    assert "already in" in p.stdout and f"{len(partial)} already in" in p.stdout
    same_rows(rows(out), rows(reference))
    assert not [q for q in out.rglob(".*") if q.name != ".lock"]  # no temporary left over


def test_rows_of_another_code_version_are_flagged(reference, study_file, tmp_path):
    out = tmp_path / "out"
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "1", *SHORT)
    assert p.returncode == 0, p.stderr
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute("UPDATE runs SET code_version = 'old' WHERE seed = 1")
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "1", *SHORT)
    assert p.returncode == 2 and "made by code version old" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    p = cli("sweep", str(study_file), "--out", str(out), "--jobs", "1", "--force", *SHORT)
    assert p.returncode == 0 and "4 ran now, 4 already in" in p.stdout, p.stderr
    same_rows(rows(out), rows(reference))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (STUDY.replace("terrain.height", "terrain.heigth"), "terrain.heigth: unknown key"),
        (STUDY.replace("[0.04, 0.06]", "[0.04, -1.0]"), "terrain.height: expected a value in"),
        (STUDY.replace("[0.04, 0.06]", "[0.04, 0.04]"), "grid.terrain.height: expected distinct"),
        (STUDY.replace("[0.04, 0.06]", "[]"), "expected a non-empty array"),
        (STUDY.replace('"terrain.height"', "seed"), "vary it with seeds"),
        (STUDY.replace("seeds = 2", "seeds = [1, 1]"), "seeds: expected distinct seeds"),
        (STUDY.replace("seeds = 2", "seeds = 0"), "seeds: expected a count"),
        (STUDY.replace('"smac"', '"pid"'), "controllers: 'pid' is neither a controller type"),
        (STUDY.replace("seeds = 2", "keep = 'some'"), "keep: expected one of"),
        (STUDY.replace("seeds = 2", "seed = 2"), "seed: unknown key"),
        (STUDY.replace('["step_carpet"]', '["nowhere"]'), "no such scenario"),
        (STUDY.replace('["step_carpet"]', '["step_carpet", "step_carpet"]'), "the same file"),
        ("[grid\n", "not valid TOML"),
    ],
)
def test_bad_study_is_one_line_exit_2_before_anything(tmp_path, text, fragment):
    study = tmp_path / "study.toml"
    study.write_text(text)
    p = cli("sweep", str(study), "--out", str(tmp_path / "out"))
    assert p.returncode == 2 and fragment in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()


def test_keep_modes_and_exports(tmp_path):
    study = tmp_path / "study.toml"
    counts = {"all": 2, "first_seed": 1, "none": 0}
    for keep, folders in counts.items():
        study.write_text(
            f'scenarios = ["step_carpet"]\ncontrollers = ["fixed"]\nseeds = 2\nkeep = "{keep}"\n'
        )
        out = tmp_path / keep
        p = cli("sweep", str(study), "--out", str(out), "--set", "duration=1", "--export", "csv")
        assert p.returncode == 0, p.stderr
        assert len(list(out.glob("runs/*/*/log.npz"))) == folders
        header, *lines = (out / "results.csv").read_text().splitlines()
        assert len(lines) == 2 and "slip_distance_m" in header and "summary_json" not in header
    pa = pytest.importorskip("pyarrow.parquet")
    p = cli("sweep", str(study), "--out", str(out), "--set", "duration=1", "--export", "parquet")
    assert p.returncode == 0, p.stderr
    table = pa.read_table(out / "results.parquet")
    assert table.num_rows == 2 and "energy_J" in table.column_names


def test_dask_local_cluster_gives_the_pool_rows(reference, study_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        out = tmp_path / "out"
        p = cli(
            "sweep",
            str(study_file),
            "--out",
            str(out),
            "--scheduler",
            cluster.scheduler_address,
            *SHORT,
        )
    assert p.returncode == 0, p.stderr
    same_rows(rows(out), rows(reference))
    assert (
        out / "runs" / "step_carpet" / "terrain.height=0.04" / "smac_seed0" / "log.npz"
    ).is_file()


def test_failed_rerun_is_a_row_and_its_stale_log_is_never_drawn(
    reference, study_file, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    shutil.copytree(reference, out, ignore=READERS_FILES)
    result = sweep.run_study(sweep.load_study(study_file, ["duration=5"]), out, progress=False)
    assert result.ran == 0
    drawn = []
    monkeypatch.setattr(
        figures.plots, "comparison_figures", lambda logs, *_: drawn.append(set(logs)) or []
    )
    figures.run_figures(result, out / "figures")
    assert sorted(map(sorted, drawn)) == [["fixed", "smac"]] * 2
    # The same run again, now unstable: its row and folder say so, and it is not drawn.
    smac = next(j for j in result.jobs if j.controller == "smac" and j.folder)
    error = "simulation unstable at t = 1.234 s: MuJoCo warning mjWARN_BADQACC"
    store = Store(out / "results.sqlite")
    made = provenance.provenance()
    sweep._record(out, store, smac, sweep.Outcome("sim_error", error, None, made), result)
    result.rows = store.rows(j.run_id for j in result.jobs)
    store.close()
    row = result.rows[smac.run_id]
    assert (row["status"], row["error"], row["summary"]) == ("sim_error", error, None)
    assert row["slip_distance_m"] is None
    assert row["provenance.code_hash"] == row["code_version"] == made["code_hash"]
    assert not (out / smac.folder / "log.npz").exists()
    drawn.clear()
    figures.run_figures(result, out / "figures")
    assert sorted(map(sorted, drawn)) == [["fixed"], ["fixed", "smac"]]
    table, _ = compare.aggregate(result.summaries(), "fixed")
    success = table[smac.label, "smac"]["success"]
    assert success.n == 2 and success.value <= 0.5  # the failure counts as no success
