"""The ``rover-sim`` command line.

Bad input (a malformed scenario, an unknown name, a missing file) is reported as one line
on stderr with exit code 2; an unstable simulation as one line with exit code 1.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import sys
import time
import traceback
from pathlib import Path


class UsageError(Exception):
    """Bad input from the user: one line, exit code 2."""


def _load(args: argparse.Namespace):
    from rover_sim.scene import scenario_file

    overrides = list(args.set)
    if getattr(args, "controller", None):
        overrides.append(f"controller.type={args.controller}")
    if getattr(args, "seed", None) is not None:
        overrides.append(f"seed={args.seed}")
    return scenario_file.load(args.scenario, overrides)


def cmd_run(args: argparse.Namespace) -> int:
    from rover_sim.scene import scenario_file
    from rover_sim.sim.controllers import check_controller
    from rover_sim.sim.runner import run
    from rover_sim.studies import interrupts, outputs

    scenario = _load(args)
    check_controller(scenario)  # all input checked before anything is written,
    scenario_file.sample(scenario)  # the seed's draws included
    default = Path("runs") / outputs.slug(
        f"{scenario.name}_{scenario.controller.type}_seed{scenario.seed}"
    )
    out = outputs.check_out(default if args.out is None else args.out, args.force)
    stage = outputs.StagedDir(out)  # made now: an unusable --out fails before the run
    try:
        with interrupts.time_limit(_run_timeout(args)):
            result = run(scenario, progress=True)
            if args.video or args.track:
                result = outputs.add_optical(result, stage.path, video=args.video, progress=True)
        interrupts.check()  # not a result written after a signal that was swallowed
        with interrupts.deferred():
            outputs.write_run(result, stage.path)
            stage.commit()
    except BaseException:
        stage.discard()
        raise
    s = result.summary
    print(
        f"{scenario.name} [{scenario.controller.type}, seed {scenario.seed}]: "
        f"success={s['success']} "
        f"slip_distance={s['slip_distance_m']:.3f} m energy={s['energy_J']:.2f} J "
        f"({s['real_time_factor']:.0f}x real time)"
    )
    if s.get("tracking_rmse_m") is not None:
        print(
            f"tracking error against the simulator: RMS {1000 * s['tracking_rmse_m']:.2f} mm, "
            f"max {1000 * s['tracking_max_m']:.2f} mm, {s['tracking_missing']} wheel-frames missing"
        )
    optical = ", tracked.csv, calibration.json" if args.video or args.track else ""
    optical += ", video.mp4" if args.video else ""
    print(f"wrote {out}/summary.json, log.npz, log_schema.json, scenario.toml{optical}")
    return 0


def _file_out(path: Path) -> Path:
    """An output file whose folder exists and is writable, checked before the work."""
    if path.is_dir():
        raise UsageError(f"--out {path}: is a directory; give a file name")
    parent = path.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"--out {path}: {parent} is not a writable directory")
    return path


def cmd_track(args: argparse.Namespace) -> int:
    from rover_sim.optics import video
    from rover_sim.optics.calibration import Calibration

    for path in (args.video, args.calibration):
        if not Path(path).is_file():
            raise UsageError(f"{path}: no such file")
    out = _file_out(Path(args.out or Path(args.video).with_suffix(".tracked.csv")))
    try:
        calibration = Calibration.load(args.calibration)
    except (OSError, ValueError) as err:
        raise UsageError(f"{args.calibration}: not a calibration file ({err})") from None
    try:
        times, paths, missing = video.track_video(args.video, calibration)
    except OSError as err:
        raise UsageError(f"{args.video}: {err}") from None
    except ValueError as err:  # the tracker's check of the calibration's scale
        raise UsageError(f"{args.calibration}: {err}") from None
    tmp = out.with_name(f".{out.name}.tmp")
    video.write_tracked_csv(tmp, times, paths)
    tmp.replace(out)
    print(f"tracked {len(times)} frames, {missing} wheel-frames missing; wrote {out}")
    return 0


def _run_dir(path: str) -> Path:
    run = Path(path)
    for name in ("log.npz", "scenario.toml"):
        if not (run / name).is_file():
            raise UsageError(f"{run}: not a run directory (no {name}); make one with rover-sim run")
    return run


def cmd_plot(args: argparse.Namespace) -> int:
    from rover_sim.analysis import plots
    from rover_sim.scene import scenario_file
    from rover_sim.studies import outputs

    run = _run_dir(args.run_dir)
    log = outputs.read_log(run)
    scenario = scenario_file.load(run / "scenario.toml")
    out = Path(args.out or run)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out {out}: cannot make the directory ({err.strerror})") from None
    if args.figure == "belief" and "belief_t" not in log:
        raise UsageError(f"{run}: the run has no estimator output (controller.estimator=false)")
    sides = plots.SIDES if args.side == "both" else (args.side,)
    try:
        if args.figure == "belief":
            times = _numbers(args.times, "--times") or plots.default_belief_times(log)
            paths = [
                plots.belief_sequence(
                    log, scenario, times, plots.figure_path(out, "fig3_beliefs", side), side
                )
                for side in sides
            ]
        else:
            paths = plots.comparison_figures(
                {scenario.controller.type: log}, scenario.name, out, sides
            )
    except (ValueError, IndexError) as err:  # LogError included: an array it lacks
        raise UsageError(f"{run}/log.npz: inconsistent arrays ({err})") from None
    for p in paths:
        print(f"wrote {p}")
    return 0


def _run_timeout(args: argparse.Namespace) -> float:
    if not 0 < args.run_timeout < 1e9:  # NaN included; setitimer takes no more
        raise UsageError(f"--run-timeout: expected seconds above 0, got {args.run_timeout}")
    return args.run_timeout


def _run_study(study, args: argparse.Namespace):
    from rover_sim.studies import sweep

    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    timeout = _run_timeout(args)
    return sweep.run_study(
        study,
        args.out,
        jobs=args.jobs,
        scheduler=args.scheduler,
        force=args.force,
        run_timeout=timeout,
    )


def _write_report(result, title: str, tables=()) -> None:
    """report.html into the study's folder; print where, its size and the time it took."""
    from rover_sim.studies import report

    start = time.perf_counter()
    path = report.write(result, title, tables)
    took = time.perf_counter() - start
    print(f"report: {path} ({path.stat().st_size / 1e3:.0f} kB, written in {took:.2f} s)")


