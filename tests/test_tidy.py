"""Tidy results: typed store columns, grid axes as columns of comparison.csv, the store
exported as a table, the log's schema written beside it."""

import csv
import io
import json
import sqlite3

import numpy as np
import pytest

from rover_sim import cli
from rover_sim.scene import scenario_file
from rover_sim.sim import log_schema
from rover_sim.sim.runner import run
from rover_sim.studies import compare, outputs
from rover_sim.studies.store import Store

ROW = {"run_id": "a1", "scenario": "step_carpet", "controller": "fixed", "seed": 0, "status": "ok"}
SUMMARY = {"success": True, "energy_J": 1.5, "steps": 3, "note": "x", "gone": None}


def _store(path, grid=(("terrain.height", 0.04), ("ground.material", "carpet"))):
    store = Store(path)
    store.add({**ROW, **dict(grid)}, SUMMARY)
    store.close()


def test_store_columns_have_sqlite_types(tmp_path):
    _store(tmp_path / "results.sqlite")
    with sqlite3.connect(tmp_path / "results.sqlite") as db:
        types = {row[1]: row[2] for row in db.execute("PRAGMA table_info(runs)")}
        seed, height = db.execute('SELECT seed, "terrain.height" FROM runs').fetchone()
    assert types["seed"] == "INTEGER" and types["scenario"] == "TEXT"
    assert types["terrain.height"] == "REAL" and types["ground.material"] == "TEXT"
    assert types["success"] == "INTEGER" and types["energy_J"] == "REAL"
    assert types["steps"] == "INTEGER" and types["note"] == "TEXT" and types["gone"] == ""
    assert (seed, height) == (0, 0.04)


def test_comparison_csv_has_the_grid_axes_as_columns_in_the_given_order():
    summaries = [
        {
            "scenario": f"step_carpet [terrain.height={h}]",
            "controller": c,
            "seed": s,
            "grid": {"terrain.height": h},
            "energy_J": 1.0 + s,
        }
        for h in (0.06, 0.04)
        for c in ("smac", "fixed")
        for s in range(2)
    ]
    table, diffs = compare.aggregate(summaries, "smac")
    rows = list(
        csv.DictReader(io.StringIO(compare.csv_text(table, diffs, compare._points(summaries))))
    )
    assert list(rows[0])[:4] == ["kind", "scenario", "terrain.height", "controller"]
    values = [(r["terrain.height"], r["controller"]) for r in rows if r["kind"] == "value"]
    assert list(dict.fromkeys(values)) == [
        ("0.06", "smac"),
        ("0.06", "fixed"),
        ("0.04", "smac"),
        ("0.04", "fixed"),
    ]
    assert {r["scenario"] for r in rows} == {"step_carpet"}
    energy = [r for r in rows if r["metric"] == "energy" and r["kind"] == "value"]
    assert float(energy[0]["mean"]) == pytest.approx(1.5)


@pytest.mark.parametrize("where", ["file", "folder"])
def test_export_store_as_csv(tmp_path, capsys, where):
    _store(tmp_path / "results.sqlite")
    source = tmp_path / "results.sqlite" if where == "file" else tmp_path
    assert (
        cli.main(["export", str(source), "--format", "csv", "--out", str(tmp_path / "t.csv")]) == 0
    )
    rows = list(csv.DictReader(open(tmp_path / "t.csv")))
    assert len(rows) == 1 and rows[0]["energy_J"] == "1.5" and rows[0]["terrain.height"] == "0.04"
    assert "summary_json" not in rows[0]
    assert cli.main(["export", str(source), "--bag", str(tmp_path / "b")]) == 2
    assert "takes --format" in capsys.readouterr().err


def test_the_log_schema_names_every_array_and_qpos(tmp_path):
    scenario = scenario_file.load("step_carpet", ["duration=0.1", "controller.type=smac"])
    result = run(scenario)
    folder = tmp_path / "run"
    folder.mkdir()
    outputs.write_run(result, folder)
    schema = json.loads((folder / "log_schema.json").read_text())
    arrays = schema["arrays"]
    assert set(arrays) == set(result.log)
    unknown = [k for k, v in arrays.items() if v["unit"] is None]
    assert not unknown, f"log keys without a unit in rover_sim.sim.log_schema.SCHEMA: {unknown}"
    for key, value in result.log.items():
        assert arrays[key]["shape"] == list(np.shape(value))
        assert len(arrays[key]["axes"]) == np.ndim(value), key
    names = schema["qpos_names"]
    assert len(names) == result.log["qpos"].shape[1] == len(set(names))
    assert names[:7] == [f"rover/root.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    assert "rover/bogie_left" in names and "rover/wheel_back_right" in names
    assert set(schema["axis_labels"]["wheel"]) == set(log_schema.LABELS["wheel"])
