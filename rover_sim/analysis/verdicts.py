"""The paper's section 3.4 claims judged over seeds: from every run's measurements
(:func:`rover_sim.analysis.claims.measure`, one dict per run) and the study's paired
differences, each claim's deciding number with its 95 % interval and n, the criterion
that judges it, stated beside it, and the verdict.

A verdict is a dict, as ``claims.json`` stores it: ``key``, ``claim`` (the paper's words),
``measure`` (what the testbed measures), ``unit``, ``value``/``lo``/``hi``/``n`` (and ``p``
for a paired difference) of the deciding number, ``criterion``, ``verdict``, ``shown``
(the sentence of the report's table) and ``details`` (the numbers beside it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from rover_sim.analysis import claims
from rover_sim.analysis.stats import Interval, median_ci, paired_difference
from rover_sim.scene import scenario_file
from rover_sim.scene.config import Scenario
from rover_sim.scene.geometry import rover_geometry
from rover_sim.sim import provenance

# The paper's sand scenarios (the no-gain claim's; the one-sided stones are beyond it).
SAND = ["step_sand", "hill_sand", "stones_sand", "step_slack_sand"]
# The step scenarios the claims are measured on: the paper's indoor step, its brick on
# sand (up and down) and the brick step on slack sand.
CLAIM_SCENARIOS = ["step_carpet", "step_sand", "step_slack_sand"]
# The Wilcoxon signed-rank test cannot reach p < 0.05 (two-sided) with fewer pairs: its
# smallest p-value is 2 / 2^n.
MIN_PAIRS = 6
# A dig-in: the sinkage grows at the face by at least this more than the flat's largest
# excursion, m (a tenth of the 11 to 18 mm the wheels sink on the flat).
DIG_IN = 0.001


def column(runs: Sequence[dict], key: str | Callable[[dict], float]) -> np.ndarray:
    """One number per run (a key of :func:`claims.measure`, or a function of its dict)."""
    get = key if callable(key) else (lambda run: run[key])
    return np.array([get(run) for run in runs], dtype=float)


def as_json(value: Interval) -> dict:
    """An interval as JSON numbers (null where undefined)."""

    def num(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    return {"value": num(value.value), "lo": num(value.lo), "hi": num(value.hi), "n": value.n} | (
        {"p": num(value.p)} if math.isfinite(value.p) else {}
    )


def fmt(value: Interval, scale: float = 1.0, spec: str = "{:.2f}", unit: str = "") -> str:
    """``median [lo, hi]`` in shown units, with n (and p for a paired difference)."""
    text = value.scaled(scale).format(spec) + (f" {unit}" if unit else "")
    extra = f", p = {value.p:.3g}" if math.isfinite(value.p) else ""
    return f"{text} (n = {value.n}{extra})"


def record(
    key: str,
    claim: str,
    measure: str,
    decides: Interval,
    unit: str,
    criterion: str,
    verdict: str,
    shown: str,
    details: dict[str, Interval] | None = None,
) -> dict:
    """One claim's verdict as the report and claims.json give it: ``decides`` (SI
    ``unit``) is the number the ``criterion`` judges; ``shown`` the sentence of the
    report's table; ``details`` the numbers beside it."""
    return {
        "key": key,
        "claim": claim,
        "measure": measure,
        "unit": unit,
        **as_json(decides),
        "criterion": criterion,
        "verdict": verdict,
        "shown": shown,
        "details": {name: as_json(v) for name, v in (details or {}).items()},
    }


def undecided(value: Interval, paired: bool = False) -> str | None:
    """The verdict while too few seeds decide it: an interval needs two, the signed-rank
    test of a paired difference MIN_PAIRS; None when enough."""
    need = MIN_PAIRS if paired else 2
    if value.n >= need:
        return None
    what = "the signed-rank test" if paired else "an interval"
    return f"undecided: {value.n} seeds ({what} needs {need})"


