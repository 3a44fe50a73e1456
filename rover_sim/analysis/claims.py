"""The paper's section 3.4 claims as measurements on run logs: one run's arrays in, numbers
out, every event timed on each curve against its own baseline.

A log is the runner's dict of arrays (SPEC section 7 and the runner's extras:
``wheel_center_est``, ``wheel_center_vel``, ``profile_*``, ``heading_correction``,
``bogie_true``, ``chassis_rpy``, ``ground``, ``wheel_radius``). Ground truth is read here,
in the analysis, never by ``smac``. Times are s, lengths m, wheel rates rad/s (joint rates,
which the motors track), speeds m/s.

On sand the wheels sink 10 to 20 mm, so a true wheel centre starts below the rigid
wheel-centre path the estimator assumes at the start; absolute heights would read that
offset as a lead or a lag. So every curve's events are taken from its own baseline: its
median over the side's approach (:func:`approach`), the time from :data:`SETTLE` until
that side's front wheel comes within :data:`CONTACT_MARGIN` of the step face, when the
whole rover is on undisturbed flat ground.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from rover_sim.scene.config import Scenario
from rover_sim.scene.terrain import WheelCenterPath
from rover_sim.sim.controllers import make_controller
from rover_sim.sim.runner import ClosedLoop
from smac.control import commands_from_displacements, side_displacements
from smac.geometry import RoverGeometry
from smac.measurement import POSITIONS

# The drives spin the wheels up from rest over the first second (they turn at 0.2 to
# 0.35 rad/s at t = 0), s.
SETTLE = 1.0
# How far short of touching the face (centre at x_up - r) the approach ends, m: a sunk
# wheel on a step lower than r touches its corner a little later, never earlier.
CONTACT_MARGIN = 0.01
# Below this the profile's noise is taken as this, m: a simulated flat profiled without
# noise would otherwise make any dip infinitely many sigmas deep.
NOISE_FLOOR = 1e-5
# A dent is a dip of the smoothed profile below its plateau of at least DENT_K times the
# profile's RMS residual on the flat (:func:`dent`).
DENT_K = 2.0
# Smoothing of the profile before its dip is taken, m: the paper's dent is 4 cm wide, the
# profile's cells 5 mm; a single noisy cell is not a dent.
DENT_SMOOTH = 0.02
# A speed change the kinematics need: the needed rate departs from nominal by more than
# this fraction of it, for at least CHANGE_MIN_DURATION s.
CHANGE_THRESHOLD = 0.2
CHANGE_MIN_DURATION = 0.1
# Smaller commanded changes than this fraction of nominal are not timed (no lag): their
# half-way crossing would time the command's noise.
CHANGE_TIMED = 0.05
# A speed change belongs to the passage of a wheel over the step nearest to it in time,
# if within this of it, s: the kinematics change the need while a wheel is on the face.
PASSAGE_GAP = 1.0


@dataclass(frozen=True)
class Step:
    """The step a run crossed: it rises at ``x_up`` (m) by ``height`` (m) and, for a block,
    falls back to the start level at ``x_down`` (m; None: the top goes on)."""

    x_up: float
    height: float
    x_down: float | None = None

    @classmethod
    def from_ground(cls, ground: np.ndarray) -> Step:
        """The step of a ground polyline (N, 2) as a run logs it (``ground``: what the
        simulator built, with any randomized position and height): where it first leaves
        its start level, its highest point above that level, and where it first returns
        to the level after that. ValueError on flat ground."""
        x, z = ground[:, 0], ground[:, 1] - ground[0, 1]
        off = np.flatnonzero(np.abs(z) > 1e-12)
        if not off.size:
            raise ValueError("ground: flat, no step")
        top = int(np.argmax(z))
        back = np.flatnonzero(np.abs(z[top:]) <= 1e-12)
        down = float(x[top + back[0]]) if back.size else None
        return cls(float(x[off[0]]), float(z[top]), down)


def _radius(log: dict) -> float:
    return float(log["wheel_radius"])


def approach(log: dict, step: Step, side: int) -> np.ndarray:
    """(T,) bool: the side's approach, from SETTLE until its front wheel centre is within
    CONTACT_MARGIN of touching the face; to the end of the run if it never gets there."""
    t = log["t"]
    front_x = log["wheel_center_true"][:, 3 * side, 0]
    near = front_x >= step.x_up - _radius(log) - CONTACT_MARGIN
    end = int(np.argmax(near)) if near.any() else len(t)
    return (t >= SETTLE) & (np.arange(len(t)) < end)


def first_crossing(t: np.ndarray, y: np.ndarray, level: float, start: int, upward: bool) -> float:
    """First time at or after sample ``start`` at which ``y`` reaches ``level`` (from below
    if ``upward``, else from above), s; NaN if it never does."""
    seg = y[start:] >= level if upward else y[start:] <= level
    return float(t[start + int(np.argmax(seg))]) if seg.any() else float("nan")


def _after(mask: np.ndarray) -> int:
    """The sample after the last one of a non-empty mask (0 if empty)."""
    idx = np.flatnonzero(mask)
    return int(idx[-1]) + 1 if idx.size else 0


def rise_time(t: np.ndarray, z: np.ndarray, base: np.ndarray, rise: float) -> float:
    """When ``z`` first rises ``rise`` (m) above its own baseline (median over the ``base``
    samples), searching after them, s; NaN without a baseline or a rise."""
    if not base.any():
        return float("nan")
    return first_crossing(t, z, float(np.median(z[base])) + rise, _after(base), True)


def height_lags(log: dict, step: Step) -> np.ndarray:
    """(2, 3) per side and wheel position: the time (s) by which the estimated wheel-centre
    height rises half the step height above its own baseline after the true one does above
    its own (positive: the estimate is late); NaN where either never rises."""
    t, true, est = log["t"], log["wheel_center_true"], log["wheel_center_est"]
    out = np.full((2, 3), np.nan)
    for side in range(2):
        base = approach(log, step, side)
        for p in range(3):
            w = 3 * side + p
            rise = step.height / 2
            out[side, p] = rise_time(t, est[:, w, 1], base, rise) - rise_time(
                t, true[:, w, 1], base, rise
            )
    return out


class Passage(NamedTuple):
    """A wheel going up the step or down a block's far edge, times in s: ``start`` when its
    centre comes within CONTACT_MARGIN of touching the face (up) or passes the far edge
    (down), ``half`` when it is half the step height above its baseline (rising or
    falling), ``end`` when 90 % up (up) or 10 % above the baseline (down); NaN where it
    does not get there."""

    start: float
    half: float
    end: float

    def distance(self, when: float) -> float:
        """How far ``when`` (s) lies outside [start, end] (0 inside; ends missing: the
        half-way time stands in)."""
        lo = self.start if math.isfinite(self.start) else self.half
        hi = self.end if math.isfinite(self.end) else self.half
        return max(lo - when, when - hi, 0.0)


def passages(log: dict, step: Step, side: int) -> dict[tuple[str, str], Passage]:
    """Each wheel of the side going up the step and, for a block, down again, by
    (position, "up" or "down"), from its true centre and its own baseline; the down
    passage is searched from the end of the up one (90 % up), so that a curve hovering
    about half way does not fall as it rises. Absent where the wheel does not get half
    way."""
    t, true = log["t"], log["wheel_center_true"]
    base = approach(log, step, side)
    out = {}
    if not base.any():
        return out
    r, h = _radius(log), step.height
    for p, position in enumerate(POSITIONS):
        x, z = true[:, 3 * side + p, 0], true[:, 3 * side + p, 1]
        z0 = float(np.median(z[base]))
        up = first_crossing(t, z, z0 + h / 2, _after(base), True)
        if math.isnan(up):
            continue
        arrive = first_crossing(t, x, step.x_up - r - CONTACT_MARGIN, 0, True)
        top = first_crossing(t, z, z0 + 0.9 * h, int(np.searchsorted(t, up)), True)
        out[position, "up"] = Passage(arrive, up, top)
        if step.x_down is None or math.isnan(top):
            continue
        after_top = int(np.searchsorted(t, top))
        down = first_crossing(t, z, z0 + h / 2, after_top, False)
        if math.isnan(down):
            continue
        edge = first_crossing(t, x, step.x_down, after_top, True)
        bottom = first_crossing(t, z, z0 + 0.1 * h, int(np.searchsorted(t, down)), False)
        out[position, "down"] = Passage(edge, down, bottom)
    return out


def rise_width(x: np.ndarray, z: np.ndarray, base: np.ndarray, height: float) -> float:
    """x distance (m) over which a path, sampled in time order, first rises from 10 % to
    90 % of ``height`` above its own baseline (median over ``base``); NaN if it does not."""
    if not base.any():
        return float("nan")
    z0 = float(np.median(z[base]))
    top = np.maximum.accumulate(z)
    lo, hi = top >= z0 + 0.1 * height, top >= z0 + 0.9 * height
    if not hi.any():
        return float("nan")
    return float(x[int(np.argmax(hi))] - x[int(np.argmax(lo))])


def face_wait(log: dict, step: Step, side: int) -> float:
    """Time (s) the side's true front wheel spent between reaching the face (centre within
    2 mm of x_up - r) and rising 1 cm above its baseline; NaN if it did neither."""
    t, true = log["t"], log["wheel_center_true"][:, 3 * side]
    base = approach(log, step, side)
    arrive = first_crossing(t, true[:, 0], step.x_up - _radius(log) - 0.002, 0, True)
    return rise_time(t, true[:, 1], base, 0.01) - arrive


def profile_noise(x: np.ndarray, z: np.ndarray) -> float:
    """RMS residual (m) of profile cells (x, z) about their least-squares line; NaN with
    fewer than 3 cells."""
    if len(x) < 3:
        return float("nan")
    fit = np.polyval(np.polyfit(x, z, 1), x)
    return float(np.sqrt(np.mean((z - fit) ** 2)))


@dataclass(frozen=True)
class Dent:
    """A dip of the profile after the step top: ``depth`` (m) of its smoothed minimum below
    the top's plateau, at ``x`` (m, from the step edge), against the profile's ``noise``
    (m) on the flat before the step."""

    depth: float
    x: float
    noise: float

    @property
    def sigmas(self) -> float:
        """The depth in units of the noise (floored at NOISE_FLOOR)."""
        return self.depth / max(self.noise, NOISE_FLOOR)

    @property
    def flagged(self) -> bool:
        return bool(self.sigmas >= DENT_K)


def dent(
    x: np.ndarray,
    z: np.ndarray,
    measured: np.ndarray,
    step: Step,
    radius: float,
    window: float = 0.30,
) -> Dent:
    """The profile's dip after it first reaches the step top (one side's profile, cells
    ``x``, heights ``z``, ``measured`` where profiled rather than assumed).

    Noise: :func:`profile_noise` over the measured cells before the face (x < x_up - r -
    CONTACT_MARGIN). Plateau: median of the measured top (x_up to the far edge less
    CONTACT_MARGIN, or to the profile's end). The profile is smoothed by a running mean
    over DENT_SMOOTH; the dip is the plateau minus the smoothed minimum, from where the
    smoothed profile first comes within DENT_K noise of the plateau to ``window`` m past
    the edge. NaN fields where the profile does not reach the top.
    """
    none = Dent(float("nan"), float("nan"), float("nan"))
    ok = measured & np.isfinite(z)
    flat = ok & (x < step.x_up - radius - CONTACT_MARGIN)
    noise = profile_noise(x[flat], z[flat])
    end = step.x_down - CONTACT_MARGIN if step.x_down is not None else np.inf
    top = ok & (x >= step.x_up) & (x <= end)
    if top.sum() < 3 or not math.isfinite(noise):
        return none
    plateau = float(np.median(z[top]))
    if plateau < float(np.median(z[flat])) + step.height / 2:
        return none
    xs, zs = x[top], z[top]
    cells = max(1, round(DENT_SMOOTH / float(np.median(np.diff(xs)))))
    kernel = np.ones(cells) / cells
    smooth = np.convolve(zs, kernel, mode="valid")
    centres = np.convolve(xs, kernel, mode="valid")
    reached = smooth >= plateau - DENT_K * max(noise, NOISE_FLOOR)
    if not reached.any():
        return none
    start = int(np.argmax(reached))
    inside = np.arange(len(smooth)) >= start
    inside &= centres <= step.x_up + window
    k = int(np.argmin(np.where(inside, smooth, np.inf)))
    return Dent(plateau - float(smooth[k]), float(centres[k] - step.x_up), noise)


def kinematic_speeds(log: dict, geometry: RoverGeometry, speed: float) -> np.ndarray:
    """(T, 6) the wheel joint rates (rad/s) that SMAC's rule gives on the TRUE wheel-centre
    paths, with each side's front wheel at its TRUE position (projected on its path: in
    sand it sinks below it) rolling on at ``speed`` (m/s), the rear bogie and the chassis
    roll at their true angles: the rates at which no wheel would slip, what the paper calls
    the decelerations "needed to match speeds". The rule of the paper's controller
    (``smac.control.side_displacements``, without the face rule of ``ground_speed``), as
    the oracle applies it (``rover_sim.sim.oracle``)."""
    r = _radius(log)
    t = log["t"]
    dt = float(t[1] - t[0])
    paths = [WheelCenterPath(log[key], r) for key in ("ground", "ground_right")]
    polylines = [(p.points[:, 0], p.points[:, 1]) for p in paths]
    centres = log["wheel_center_true"]
    theta, roll = log["bogie_true"][:, 2], log["chassis_rpy"][:, 0]
    out = np.zeros((len(t), 6))
    beta = [0.0, 0.0]  # warm starts of the chassis pitch solve, as the controllers keep
    for k in range(len(t)):
        disp = []
        for side in range(2):
            _, _, s = paths[side].nearest(centres[k, 3 * side])
            front = paths[side].point_at(s)
            d = side_displacements(
                geometry,
                polylines[side],
                (float(front[0]), float(front[1])),
                speed * dt,
                float(theta[k]),
                side,
                beta[side],
                float(roll[k]),
            )
            beta[side] = d.beta
            disp.append(d)
        out[k] = commands_from_displacements(disp, dt, r)
    return out


def controller_speeds(log: dict) -> np.ndarray:
    """(T, 6) the controller's own commands, rad/s: the logged command less the heading
    hold's correction (added to the left wheels, taken from the right ones)."""
    side = np.repeat([1.0, -1.0], 3)
    return log["wheel_speed_cmd"] - log["heading_correction"][:, None] * side


