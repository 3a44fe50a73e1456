"""Torque-level traction controllers from the literature SMAC is set against: wheel
torques from the quasi-static model (``smac.statics``), inside a speed loop.

Every control step: a PI loop on the rover's odometric speed asks for a forward force
(:class:`SpeedLoop`); a contact-angle source gives each wheel's contact angle; the
quasi-static model spreads the force over the wheels, and the controller commands the
resulting motor torques (``mode = "torque"``, SPEC section 11):

- :class:`TorqueDistribution` with :class:`KinematicAngles` (``torque_dist``): the
  optimal torque distribution of Lamon and Siegwart (2005) and Krebs et al. (2010), the
  torques that minimize the largest traction-to-normal ratio, the friction the rover
  needs, with the contact angles from the wheel rates, the suspension angles' rates and
  the IMU pitch;
- the same with :class:`ProfileAngles` (``torque_dist_smac``): the contact angles are
  the slopes of SMAC's profiled wheel-center paths under the estimated wheel centers;
- :class:`TorqueDistribution` with :class:`EkfAngles` and ``criterion="rtc"``
  (``rtc``): Iagnemma and Dubowsky's rough-terrain control (2004), contact angles from
  an extended Kalman filter over the same kinematic relations, and the torques optimal
  for traction where the friction margin is small, for power where it is large.

A new controller of this family is a new contact-angle source (an object with
``update(meas, estimate) -> (6,)`` contact angles, rad, and ``needs_estimate``) or a new
criterion in :meth:`TorqueDistribution.command`. docs/CONTROLLERS.md says where the
published descriptions left a choice and what was chosen.
"""

from __future__ import annotations

import math
import time

import numpy as np

from smac.estimator import Estimate
from smac.geometry import RoverGeometry
from smac.kinematics import back_relative, mount_pitch, path_z
from smac.measurement import Measurement
from smac.statics import Configuration, Forces, QuasiStatic

POSITIONS = ("front", "middle", "back")


def _finite(value: float, fallback: float) -> float:
    return float(value) if math.isfinite(value) else fallback


class _Rates:
    """Low-passed time derivatives of a few signals (first-order, time constant ``tau``
    s): noisy angles and quantized encoders differentiated once per control step."""

    def __init__(self, n: int, tau: float):
        self.tau = tau
        self.value = np.full(n, np.nan)
        self.rate = np.zeros(n)
        self.t: float | None = None

    def update(self, t: float, value: np.ndarray) -> np.ndarray:
        value = np.where(np.isfinite(value), value, self.value)  # a dropout keeps the last
        if self.t is not None and t > self.t:
            dt = t - self.t
            raw = np.where(np.isfinite(self.value), (value - self.value) / dt, 0.0)
            self.rate += dt / (self.tau + dt) * (np.nan_to_num(raw) - self.rate)
        self.value, self.t = value, t
        return self.rate


class _Pairs:
    """The two rigid wheel pairs of each side that carry the kinematic relations: the
    front and middle wheels on the side bogie, the middle and back wheels on the chassis
    and rear bogie. Per control step, their links' world angles and rates and the six
    wheels' ground speeds (absolute rate times r, no slip assumed)."""

    def __init__(self, geom: RoverGeometry, tau: float):
        self.geom = geom
        self._angles = _Rates(4, tau)  # (front-middle, middle-back) x (left, right)
        self._speeds = _Rates(6, tau)  # absolute wheel angles: their rates are speeds

    def update(self, meas: Measurement):
        """(angles (4,), rates (4,), lengths (4,), speeds (6,), link slopes (6,)) with
        the links ordered left front-middle, left middle-back, right front-middle, right
        middle-back; ``slopes`` is, per wheel, its link's angle (where the contact
        angle is taken to be when nothing else is known)."""
        g = self.geom
        beta = _finite(meas.pitch, 0.0)
        theta = _finite(meas.bogie[2], 0.0)
        angles, lengths, absolute = np.zeros(4), np.zeros(4), np.zeros(6)
        for k in range(2):
            phi = _finite(meas.bogie[k], 0.0)
            angles[2 * k] = beta + phi + g.alpha0
            lengths[2 * k] = g.l_front
            dx, dz = back_relative(g, beta, phi, theta, k)
            angles[2 * k + 1] = math.atan2(-dz, -dx)  # back wheel to middle wheel
            lengths[2 * k + 1] = math.hypot(dx, dz)
            for j, position in enumerate(POSITIONS):
                absolute[3 * k + j] = meas.wheel_angle[3 * k + j] - mount_pitch(
                    g, beta, phi, position
                )
        rates = self._angles.update(meas.t, angles)
        speeds = g.wheel_radius * self._speeds.update(meas.t, absolute)
        slopes = angles[[0, 0, 1, 2, 2, 3]]
        return angles, rates, lengths, speeds, slopes