def claim_flatter_slope(runs: list[dict]) -> dict:
    ratio = median_ci(column(runs, "rise_width_ratio"))
    wait = median_ci(column(runs, "face_wait_s"))
    return record(
        "flatter_slope",
        "The profiled slope at the step is flatter than the true one, because the rover "
        "stands still (slips) when the front wheel meets the step",
        "front wheel, step_carpet: x distance over which the estimated path rises from 10 % "
        "to 90 % of the step above its own baseline, over the true path's; and the time the "
        "front wheel waits at the face before rising 1 cm",
        ratio,
        "",
        "flatter: the ratio's interval lies above 1",
        undecided(ratio) or ("yes" if ratio.lo > 1 else "no"),
        f"rise width ratio {fmt(ratio)}; the front wheel waits {fmt(wait, unit='s')} at the face",
        {"face_wait_s": wait},
    )


def _band_verdict(ratio: Interval, lag: Interval | None, band: tuple[float, float]) -> str:
    """The size: the ratio's interval meets the band, or at least lies below 0.9 (smaller
    than needed); the timing, if judged: the lag's interval lies above 0 (late)."""
    size = ratio.lo <= band[1] and ratio.hi >= band[0]
    smaller = ratio.hi < 0.9
    late = lag is None or lag.lo > 0
    if size and late:
        return "yes"
    if size:
        return "partly: the size, but the commands are not late"
    if smaller and late:
        return "qualitatively (smaller than needed and late; the size differs)"
    if smaller:
        return "partly: smaller than needed (the size differs), but not late"
    return "no"


def _per_climb(runs: list[dict], template: str, scale: float = 1.0) -> dict[str, Interval]:
    return {
        template.format(p): median_ci(column(runs, template.format(p)) * scale)
        for p in claims.POSITIONS
    }


def claim_decelerations(
    runs: list[dict], name: str, key: str, text: str, band: tuple[float, float], with_lag: bool
) -> dict:
    ratio = median_ci(column(runs, "decel_ratio"))
    lag = median_ci(column(runs, "decel_lag_s"))
    details = {"decel_lag_s": lag} | _per_climb(runs, "decel_ratio_{}_climb")
    lo, hi = (round(100 * b) for b in band)
    criterion = f"the interval of the median meets {lo}-{hi} %" + (
        " and the lag's lies above 0" if with_lag else ""
    )
    return record(
        key,
        text,
        f"{name}: per deceleration of a wheel's kinematically needed rate at a climb (the "
        "SMAC rule on the true path from the true front-wheel position, more than 20 % "
        "below nominal for 0.1 s), the commanded deceleration (less the heading hold's "
        "correction) as a fraction of the needed one, median over the run's events of both "
        "sides; the lag between the two curves passing half their own change",
        ratio,
        "",
        criterion,
        undecided(ratio) or _band_verdict(ratio, lag if with_lag else None, band),
        f"{fmt(ratio, 100, '{:.0f}', '%')} of the needed deceleration, lag "
        f"{fmt(lag, unit='s')}; by climb: "
        + "; ".join(
            f"{p} {details[f'decel_ratio_{p}_climb'].scaled(100).format('{:.0f}')} %"
            if math.isfinite(details[f"decel_ratio_{p}_climb"].value)
            else f"{p} none"
            for p in claims.POSITIONS
        ),
        details,
    )


def claim_dent(runs: list[dict], l_front: float, radius: float) -> dict:
    sigmas = median_ci(column(runs, "dent_sigmas"))
    depth = median_ci(column(runs, "dent_depth_m"))
    where = median_ci(column(runs, "dent_x_m"))
    flagged = median_ci(column(runs, "dent_flagged"))
    return record(
        "dent",
        "A dent in the profile after the step, formed by the front wheel while the middle "
        "wheel climbs the face",
        "step_carpet, each side's final profile: the dip of its 2 cm running mean below the "
        "plateau of the step top, from where it first reaches the plateau to 0.3 m past the "
        "edge, in units of the profile's RMS residual about a line on the flat before the "
        "step",
        sigmas,
        "noise sigmas",
        f"a dent: the interval lies above {claims.DENT_K:g} sigmas",
        undecided(sigmas) or ("yes" if sigmas.lo >= claims.DENT_K else "no"),
        f"{fmt(sigmas, spec='{:.1f}')} sigmas deep ({fmt(depth, 1000, '{:.1f}', 'mm')}) at "
        f"{fmt(where, 1000, '{:.0f}', 'mm')} from the edge; the front wheel profiled about "
        f"{1000 * (l_front - radius):.0f} mm from it (l_FB - r) while the middle wheel "
        f"climbed; share of sides with a dent {flagged.format('{:.2f}')}",
        {"depth_m": depth, "x_from_edge_m": where, "flagged_share": flagged},
    )


