"""Wheel-speed controllers: measurement record in, six wheel-speed commands (rad/s) out.

The SMAC controller (paper section 2.3, SPEC section 4 step 6) and the oracle share
:func:`side_displacements`: the front wheel is moved along a wheel-centre path by the
distance the desired speed covers in one control interval, the middle wheel follows at
l_FB behind it on the path and the back wheel where the rigid chassis and rear bogie put
it on the path; each wheel's command is its displacement over the interval, divided by
the interval and by r. The SMAC controller does this on its profiled terrain
(extrapolated linearly ahead of the front wheel from the last slope); the oracle in
``rover_sim`` does it on the true path from the true wheel positions.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from smac.estimator import Estimate, EstimatorParams, SmacEstimator
from smac.geometry import RoverGeometry
from smac.kinematics import Path, path_z, point_at_distance, solve_back
from smac.measurement import SIDES, Measurement


class Controller(Protocol):
    """Called once per control period with the latest measurements only."""

    def command(self, meas: Measurement) -> np.ndarray:
        """Wheel angular speed commands (6,), rad/s, in the order of ``WHEELS``."""
        ...


class FixedSpeedController:
    """The baseline: every wheel turns at speed / r, whatever the terrain."""

    def __init__(self, speed: float, wheel_radius: float):
        self._cmd = np.full(6, speed / wheel_radius)

    def command(self, meas: Measurement) -> np.ndarray:
        return self._cmd.copy()


class Displacements(NamedTuple):
    """Path displacements (m) of one side's wheels over one interval, and the pitch of
    the starting configuration (rad, a warm start for the next call)."""

    front: float
    middle: float
    back: float
    beta: float


def _configuration(geom: RoverGeometry, path: Path, front, theta: float, side, beta_hint):
    middle = point_at_distance(path, front[0], front[1], geom.l_front, -1)
    alpha = math.atan2(front[1] - middle[1], front[0] - middle[0])
    beta, back = solve_back(geom, path, middle, alpha, theta, side, beta_hint)
    return middle, back, beta


def side_displacements(
    geom: RoverGeometry,
    path: Path,
    front: tuple[float, float],
    ds: float,
    theta: float = 0.0,
    side: str | int = "left",
    beta_hint: float = 0.0,
) -> Displacements:
    """Displacements of the three wheels of one side when the front wheel, at ``front``
    on ``path``, moves ``ds`` (m) forward along it.

    Both configurations (before and after) are computed the same way, so errors in where
    the front wheel is put cancel in the differences instead of turning into speed noise.
    """
    m0, b0, beta = _configuration(geom, path, front, theta, side, beta_hint)
    f1 = point_at_distance(path, front[0], front[1], ds, 1)
    m1, b1, _ = _configuration(geom, path, f1, theta, side, beta)
    return Displacements(ds, math.dist(m0, m1), math.dist(b0, b1), beta)


def commands_from_displacements(disp: list[Displacements], dt: float, r: float) -> np.ndarray:
    """(6,) wheel angular speeds in WHEELS order from the (left, right) displacements."""
    return np.array([[d.front, d.middle, d.back] for d in disp]).ravel() / (dt * r)


class SmacController:
    """SMAC: the estimator's profile and wheel positions drive terrain-aware speeds.

    Commands are clipped to [0, ``max_factor`` * speed / r]: a glitch of the estimate must
    not turn into a lunge; where no configuration fits the profile a side drives at the
    fixed speed (counted in ``fallbacks``). Exposes ``estimator`` and ``last_estimate``.
    """

    def __init__(
        self,
        geom: RoverGeometry,
        speed: float,
        dt: float,
        params: EstimatorParams | None = None,
        x0_middle: float = 0.0,
        z0: float | None = None,
        max_factor: float = 3.0,
    ):
        self.geom, self.speed, self.dt = geom, speed, dt
        self.estimator = SmacEstimator(geom, params, x0_middle, z0)
        self.last_estimate: Estimate | None = None
        self._limit = max_factor * speed / geom.wheel_radius
        self._beta = [0.0, 0.0]
        self.fallbacks = 0  # control steps where a side fell back to fixed speed

    def profile_path(self, k: int) -> Path:
        """Side ``k``'s profile with a linear extension 1 m ahead of its last vertex."""
        profile = self.estimator.profiles[k]
        px, pz = profile.vertices
        xl = float(px[-1])
        slope = profile.slope(xl + profile.resolution)
        return np.append(px, xl + 1.0), np.append(pz, float(pz[-1]) + slope)

    def command(self, meas: Measurement) -> np.ndarray:
        est = self.estimator.update(meas)
        self.last_estimate = est
        theta = float(meas.bogie[2]) if math.isfinite(meas.bogie[2]) else 0.0
        ds = self.speed * self.dt
        disp = []
        for k, side in enumerate(SIDES):
            path = self.profile_path(k)
            x_front = est.sides[k].front[0]
            front = (x_front, float(path_z(path, x_front)))  # on the profile it extends
            try:
                d = side_displacements(self.geom, path, front, ds, theta, side, self._beta[k])
            except ValueError:  # no configuration fits the profile: drive straight on
                self.fallbacks += 1
                d = Displacements(ds, ds, ds, self._beta[k])
            self._beta[k] = d.beta
            disp.append(d)
        cmd = commands_from_displacements(disp, self.dt, self.geom.wheel_radius)
        return np.clip(cmd, 0.0, self._limit)
