"""Studies: scenarios x grid points x controllers x seeds (SPEC section 9), run into a
resumable results store.

A study file (TOML)::

    scenarios = ["step_carpet", "step_sand"]     # shipped names or paths
    controllers = ["fixed", "smac", "oracle"]    # the first is the tables' baseline
    seeds = 5                                     # or a list: [0, 1, 2]
    keep = "first_seed"                           # run folders kept: first_seed | all | none
    keep_every_seed = { scenarios = ["step_carpet"], controllers = ["smac"] }  # and these
    video = false                                 # kept runs also render and track video
    [grid]                                        # dotted scenario keys -> values
    "terrain.height" = [0.04, 0.06, 0.08]
    [variants.smac_gs]                            # a named controller variant (variants.py)
    controller = "smac"
    set = { "sensors.ground_speed" = true }
    [report.reproduction]                         # a report section and its settings
    [search]                                      # optional: one key bisected per line
    key = "ground.friction"                       #   (rover_sim.studies.search)
    low = 0.05
    high = 1.1
    resolution = 0.01

``seeds = N`` means the scenario's own seed and the N - 1 after it, as in ``compare``.
:func:`plan` resolves and checks every run before anything is written; :func:`run_study`
runs the runs that have no row in ``DIR/results.sqlite`` and writes each row (and the
kept run folder) as its run ends, so an interrupted or killed sweep, run again, ends
with exactly the rows of an uninterrupted one. ``compare`` is a study without a grid. A
study with ``[search]`` has no fixed runs: :func:`plan_lines` checks its lines and
:func:`run_study` runs each line's search in rounds, a row per tested value.
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import itertools
import json
import math
import tempfile
import tomllib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_sim.scene import config, model_checks, scenario_file, terrain, toml_file
from rover_sim.sim import provenance
from rover_sim.sim.progress import bar as progress_bar
from rover_sim.studies import executors, interrupts, outputs, search
from rover_sim.studies import variants as variant_table
from rover_sim.studies.search import Found, Pending, Search, decide

# StudyError lives with the store, which raises it too; the rest import it from here.
from rover_sim.studies.store import FILE as STORE_FILE
from rover_sim.studies.store import Store, StudyError, scalars

KEEP = ("first_seed", "all", "none")
# Keys the grid may not vary: the study has its own lists for them.
NOT_GRID = {"seed": "seeds", "controller.type": "controllers"}
MAX_RUNS = 1_000_000
# A run's seed has the scenario file's bounds: the worker reads its run back from the
# resolved TOML, which refuses a seed outside them, so every such run would fail.
SEEDS = config.TOP_LIMITS["seed"]


@dataclass(frozen=True)
class Study:
    """What to run. ``grid`` maps dotted scenario keys to the values to try, in order;
    ``overrides`` (``--set``) apply to every run, before the grid. ``controllers`` name
    types or ``variants``; ``keep_every_seed`` = (scenario names, controller names) whose
    runs keep every seed's folder whatever ``keep`` says; ``report`` = (section name,
    its settings) pairs for :mod:`rover_sim.studies.sections`; ``belief_times``: scenario
    name -> the times (s) of figure 3 with ``--plot``, only for those named (None: every
    scenario, at evenly spread times)."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: int | tuple[int, ...] = 3
    grid: tuple[tuple[str, tuple], ...] = ()
    keep: str = "first_seed"
    video: bool = False
    overrides: tuple[str, ...] = ()
    source: str = "<study>"
    search: Search | None = None  # [search]: one key bisected per line (studies.search)
    variants: tuple[variant_table.Variant, ...] = ()
    keep_every_seed: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
    report: tuple[tuple[str, dict], ...] = ()
    belief_times: tuple[tuple[str, tuple[float, ...]], ...] | None = None

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)