def _middle_back(run: dict) -> float:
    return float(np.nanmean([run["height_lag_middle_s"], run["height_lag_back_s"]]))


def claim_sand_lag(per: dict[str, list[dict]]) -> dict:
    sand = median_ci(column(per["step_sand"], _middle_back))
    sunk = median_ci(column(per["step_sand"], "sinkage_m"))
    carpet = median_ci(column(per["step_carpet"], _middle_back))
    details = {}
    for name in CLAIM_SCENARIOS:
        for p in claims.POSITIONS:
            if name in per:
                details[f"{name}.{p}_s"] = median_ci(column(per[name], f"height_lag_{p}_s"))
    late = sand.lo > 0 and sand.lo > carpet.value
    rows = "; ".join(
        f"{name}: "
        + ", ".join(f"{p} {details[f'{name}.{p}_s'].format('{:+.2f}')} s" for p in claims.POSITIONS)
        for name in CLAIM_SCENARIOS
        if name in per
    )
    return record(
        "sand_lag",
        "A growing lag of the profiled wheel height on sand",
        "per wheel: the time by which the estimated wheel-centre height rises half the step "
        "height above its own baseline after the true one does above its own (the wheels "
        f"start {fmt(sunk, 1000, '{:.1f}', 'mm')} sunk on step_sand), both sides; the "
        "deciding number is the middle and back wheels' mean on step_sand",
        sand,
        "s",
        "late on sand: the interval lies above 0 and above step_carpet's median",
        undecided(sand) or ("yes" if late else "no"),
        f"middle and back wheels on step_sand {fmt(sand, unit='s')}, on step_carpet "
        f"{carpet.format('{:+.2f}')} s; " + rows,
        details | {"step_carpet_middle_back_s": carpet, "step_sand_sinkage_m": sunk},
    )


def claim_dig_in(runs: list[dict]) -> dict:
    climbs = {p: column(runs, f"dig_in_{p}_climb_m") for p in claims.POSITIONS}
    flat = column(runs, "dig_in_flat_m")
    smallest = np.min(np.vstack(list(climbs.values())), axis=0)
    decides = paired_difference(smallest, flat)
    details = {f"{p}_climb_m": median_ci(v) for p, v in climbs.items()}
    details |= {f"{p}_climb_minus_flat_m": paired_difference(v, flat) for p, v in climbs.items()}
    details["flat_m"] = median_ci(flat)
    passing = [
        p
        for p in claims.POSITIONS
        if details[f"{p}_climb_minus_flat_m"].lo >= DIG_IN
        and details[f"{p}_climb_minus_flat_m"].significant
    ]
    verdict = undecided(decides, paired=True) or (
        "yes"
        if len(passing) == 3
        else f"partly: the {', '.join(passing)} climbs"
        if passing
        else "no"
    )
    return record(
        "dig_in",
        "A dig-in each time a wheel climbs the step (sand)",
        "step_sand, per climb of each wheel: the largest increase of any wheel's sinkage on "
        "that side (true wheel-centre height against the sand surface) over its own "
        "baseline while the climbing wheel is at the face, against the same over as long "
        "on the flat approach; the deciding number is the smallest climb's, paired with "
        "the flat's",
        decides,
        "m",
        f"a dig-in at every climb: the paired difference's interval lies above "
        f"{1000 * DIG_IN:g} mm with Wilcoxon p < 0.05, for each climb",
        verdict,
        f"smallest climb minus flat {fmt(decides, 1000, '{:.2f}', 'mm')}; by climb "
        + "; ".join(
            f"{p} {details[f'{p}_climb_m'].scaled(1000).format('{:.2f}')} mm" for p in climbs
        )
        + f"; flat {details['flat_m'].scaled(1000).format('{:.3f}')} mm",
        details,
    )