def _report(result) -> int:
    """Print the failed runs (up to ten) and the run counts; exit 1 if any failed."""
    failures = result.failures()
    for line in failures[:10]:
        print(f"run failed: {line}")
    if len(failures) > 10:
        print(f"... and {len(failures) - 10} more failed runs (status in the store)")
    print(
        f"{len(result.jobs)} runs: {result.ran} ran now, {result.skipped} already in "
        f"{result.out / 'results.sqlite'}, {len(failures)} failed"
    )
    return 1 if failures else 0


@contextlib.contextmanager
def _after(result):
    """What an interrupt while writing a study's tables and figures leaves."""
    from rover_sim.studies import interrupts

    try:
        yield
    except interrupts.Interrupted as err:
        err.kept = (
            f"the study's {len(result.rows)} rows are in {result.out / 'results.sqlite'}, "
            "not every table and figure was written; run the same command again to write them"
        )
        raise


def cmd_compare(args: argparse.Namespace) -> int:
    from rover_sim.scene import config, scenario_file
    from rover_sim.sim.controllers import check_controller
    from rover_sim.studies import compare, figures
    from rover_sim.studies.store import mixed_versions

    controllers = _names(args.controllers, "--controllers")
    args.scenarios = _names(args.scenarios, "scenarios")
    unknown = [c for c in controllers if not config.is_controller_type(c)]
    if unknown:
        allowed = ", ".join(config.SHIPPED_CONTROLLERS)
        raise UsageError(f"--controllers: unknown {unknown}; allowed: {allowed} or MODULE:FACTORY")
    for name in args.scenarios:  # every controller named and built before any run
        for c in controllers:
            check_controller(scenario_file.load(name, [*args.set, f"controller.type={c}"]))
    if args.seeds < 1:
        raise UsageError("--seeds must be at least 1")
    study = compare.study(args.scenarios, controllers, args.seeds, args.set, args.video)
    result = _run_study(study, args)
    out = result.out
    with _after(result):
        paths = compare.write_tables(
            result.summaries(), out, controllers[0], mixed_versions(result.rows.values())
        )
        figures.run_figures(result, out / "figures")
        _write_report(result, "Comparison: " + ", ".join(args.scenarios))
    print(Path(paths["markdown"]).read_text())
    print(f"table: {paths['markdown']} and {paths['csv']}")
    print(f"figures: {out / 'figures'}/<scenario>/*.png")
    print(
        f"runs: {out / 'runs'}/<scenario>/<controller>_seed<N>/"
        + (" (first seeds with video.mp4)" if args.video else "")
    )
    return _report(result)