# Wheel indices of each link in _Pairs' order: (leading wheel, trailing wheel).
LINKS = ((0, 1), (1, 2), (3, 4), (4, 5))


class KinematicAngles:
    """Contact angles from the rover's kinematics (Iagnemma and Dubowsky's closed form,
    as Lamon and Siegwart measure them): two wheels on a rigid link of length l and
    world angle a, rolling without slip at speeds v1 (leading) and v2, obey

        v1 cos(g1 - a) = v2 cos(g2 - a)         (the link does not stretch)
        v1 sin(g1 - a) - v2 sin(g2 - a) = l a'  (it turns at a')

    so sin(g1 - a) = (v1^2 + (l a')^2 - v2^2) / (2 v1 l a'), and g2 follows. The middle
    wheel gets its angle from the front link. Where the link barely turns (|l a'| below
    ``min_turn`` times the speed: smooth terrain, or the rover at rest) the relations do
    not determine the angles, the published method's blind spot (the SMAC paper's
    remark). If both wheels roll (faster than ``rolling`` m/s) the link translates, so
    both move along one direction and touch the ground at one angle: taken to be the
    link's (the ground under both one plane), since the relations do not say which. If
    not (the rover held at a face), each wheel keeps its last angle relative to its link
    (at the start, the link's slope). Without the first rule the angle a front wheel had
    on a face stays with it, relative to its link, once it is on the flat above, and the
    distribution keeps pushing it up a face that is no longer there."""

    needs_estimate = False

    def __init__(
        self, geom: RoverGeometry, rolling: float, tau: float = 0.2, min_turn: float = 0.05
    ):
        self.pairs = _Pairs(geom, tau)
        self.rolling, self.min_turn = rolling, min_turn
        self.reset()

    def reset(self) -> None:
        self.pairs = _Pairs(self.pairs.geom, self.pairs._angles.tau)
        self.relative = np.zeros(6)  # each wheel's contact angle minus its link's angle

    def update(self, meas: Measurement, estimate: Estimate | None = None) -> np.ndarray:
        angles, rates, lengths, speeds, slopes = self.pairs.update(meas)
        for link, (i, j) in enumerate(LINKS):
            solved = _solve_link(speeds[i], speeds[j], lengths[link] * rates[link], self.min_turn)
            if solved is None:
                if min(speeds[i], speeds[j]) <= self.rolling:
                    continue  # held: the last angles stand
                solved = (0.0, 0.0)  # translating: both at the link's slope
            if link in (0, 2):  # the bogie link: front and middle wheels
                self.relative[i], self.relative[j] = solved
            else:  # the chassis link: its trailing (back) wheel only
                self.relative[j] = solved[1]
        return slopes + self.relative


def _solve_link(v1: float, v2: float, w: float, min_turn: float) -> tuple[float, float] | None:
    """(g1 - a, g2 - a) from the two relations of :class:`KinematicAngles`, or None where
    they do not determine them."""
    speed = max(abs(v1), abs(v2))
    if speed <= 0.0 or abs(w) < min_turn * speed or v1 <= 0.0 or v2 <= 0.0:
        return None
    s1 = (v1 * v1 + w * w - v2 * v2) / (2.0 * v1 * w)
    if abs(s1) > 1.0:
        return None
    c1 = math.sqrt(1.0 - s1 * s1)
    first = math.asin(s1)
    second = math.atan2((v1 * s1 - w) / v2, v1 * c1 / v2)
    return first, second


