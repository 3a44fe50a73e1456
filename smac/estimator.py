"""SMAC state estimator (SPEC section 4, steps 1-5): per side, Markov localization of the
middle wheel x on the profile, and profiling of the front wheel path from it.

Missing readings (NaN, or non-finite) never stop the filter; they are counted:
- middle wheel encoder missing, or a step longer than ``max_step``: the motion update uses
  r * wheel_rate * dt if the rate is finite (and not too long), else the last good step
  distance, with the normal part widened to ``sigma_encoder_missing``; the extrapolated
  distance is subtracted from the encoder delta once the encoder is back.
- pitch or that side's bogie angle missing: no sensor update and no profiling this step.
- rear bogie angle missing: the back term is skipped.
- a sensor update that underflows falls back to the prior (counted in ``fallbacks``).
Reported wheel centres use the last good angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from smac.geometry import RoverGeometry
from smac.kinematics import back_relative, front_relative
from smac.localization import GridBelief, likelihood, log_likelihood
from smac.measurement import SIDES, Measurement
from smac.profile import TerrainProfile


def _p(default: float, doc: str, lo: float | None = None, hi: float | None = None):
    meta = {"doc": doc}
    if lo is not None:
        meta["min"] = lo
    if hi is not None:
        meta["max"] = hi
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class EstimatorParams:
    """Estimator settings; the ``[estimator]`` scenario section. Bounds are inclusive."""

    sigma_motion: float = _p(
        0.005,
        "random-walk std of the middle wheel x per sqrt(m) rolled, m/sqrt(m)",
        1e-6,
        1.0,
    )
    sigma_motion_min: float = _p(1e-4, "floor of the per-update motion std, m", 1e-6, 0.1)
    sigma_encoder_missing: float = _p(
        2e-3, "per-update motion std while the middle encoder is missing, m", 1e-6, 0.1
    )
    p_slip: float = _p(0.005, "probability that a wheel slips during one update", 0.0, 1.0)
    slip_edge: float = _p(5e-4, "sigmoid edge width of the slip uniform, m", 1e-6, 0.1)
    sigma_front: float = _p(4e-3, "std of the front wheel height in the sensor model, m", 1e-5, 1.0)
    sigma_back: float = _p(4e-3, "std of the back wheel height in the sensor model, m", 1e-5, 1.0)
    window_factor: float = _p(1.5, "belief window width / rover length", 0.05, 1000.0)
    resolution: float = _p(2e-3, "belief grid cell, m", 1e-4, 0.05)
    profile_resolution: float = _p(5e-3, "profile cell, m", 1e-4, 0.1)
    profile_margin: float = _p(0.1, "flat start profile behind the back wheel, m", 0.0, 10.0)
    extrap_base: float = _p(
        0.02, "length over which the extrapolation slope is taken, m", 1e-4, 1.0
    )
    max_extrap_slope: float = _p(2.0, "clip of the extrapolation slope, dz/dx", 0.0, 100.0)
    front_margin: float = _p(
        0.03,
        "the front term is skipped where the front wheel lands less than this behind the "
        "last profiled point (or ahead of it), m",
        0.0,
        10.0,
    )
    init_sigma: float = _p(3e-3, "std of the initial middle wheel x belief, m", 1e-5, 1.0)
    max_step: float = _p(0.05, "longest credible encoder distance in one update, m", 1e-4, 10.0)
    recenter_fraction: float = _p(
        0.05,
        "recentre the window when the mean is off-centre by this fraction",
        0.0,
        0.5,
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"estimator.{f.name} must be a finite number, got {v!r}")
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"estimator.{f.name} = {v!r} is outside [{lo}, {hi}]")


Point = tuple[float, float]


class SideEstimate(NamedTuple):
    """One side after an update. Points are (x, z) wheel centres, m."""

    x_mean: float
    x_std: float
    front: Point
    middle: Point
    back: Point
    encoder_ok: bool
    front_term: bool
    back_term: bool
    fallback: bool


@dataclass(frozen=True)
class Estimate:
    """Output of :meth:`SmacEstimator.update`; ``counters`` are cumulative per side
    (left, right): encoder_missing, front_skipped, back_skipped, fallbacks,
    profile_skipped, profile_rejected."""

    t: float
    sides: tuple[SideEstimate, SideEstimate]
    counters: dict[str, tuple[int, int]]

    @property
    def mw_x(self) -> np.ndarray:
        """(2,) estimated middle wheel x (left, right), m."""
        return np.array([s.x_mean for s in self.sides])

    @property
    def wheel_centres(self) -> np.ndarray:
        """(6, 2) estimated (x, z) in WHEELS order."""
        return np.array([p for s in self.sides for p in (s.front, s.middle, s.back)])


class _SideState:
    def __init__(self) -> None:
        self.angle: float | None = None
        self.pending = 0.0
        self.missing = 0
        self.last_d = 0.0
        self.angles = (0.0, 0.0, 0.0)
        self.mean = 0.0
        self.counts = dict.fromkeys(
            (
                "encoder_missing",
                "front_skipped",
                "back_skipped",
                "fallbacks",
                "profile_skipped",
            ),
            0,
        )


class SmacEstimator:
    """Per-side SMAC estimator. Attributes: ``beliefs`` (left, right) :class:`GridBelief`
    (``.grid``, ``.values``), ``profiles`` (left, right) :class:`TerrainProfile`."""

    def __init__(
        self,
        geom: RoverGeometry,
        params: EstimatorParams | None = None,
        x0_middle: float = 0.0,
        z0: float | None = None,
    ) -> None:
        self.geom = geom
        self.params = p = params or EstimatorParams()
        z0 = geom.wheel_radius if z0 is None else z0
        cells = max(3, round(p.window_factor * geom.length / p.resolution)) | 1
        fdx, _ = front_relative(geom, 0.0, 0.0)
        bdx, _ = back_relative(geom, 0.0, 0.0, 0.0, "left")
        origin = x0_middle + float(bdx) - p.profile_margin
        self.beliefs = tuple(
            GridBelief(x0_middle, p.init_sigma, cells, p.resolution) for _ in SIDES
        )
        self.profiles = tuple(
            TerrainProfile(
                origin,
                p.profile_resolution,
                z0,
                x0_middle + float(fdx),
                p.extrap_base,
                p.max_extrap_slope,
            )
            for _ in SIDES
        )
        self._state = tuple(_SideState() for _ in SIDES)
        for st in self._state:
            st.mean = float(x0_middle)
        self._t: float | None = None

    def update(self, meas: Measurement) -> Estimate:
        """Run motion update, sensor update and profiling for both sides."""
        dt = 0.0 if self._t is None else float(meas.t) - self._t
        sides = tuple(self._update_side(k, meas, dt) for k in range(2))
        self._t = float(meas.t)
        return Estimate(float(meas.t), sides, self.counters)

    @property
    def counters(self) -> dict[str, tuple[int, int]]:
        """Cumulative per-side (left, right) counts of skipped terms and fallbacks."""
        out = {key: tuple(s.counts[key] for s in self._state) for key in self._state[0].counts}
        out["profile_rejected"] = tuple(pr.rejected for pr in self.profiles)
        return out

    def profile_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(profile_x, profile_z), each (2, N) (left, right) on the common profile grid,
        z NaN where unknown."""
        n = max(pr.grid_size for pr in self.profiles)
        pr0 = self.profiles[0]
        x = pr0.origin + pr0.resolution * np.arange(n)
        return np.vstack([x, x]), np.vstack([pr.on_grid(n) for pr in self.profiles])

    def _update_side(self, k: int, meas: Measurement, dt: float) -> SideEstimate:
        p, g, st = self.params, self.geom, self._state[k]
        bel, prof = self.beliefs[k], self.profiles[k]
        side = SIDES[k]
        enc = float(meas.wheel_angle[3 * k + 1])
        encoder_ok = math.isfinite(enc)
        if self._t is not None:
            d = math.nan
            if st.angle is not None:
                d = g.wheel_radius * (enc - st.angle) - st.pending
            encoder_ok = abs(d) <= p.max_step * (1 + st.missing)
            if encoder_ok:
                st.angle, st.pending, st.missing, st.last_d = enc, 0.0, 0, d
                sigma = math.sqrt(p.sigma_motion_min**2 + p.sigma_motion**2 * abs(d))
            else:
                st.counts["encoder_missing"] += 1
                d = g.wheel_radius * float(meas.wheel_rate[3 * k + 1]) * dt
                if not abs(d) <= p.max_step:
                    d = st.last_d
                st.pending += d
                st.missing += 1
                sigma = p.sigma_encoder_missing
            slope = prof.slope(st.mean)
            bel.predict(d / math.sqrt(1.0 + slope * slope), sigma, p.p_slip, p.slip_edge)
        if st.angle is None and math.isfinite(enc):
            st.angle, st.pending, st.missing = enc, 0.0, 0

        beta, phi, theta = float(meas.pitch), float(meas.bogie[k]), float(meas.bogie[2])
        front_term = math.isfinite(beta) and math.isfinite(phi)
        back_term = front_term and math.isfinite(theta)
        front = back = None
        if front_term:
            front = tuple(map(float, front_relative(g, beta, phi)))
            st.angles = (beta, phi, theta if back_term else st.angles[2])
        else:
            st.counts["front_skipped"] += 1
        if back_term:
            back = tuple(map(float, back_relative(g, beta, phi, theta, side)))
        else:
            st.counts["back_skipped"] += 1
        fallback = False
        if front is not None:
            ll = log_likelihood(
                bel.grid,
                prof.query,
                front,
                back,
                p.sigma_front,
                p.sigma_back,
                prof.x_last - p.front_margin,
                bel.dx,
            )
            fallback = not bel.update(likelihood(ll))
            st.counts["fallbacks"] += fallback

        mean, std = bel.moments()
        if bel.recenter(mean, p.recenter_fraction * bel.width):
            mean, std = bel.moments()
        st.mean = mean
        zm = float(prof.query(mean))
        b, f, th = st.angles
        fdx, fdz = (float(v) for v in front_relative(g, b, f))
        bdx, bdz = (float(v) for v in back_relative(g, b, f, th, side))
        if front_term:
            prof.add(mean + fdx, zm + fdz)
        else:
            st.counts["profile_skipped"] += 1
        return SideEstimate(
            mean,
            std,
            (mean + fdx, zm + fdz),
            (mean, zm),
            (mean + bdx, zm + bdz),
            encoder_ok,
            front_term,
            back_term,
            fallback,
        )