def check_study(study: Study) -> Study:
    """The study with its lists checked (not yet its scenarios: :func:`plan` does that)."""
    where = study.source

    def fail(key: str, expected: str, got: Any) -> None:
        shown = repr(got)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise StudyError(f"{where}: {key}: expected {expected}, got {shown}")

    def strings(key: str, value: Any) -> tuple[str, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            fail(key, "a non-empty array of strings", value)
        if not all(isinstance(v, str) and v for v in value):
            fail(key, "an array of non-empty strings", value)
        return tuple(value)

    strings("scenarios", study.scenarios)
    controllers = strings("controllers", study.controllers)
    if len(set(controllers)) < len(controllers):
        fail("controllers", "distinct names", list(controllers))
    variant_table.check(controllers, study.variants, where)
    for key, names in zip(("scenarios", "controllers"), study.keep_every_seed, strict=True):
        if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
            fail(f"keep_every_seed.{key}", "an array of names", names)
    seeds = study.seeds
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if not 1 <= seeds <= 10_000:
            fail("seeds", "a count from 1 to 10000, or an array of seeds", seeds)
    elif isinstance(seeds, (list, tuple)) and seeds:
        if not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
            fail("seeds", "an array of integers", seeds)
        if not all(SEEDS["min"] <= s <= SEEDS["max"] for s in seeds):
            fail("seeds", f"seeds from {SEEDS['min']} to {SEEDS['max']}", seeds)
        if len(set(seeds)) < len(seeds):
            fail("seeds", "distinct seeds", seeds)
        seeds = tuple(seeds)
    else:
        fail("seeds", "a count, or a non-empty array of seeds", seeds)
    if study.keep not in KEEP:
        fail("keep", f"one of {', '.join(KEEP)}", study.keep)
    if not isinstance(study.video, bool):
        fail("video", "true or false", study.video)
    grid, named = [], {}
    for written, values in study.grid:
        # " terrain.height" and "terrain.height" are one key: two axes would repeat runs.
        key = ".".join(part.strip() for part in str(written).split("."))
        if key in named:
            raise StudyError(
                f"{where}: grid: {named[key]!r} and {written!r} are the same key {key!r}"
            )
        named[key] = written
        if key in NOT_GRID:
            raise StudyError(f"{where}: grid.{key}: vary it with {NOT_GRID[key]} = [...]")
        if not isinstance(values, (list, tuple)) or not values:
            fail(f"grid.{key}", "a non-empty array of values", values)
        if not all(isinstance(v, (bool, int, float, str)) for v in values):
            fail(f"grid.{key}", "an array of numbers, strings or booleans", values)
        if len(set(values)) < len(values):
            fail(f"grid.{key}", "distinct values", values)
        grid.append((key, tuple(values)))
    if study.search is not None:
        key = study.search.key
        if key in NOT_GRID:
            raise StudyError(f"{where}: search.key: vary {key} with {NOT_GRID[key]} = [...]")
        if key in named:
            raise StudyError(f"{where}: search.key: {key} is a grid key too")
    # Counted from the lengths, so a huge grid is refused before any plan is built.
    count = math.prod(len(values) for _, values in grid)
    count *= len(study.scenarios) * len(controllers)
    count *= seeds if isinstance(seeds, int) else len(seeds)
    if count > MAX_RUNS:
        raise StudyError(f"{where}: {count} runs; at most {MAX_RUNS} in one study")
    every = tuple(tuple(names) for names in study.keep_every_seed)
    return dataclasses.replace(
        study, controllers=controllers, seeds=seeds, grid=tuple(grid), keep_every_seed=every
    )


STUDY_KEYS = ("scenarios", "controllers", "seeds", "keep", "video", "grid", "search")
STUDY_KEYS += ("keep_every_seed", "variants", "report", "belief_times")


def _seconds(t: Any) -> bool:
    return isinstance(t, (int, float)) and not isinstance(t, bool) and t >= 0


def load_study(path: str | Path, overrides: Sequence[str] = ()) -> Study:
    """Read and check a study file; ``overrides`` are ``--set`` values for every run."""
    path = Path(path)
    if not path.exists():
        raise StudyError(f"{path}: no such study file")
    raw = toml_file.read(path, str(path), StudyError)
    for key in raw:
        if key not in STUDY_KEYS and key != "description":
            raise StudyError(f"{path}: {key}: unknown key; allowed: {', '.join(STUDY_KEYS)}")
    for key in ("scenarios", "controllers"):
        if key not in raw:
            raise StudyError(f"{path}: {key}: missing")
    grid = raw.get("grid", {})
    if not isinstance(grid, dict):
        raise StudyError(f"{path}: grid: expected a table of dotted keys and arrays")
    # Scenario paths are relative to the study file, as a reader of the file expects.
    scenarios = raw["scenarios"]
    if isinstance(scenarios, list):
        scenarios = [
            str(path.parent / s) if isinstance(s, str) and s.endswith(".toml") else s
            for s in scenarios
        ]
    every = raw.get("keep_every_seed", {})
    if not isinstance(every, dict) or set(every) - {"scenarios", "controllers"}:
        raise StudyError(f"{path}: keep_every_seed: expected a table of scenarios and controllers")
    beliefs = raw.get("belief_times")
    if beliefs is not None:
        times = lambda v: isinstance(v, list) and all(_seconds(t) for t in v)  # noqa: E731
        if not isinstance(beliefs, dict) or not all(times(v) for v in beliefs.values()):
            raise StudyError(f"{path}: belief_times: expected scenario names -> arrays of s")
        beliefs = tuple((k, tuple(float(t) for t in v)) for k, v in beliefs.items())
    report = raw.get("report", {})
    if not isinstance(report, dict) or not all(isinstance(v, dict) for v in report.values()):
        raise StudyError(f"{path}: report: expected a table of section tables")
    # Scenario paths are relative to the study file, as a reader of the file expects.
    scenarios = raw["scenarios"]
    if isinstance(scenarios, list):
        scenarios = [
            str(path.parent / s) if isinstance(s, str) and s.endswith(".toml") else s
            for s in scenarios
        ]
    return check_study(
        Study(
            scenarios=scenarios,
            controllers=raw["controllers"],
            seeds=raw.get("seeds", 3),
            grid=tuple(grid.items()),
            keep=raw.get("keep", "first_seed"),
            video=raw.get("video", False),
            overrides=tuple(overrides),
            source=str(path),
            search=search.from_table(raw["search"], str(path)) if "search" in raw else None,
            variants=variant_table.parse(raw.get("variants", {}), str(path)),
            keep_every_seed=(every.get("scenarios", ()), every.get("controllers", ())),
            report=tuple(report.items()),
            belief_times=beliefs,
        )
    )


@dataclass(frozen=True)
class Job:
    """One run of a study. ``resolved`` is the resolved scenario TOML (it holds the
    controller and the seed): the worker runs exactly that, and ``run_id`` hashes it."""

    run_id: str
    scenario: str
    controller: str
    seed: int
    point: tuple[tuple[str, Any], ...]
    resolved: str
    folder: str | None  # kept run folder, relative to the sweep directory
    video: bool = False
    sim_time: float = 0.0  # simulated seconds: the run's cost, to start the longest first
    run_timeout: float = interrupts.RUN_TIMEOUT_S  # wall-clock seconds the worker allows it

    @property
    def point_label(self) -> str:
        return ",".join(f"{k}={v}" for k, v in self.point)

    @property
    def label(self) -> str:
        """The scenario name, and the grid point if any: the tables' row name."""
        return f"{self.scenario} [{self.point_label}]" if self.point else self.scenario

    @property
    def group_folder(self) -> str:
        """Folder of the (scenario, grid point): runs/ and figures/ use it."""
        parts = [outputs.slug(self.scenario)] + (
            [outputs.slug(self.point_label)] if self.point else []
        )
        return "/".join(parts)


def run_id(resolved: str) -> str:
    """Hash of the resolved scenario and of the contents of every heightmap file it names:
    the TOML holds only the map's path, and a rewritten map must make a new run, not reuse
    the stored one. A scenario without a heightmap keeps the id of its TOML alone."""
    digest = hashlib.sha256(resolved.encode())
    if '"heightmap"' in resolved:  # parse only the few scenarios that can name a map
        tables, files = [tomllib.loads(resolved)], set()
        while tables:
            table = tables.pop()
            if table.get("type") == "heightmap" and isinstance(table.get("file"), str):
                files.add(table["file"])
            tables += [v for v in table.values() if isinstance(v, dict)]
        for file in sorted(files):
            try:
                digest.update(f"\0{file}\0{terrain.file_digest(file)}".encode())
            except ValueError as err:  # the map went away or changed kind after loading
                raise StudyError(str(err)) from None
    return digest.hexdigest()[:32]


def with_seed(resolved: str, seed: int) -> str:
    """The resolved scenario TOML ``resolved`` with its top-level ``seed`` set to ``seed``:
    the one line ``seed = N`` before the first table (a name or description cannot hold a
    line break: the TOML writer escapes it)."""
    head, table, rest = resolved.partition("\n[")
    lines = head.split("\n")
    at = next(i for i, line in enumerate(lines) if line.startswith("seed = "))
    lines[at] = f"seed = {seed}"
    return "\n".join(lines) + table + rest


def plan(study: Study) -> list[Job]:
    """Every run of the study, resolved and checked: a bad scenario, grid key or value, or
    two scenarios sharing a name (their rows and folders would mix) fail here, as one
    line, before anything runs. A search study has no fixed runs: see :func:`plan_lines`."""
    if study.search is not None:
        raise ValueError("a search study's runs are planned line by line (plan_lines)")
    seen: dict[str, str] = {}
    return [job for line in _lines(study) for job in line_jobs(study, line, seen)]


@dataclass(frozen=True)
class Line:
    """One (scenario file, grid point, controller) of a study: a search runs one per line."""

    path: Path
    scenario: str  # its name
    point: tuple[tuple[str, Any], ...]
    controller: str


def _lines(study: Study) -> Iterator[Line]:
    files = {}
    for name in study.scenarios:
        path = scenario_file.resolve_path(name).resolve()
        scn_name = scenario_file.load(path, study.overrides).name
        if scn_name in files:
            same = "the same file" if files[scn_name] == path else f"{files[scn_name]} and {path}"
            raise StudyError(
                f"{study.source}: scenarios: {same} both have the name {scn_name!r}; the "
                "tables and run folders are keyed by name, so give each a distinct name"
            )
        files[scn_name] = path
    for variant in study.variants:
        strays = [s for s in variant.scenarios if s not in files]
        if strays:
            raise StudyError(
                f"{study.source}: variants.{variant.name}: scenarios: {strays[0]!r} is not a "
                f"scenario of the study ({', '.join(files)})"
            )
    keys = study.grid_keys
    # check_study counted the runs; the points are made one at a time, never as a list.
    points = itertools.product(*(values for _, values in study.grid))
    for (name, path), values in itertools.product(files.items(), points):
        point = tuple(zip(keys, values, strict=True))
        for controller in study.controllers:
            if variant_table.resolve(controller, study.variants).runs_on(name):
                yield Line(path, name, point, controller)


def plan_lines(study: Study) -> list[Line]:
    """A search study's lines, each checked at its search's lowest and highest values
    (the whole first seed, as :func:`plan` checks a run), so a bad key or a value out of
    the key's range fails before anything runs."""
    lines, seen = list(_lines(study)), {}
    for line in lines:
        for value in (study.search.low, study.search.ceiling):
            line_jobs(study, line, seen, value)
    return lines


def line_jobs(
    study: Study, line: Line, seen: dict[str, str], value: float | None = None
) -> list[Job]:
    """The runs of one line, a run per seed; ``value``: the search key's value, which
    joins the grid point. ``seen`` (run_id -> label) catches a grid that repeats a run."""
    from rover_sim.sim.controllers import check_controller

    path, controller = line.path, line.controller
    variant = variant_table.resolve(controller, study.variants)
    point = line.point + (() if value is None else ((study.search.key, value),))
    grid_overrides = [f"{k}={variant_table.literal(v)}" for k, v in point]
    where = f"{study.source}: {path.name} [{','.join(grid_overrides)}]" if point else None
    if variant.overrides:
        where = f"{where or study.source}: variants.{controller}"
    try:
        base = scenario_file.load(
            path,
            [
                *study.overrides,
                *variant.overrides,
                *grid_overrides,
                f"controller.type={variant.controller}",
            ],
        )
        check_controller(base)
    except config.ScenarioError as err:
        raise StudyError(f"{where}: {err}" if where else str(err)) from None
    if isinstance(study.seeds, int) and base.seed + study.seeds - 1 > SEEDS["max"]:
        raise StudyError(
            f"{study.source}: seeds: {study.seeds} seeds from the scenario's seed "
            f"{base.seed} go past the largest seed, {SEEDS['max']}"
        )
    seeds = (
        range(base.seed, base.seed + study.seeds) if isinstance(study.seeds, int) else study.seeds
    )
    jobs, first = [], None
    for i, seed in enumerate(seeds):
        if first is None:
            # The first seed is checked whole here (its start, its draws), so a bad
            # scenario fails before anything runs; every other seed differs from it only
            # in the seed, and its draws are checked by its worker (execute): planning
            # stays a few microseconds a run.
            scenario = dataclasses.replace(base, seed=seed)
            try:
                model_checks.check_start(scenario, str(path))
                scenario_file.sample(scenario)
            except config.ScenarioError as err:
                raise StudyError(f"{where}: {err}" if where else str(err)) from None
            first, resolved = seed, scenario_file.dumps(scenario)
        else:
            resolved = with_seed(resolved, seed)
        rid = run_id(resolved)
        job = Job(
            rid, base.name, controller, seed, point, resolved, None, study.video, base.duration
        )
        if rid in seen:
            raise StudyError(
                f"{study.source}: {job.label} [{controller}, seed {seed}] is the same "
                f"run as {seen[rid]}; the grid or the seeds repeat a run"
            )
        seen[rid] = f"{job.label} [{controller}, seed {seed}]"
        every = line.scenario in study.keep_every_seed[0] and controller in study.keep_every_seed[1]
        if every or study.keep == "all" or (study.keep == "first_seed" and i == 0):
            folder = f"runs/{job.group_folder}/{controller}_seed{seed}"
            job = dataclasses.replace(job, folder=folder)
        jobs.append(job)
    return jobs


@dataclass
class Outcome:
    """What a worker returns: status ``ok`` or ``sim_error``, the error text, the summary,
    the worker's provenance (the summary's, for a run that ended) and, for a kept run, its
    folder's files by name."""

    status: str
    error: str | None
    summary: dict | None
    provenance: dict
    files: dict[str, bytes] = field(default_factory=dict)


def execute(job: Job) -> Outcome:
    """Run one job (in a worker process or on a Dask worker) and return its outcome."""
    from rover_sim.sim.runner import run
    from rover_sim.sim.simulation import SimulationError

    scenario = scenario_file.from_dict(tomllib.loads(job.resolved), job.label)
    files = {}
    try:
        model_checks.check_start(scenario, job.label)  # plan checked the first seed's only
        scenario_file.sample(scenario)
    except config.ScenarioError as err:
        return Outcome("sim_error", f"seed {job.seed}: {err}", None, provenance.provenance())
    try:
        with interrupts.time_limit(job.run_timeout):
            result = run(scenario)
            if job.folder is not None and job.video:
                with tempfile.TemporaryDirectory(prefix="rover-sim-") as tmp:
                    result = outputs.add_optical(result, Path(tmp), video=True)
                    files = outputs.read_files(Path(tmp))
    except (SimulationError, interrupts.RunTimeout) as err:
        return Outcome("sim_error", str(err), None, provenance.provenance())
    if job.folder is not None:
        files |= outputs.run_files(result, run_id=job.run_id)
    return Outcome("ok", None, result.summary, result.summary["provenance"], files)


@dataclass
class StudyResult:
    """A finished (or resumed) study: its jobs in plan order and the store's rows of them."""

    study: Study
    out: Path
    jobs: list[Job]
    rows: dict[str, dict] = field(default_factory=dict)
    ran: int = 0
    failed: int = 0
    skipped: int = 0
    crashed: list[tuple[Job, str]] = field(default_factory=list)
    # A search study's lines and their results (None: a run of it crashed, no result).
    found: list[tuple[Line, Found | None]] = field(default_factory=list)

    def outcomes(self) -> Iterator[tuple[Job, dict]]:
        """Per job with a row, in plan order: the job and its summary, or the error of a
        failed run; ``scenario`` is the job's label (name and grid point), ``grid`` the
        point (dotted key -> value)."""
        for job in self.jobs:
            row = self.rows.get(job.run_id)
            if row is not None:
                ids = {"scenario": job.label, "controller": job.controller, "seed": job.seed}
                ids["grid"] = dict(job.point)
                found = {"error": row["error"]} if row["summary"] is None else row["summary"]
                yield job, found | ids

    def summaries(self) -> list[dict]:
        """The summaries of :meth:`outcomes`, for the tables."""
        return [summary for _, summary in self.outcomes()]

    def kept_folder(self, job: Job) -> Path | None:
        """The job's kept folder, if the study's own successful row wrote its log there
        (not an older run of another row)."""
        row = self.rows.get(job.run_id)
        if job.folder is None or row is None or row["status"] != "ok":
            return None
        folder = self.out / job.folder
        try:
            made = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError):
            return None
        return (
            folder if made.get("run_id") == job.run_id and (folder / "log.npz").is_file() else None
        )

    def failures(self) -> list[str]:
        """One line per failed or crashed run of the study."""
        lines = [
            f"{job.label} [{job.controller}, seed {job.seed}]: {self.rows[job.run_id]['error']}"
            for job in self.jobs
            if job.run_id in self.rows and self.rows[job.run_id]["status"] != "ok"
        ]
        lines += [
            f"{job.label} [{job.controller}, seed {job.seed}]: crashed, no row ({message})"
            for job, message in self.crashed
        ]
        return lines


