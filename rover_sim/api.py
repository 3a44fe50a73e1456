"""The Python interface (docs/PYTHON.md): one run, a comparison, a study, as functions.

``rover_sim.run``, ``rover_sim.compare``, ``rover_sim.sweep`` and ``rover_sim.replay`` are
these functions; ``import rover_sim`` imports this module only when one of them is first
used, so the package stays cheap to import. They do what the ``rover-sim`` commands of
the same names do and raise the same errors (``ScenarioError``, ``StudyError``, ...),
without progress bars.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rover_sim.analysis.replay import ReplayResult
from rover_sim.scene import scenario_file
from rover_sim.scene.config import Scenario
from rover_sim.sim.runner import RunResult
from rover_sim.studies import outputs
from rover_sim.studies.store import scalars
from rover_sim.studies.sweep import Study, StudyResult, check_study, load_study, run_study


def _scenario(scenario: str | Path | Scenario, overrides: Iterable[str]) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario_file.replace(scenario, overrides)
    return scenario_file.load(scenario, overrides)


@dataclass(frozen=True)
class Run:
    """A finished run: ``summary`` (summary.json's dict), ``log`` (log.npz's arrays by
    name, SPEC section 7) and ``scenario`` (the scenario as given, what reruns it)."""

    result: RunResult

    @property
    def summary(self) -> dict:
        return self.result.summary

    @property
    def log(self) -> dict[str, np.ndarray]:
        return self.result.log

    @property
    def scenario(self) -> Scenario:
        return self.result.scenario

    def write(self, folder: str | Path, force: bool = False) -> Path:
        """The run folder (summary.json, log.npz, log_schema.json, scenario.toml), staged
        and renamed into place as ``rover-sim run --out`` writes it; ``force`` replaces a
        run already there. Raises ``OutputError`` for a folder that cannot take it."""
        with outputs.StagedDir(outputs.check_out(folder, force, "folder")) as stage:
            outputs.write_run(self.result, stage)
        return Path(folder)


def run(
    scenario: str | Path | Scenario,
    controller: str = "smac",
    seed: int = 0,
    overrides: Iterable[str] = (),
    out: str | Path | None = None,
) -> Run:
    """Run ``scenario`` (a shipped name, a file or a :class:`Scenario`) with ``controller``
    (a shipped type or ``MODULE:FACTORY``), ``seed`` and ``--set``-style ``overrides``;
    with ``out``, also write its folder there (which must be new or empty)."""
    from rover_sim.sim.controllers import check_controller
    from rover_sim.sim.runner import run as run_loop

    scenario = _scenario(scenario, [*overrides, f"controller.type={controller}", f"seed={seed}"])
    check_controller(scenario)
    result = Run(run_loop(scenario))
    if out is not None:
        result.write(out)
    return result


class Records(Sequence[dict]):
    """Tidy results: one record (a dict) per run, with ``scenario``, ``controller``,
    ``seed``, one entry per grid axis (the dotted scenario key), ``status``, and every
    scalar of the run's summary by its dotted name, units in the names (``energy_J``,
    ``slip_mean_abs_by_position_mps.front``); the provenance is left out (it is in the
    store). :meth:`to_pandas` makes it a DataFrame."""

    def __init__(self, records: Iterable[Mapping[str, Any]], out: Path | None = None):
        self._records = [dict(r) for r in records]
        self.out = out  # the sweep directory that holds the store, when it was kept

    def __getitem__(self, index):
        return self._records[index]

    def __len__(self) -> int:
        return len(self._records)

    def __iter__(self) -> Iterator[dict]:
        return iter(self._records)

    def to_pandas(self):
        """A ``pandas.DataFrame``, one row per run and one column per field (pandas is an
        optional extra: ``pip install 'smac-rover-testbed[pandas]'``)."""
        try:
            import pandas
        except ImportError:
            raise ImportError(
                "to_pandas needs pandas: pip install 'smac-rover-testbed[pandas]'"
            ) from None
        return pandas.DataFrame.from_records(self._records)


def records(result: StudyResult) -> Records:
    """The tidy records of a finished study, in plan order."""
    rows = []
    for job in result.jobs:
        row = result.rows.get(job.run_id)
        if row is None:
            continue
        record = {"scenario": job.scenario, "controller": job.controller, "seed": job.seed}
        record |= dict(job.point)
        record |= {"status": row["status"], "error": row["error"]}
        summary = row["summary"] or {}
        record |= {
            k: v for k, v in scalars(summary) if not k.startswith("provenance.") and k not in record
        }
        rows.append(record)
    return Records(rows, result.out)


def _study_records(study: Study, out: str | Path | None, jobs: int) -> Records:
    if out is not None:
        return records(run_study(study, out, jobs=jobs, progress=False))
    with tempfile.TemporaryDirectory(prefix="rover-sim-") as tmp:
        found = records(run_study(study, Path(tmp) / "sweep", jobs=jobs, progress=False))
    found.out = None
    return found


def compare(
    scenarios: str | Sequence[str],
    controllers: Sequence[str] = ("fixed", "smac", "oracle"),
    seeds: int = 3,
    overrides: Sequence[str] = (),
    out: str | Path | None = None,
    jobs: int = 1,
) -> Records:
    """``rover-sim compare``: every scenario with every controller over ``seeds`` seeds, on
    ``jobs`` worker processes. With ``out`` the sweep directory (store, kept runs) is kept
    there and resumes as the command's does; without, it is temporary."""
    from rover_sim.studies import compare as compare_mod

    names = [scenarios] if isinstance(scenarios, str | Path) else list(scenarios)
    study = compare_mod.study([str(n) for n in names], controllers, seeds, overrides)
    return _study_records(study, out, jobs)