def cmd_sweep(args: argparse.Namespace) -> int:
    from rover_sim.studies import sweep

    study = sweep.load_study(args.study, args.set)
    if args.export == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError(
                "--export parquet needs pyarrow: pip install 'smac-rover-testbed[parquet]'"
            ) from None
    from rover_sim.studies import sections

    sections.check(study)
    result = sweep.stored_result(study, args.out) if args.from_store else _run_study(study, args)
    with _after(result):
        return _sweep_outputs(args, study, result)


def _sweep_outputs(args: argparse.Namespace, study, result) -> int:
    from rover_sim.studies import compare, outputs, sections
    from rover_sim.studies.store import mixed_versions

    out = result.out
    paths = compare.write_tables(
        result.summaries(), out, study.controllers[0], mixed_versions(result.rows.values())
    )
    print(f"table: {paths['markdown']} and {paths['csv']}")
    limits = compare.success_limits(result) if study.search is None else _search_limits(result)
    if limits:
        outputs.write_atomic(out / "limits.md", limits.encode())
        print(limits)
        print(f"limits: {out / 'limits.md'}")
    if args.export:
        from rover_sim.studies.store import Store

        store = Store(out / "results.sqlite")
        try:
            data = store.export(args.export)
        finally:
            store.close()
        outputs.write_atomic(out / f"results.{args.export}", data)
        print(f"exported: {out / f'results.{args.export}'}")
    if args.plot:
        from rover_sim.studies import figures  # matplotlib: imported only to draw

        # Grid figures (<scenario>/<key>.png) sit beside the run figures' point folders.
        drawn = (
            figures.run_figures(
                result,
                out / "figures",
                dict(study.belief_times) if study.belief_times is not None else None,
            )
            + figures.grid_figures(result, out / "figures")
            + figures.sweep_figures(result, out / "figures")
            if study.search is None
            else figures.search_figures(result, out / "figures")
        )
        print(f"figures: {len(drawn)} in {out / 'figures'}")
    shown = sections.write(result, Path(args.results) if args.results else None)
    for _, name in shown:
        print(
            f"section: {out / name}"
            + (f" (results files also in {args.results})" if args.results else "")
        )
    _write_report(result, f"Sweep: {Path(args.study).name}", [("Limits", "limits.md"), *shown])
    return _report(result)


def _search_limits(result) -> str:
    """A search study's limits table; also writes limits.csv beside it."""
    from rover_sim.studies import outputs, search

    spec = result.study.search
    rows = search.limits(spec, result.found)
    outputs.write_atomic(result.out / "limits.csv", search.limits_csv(rows))
    return search.limits_markdown(spec, rows, result.study.grid_keys)


def _topics(pairs: list[str]) -> dict[str, str]:
    from rover_sim.analysis.recordings import TOPICS

    topics = {}
    for pair in _names(pairs, "--topic") if pairs else ():
        name, sep, topic = pair.partition("=")
        if not sep or name not in TOPICS or not topic.startswith("/"):
            raise UsageError(
                f"--topic {pair}: expected NAME=/TOPIC with NAME one of {', '.join(TOPICS)}"
            )
        topics[name] = topic
    return topics