@dataclass(frozen=True)
class SpeedChange:
    """One change of a wheel's needed rate away from nominal and back: its ``wheel`` (SPEC
    index), ``direction`` (-1 a deceleration, +1 an acceleration), the needed and the
    commanded change (rad/s, signed: the extreme minus nominal, the command's taken in the
    same direction from LEAD s before the need's half-way time to FOLLOW s after the
    event), and the times (s) at which each curve, on its way to that extreme, passes
    half of it (NaN for a command that moved less than CHANGE_TIMED of nominal that way,
    or was past half already when the window opens)."""

    wheel: int
    direction: int
    need: float
    command: float
    t_need: float
    t_command: float

    @property
    def ratio(self) -> float:
        """The commanded change as a fraction of the needed one (0: none that way)."""
        return max(self.command * self.direction, 0.0) / abs(self.need)

    @property
    def lag(self) -> float:
        """How late (s) the command passes half its change after the need passes half its."""
        return self.t_command - self.t_need


# The window over which a needed change's command is looked for, s before and after the
# need's: the command may come early (a position estimate ahead of the truth) or late.
LEAD, FOLLOW = 2.0, 2.0


def half_way(t: np.ndarray, dev: np.ndarray) -> tuple[float, float]:
    """(extreme, time) of a deviation ``dev`` (positive the way of the change): its
    maximum, and when it last rose through half of it before reaching it, s (NaN if it
    was at or past half from the first sample, or never went that way at all)."""
    k = int(np.argmax(dev))
    if not dev[k] > 0.0:  # (then even its maximum lies below half of itself)
        return float(dev[k]), float("nan")
    below = np.flatnonzero(dev[: k + 1] < dev[k] / 2)
    return float(dev[k]), float(t[below[-1] + 1]) if below.size else float("nan")