def check_dir(out: str | Path) -> Path:
    """``out`` as a sweep directory: missing, empty, or one holding a results store."""
    if str(out) == "":
        raise StudyError("--out: empty path")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise StudyError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not (path / STORE_FILE).is_file():
        raise StudyError(
            f"--out {path}: holds files but no {STORE_FILE}, so it is not a sweep's "
            "directory; choose another"
        )
    return path


@contextmanager
def _locked(out: Path) -> Iterator[None]:
    """One sweep at a time in a directory (the lock goes with the process, even killed)."""
    try:
        fh = open(out / ".lock", "w")
    except OSError as err:
        # A read-only --out fails here first, before the store would.
        raise StudyError(
            f"--out {out}: cannot write in it ({err.strerror}); choose another --out"
        ) from None
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StudyError(f"--out {out}: another sweep is running in it") from None
        yield


def _write_folder(out: Path, job: Job, reply: Outcome) -> None:
    """The kept run folder, replacing any earlier one: a failed run leaves only its
    summary.json, so no figure is ever drawn from an older run's log."""
    files = reply.files
    if reply.status != "ok":
        error = {"run_id": job.run_id, "status": reply.status, "error": reply.error}
        files = {"summary.json": outputs.json_bytes(error)}
    with outputs.StagedDir(out / job.folder, root=out) as stage:
        outputs.write_files(stage, files)


