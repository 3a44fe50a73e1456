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
from smac.kinematics import back_relative, front_relative, side_sign
from smac.localization import BeliefBatch, cell_log_likelihood
from smac.measurement import SIDES, Measurement
from smac.profile import SENTINEL, TerrainProfile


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


_COUNT_KEYS = ("encoder_missing", "front_skipped", "back_skipped", "fallbacks", "profile_skipped")
_MISSING, _FRONT_SKIPPED, _BACK_SKIPPED, _FALLBACKS, _PROFILE_SKIPPED = range(5)


class _SideState:
    def __init__(self) -> None:
        self.angle: float | None = None
        self.pending = 0.0
        self.missing = 0
        self.last_d = 0.0
        self.angles = (0.0, 0.0, 0.0)
        self.mean = 0.0
        self.counts = [0] * len(_COUNT_KEYS)


class SmacEstimator:
    """Per-side SMAC estimator. Attributes: ``beliefs`` (left, right) views with the
    :class:`GridBelief` read interface (``.grid``, ``.values``) of one batched
    :class:`BeliefBatch` (both sides are updated by the same numpy calls),
    ``profiles`` (left, right) :class:`TerrainProfile`."""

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
        self._batch = BeliefBatch(x0_middle, p.init_sigma, cells, p.resolution, len(SIDES))
        self.beliefs = self._batch.rows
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
        # constants of smac.kinematics.front_relative / back_relative (same arithmetic)
        px, pz = geom.pivot
        self._kin = (
            geom.alpha0,
            geom.l_front,
            px,
            pz,
            geom.middle[0] - px,
            geom.middle[1] - pz,
            geom.rear_pivot[0],
            geom.rear_pivot[1],
            geom.back_dy,
            geom.back_dz,
        )
        self._signs = tuple(side_sign(s) for s in SIDES)
        self._wz = np.zeros((len(SIDES), 2))
        self._coef = np.zeros((len(SIDES), 2))
        self._cf = -0.5 / p.sigma_front**2
        self._cb = -0.5 / p.sigma_back**2
        self._recenter_tol = p.recenter_fraction * self.beliefs[0].width

    def _front(self, beta: float, phi: float) -> tuple[float, float]:
        a0, lf = self._kin[0], self._kin[1]
        a = beta + phi + a0
        return lf * math.cos(a), lf * math.sin(a)

    def _back(self, beta: float, phi: float, theta: float, s: float) -> tuple[float, float]:
        _, _, px, pz, mx0, mz0, bx, rz, bdy, bdz = self._kin
        c, si = math.cos(phi), math.sin(phi)
        mx = px + c * mx0 - si * mz0
        mz = pz + si * mx0 + c * mz0
        bz = rz + s * bdy * math.sin(theta) + bdz * math.cos(theta)
        ux, uz = bx - mx, bz - mz
        cb, sb = math.cos(beta), math.sin(beta)
        return cb * ux - sb * uz, sb * ux + cb * uz

    def update(self, meas: Measurement) -> Estimate:
        """Run motion update, sensor update and profiling for both sides."""
        p, bat, profs, states = self.params, self._batch, self.profiles, self._state
        t = float(meas.t)
        first = self._t is None
        dt = 0.0 if first else t - self._t
        angles = meas.wheel_angle
        r = self.geom.wheel_radius
        encs = (float(angles[1]), float(angles[4]))
        ok_enc = [math.isfinite(e) for e in encs]
        if not first:  # 1. motion update (both sides in one call)
            ds, sigmas = [], []
            for k, st in enumerate(states):
                enc = encs[k]
                d = math.nan
                if st.angle is not None:
                    d = r * (enc - st.angle) - st.pending
                good = abs(d) <= p.max_step * (1 + st.missing)
                ok_enc[k] = good
                if good:
                    st.angle, st.pending, st.missing, st.last_d = enc, 0.0, 0, d
                    sigma = math.sqrt(p.sigma_motion_min**2 + p.sigma_motion**2 * abs(d))
                else:
                    st.counts[_MISSING] += 1
                    d = r * float(meas.wheel_rate[3 * k + 1]) * dt
                    if not abs(d) <= p.max_step:
                        d = st.last_d
                    st.pending += d
                    st.missing += 1
                    sigma = p.sigma_encoder_missing
                slope = profs[k].slope(st.mean)
                ds.append(d / math.sqrt(1.0 + slope * slope))
                sigmas.append(sigma)
            bat.predict(ds, sigmas, p.p_slip, p.slip_edge)
        for k, st in enumerate(states):
            if st.angle is None and math.isfinite(encs[k]):
                st.angle, st.pending, st.missing = encs[k], 0.0, 0

        beta, theta = float(meas.pitch), float(meas.bogie[2])
        bog = meas.bogie
        terms = []
        for k, st in enumerate(states):  # 2. sensor geometry per side
            phi = float(bog[k])
            front_term = math.isfinite(beta) and math.isfinite(phi)
            back_term = front_term and math.isfinite(theta)
            front = back = None
            if front_term:
                front = self._front(beta, phi)
                st.angles = (beta, phi, theta if back_term else st.angles[2])
            else:
                st.counts[_FRONT_SKIPPED] += 1
            if back_term:
                back = self._back(beta, phi, theta, self._signs[k])
            else:
                st.counts[_BACK_SKIPPED] += 1
            terms.append((front_term, back_term, front, back))
        active = [k for k in range(len(states)) if terms[k][0]]
        fallbacks = [False] * len(states)
        self._moments = None
        if active:  # 3. sensor update (both sides in one pass)
            self._sensor_update(terms, active, fallbacks)

        moments = self._moments or bat.moments()
        self._moments = None
        sides = []
        tol, half = self._recenter_tol, bat._half * bat.dx
        for k, st in enumerate(states):  # 4. recentring and 5. profiling
            prof = profs[k]
            front_term, back_term, front, back = terms[k]
            mean, std = moments[k]
            if abs(mean - (bat.origins[k] + half)) > tol and bat.recenter(k, mean, tol):
                mean, std = bat.moments()[k]
            st.mean = mean
            if mean < prof.x_last + 0.5 * SENTINEL:
                zm = prof.query_fast(mean).item()
            else:
                zm = float(prof.query(mean))
            b, f, th = st.angles
            fdx, fdz = front if front_term else self._front(b, f)
            bdx, bdz = back if back_term else self._back(b, f, th, self._signs[k])
            if front_term:
                prof.add(mean + fdx, zm + fdz)
            else:
                st.counts[_PROFILE_SKIPPED] += 1
            sides.append(
                SideEstimate(
                    mean,
                    std,
                    (mean + fdx, zm + fdz),
                    (mean, zm),
                    (mean + bdx, zm + bdz),
                    ok_enc[k],
                    front_term,
                    back_term,
                    fallbacks[k],
                )
            )
        self._t = t
        return Estimate(t, tuple(sides), self.counters)

    def _sensor_update(self, terms, active, fallbacks) -> None:
        p, bat, profs, states = self.params, self._batch, self.profiles, self._state
        offsets = []
        wz, coef = self._wz, self._coef
        fronts_until = []
        for k, (front_term, back_term, front, back) in enumerate(terms):
            f = front if front_term else (0.0, 0.0)
            b = back if back_term else (0.0, 0.0)
            offsets.append((f[0], b[0]))
            wz[k, 0], wz[k, 1] = f[1], b[1]
            coef[k, 0] = self._cf if front_term else 0.0
            coef[k, 1] = self._cb if back_term else 0.0
            fronts_until.append(profs[k].x_last - p.front_margin)
        q = bat.query_points(offsets)
        top_x = bat.edges.item(-1) + max(0.0, *(max(o) for o in offsets))
        z = [
            prof.query_fast(qk.ravel()).reshape(qk.shape)
            if o + top_x < prof.x_last + 0.5 * SENTINEL
            else prof.query(qk)
            for prof, qk, o in zip(profs, q, bat.origins, strict=True)
        ]
        cut = [int(q[k, 1, 1:].searchsorted(u, "right")) for k, u in enumerate(fronts_until)]
        ll = cell_log_likelihood(z, wz, coef, cut, bat._ll)
        oks, self._moments = bat.sensor_update(ll, active)
        for k, good in zip(active, oks, strict=True):
            fallbacks[k] = not good
            states[k].counts[_FALLBACKS] += not good

    @property
    def counters(self) -> dict[str, tuple[int, int]]:
        """Cumulative per-side (left, right) counts of skipped terms and fallbacks."""
        a, b = self._state
        out = dict(zip(_COUNT_KEYS, zip(a.counts, b.counts, strict=True), strict=True))
        out["profile_rejected"] = (self.profiles[0].rejected, self.profiles[1].rejected)
        return out

    def profile_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(profile_x, profile_z), each (2, N) (left, right) on the common profile grid,
        z NaN where unknown."""
        n = max(pr.grid_size for pr in self.profiles)
        pr0 = self.profiles[0]
        x = pr0.origin + pr0.resolution * np.arange(n)
        return np.vstack([x, x]), np.vstack([pr.on_grid(n) for pr in self.profiles])