def cmd_replay(args: argparse.Namespace) -> int:
    from rover_sim import api
    from rover_sim.studies import outputs

    topics = _topics(args.topic)
    out = outputs.check_out(args.out, args.force)
    result = api.replay(args.log, args.scenario, topics, args.set)
    paths = result.write(out, force=args.force)
    s = result.summary
    print(
        f"replayed {s['recorded_time_s']:.1f} s of {args.log} ({s['samples']} instants, "
        f"{s['missing_readings']} readings missing) in {s['wall_time_s']:.2f} s "
        f"({s['replay_speed']:.0f} recorded s per wall s)"
    )
    print(f"wrote {out}/" + ", ".join(p.name for p in paths))
    return 0


def _export_store(args: argparse.Namespace, path: Path) -> int:
    from rover_sim.studies import outputs
    from rover_sim.studies.store import Store

    if args.bag or args.csv:
        raise UsageError(
            f"export {path}: a results store takes --format and --out, not --bag/--csv"
        )
    kind = args.format or "csv"
    if kind == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError(
                "--format parquet needs pyarrow: pip install 'smac-rover-testbed[parquet]'"
            ) from None
    out = _file_out(Path(args.out or path.with_suffix(f".{kind}")))
    store = Store(path)
    try:
        data = store.export(kind)
    finally:
        store.close()
    outputs.write_atomic(out, data)
    print(f"exported {path} to {out}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from rover_sim import api
    from rover_sim.studies.store import FILE

    source = Path(args.source)
    store = source / FILE if source.is_dir() and not (source / "log.npz").exists() else source
    if store.is_file() and store.suffix == ".sqlite":
        return _export_store(args, store)
    run = _run_dir(args.source)
    if args.format or args.out:
        raise UsageError(f"export {run}: a run folder takes --bag DIR or --csv FILE")
    if (args.bag is None) == (args.csv is None):
        raise UsageError("export RUN: give one of --bag DIR or --csv FILE")
    if args.csv is not None:
        target = _file_out(Path(args.csv))
    else:
        target = Path(args.bag)
        if target.exists():
            raise UsageError(f"--bag {target}: exists; a bag is written into a new folder")
    n = api.export(run, bag=args.bag, csv=args.csv, storage=args.storage)
    print(f"exported {n} instants of {run} to {target}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from rover_sim import viewer
    from rover_sim.sim.controllers import check_controller

    scenario = _load(args)
    check_controller(scenario)
    try:
        viewer.view(scenario)
    except viewer.NoDisplay as err:
        raise UsageError(
            f"view needs a display: {err}; rover-sim run --video renders off-screen"
        ) from None
    return 0


def _names(values: str | list[str] | None, option: str) -> list[str] | None:
    """A list option's items: comma-separated, space-separated (the older form of some
    options) or both, ``a,b c`` being three items."""
    if values is None:
        return None
    parts = [values] if isinstance(values, str) else values
    names = [n.strip() for part in parts for n in part.split(",") if n.strip()]
    if not names:
        raise UsageError(f"{option}: expected comma-separated names")
    return names


def _numbers(values: list[str] | None, option: str) -> list[float] | None:
    names = _names(values, option)
    if names is None:
        return None
    try:
        return [float(n) for n in names]
    except ValueError:
        raise UsageError(f"{option}: expected comma-separated numbers, got {names}") from None


def cmd_reproduce(args: argparse.Namespace) -> int:
    from rover_sim.sim import provenance
    from rover_sim.studies import golden

    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    scenarios = _names(args.scenarios, "--scenarios")
    controllers = _names(args.controllers, "--controllers")
    path = Path(args.reference) if args.reference else golden.REFERENCE_FILE
    if args.update:
        _file_out(path)
        # The update's --set is part of the set it records: a check reruns it.
        gset = golden.load_golden().reduced(scenarios, controllers, args.seeds)
        gset = dataclasses.replace(gset, overrides=(*gset.overrides, *args.set))
        result = golden.run(gset, (), args.out, args.jobs)
        if _failed_runs(result):
            print(f"reference not written: the golden set must run without failures ({path})")
            return 1
        made = provenance.provenance()
        reference = golden.Reference(gset, golden.measure(gset, result), made)
        golden.write_reference(reference, path)
        print(golden.reference_markdown(reference))
        print(f"wrote {path}")
        return 0
    if args.seeds is not None:
        raise UsageError(
            "--seeds: only with --update (a median over fewer seeds than the reference's "
            "is another statistic)"
        )
    reference = golden.read_reference(path)
    if args.reference is None:
        packaged = golden.load_golden()
        if packaged != reference.golden:
            raise UsageError(
                f"{path} was measured on another golden set than {golden.GOLDEN_FILE}; "
                "rewrite it with rover-sim reproduce --update"
            )
    gset = reference.golden.reduced(scenarios, controllers)
    result = golden.run(gset, args.set, args.out, args.jobs)
    rows = golden.compare(reference, gset, result)
    table = golden.check_markdown(rows, gset)
    changes = golden.provenance_changes(reference.provenance, provenance.provenance())
    if changes:
        table += "\nThe reference was made on another install: " + "; ".join(changes) + "\n"
    print(table)
    if args.out:
        from rover_sim.studies import outputs

        outputs.write_atomic(Path(args.out) / "check.md", table.encode())
        print(f"wrote {Path(args.out) / 'check.md'}")
        from rover_sim.studies import figures

        figures.run_figures(result, Path(args.out) / "figures")
        _write_report(result, "Golden check", [("The check", "check.md")])
    return 1 if _failed_runs(result) or any(r.failed for r in rows) else 0


def _failed_runs(result) -> int:
    """Print the golden set's failed runs (up to ten); their number."""
    failures = result.failures()
    for line in failures[:10]:
        print(f"run failed: {line}")
    if len(failures) > 10:
        print(f"... and {len(failures) - 10} more failed runs")
    return len(failures)


def cmd_rig(args: argparse.Namespace) -> int:
    from rover_sim.studies import rig

    scenario = rig.rig_scenario(args.ground, list(args.set))
    slips = _numbers(args.slips, "--slips")
    speed, load, slips = rig.checked_inputs(
        rig.DEFAULT_SPEED if args.speed is None else args.speed,
        args.load,
        rig.DEFAULT_SLIPS if slips is None else tuple(slips),
    )
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out {out}: cannot make the directory ({err.strerror})") from None
    result = rig.run(scenario, speed=speed, load=load, slips=slips)
    paths = rig.write(result, out)
    for row in result.rows:
        flag = "" if row["steady"] else "  (not steady)"
        print(
            f"slip {row['slip']:.3f}: DP/W {row['dp_over_w']:+.3f}, sinkage "
            f"{1000 * row['sinkage_m']:.1f} mm, torque {row['torque_Nm']:.3f} N*m{flag}"
        )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0 if all(row["steady"] for row in result.rows) else 1


def version() -> str:
    """The package version and the MuJoCo version, as ``rover-sim --version`` prints them."""
    from rover_sim.sim import provenance

    package = provenance.package_version() or "(not installed)"
    mujoco = provenance.library_versions()["mujoco"] or "not installed"
    return f"rover-sim {package}, MuJoCo {mujoco}"


def build_parser() -> argparse.ArgumentParser:
    from rover_sim.scene.scenario_file import shipped_names

    parser = argparse.ArgumentParser(
        prog="rover-sim",
        description="SMAC rover testbed: run scenarios in MuJoCo, compare controllers, "
        "draw the paper's figures, track wheel markers in video.",
        epilog="Shipped scenarios: " + ", ".join(shipped_names()),
    )
    parser.add_argument("--version", action="version", version=version())
    _add_verbosity(parser, False)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        _run_parser,
        _track_parser,
        _compare_parser,
        _view_parser,
        _sweep_parser,
        _replay_parser,
        _export_parser,
        _plot_parser,
        _reproduce_parser,
        _rig_parser,
    ):
        add(sub)
    for p in sub.choices.values():  # before or after the command: rover-sim -q run ... -q
        _add_verbosity(p, argparse.SUPPRESS)
    return parser


def _run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one scenario in closed loop and write its outputs")
    p.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    p.add_argument(
        "--controller",
        help="fixed, smac, oracle or MODULE:FACTORY (overrides controller.type; "
        "docs/CONTROLLERS.md)",
    )
    p.add_argument("--seed", type=int, help="run seed (sensor noise, stones)")
    p.add_argument("--out", help="output directory (default runs/<name>_<controller>_seed<seed>)")
    p.add_argument("--force", action="store_true", help="replace the run already in --out")
    _add_run_timeout(p)
    _add_set(p, "override a scenario value, e.g. terrain.height=0.1 (repeatable)")
    p.add_argument(
        "--video",
        action="store_true",
        help="render the side camera to video.mp4 and track the wheel markers",
    )
    p.add_argument(
        "--track",
        action="store_true",
        help="render and track the wheel markers without writing a video",
    )
    p.set_defaults(func=cmd_run)


def _track_parser(sub) -> None:
    p = sub.add_parser("track", help="track the wheel markers in a video file")
    p.add_argument("video", help="an MP4 (or any video PyAV reads)")
    p.add_argument(
        "--calibration", required=True, help="calibration.json (written beside a run's video)"
    )
    p.add_argument("--out", help="CSV of tracked wheel centers (default VIDEO.tracked.csv)")
    p.set_defaults(func=cmd_track)


def _compare_parser(sub) -> None:
    p = sub.add_parser("compare", help="run scenarios x controllers x seeds and tabulate")
    p.add_argument(
        "scenarios", nargs="+", help="scenario files or shipped names (spaces or commas)"
    )
    p.add_argument(
        "--controllers",
        nargs="+",
        default="fixed,smac,oracle",
        help="comma-separated shipped names or MODULE:FACTORY, tabulated in this order; the "
        "first is the baseline (default fixed,smac,oracle)",
    )
    p.add_argument("--seeds", type=int, default=3, help="seeds per scenario (default 3)")
    p.add_argument("--out", default="runs/compare", help="sweep directory (default runs/compare)")
    _add_execution(p)
    _add_set(p, "override a value in every scenario (repeatable)")
    p.add_argument(
        "--video",
        action="store_true",
        help="render and track the first seed of every scenario and controller",
    )
    p.set_defaults(func=cmd_compare)


def _view_parser(sub) -> None:
    p = sub.add_parser(
        "view", help="watch a scenario's closed loop in MuJoCo's viewer, in real time"
    )
    p.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    p.add_argument("--controller", help="fixed, smac, oracle or MODULE:FACTORY")
    p.add_argument("--seed", type=int, help="run seed (sensor noise, stones)")
    _add_set(p, "override a scenario value (repeatable)")
    p.set_defaults(func=cmd_view)


def _sweep_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a study (scenarios x grid x controllers x seeds) into a resumable store",
        description="Run the runs of STUDY.toml that have no row in DIR/results.sqlite yet "
        "(SPEC section 9), then write the tables; rerunning the same command resumes.",
    )
    p.add_argument(
        "study", help="study file (TOML): scenarios, controllers, seeds, [grid], [search]"
    )
    p.add_argument("--out", required=True, help="sweep directory (results.sqlite, runs/, ...)")
    _add_execution(p)
    _add_set(p, "override a value in every run (repeatable)")
    p.add_argument("--export", choices=("csv", "parquet"), help="also write results.csv|parquet")
    p.add_argument(
        "--plot",
        action="store_true",
        help="draw every metric against each grid key, and the kept runs' figures",
    )
    p.add_argument(
        "--results",
        metavar="DIR",
        help="also write the study's [report] sections' results files into DIR (docs/results)",
    )
    p.add_argument(
        "--from-store",
        action="store_true",
        help="run nothing: write the tables, figures and report from the rows in DIR's store",
    )
    p.set_defaults(func=cmd_sweep)