def claim_down_peak(runs: list[dict]) -> dict:
    peaks = {p: column(runs, f"down_centre_speed_{p}") for p in claims.POSITIONS}
    flat = column(runs, "down_centre_speed_flat")
    smallest = np.min(np.vstack(list(peaks.values())), axis=0)
    decides = paired_difference(smallest, flat)
    details = {}
    for kind in claims.PEAKS:
        for p in [*claims.POSITIONS, "flat"]:
            details[f"{kind}_{p}"] = median_ci(column(runs, f"down_{kind}_{p}"))
    positive = decides.significant and decides.value > 0
    verdict = undecided(decides, paired=True) or ("yes" if positive else "no")
    return record(
        "down_step_peak",
        "A high speed peak as the wheels fall off the second (down) step",
        "step_sand (a 24 cm brick): per wheel, the peak speed of its true centre (what the "
        "paper's tracking measured) within 1 s of falling half way down, over the "
        "commanded ground speed; against the largest of the side's wheels over the last "
        "2 s of the flat approach; the deciding number is the smallest wheel's peak minus "
        "the flat's, paired over seeds",
        decides,
        "speed / commanded speed",
        "every wheel peaks above the flat: the paired difference is positive with "
        "Wilcoxon p < 0.05",
        verdict,
        f"smallest wheel's peak minus the flat's {fmt(decides)} times the commanded speed; "
        "centre speed peaks "
        + "; ".join(
            f"{p} {details[f'centre_speed_{p}'].format('{:.2f}')}"
            for p in [*claims.POSITIONS, "flat"]
        )
        + "; encoder rate x r "
        + "; ".join(
            f"{p} {details[f'wheel_rate_{p}'].format('{:.2f}')}"
            for p in [*claims.POSITIONS, "flat"]
        ),
        details,
    )


def claim_lag_pattern(runs: list[dict]) -> dict:
    lags = {p: column(runs, f"change_lag_{p}_climb_s") for p in claims.POSITIONS}
    back = paired_difference(lags["back"], lags["middle"])
    front = paired_difference(lags["front"], lags["middle"])
    details = {f"{p}_climb_s": median_ci(v) for p, v in lags.items()}
    details["front_minus_middle_s"] = front
    ok = [d.significant and d.value > 0 for d in (front, back)]
    verdict = undecided(back, paired=True) or ("yes" if all(ok) else "partly" if any(ok) else "no")
    return record(
        "lag_pattern",
        "The command's lag is smaller when the middle wheel climbs (paper: 16 s) than when "
        "the front one does, and larger again when the back wheel climbs (24 s)",
        "step_carpet, at each wheel's climb: the lag of the other wheels' commanded speed "
        "changes (either direction) behind the kinematically needed ones, each curve timed "
        "half way to its own extreme, median over the run's events; the deciding number is "
        "the back climb's lag minus the middle climb's, paired over seeds",
        back,
        "s",
        "both the back and the front climbs' lags exceed the middle climb's "
        "(Wilcoxon p < 0.05, positive)",
        verdict,
        f"back minus middle {fmt(back, unit='s')}, front minus middle "
        f"{front.format('{:+.2f}')} s; lags "
        + "; ".join(
            f"{p} climb {details[f'{p}_climb_s'].format('{:+.2f}')} s" for p in claims.POSITIONS
        ),
        details,
    )