def run_study(
    study: Study,
    out: str | Path,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    progress: bool = True,
    run_timeout: float = interrupts.RUN_TIMEOUT_S,
) -> StudyResult:
    """Run what of ``study`` has no row in ``out/results.sqlite``, on ``jobs`` local worker
    processes or the Dask scheduler at ``scheduler``; a run longer than ``run_timeout``
    s of wall-clock time is ended by its worker and stored as failed (not on Dask, whose
    tasks run outside the main thread, where no signal arrives).

    Rows made by another code version are an error unless ``force`` (then they are run
    again and replaced). On SIGINT or SIGTERM (inside :func:`interrupts.as_exception`)
    the workers are ended and :class:`interrupts.Interrupted` is raised with ``kept``,
    a line saying what was kept.
    """
    planned = plan(study) if study.search is None else plan_lines(study)
    out = check_dir(out)
    try:
        executor = (
            executors.DaskCluster(execute, scheduler)
            if scheduler
            else executors.ProcessPool(execute, jobs)
        )
    except ValueError as err:
        raise StudyError(str(err)) from None
    result = None
    try:
        with executor:
            try:
                out.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise StudyError(
                    f"--out {out}: cannot make the directory ({err.strerror})"
                ) from None
            with _locked(out):
                outputs.remove_stale_stages(out)
                store = Store(out / STORE_FILE)
                try:
                    run = _run if study.search is None else _run_search
                    result = run(study, planned, out, store, executor, force, progress, run_timeout)
                finally:
                    store.close()
        interrupts.check()  # a signal whose exception some code swallowed
    except interrupts.Interrupted as err:
        if result is not None:  # while the workers ended: the runs were all done
            err.kept = (
                f"the study's {len(result.rows)} rows are in {out / STORE_FILE}; run the "
                "same command again for its tables"
            )
        raise
    return result