class ProfileAngles:
    """Contact angles from SMAC's profile: a wheel rolling on a wheel-center path touches
    the ground where the path's normal points, so its contact angle is the path's slope
    under the wheel center, here the estimator's profiled path (extrapolated ahead of
    the front wheel with its last slope) at its estimated wheel centers, over
    ``span`` m (a sharp step's vertical segment gives 90 degrees).

    The front wheel profiles the path as it goes, so a face it is held against is not
    in the profile yet, and a wheel behind it may be held a centimetre short of a
    profiled face by the estimate's error. So, as SMAC's controller does
    (``smac.control.SmacController``), a rover held still is taken to be at a face:
    when the odometric speed (the median encoder rate times r) has stayed below
    ``held_ratio`` of ``speed`` for ``held_time`` s, and until it has rolled again for
    as long, each middle and back wheel takes the steepest slope of its path over the
    next ``held_span`` m, and the front wheels, if no wheel behind them sees a face
    there (steeper than 45 degrees), are taken against one not yet profiled (90
    degrees)."""

    needs_estimate = True

    def __init__(
        self,
        geom: RoverGeometry,
        speed: float,
        span: float = 0.01,
        held_ratio: float = 0.1,
        held_time: float = 0.5,
        held_span: float = 0.03,
    ):
        self.geom, self.span, self.speed = geom, span, speed
        self.held_ratio, self.held_time, self.held_span = held_ratio, held_time, held_span
        self.reset()

    def reset(self) -> None:
        self._since: float | None = None  # when the encoders last changed their verdict, s
        self._rolling = True  # their verdict: rolling, or held still
        self._held = False  # the state: held for held_time, until rolled for held_time

    def held(self, meas: Measurement) -> bool:
        """Whether the rover is held (class docstring), by its encoders."""
        rates = meas.wheel_rate[np.isfinite(meas.wheel_rate)]
        rolling = bool(rates.size) and self.geom.wheel_radius * float(np.median(rates)) >= (
            self.held_ratio * self.speed
        )
        if self._since is None or rolling != self._rolling:
            self._since, self._rolling = meas.t, rolling
        if meas.t - self._since >= self.held_time:
            self._held = not rolling
        return self._held

    def update(self, meas: Measurement, estimate: Estimate) -> np.ndarray:
        if not self.held(meas):
            return self.path_angles(estimate)
        gamma = self.path_angles(estimate, self.held_span)
        for front in (0, 3):
            if gamma[front + 1 : front + 3].max() < 0.25 * math.pi:
                gamma[front] = 0.5 * math.pi
        return gamma

    def path_angles(self, estimate: Estimate, ahead: float = 0.0) -> np.ndarray:
        """(6,) the profiled paths' slopes under the estimated wheel centers, rad; with
        ``ahead`` (m), each the steepest over the next ``ahead`` of its path."""
        gamma = np.zeros(6)
        for k, side in enumerate(estimate.sides):
            px, pz = side.profile
            px = np.append(px, px[-1] + 1.0)
            pz = np.append(pz, pz[-1] + side.slope_ahead)
            for j, (x, z) in enumerate((side.front, side.middle, side.back)):
                steepest = -0.5 * math.pi
                for dx in np.arange(0.0, ahead + 1e-9, self.span):
                    x0 = x + dx
                    z0 = z if dx == 0.0 else float(path_z((px, pz), x0))
                    x1, z1 = _along(px, pz, x0, z0, self.span)
                    steepest = max(steepest, math.atan2(z1 - z0, x1 - x0))
                gamma[3 * k + j] = steepest
        return gamma


def _along(px: np.ndarray, pz: np.ndarray, x: float, z: float, span: float):
    """The point ``span`` m along the polyline path (px, pz) ahead of its point nearest
    to (x, z): a vertical segment, where x alone does not say where the wheel is, is
    followed up from the wheel's height."""
    z_path = float(path_z((px, pz), x))
    if z < z_path - 1e-3:  # below the path's top at x: on a vertical segment
        return x, min(z + span, z_path)
    x1 = x + span
    return x1, float(path_z((px, pz), x1))