def speed_changes(
    t: np.ndarray, need: np.ndarray, command: np.ndarray, nominal: float
) -> list[SpeedChange]:
    """Every needed speed change (:data:`CHANGE_THRESHOLD`, :data:`CHANGE_MIN_DURATION`) of
    every wheel (columns of ``need`` and ``command``, rad/s) about ``nominal`` (rad/s: both
    curves' level on the flat), with the commanded change it got (:func:`half_way` of each
    curve: the need's over the event from its last nominal sample, the command's from LEAD
    s before the need's half-way time to FOLLOW s after the event)."""
    out = []
    for w in range(need.shape[1]):
        dev = need[:, w] - nominal
        sign = np.where(dev > CHANGE_THRESHOLD * nominal, 1, 0)
        sign = np.where(dev < -CHANGE_THRESHOLD * nominal, -1, sign)
        edges = np.flatnonzero(np.diff(np.r_[0, sign, 0]))
        for s, e in zip(edges[:-1], edges[1:]):
            direction = int(sign[s])
            if direction == 0 or t[e - 1] - t[s] < CHANGE_MIN_DURATION:
                continue
            # from the last nominal sample before the event: its half-way crossing is inside
            lo_need = int(np.flatnonzero(np.r_[True, direction * dev[:s] <= 0])[-1]) - 1
            need_dev, t_need = half_way(
                t[max(lo_need, 0) : e], direction * dev[max(lo_need, 0) : e]
            )
            # an event from the first sample has no half-way time: its start stands in
            lo = int(np.searchsorted(t, (t_need if math.isfinite(t_need) else t[s]) - LEAD))
            hi = int(np.searchsorted(t, t[e - 1] + FOLLOW, "right"))
            cmd_dev, t_cmd = half_way(t[lo:hi], direction * (command[lo:hi, w] - nominal))
            if cmd_dev < CHANGE_TIMED * nominal:
                t_cmd = float("nan")
            out.append(
                SpeedChange(w, direction, direction * need_dev, direction * cmd_dev, t_need, t_cmd)
            )
    return out