def _run(study, planned, out, store, executor, force, progress, run_timeout) -> StudyResult:
    version = provenance.provenance()["code_hash"]
    done = store.versions()
    stale = {j.run_id for j in planned if done.get(j.run_id, version) != version}
    if stale and not force:
        others = sorted({done[r] for r in stale})
        raise StudyError(
            f"--out {out}: {len(stale)} of the study's rows were made by code version "
            f"{', '.join(others)} (this is {version}); pass --force to run them again, or "
            "choose another directory"
        )
    todo = [
        dataclasses.replace(j, run_timeout=run_timeout)
        for j in planned
        if j.run_id not in done or j.run_id in stale
    ]
    for job in todo:  # a planted symlink (runs -> elsewhere) is refused before any run
        if job.folder is not None:
            outputs.confine(out / job.folder, out)
    # Longest first: the last runs to end are short ones, so no worker idles long at the end.
    todo.sort(key=lambda j: -j.sim_time)
    result = StudyResult(study, out, planned, skipped=len(planned) - len(todo))
    try:
        replies = executor.results(todo)  # local workers start here, before any thread
        bar = progress_bar(
            progress,
            total=len(planned),
            initial=result.skipped,
            unit="run",
            desc="sweep",
        )
        with bar:
            bar.set_postfix(failed=0, skipped=result.skipped)
            for job, reply in replies:
                with interrupts.deferred():  # a finished run is written whole
                    _record(out, store, job, reply, result)
                interrupts.check()  # a signal whose exception some code swallowed
                bar.update()
                bar.set_postfix(failed=result.failed, skipped=result.skipped)
        result.rows = store.rows(j.run_id for j in planned)
    except interrupts.Interrupted as err:
        left = len(todo) - result.ran
        err.kept = f"kept the {result.ran} runs finished before it ({len(store.versions())} rows "
        err.kept += f"in {out / STORE_FILE}); " + (
            f"run the same command again to finish the other {left}"
            if left
            else "every run has its row; run the same command again for the tables"
        )
        raise
    return result