class EkfAngles:
    """Contact angles from an extended Kalman filter, as Iagnemma and Dubowsky estimate
    them: the state is the six contact angles, a random walk (``process`` rad per
    square-root second); each control step, each of the four links' two kinematic
    relations (:class:`KinematicAngles`) is a measurement of zero with the wheel speeds
    and the link rate plugged in (``noise``, m/s), and each angle is pulled weakly
    toward its link's slope (``prior`` rad), so that where the relations say nothing
    (no turning, no rolling) the estimate relaxes to the terrain plane under the wheels
    instead of drifting. Where a link translates (both wheels rolling faster than
    ``rolling`` m/s, the link turning less than :class:`KinematicAngles`' ``min_turn``)
    the relations say only that its wheels touch at one angle, and the pull toward its
    slope is firmer (``translating`` rad), for the reason :class:`KinematicAngles` gives:
    the angle a face gave would otherwise stay while the rover rolls on from it."""

    needs_estimate = False

    def __init__(
        self,
        geom: RoverGeometry,
        dt: float,
        rolling: float,
        tau: float = 0.2,
        process: float = 1.0,
        noise: float = 0.003,
        prior: float = 0.5,
        translating: float = 0.05,
        min_turn: float = 0.05,
    ):
        self.geom, self.dt, self.tau = geom, dt, tau
        self.q = process**2 * dt
        self.noise, self.prior = noise, prior
        self.rolling, self.translating, self.min_turn = rolling, translating, min_turn
        self.reset()

    def reset(self) -> None:
        self.pairs = _Pairs(self.geom, self.tau)
        self.gamma: np.ndarray | None = None
        self.cov = np.eye(6) * 0.1

    def update(self, meas: Measurement, estimate: Estimate | None = None) -> np.ndarray:
        angles, rates, lengths, speeds, slopes = self.pairs.update(meas)
        if self.gamma is None:
            self.gamma = slopes.copy()
        cov = self.cov + self.q * np.eye(6)
        rows, residual, variance = [], [], []
        pull = np.full(6, self.prior)
        for link, (i, j) in enumerate(LINKS):
            a, w = angles[link], lengths[link] * rates[link]
            v = min(speeds[i], speeds[j])
            if v > self.rolling and abs(w) < self.min_turn * max(speeds[i], speeds[j]):
                pull[[i, j]] = self.translating
            d1, d2 = self.gamma[i] - a, self.gamma[j] - a
            v1, v2 = speeds[i], speeds[j]
            h = np.array(
                [v1 * math.cos(d1) - v2 * math.cos(d2), v1 * math.sin(d1) - v2 * math.sin(d2)]
            )
            jac = np.zeros((2, 6))
            jac[0, i], jac[0, j] = -v1 * math.sin(d1), v2 * math.sin(d2)
            jac[1, i], jac[1, j] = v1 * math.cos(d1), -v2 * math.cos(d2)
            rows.extend(jac)
            residual.extend(np.array([0.0, w]) - h)
            variance.extend([self.noise**2] * 2)
        for i in range(6):  # the weak pull toward the link's slope
            row = np.zeros(6)
            row[i] = 1.0
            rows.append(row)
            residual.append(slopes[i] - self.gamma[i])
            variance.append(pull[i] ** 2)
        h = np.array(rows)
        s = h @ cov @ h.T + np.diag(variance)
        gain = np.linalg.solve(s, h @ cov).T
        self.gamma = self.gamma + gain @ np.array(residual)
        self.cov = (np.eye(6) - gain @ h) @ cov
        # A contact angle lies within a right angle of the vertical.
        self.gamma = np.clip(self.gamma, -0.5 * math.pi, 0.5 * math.pi)
        return self.gamma.copy()


class SpeedLoop:
    """The speed loop these controllers run in (Lamon and Siegwart's torque correction
    that holds the commanded speed): a PI on the rover's odometric speed (the median of
    the six wheels' encoder rates times r, so that one spinning wheel does not fool it),
    giving the traction (N) the wheels must add to the equilibrium's, within
    +-``limit``. The integral unwinds ``unwind`` times faster than it winds up, and
    never below zero, and is dropped when every wheel turns faster than ``release``
    times the command (the rover running ahead, not a few wheels spinning at a face,
    where the integral is what climbs it): the force that pushed the rover up a face is
    far more than rolling on needs, and would otherwise hurl the rover off the top. The
    gains must be made for the mass the wheels accelerate, the rover's and the drives'
    rotors seen through their gears (:func:`effective_mass`)."""

    def __init__(
        self,
        speed: float,
        radius: float,
        kp: float,
        ki: float,
        limit: float,
        unwind: float = 4.0,
        release: float = 1.25,
    ):
        self.speed, self.radius = speed, radius
        self.kp, self.ki, self.limit, self.unwind = kp, ki, limit, unwind
        self.release = release
        self.reset()

    def reset(self) -> None:
        self.integral, self.t = 0.0, None
        self.ahead = False  # every wheel faster than release times the command

    def update(self, meas: Measurement) -> float:
        rates = meas.wheel_rate[np.isfinite(meas.wheel_rate)]
        speed = self.radius * float(np.median(rates)) if rates.size else self.speed
        error = self.speed - speed
        self.ahead = bool(rates.size) and self.radius * float(rates.min()) > (
            self.release * self.speed
        )
        if self.ahead:
            # Off the top of a face: what pushed the rover up it would now race it on.
            self.integral = 0.0
        elif self.t is not None:
            self.integral += error * (meas.t - self.t) * (1.0 if error > 0 else self.unwind)
            # Anti-windup: the integral alone never asks for more than the limit, nor
            # brakes (a speed spike off a face would wind it far below zero, and the
            # rover would then sit at the next face until it unwound; the proportional
            # term brakes downhill).
            self.integral = min(max(self.integral, 0.0), self.limit / self.ki)
        self.t = meas.t
        return min(max(self.kp * error + self.ki * self.integral, -self.limit), self.limit)


