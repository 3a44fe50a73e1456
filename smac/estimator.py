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
from functools import partial
from typing import NamedTuple

import numpy as np

from smac.geometry import RoverGeometry
from smac.kinematics import back_relative, front_relative
from smac.localization import BeliefBatch, cell_log_likelihood
from smac.measurement import SIDES, Measurement
from smac.profile import SENTINEL, TerrainProfile, _interp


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


class Estimate:
    """Output of :meth:`SmacEstimator.update`; ``counters`` are cumulative per side
    (left, right): encoder_missing, front_skipped, back_skipped, fallbacks,
    profile_skipped, profile_rejected. Immutable; ``counters`` may be given as the dict
    or (internally) as a snapshot tuple from which the dict is built on first access."""

    __slots__ = ("t", "sides", "_counters")

    def __init__(self, t: float, sides: tuple[SideEstimate, SideEstimate], counters) -> None:
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "sides", sides)
        object.__setattr__(self, "_counters", counters)

    def __setattr__(self, name, value):
        raise AttributeError("Estimate is immutable")

    @property
    def counters(self) -> dict[str, tuple[int, int]]:
        """Cumulative per-side (left, right) counts at the time of this estimate."""
        c = self._counters
        if isinstance(c, tuple):  # (left counts, right counts, left rejected, right rejected)
            a, b, ra, rb = c
            c = dict(zip(_COUNT_KEYS, zip(a, b, strict=True), strict=True))
            c["profile_rejected"] = (ra, rb)
            object.__setattr__(self, "_counters", c)
        return c

    def __eq__(self, other) -> bool:
        if not isinstance(other, Estimate):
            return NotImplemented
        return (self.t, self.sides, self.counters) == (other.t, other.sides, other.counters)

    __hash__ = None

    def __repr__(self) -> str:
        return f"Estimate(t={self.t!r}, sides={self.sides!r}, counters={self.counters!r})"

    @property
    def mw_x(self) -> np.ndarray:
        """(2,) estimated middle wheel x (left, right), m."""
        return np.array([s.x_mean for s in self.sides])

    @property
    def wheel_centres(self) -> np.ndarray:
        """(6, 2) estimated (x, z) in WHEELS order."""
        return np.array([p for s in self.sides for p in (s.front, s.middle, s.back)])