def nearest_passage(when: float, found: dict[tuple[str, str], Passage]) -> tuple[str, str] | None:
    """The passage (position, direction) nearest to ``when`` (s, :meth:`Passage.distance`),
    if within PASSAGE_GAP s."""
    if not found:
        return None
    key = min(found, key=lambda k: found[k].distance(when))
    return key if found[key].distance(when) <= PASSAGE_GAP else None


def attributed_changes(
    log: dict, step: Step, need: np.ndarray, nominal: float
) -> list[tuple[tuple[str, str], SpeedChange]]:
    """The run's speed changes (:func:`speed_changes` of the controller's own command
    against ``need``), each with the passage of its side it belongs to
    (:func:`nearest_passage`); changes near none are left out."""
    changes = speed_changes(log["t"], need, controller_speeds(log), nominal)
    found = [passages(log, step, side) for side in range(2)]
    out = []
    for change in changes:
        key = nearest_passage(change.t_need, found[change.wheel // 3])
        if key is not None:
            out.append((key, change))
    return out


def sinkage(log: dict) -> np.ndarray:
    """(T, 6) how far each true wheel centre is below where it would roll on the start
    level's surface (the soil on sand), m; negative where it is above (on the step)."""
    level = float(log["ground"][0, 1])
    return level + _radius(log) - log["wheel_center_true"][..., 1]


def dig_in(log: dict, step: Step, side: int) -> tuple[dict[str, float], float]:
    """Per climbing wheel position of the side: the largest increase (m) of any of the
    side's wheels' sinkage over its own baseline while that wheel is at the face (from its
    centre coming within CONTACT_MARGIN of touching it until it is half way up); and the
    same statistic over the end of the approach, as long as the longest climb (at most
    the whole approach): what the flat gives without a climb."""
    t = log["t"]
    base = approach(log, step, side)
    if not base.any():
        return {}, float("nan")
    sink = sinkage(log)[:, 3 * side : 3 * side + 3]
    excess = sink - np.median(sink[base], axis=0)
    found = passages(log, step, side)
    out, longest = {}, 0.0
    for position in POSITIONS:
        up = found.get((position, "up"))
        if up is None:
            continue
        at_face = (t >= up.start) & (t <= up.half)
        if at_face.any():
            out[position] = float(excess[at_face].max())
            longest = max(longest, up.half - up.start)
    end = t[_after(base) - 1]
    flat = base & (t >= end - longest)
    return out, float(excess[flat].max())


PEAKS = ("centre_speed", "wheel_rate", "slip_speed")


def down_peaks(
    log: dict, step: Step, side: int, speed: float, half_window: float = 1.0
) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """Per wheel position of the side falling off the block: its peaks within
    ``half_window`` s of its down passage, relative to the commanded ground speed
    ``speed`` (m/s): ``centre_speed``, its true centre's speed (what the paper's tracking
    measured); ``wheel_rate``, its encoder rate times r; ``slip_speed``, its |slip
    velocity|. Also the same peaks over the side's three wheels over the last 2
    ``half_window`` s of the approach: what the flat gives."""
    t, r = log["t"], _radius(log)
    wheels = slice(3 * side, 3 * side + 3)
    signals = {
        "centre_speed": np.linalg.norm(log["wheel_center_vel"][:, wheels], axis=-1),
        "wheel_rate": np.abs(log["wheel_speed"][:, wheels]) * r,
        "slip_speed": np.abs(log["slip_velocity"][:, wheels]),
    }
    found = passages(log, step, side)
    out = {}
    for p, position in enumerate(POSITIONS):
        down = found.get((position, "down"))
        if down is None:
            continue
        near = np.abs(t - down.half) <= half_window
        out[position] = {k: float(v[near, p].max()) / speed for k, v in signals.items()}
    base = approach(log, step, side)
    flat = base & (t >= t[max(_after(base) - 1, 0)] - 2 * half_window)
    control = {
        k: float(v[flat].max()) / speed if flat.any() else float("nan") for k, v in signals.items()
    }
    return out, control


class _Timed:
    """Forwards every attribute to ``inner`` and records the thread CPU time (s) of each
    call of its method ``name`` in ``times``."""

    def __init__(self, inner: Any, name: str):
        self._inner, self._name = inner, name
        self.times: list[float] = []

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._inner, attr)
        if attr != self._name:
            return value

        def timed(*args, **kwargs):
            start = time.thread_time_ns()
            out = value(*args, **kwargs)
            self.times.append((time.thread_time_ns() - start) * 1e-9)
            return out

        return timed


def control_step_times(scenario: Scenario) -> np.ndarray:
    """(n, 2) per control step of a SMAC run of ``scenario``, run here in this process: the
    thread CPU time (s) of the estimator's update and of the controller's command. CPU,
    not wall time: other processes on the machine take the core away between the two
    clock reads without the step costing more."""
    if scenario.controller.type != "smac":
        raise ValueError(f"controller.type: expected 'smac', got {scenario.controller.type!r}")
    loop = ClosedLoop(scenario)
    estimator = _Timed(loop.estimator, "update")
    loop.estimator = estimator
    controller = _Timed(make_controller(scenario, loop.sim, loop.paths).controller, "command")
    while not loop.done:
        meas, est = loop.observe()
        loop.advance(controller.command(meas, est))
    return np.column_stack([estimator.times, controller.times])


def _mean(values) -> float:
    """Mean of the finite values, NaN if none (a side that never climbed counts for none)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _median(values) -> float:
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def measure(log: dict, step: Step, geometry: RoverGeometry, speed: float) -> dict[str, float]:
    """Every claim's number for one SMAC run over ``step`` at commanded ``speed`` (m/s):
    per-side figures averaged over the two sides, per-event figures the median over the
    run's events of both sides. Keys (units in the name or as below):

    - ``sinkage_m``: the wheels' median :func:`sinkage` over the approach;
    - ``height_lag_<position>_s``: :func:`height_lags`;
    - ``rise_width_ratio``: the estimated front path's :func:`rise_width` over the true
      one's; ``face_wait_s``: :func:`face_wait`;
    - ``dent_sigmas``, ``dent_depth_m``, ``dent_x_m``: :func:`dent` of each side's final
      profile; ``dent_flagged``: the share of the sides whose dent is flagged;
    - ``decel_ratio``, ``decel_lag_s``: the commanded decelerations at the climbs (speed
      changes of direction -1 belonging to an "up" passage) as a fraction of the needed
      ones (:func:`kinematic_speeds`), and their lag; ``decel_ratio_<position>_climb``:
      those of that wheel's climb alone;
    - ``change_lag_<position>_climb_s``: the lag of the other wheels' speed changes (either
      direction) at that wheel's climb;
    - ``dig_in_<position>_climb_m``, ``dig_in_flat_m``: :func:`dig_in`;
    - ``down_<peak>_<position>``, ``down_<peak>_flat``: :func:`down_peaks` (ratios to the
      commanded speed), on a block.
    """
    r = _radius(log)
    out: dict[str, float] = {}
    sink = sinkage(log)
    out["sinkage_m"] = _median(
        [np.median(sink[approach(log, step, side), 3 * side : 3 * side + 3]) for side in range(2)]
    )
    lags = height_lags(log, step)
    for p, position in enumerate(POSITIONS):
        out[f"height_lag_{position}_s"] = _mean(lags[:, p])
    est, true = log["wheel_center_est"], log["wheel_center_true"]
    widths, waits, dents = [], [], []
    for side in range(2):
        base = approach(log, step, side)
        f = 3 * side
        widths.append(
            rise_width(est[:, f, 0], est[:, f, 1], base, step.height)
            / rise_width(true[:, f, 0], true[:, f, 1], base, step.height)
        )
        waits.append(face_wait(log, step, side))
        measured = log["profile_measured"][side]
        dents.append(dent(log["profile_x"][side], log["profile_z"][side], measured, step, r))
    out["rise_width_ratio"], out["face_wait_s"] = _mean(widths), _mean(waits)
    out["dent_sigmas"] = _mean([d.sigmas for d in dents])
    out["dent_depth_m"] = _mean([d.depth for d in dents])
    out["dent_x_m"] = _mean([d.x for d in dents])
    out["dent_flagged"] = _mean([d.flagged if math.isfinite(d.depth) else np.nan for d in dents])

    need = kinematic_speeds(log, geometry, speed)
    changes = attributed_changes(log, step, need, speed / r)
    decels = [(key, c) for key, c in changes if key[1] == "up" and c.direction < 0]
    out["decel_ratio"] = _median([c.ratio for _, c in decels])
    out["decel_lag_s"] = _median([c.lag for _, c in decels])
    for p, position in enumerate(POSITIONS):
        climb = (position, "up")
        out[f"decel_ratio_{position}_climb"] = _median([c.ratio for k, c in decels if k == climb])
        others = [c.lag for k, c in changes if k == climb and c.wheel % 3 != p]
        out[f"change_lag_{position}_climb_s"] = _median(others)

    digs = [dig_in(log, step, side) for side in range(2)]
    for position in POSITIONS:
        out[f"dig_in_{position}_climb_m"] = _mean([d.get(position, np.nan) for d, _ in digs])
    out["dig_in_flat_m"] = _mean([flat for _, flat in digs])
    if step.x_down is not None:
        peaks = [down_peaks(log, step, side, speed) for side in range(2)]
        for kind in PEAKS:
            for position in POSITIONS:
                values = [p.get(position, {}).get(kind, np.nan) for p, _ in peaks]
                out[f"down_{kind}_{position}"] = _mean(values)
            out[f"down_{kind}_flat"] = _mean([flat[kind] for _, flat in peaks])
    return out