def effective_mass(mass: float, reflected_inertia: float, radius: float) -> float:
    """The mass (kg) six driven wheels accelerate: the rover's ``mass`` and each drive's
    rotor inertia through its gear (``reflected_inertia``, kg m^2 at the wheel) over r^2.
    For the default drives the rotors are three times the 6 kg rover."""
    return mass + 6.0 * reflected_inertia / radius**2


class TorqueDistribution:
    """Wheel torques (N m, ``mode = "torque"``) from the quasi-static model: the
    equilibrium's tractions at the contact angles ``angles`` gives, plus the speed
    loop's correction, spread over the wheels in proportion to their normal forces, so
    that it raises every wheel's traction-to-normal ratio alike and the distribution
    stays the one that needs the least friction (at a face the front wheel's share
    pushes it up the face, where its traction points). While the rover runs ahead of the
    command (:attr:`SpeedLoop.ahead`) the equilibrium's forward tractions are dropped,
    its braking ones kept.

    ``criterion``: ``"traction"`` (Lamon and Siegwart, Krebs et al.: always the
    distribution that needs the least friction) or ``"rtc"`` (Iagnemma and Dubowsky: the
    traction-optimal distribution's friction mu* against the friction ``mu_assumed`` the
    ground is taken to give; where the margin is large, mu* below ``power_margin`` times
    it, the distribution with the least copper loss that needs at most that much
    friction, else the traction-optimal one). Where no distribution holds the rover
    within the torque limit, every wheel gets the same torque (counted in
    ``fallbacks``). ``solve_times``: the seconds each command spent in the solver.
    """

    mode = "torque"

    def __init__(
        self,
        model: QuasiStatic,
        angles,
        loop: SpeedLoop,
        torque_limit: float,
        criterion: str = "traction",
        mu_assumed: float = 0.6,
        power_margin: float = 0.5,
    ):
        if criterion not in ("traction", "rtc"):
            raise ValueError(f"criterion must be traction or rtc, got {criterion!r}")
        self.model, self.angles, self.loop = model, angles, loop
        self.needs_estimate = angles.needs_estimate
        self.torque_limit, self.criterion = torque_limit, criterion
        self.mu_assumed, self.power_margin = mu_assumed, power_margin
        self.reset()

    def reset(self) -> None:
        self.angles.reset()
        self.loop.reset()
        self.last: Forces | None = None
        self.fallbacks = 0
        self.power_steps = 0  # rtc: control steps on the power-optimal distribution
        self.solve_times: list[float] = []

    def command(self, meas: Measurement, estimate: Estimate | None = None) -> np.ndarray:
        correction = self.loop.update(meas)
        gamma = self.angles.update(meas, estimate)
        config = Configuration(
            _finite(meas.pitch, 0.0),
            (_finite(meas.bogie[0], 0.0), _finite(meas.bogie[1], 0.0)),
            _finite(meas.bogie[2], 0.0),
        )
        start = time.perf_counter()
        forces = self.model.traction_optimal(config, gamma, 0.0, self.torque_limit, self.last)
        chosen = forces
        if (
            forces is not None
            and self.criterion == "rtc"
            and forces.ratio < self.power_margin * self.mu_assumed
        ):
            power = self.model.power_optimal(
                config, gamma, 0.0, self.power_margin * self.mu_assumed
            )
            if power is not None and np.abs(power.torque).max() <= self.torque_limit:
                self.power_steps += 1
                chosen = power
        self.solve_times.append(time.perf_counter() - start)
        r = self.model.geometry.wheel_radius
        if chosen is None:
            self.fallbacks += 1
            return np.full(6, correction * r / 6.0)
        self.last = forces
        share = chosen.normal / chosen.normal.sum()
        traction = chosen.traction
        if self.loop.ahead:
            # The equilibrium is the rover's at the contact angles it was given; running
            # ahead, those are likely a face's it has left behind (the angle sources lag
            # by their filters), and their forward push would race it on. Its braking
            # (downhill) stays.
            traction = np.minimum(traction, 0.0)
        return r * (traction + correction * share)