def _replay_parser(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="run the SMAC estimator on recorded measurements (CSV or ROS 2 bag)",
        description="Run the SMAC estimator offline on a CSV log or a ROS 2 bag "
        "(docs/REPLAY.md: formats, topics, time alignment); write log.npz, summary.json "
        "and figures 3, 5 and 6 into --out.",
    )
    p.add_argument("log", help="a .csv file, or a rosbag2 folder (sqlite3 or MCAP) or file")
    p.add_argument(
        "--scenario",
        default="step_carpet",
        help="the rover and estimator configuration (default step_carpet: the shipped "
        "scenarios share them)",
    )
    p.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="NAME=TOPIC",
        help="read NAME (imu, joint_states, ground_speed) from TOPIC (repeatable)",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="replace the replay already in --out")
    _add_set(p, "override a scenario value, e.g. estimator.sigma_front=0.01 (repeatable)")
    p.set_defaults(func=cmd_replay)


def _export_parser(sub) -> None:
    p = sub.add_parser(
        "export",
        help="write a run's measurements as a ROS 2 bag or CSV, or a results store as a table",
        description="RUN --bag DIR | --csv FILE: a run folder's measurements on /imu, "
        "/joint_states (and /ground_speed), its truth on /truth/..., as a rosbag2 or as "
        "CSV, the formats rover-sim replay reads (docs/REPLAY.md). STORE --format "
        "csv|parquet [--out FILE]: a sweep's results.sqlite (or its folder) as one row per "
        "run, the summary's figures with their units in the column names.",
    )
    p.add_argument("source", help="a run folder, or a results.sqlite (or the sweep folder)")
    p.add_argument("--bag", help="rosbag2 folder to create")
    p.add_argument("--csv", help="CSV file to write")
    p.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="bag storage")
    p.add_argument("--format", choices=("csv", "parquet"), help="STORE: table format (csv)")
    p.add_argument("--out", help="STORE: the table file (default: beside the store)")
    p.set_defaults(func=cmd_export)