def sweep(
    study: str | Path | Study,
    out: str | Path | None = None,
    overrides: Sequence[str] = (),
    jobs: int = 1,
) -> Records:
    """``rover-sim sweep``: a study file (or :class:`Study`) into the sweep directory
    ``out`` (temporary when None), resuming what is already in its store."""
    if isinstance(study, Study):
        study = check_study(dataclasses.replace(study, overrides=(*study.overrides, *overrides)))
    else:
        study = load_study(study, overrides)
    return _study_records(study, out, jobs)


@dataclass(frozen=True)
class Replay:
    """A replay of recorded measurements: ``summary`` (summary.json's dict), ``log``
    (log.npz's arrays: the records and the estimator's outputs, no truth)."""

    result: ReplayResult

    @property
    def summary(self) -> dict:
        return self.result.summary

    @property
    def log(self) -> dict[str, np.ndarray]:
        return self.result.log

    def write(self, folder: str | Path, force: bool = False) -> list[Path]:
        """log.npz, log_schema.json, summary.json, scenario.toml and figures 3, 5 and 6
        (without truth lines) into ``folder``, staged and renamed into place; the files
        written."""
        from rover_sim.analysis import plots

        result = self.result
        scenario, log = result.scenario, result.log
        with outputs.StagedDir(outputs.check_out(folder, force, "folder")) as stage:
            files = {
                **outputs.log_files(log),
                "summary.json": outputs.json_bytes(result.summary),
                "scenario.toml": scenario_file.dumps(scenario).encode(),
            }
            outputs.write_files(stage, files)
            times = plots.default_belief_times(log)
            drawn = [
                plots.belief_sequence(log, scenario, times, stage / "fig3_beliefs.png"),
                plots.profile_vs_true({"smac": log}, scenario.name, stage / "fig5_profile.png"),
                plots.front_wheel_xz({"smac": log}, scenario.name, stage / "fig6_front_wheel.png"),
            ]
        return [Path(folder) / name for name in files] + [Path(folder) / p.name for p in drawn]


def replay(
    log: str | Path,
    scenario: str | Path | Scenario = "step_carpet",
    topics: Mapping[str, str] | None = None,
    overrides: Iterable[str] = (),
    out: str | Path | None = None,
) -> Replay:
    """The SMAC estimator on a recorded log (a CSV file or a ROS 2 bag, docs/REPLAY.md),
    with the rover and estimator of ``scenario``; ``topics`` renames the bag's topics
    (``{"imu": "/my/imu"}``). Raises ``RecordingError`` (one line) on a bad log."""
    from rover_sim.analysis import recordings
    from rover_sim.analysis import replay as replay_mod

    scenario = _scenario(scenario, overrides)
    recording = recordings.read(Path(log), scenario.control_dt, topics)
    result = Replay(replay_mod.replay(recording, scenario, str(log)))
    if out is not None:
        result.write(out)
    return result


def export(
    run: str | Path,
    bag: str | Path | None = None,
    csv: str | Path | None = None,
    storage: str = "sqlite3",
) -> int:
    """``rover-sim export RUN``: a run folder's measurements (and, apart, its truth) as a
    new rosbag2 folder ``bag`` (``storage`` sqlite3 or mcap) or a CSV file ``csv``, in
    the formats :func:`replay` reads (docs/REPLAY.md); the number of instants written.
    Raises ``LogError`` or ``OutputError`` (one line) for a folder or target it cannot use."""
    import json

    from rover_sim.analysis import recordings

    if (bag is None) == (csv is None):
        raise outputs.OutputError("export: give one of bag= and csv=")
    run = Path(run)
    log = outputs.read_log(run)
    try:
        start_x = float(json.loads((run / "summary.json").read_text())["start_x_m"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise outputs.OutputError(f"{run}/summary.json: no start_x_m ({err})") from None
    # The frame the run's estimator started in: its start x and the wheel-center height there.
    meta = {"start_x_m": start_x, "start_z_m": float(np.interp(start_x, *log["path_true"].T))}
    if csv is not None:
        target = Path(csv)
        tmp = target.with_name(f".{target.name}.tmp")
        recordings.write_csv(tmp, log, meta)
        tmp.replace(target)
        return len(log["t"])
    target = Path(bag)
    if target.exists():
        raise outputs.OutputError(f"{target}: exists; a bag is written into a new folder")
    stage = outputs.StagedDir(target)  # the bag is made in the stage, then moved into place
    try:
        recordings.write_bag(stage.path / "bag", log, meta, storage)
        os.replace(stage.path / "bag", target)
    finally:
        stage.discard()
    return len(log["t"])