def _record(out: Path, store: Store, job: Job, reply, result: StudyResult) -> None:
    if isinstance(reply, executors.Crash):
        result.crashed.append((job, reply.message))
        result.failed += 1
        return
    if job.folder is not None:
        _write_folder(out, job, reply)
    row = {
        "run_id": job.run_id,
        "scenario": job.scenario,
        "controller": job.controller,
        "seed": job.seed,
        "status": reply.status,
        "error": reply.error,
        # The worker's code hash: the code that computed the row, not the dispatcher's.
        "code_version": reply.provenance["code_hash"],
        "folder": job.folder,
        "resolved": job.resolved,
        **dict(job.point),
        # Also for a run that failed, which has no summary to carry it.
        **dict(scalars(reply.provenance, "provenance.")),
    }
    store.add(row, reply.summary)
    result.ran += 1
    result.failed += reply.status != "ok"


def _run_search(study, lines, out, store, executor, force, progress, run_timeout) -> StudyResult:
    """A search study in rounds: each round asks every open line's protocol
    (:func:`search.decide`) what to run next, answers from the store's rows what it can,
    and runs the rest of every line together, so the workers stay busy across lines. A
    line whose run crashed (no row) is closed without a result."""
    version = provenance.provenance()["code_hash"]
    spec = study.search
    rows = {rid: row for rid, row in store.rows().items() if row["code_version"] == version}
    seen: dict[str, str] = {}
    known: list[dict[int, bool]] = [{} for _ in lines]
    by_value: dict[tuple[int, int], list[Job]] = {}  # (line, grid index) -> its runs
    line_of: dict[str, int] = {}  # run_id -> line
    found: list[Found | None] = [None] * len(lines)
    total = StudyResult(study, out, [])
    open_lines = list(range(len(lines)))
    while open_lines:
        todo, waiting = [], []
        for i in open_lines:
            while isinstance(step := decide(spec, known[i]), Pending):
                for k in step.values:
                    if (i, k) not in by_value:
                        by_value[i, k] = line_jobs(study, lines[i], seen, spec.value(k))
                        total.jobs += by_value[i, k]
                        line_of |= {j.run_id: i for j in by_value[i, k]}
                missing = [j for k in step.values for j in by_value[i, k] if j.run_id not in rows]
                if missing:
                    todo += missing
                    waiting.append(i)
                    break
                for k in step.values:
                    known[i][k] = all(_succeeded(rows[j.run_id], spec) for j in by_value[i, k])
            else:
                found[i] = step
        if not todo:
            break
        try:
            ran = _run(study, todo, out, store, executor, force, progress, run_timeout)
        except interrupts.Interrupted as err:
            err.kept = (
                f"kept every finished run ({len(store.versions())} rows in {out / STORE_FILE}); "
                "run the same command again to go on with the search"
            )
            raise
        rows |= ran.rows
        total.ran += ran.ran
        total.failed += ran.failed
        total.crashed += ran.crashed
        broken = {line_of[j.run_id] for j, _ in ran.crashed}
        open_lines = [i for i in waiting if i not in broken]
    total.rows = {j.run_id: rows[j.run_id] for j in total.jobs if j.run_id in rows}
    total.skipped = len(total.jobs) - total.ran - len(total.crashed)
    total.found = list(zip(lines, found, strict=True))
    return total


def _succeeded(row: dict, spec: Search) -> bool:
    """A stored run's outcome for the search: a failed run does not succeed."""
    return row["summary"] is not None and bool(row["summary"].get(spec.criterion))


def stored_result(study: Study, out: str | Path) -> StudyResult:
    """The study's rows already in ``out/results.sqlite``, whatever code version made them,
    running nothing: to write its tables and report again after a change to them."""
    if study.search is not None:
        raise StudyError(f"{study.source}: a search study's tables are written as it runs")
    planned = plan(study)
    out = check_dir(out)
    if not (out / STORE_FILE).is_file():
        raise StudyError(f"--out {out}: no {STORE_FILE} to read the study's rows from")
    store = Store(out / STORE_FILE)
    try:
        rows = store.rows(j.run_id for j in planned)
    finally:
        store.close()
    return StudyResult(study, out, planned, rows, skipped=len(rows))