def _plot_parser(sub) -> None:
    p = sub.add_parser("plot", help="draw the paper's figures from a run directory")
    p.add_argument(
        "figure",
        choices=("belief", "run"),
        help="belief: figure 3; run: figures 5, 6, 7 and slip velocity",
    )
    p.add_argument("run_dir")
    p.add_argument("--times", nargs="+", help="belief: comma-separated times to show (s)")
    p.add_argument(
        "--side",
        choices=("left", "right", "both"),
        default="left",
        help="the wheels drawn (default left, the camera's side); right-side files end _right",
    )
    p.add_argument("--out", help="directory for the PNG files (default: the run directory)")
    p.set_defaults(func=cmd_plot)


def _reproduce_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="the golden check: rerun the golden set and compare it with its reference",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""Rerun the golden set (rover_sim/golden/golden.toml: three rigid-ground
scenarios x fixed, smac, oracle x 10 seeds) and compare every metric's median
with the committed reference (rover_sim/golden/reference.json, SPEC section 10).

A median passes when it lies within
    [lo - tol * scale, hi + tol * scale],  scale = max(|reference median|, floor),
[lo, hi] the reference's 95 % bootstrap interval of the median (success: the
rate and its Wilson interval), tol the golden file's relative tolerance and
floor the metric's noise level (golden.toml states both, with the reason), so
a figure near zero is not judged on relative noise.