def claim_no_gain_on_sand(diffs: dict) -> dict | None:
    rows, gains = [], []
    for name in SAND:
        d = diffs.get((name, "smac"))
        if d is None:
            continue
        e = d["slip_distance"]
        rows.append((name, e))
        gains.append(e.significant and e.value < 0)
    if not rows:
        return None
    gained = [name for (name, _), g in zip(rows, gains) if g]
    decides = dict(rows).get("step_sand", rows[0][1])
    return record(
        "no_gain_on_sand",
        "No significant control gain (slip) on sand",
        "SMAC minus fixed slip distance, paired over seeds, per sand scenario; the deciding "
        "number is step_sand's (the test the paper discusses), the verdict every one's",
        decides,
        "m",
        "no sand scenario shows a significant (Wilcoxon p < 0.05) reduction",
        undecided(decides, paired=True)
        or ("no: SMAC's gain is significant on " + ", ".join(gained) if gained else "yes"),
        "; ".join(
            f"{name}: {e.format('{:+.3f}')} m{' *' if e.significant else ''}" for name, e in rows
        )
        + " (* = p < 0.05)",
        {f"{name}_m": e for name, e in rows},
    )


def claim_cpu(runs: Sequence[Scenario]) -> dict:
    """Timed here, in this process: one SMAC run of each of ``runs`` (resolved scenarios)."""
    names, seed = [run.name for run in runs], runs[0].seed
    per_step, periods = [], []
    for scenario in runs:
        times = claims.control_step_times(scenario)
        per_step.append(times)
        periods.append(np.full(len(times), scenario.control_dt))
    steps = np.vstack(per_step)
    share = steps.sum(axis=1) / np.concatenate(periods)
    median = median_ci(share)
    p99 = float(np.quantile(share, 0.99))
    details = {
        "estimator_s": median_ci(steps[:, 0]),
        "controller_s": median_ci(steps[:, 1]),
        "p99_share": Interval(p99, float("nan"), float("nan"), len(share)),
        "max_share": Interval(float(share.max()), float("nan"), float("nan"), len(share)),
    }
    return record(
        "cpu",
        "SMAC occupies 10-15 % of the capacity of an Atom-based embedded PC (FitPC2)",
        f"thread CPU time of the estimator's update plus the controller's command per "
        f"control step, over the 50 Hz period, on one SMAC run (seed {seed}) of "
        f"{', '.join(names)}, here on {provenance.cpu_model()}",
        median,
        "share of the control period",
        "within the paper's share: the median at most 15 % (an upper bound only: this CPU "
        "is not the paper's)",
        "yes" if median.value <= 0.15 else "no",
        f"median {fmt(median, 100, '{:.1f}', '%')}, p99 {100 * p99:.1f} %, max "
        f"{100 * share.max():.1f} % of the period; estimator "
        f"{details['estimator_s'].scaled(1000).format('{:.2f}')} ms, controller "
        f"{details['controller_s'].scaled(1000).format('{:.2f}')} ms per step",
        details,
    )


def all_claims(per: dict[str, list[dict]], diffs: dict, timed: Sequence[Scenario]) -> list[dict]:
    """Every claim whose scenarios ran (a reduced study leaves some out): ``per`` maps a
    claims scenario to its runs' measurements, ``diffs`` is :func:`compare.aggregate`'s
    paired differences, ``timed`` the resolved SMAC runs whose CPU time is measured."""
    out = []
    if "step_carpet" in per:
        carpet = per["step_carpet"]
        geom = rover_geometry(scenario_file.load("step_carpet").rover)
        out += [
            claim_flatter_slope(carpet),
            claim_decelerations(
                carpet,
                "step_carpet",
                "carpet_decelerations",
                "The controller's decelerations are about 30 % smaller than needed and lag behind",
                (0.6, 0.8),
                True,
            ),
            claim_dent(carpet, geom.l_front, geom.wheel_radius),
            claim_lag_pattern(carpet),
        ]
    if "step_carpet" in per and "step_sand" in per:
        out.append(claim_sand_lag(per))
    if "step_sand" in per:
        out += [
            claim_decelerations(
                per["step_sand"],
                "step_sand",
                "sand_decelerations",
                "On sand some decelerations are only about 30 % of what would have been "
                "needed to match speeds, and late",
                (0.2, 0.4),
                True,
            ),
            claim_dig_in(per["step_sand"]),
            claim_down_peak(per["step_sand"]),
        ]
    gain = claim_no_gain_on_sand(diffs)
    if gain is not None:
        out.append(gain)
    if timed:
        out.append(claim_cpu(timed))
    return out