_new_side = partial(tuple.__new__, SideEstimate)  # SideEstimate(*v) without the Python __new__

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
    """Per-side SMAC estimator. Attributes: ``beliefs`` (left, right) read-only views
    (``.grid``, ``.values``) of one :class:`BeliefBatch` (both sides are updated by the
    same numpy calls),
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
        self._wz = np.zeros((len(SIDES), 2, 1))
        self._coef = np.zeros((len(SIDES), 1, 2))
        self._cf = -0.5 / p.sigma_front**2
        self._cb = -0.5 / p.sigma_back**2
        self._recenter_tol = p.recenter_fraction * self.beliefs[0].width
        # hot-path constants and scratch (same arithmetic as the plain expressions)
        self._hot = (
            geom.wheel_radius,
            p.max_step,
            p.sigma_motion_min**2,
            p.sigma_motion**2,
            p.sigma_encoder_missing,
            p.p_slip,
            p.slip_edge,
            p.front_margin,
        )
        self._ds, self._sigmas, self._terms = [0.0, 0.0], [0.0, 0.0], [None, None]
        self._bnd = np.empty(2)
        self._coef_terms = [None, None]  # (front_term, back_term) that _coef holds
        bat = self._batch
        self._e0, self._e1 = bat.edges.item(0), bat.edges.item(-1)
        self._qflat = tuple(bat._q[k].reshape(-1) for k in range(len(SIDES)))  # views
        self._qfront = tuple(bat._q[k, 1, 1:] for k in range(len(SIDES)))
        assert all(np.shares_memory(v, bat._q) for v in self._qflat)

    def update(self, meas: Measurement) -> Estimate:
        """Run motion update, sensor update and profiling for both sides."""
        bat, profs, states = self._batch, self.profiles, self._state
        (r, max_step, smin2, sm2, smiss, p_slip, edge, fmargin) = self._hot
        isfinite, sqrt = math.isfinite, math.sqrt
        t = float(meas.t)
        prev_t = self._t
        angles = meas.wheel_angle
        encs = (float(angles[1]), float(angles[4]))
        ok_enc = [isfinite(encs[0]), isfinite(encs[1])]
        if prev_t is not None:  # 1. motion update (both sides in one call)
            dt = t - prev_t
            ds, sigmas = self._ds, self._sigmas
            for k in (0, 1):
                st, enc = states[k], encs[k]
                d = math.nan if st.angle is None else r * (enc - st.angle) - st.pending
                if abs(d) <= max_step * (1 + st.missing):
                    st.angle, st.pending, st.missing, st.last_d = enc, 0.0, 0, d
                    sigmas[k] = sqrt(smin2 + sm2 * abs(d))
                else:
                    ok_enc[k] = False
                    st.counts[_MISSING] += 1
                    d = r * float(meas.wheel_rate[3 * k + 1]) * dt
                    if not abs(d) <= max_step:
                        d = st.last_d
                    st.pending += d
                    st.missing += 1
                    sigmas[k] = smiss
                slope = profs[k].slope(st.mean)
                ds[k] = d / sqrt(1.0 + slope * slope)
            bat.predict(ds, sigmas, p_slip, edge)
        for k in (0, 1):
            st = states[k]
            if st.angle is None and isfinite(encs[k]):
                st.angle, st.pending, st.missing = encs[k], 0.0, 0

        # 2. sensor geometry per side
        geom = self.geom
        beta, bog = float(meas.pitch), meas.bogie
        theta = float(bog[2])
        beta_ok, theta_ok = isfinite(beta), isfinite(theta)
        terms = self._terms
        for k in (0, 1):
            st = states[k]
            phi = float(bog[k])
            front_term = beta_ok and isfinite(phi)
            back_term = front_term and theta_ok
            front = back = None
            if front_term:
                front = front_relative(geom, beta, phi)
                st.angles = (beta, phi, theta if back_term else st.angles[2])
                if back_term:
                    back = back_relative(geom, beta, phi, theta, SIDES[k])
                else:
                    st.counts[_BACK_SKIPPED] += 1
            else:
                st.counts[_FRONT_SKIPPED] += 1
                st.counts[_BACK_SKIPPED] += 1
            terms[k] = (front_term, back_term, front, back)
        fallbacks = [False, False]
        moments = None
        if terms[0][0] or terms[1][0]:  # 3. sensor update (both sides in one pass)
            moments = self._sensor_update(terms, fallbacks, fmargin)
        if moments is None:
            moments = bat.moments()

        sides = []
        tol, half, origins = self._recenter_tol, bat._half * bat.dx, bat.origins
        for k in (0, 1):  # 4. recentring and 5. profiling
            st, prof = states[k], profs[k]
            front_term, back_term, front, back = terms[k]
            mean, std = moments[k]
            if abs(mean - (origins[k] + half)) > tol and bat.recenter(k, mean, tol):
                mean, std = bat.moments()[k]
            st.mean = mean
            x_last = prof._last[0]  # (prof.x_last)
            if mean < x_last + 0.5 * SENTINEL:
                xe, ze = prof._xe, prof._ze
                zm = _interp(mean, xe, ze).item()
            else:
                zm = float(prof.query(mean))
            b, f, th = st.angles
            fdx, fdz = front if front_term else front_relative(geom, b, f)
            bdx, bdz = back if back_term else back_relative(geom, b, f, th, SIDES[k])
            if front_term:
                prof.add(mean + fdx, zm + fdz)
            else:
                st.counts[_PROFILE_SKIPPED] += 1
            sides.append(
                _new_side(
                    (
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
            )
        self._t = t
        s0, s1 = states
        snap = (tuple(s0.counts), tuple(s1.counts), profs[0].rejected, profs[1].rejected)
        return Estimate(t, tuple(sides), snap)

    def _sensor_update(self, terms, fallbacks, fmargin):
        """Sensor update of both sides (a side without a front term keeps its prior);
        returns the per-side (mean, std)."""
        bat, profs = self._batch, self.profiles
        wz, coef, qo, bnd = self._wz, self._coef, bat._qoff, self._bnd
        origins, e0, e1 = bat.origins, self._e0, self._e1
        zs, cut, active, spans = [], [], [], []
        for k in (0, 1):
            front_term, back_term, front, back = terms[k]
            fx, fz = front if front_term else (0.0, 0.0)
            bx, bz = back if back_term else (0.0, 0.0)
            if front_term:
                active.append(k)
            wz[k, 0, 0], wz[k, 1, 0] = fz, bz
            if self._coef_terms[k] != (front_term, back_term):  # coef only when it changes
                coef[k, 0, 0] = self._cf if front_term else 0.0
                coef[k, 0, 1] = self._cb if back_term else 0.0
                self._coef_terms[k] = (front_term, back_term)
            o = origins[k]
            span = (o, o + fx, o + bx)
            qo[k, 0, 0], qo[k, 1, 0], qo[k, 2, 0] = span
            spans.append(span)
        q = np.add(bat.edges, qo, out=bat._q)
        for k in (0, 1):
            prof = profs[k]
            span = spans[k]
            lo, hi = min(span) + e0, max(span) + e1
            xe, ze = prof._xe, prof._ze
            x_last = prof._last[0]  # (prof.x_last)
            if hi < x_last + 0.5 * SENTINEL:
                # only the vertices that cover the query span (the cost does not grow
                # with the track length); np.interp on them gives the same numbers
                bnd[0], bnd[1] = lo - 1e-9, hi + 1e-9
                i0, i1 = xe.searchsorted(bnd, "right").tolist()
                i0 = i0 - 1 if i0 > 0 else 0
                zs.append(_interp(self._qflat[k], xe[i0 : i1 + 1], ze[i0 : i1 + 1]))
            else:
                zs.append(prof.query(q[k]).ravel())
            cut.append(int(self._qfront[k].searchsorted(x_last - fmargin, "right")))
        ll = cell_log_likelihood(zs, wz, coef, cut, bat._ll)
        oks, moments = bat.sensor_update(ll[:, 0], active)
        states = self._state
        for k, good in zip(active, oks, strict=True):
            fallbacks[k] = not good
            states[k].counts[_FALLBACKS] += not good
        return moments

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