--check prints every compared figure as a Markdown table and exits 0 when all
lie within their bands, 1 when any moved (or a run failed), 2 on bad input.
--update measures the golden set and rewrites the reference.""",
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--check", action="store_true", help="rerun and compare (exit 1: moved)")
    what.add_argument("--update", action="store_true", help="rerun and rewrite the reference")
    p.add_argument(
        "--reference",
        help="reference file (default: the package's rover_sim/golden/reference.json); "
        "--check reruns the set it records",
    )
    p.add_argument(
        "--scenarios", nargs="+", help="comma-separated: only these scenarios of the set"
    )
    p.add_argument(
        "--controllers", nargs="+", help="comma-separated: only these controllers of the set"
    )
    p.add_argument("--seeds", type=int, help="with --update: only the set's first N seeds")
    p.add_argument(
        "--out",
        help="sweep directory to keep the runs in (resumable; --check also writes check.md); "
        "default: a temporary one",
    )
    p.add_argument("--jobs", type=int, default=2, help="local worker processes (default 2)")
    _add_set(p, "override a value in every run, e.g. ground.friction=0.9 (repeatable)")
    p.set_defaults(func=cmd_reproduce)


def _rig_parser(sub) -> None:
    p = sub.add_parser(
        "rig",
        help="single-wheel test rig on a soil: drawbar pull, sinkage and torque against slip",
    )
    p.add_argument("--ground", required=True, help="a soil material (sand, slack_sand)")
    p.add_argument("--speed", type=float, help="carriage speed, m/s (default 0.03)")
    p.add_argument("--load", type=float, help="wheel load, N (default: rover weight / 6)")
    p.add_argument(
        "--slips", nargs="+", help="comma-separated slips, in [0, 0.95] (default 0 to 0.9)"
    )
    p.add_argument("--out", required=True, help="directory for rig.csv, rig.json, rig.png")
    _add_set(p, "override a scenario value, e.g. ground.soil.phi=0.5 (repeatable)")
    p.set_defaults(func=cmd_rig)


def _add_verbosity(parser: argparse.ArgumentParser, default) -> None:
    """-q and -v; a subcommand's copies default to SUPPRESS, leaving the main parser's."""
    loud = parser.add_mutually_exclusive_group()
    loud.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default,
        help="print errors only: no progress bars, no tables or 'wrote' lines (the exit code "
        "tells)",
    )
    loud.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=default,
        help="progress bars off a terminal too, and the traceback behind a one-line error",
    )


def _add_execution(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--jobs", type=int, default=_cores(), help="local worker processes (default: all cores)"
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (tcp://host:8786)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="run again the runs whose rows were made by another code version",
    )
    _add_run_timeout(parser)


def _add_run_timeout(parser: argparse.ArgumentParser) -> None:
    from rover_sim.studies.interrupts import RUN_TIMEOUT_S

    parser.add_argument(
        "--run-timeout",
        type=float,
        default=RUN_TIMEOUT_S,
        metavar="SECONDS",
        help=f"end a run that takes longer than this, wall-clock (default {RUN_TIMEOUT_S:g});"
        " it fails, one line naming the limit (in a sweep: a failed row)",
    )


def _add_set(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=text)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def main(argv: list[str] | None = None) -> int:
    from rover_sim.studies import interrupts  # the standard library only: a fast import

    with interrupts.at_startup("rover-sim"):  # before argparse and every heavy import
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    from rover_sim.studies import interrupts

    parser = build_parser()
    args = parser.parse_args(argv)
    from rover_sim.analysis.recordings import RecordingError
    from rover_sim.scene.config import ScenarioError
    from rover_sim.sim import progress
    from rover_sim.sim.simulation import SimulationError
    from rover_sim.studies.outputs import LogError, OutputError
    from rover_sim.studies.sweep import StudyError

    progress.set_mode("quiet" if args.quiet else "verbose" if args.verbose else None)
    # -q: the commands' own lines (tables, "wrote ...") go nowhere; errors still reach stderr.
    hush = contextlib.redirect_stdout(io.StringIO()) if args.quiet else contextlib.nullcontext()
    with interrupts.as_exception(), hush:
        try:
            code = args.func(args)
            signum = interrupts.received()
            if signum is not None:  # its exception was swallowed, and the work went on
                kept = "the work had finished before it took effect, and is whole"
                print(f"rover-sim: {interrupts.message(signum, kept)}", file=sys.stderr)
                return 128 + signum
            return code
        except (
            ScenarioError,
            StudyError,
            OutputError,
            LogError,
            RecordingError,
            UsageError,
        ) as err:
            _trace(args)
            print(f"rover-sim: error: {err}", file=sys.stderr)
            return 2
        except (SimulationError, interrupts.RunTimeout) as err:
            _trace(args)
            print(f"rover-sim: {err}", file=sys.stderr)
            return 1
        except interrupts.Interrupted as err:
            kept = getattr(err, "kept", interrupts.NOTHING_WRITTEN)
            print(f"rover-sim: {interrupts.message(err.signum, kept)}", file=sys.stderr)
            return err.exit_code
        except BaseException:
            signum = interrupts.received()
            if signum is None:
                raise
            # The signal's exception, turned into another by the code it cut (an import
            # in progress, a parser that re-raises what it caught with its own text).
            print(f"rover-sim: {interrupts.message(signum)}", file=sys.stderr)
            return 128 + signum


def _trace(args: argparse.Namespace) -> None:
    """-v: the traceback behind the one-line error, on stderr before it."""
    if args.verbose:
        traceback.print_exc(file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
