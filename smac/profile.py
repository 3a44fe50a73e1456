"""Terrain profile of one side: the wheel-centre path z(x) built from front wheel points.

Storage is a polyline of vertices about ``resolution`` apart *along the path* (not in x),
so that the vertical segment of a sharp step stays vertical instead of being smeared
over an x cell. A new point within ``resolution`` of the last vertex is averaged into it
(running mean of x and z, x kept non-decreasing): consecutive front wheel points at
50 Hz and 0.03 m/s fall ~8 per vertex, which filters noise; a farther point starts a
new vertex. A jump of at least ``resolution`` between two consecutive points (the front
wheel hitting a sharp step) also keeps the last point before it as a vertex, so the
corner is not cut. A point more than half a resolution *behind* the last vertex (the estimate
moved back) refines the height of the vertex nearest to it by a running mean
(a count of the points per vertex is kept; 0 = the flat start assumption, replaced by
the first measurement). The initial flat part has one vertex per ``resolution`` in x.
Vertices live in a preallocated array that doubles when full: the track length is
unbounded and a query costs a binary search (O(log N)). :meth:`on_grid` resamples the
profile on the regular x grid ``origin + i*resolution`` for logging.

Query: linear interpolation between vertices, constant behind the first vertex (the flat
start assumption), and ahead of the last vertex a linear extrapolation with the slope of
the secant over the last ``extrap_base`` metres, clipped to +-``max_extrap_slope``.
"""

from __future__ import annotations

import math

import numpy as np

try:  # the compiled kernel of np.interp, without its argument checks (hot path)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover
    _interp = np.interp

#: x distance of the extrapolation sentinel vertex past the last vertex, m
SENTINEL = 1000.0


class TerrainProfile:
    """Wheel-centre path of one side, growing forward from a flat start."""

    def __init__(
        self,
        origin: float,
        resolution: float,
        z0: float,
        x_end: float,
        extrap_base: float = 0.02,
        max_extrap_slope: float = 2.0,
        capacity: int = 1024,
    ) -> None:
        """Flat at ``z0`` from ``origin`` to ``x_end`` (m); vertex spacing ``resolution`` m."""
        if not resolution > 0 or not x_end >= origin:
            raise ValueError("need resolution > 0 and x_end >= origin")
        self.origin = float(origin)
        self.resolution = float(resolution)
        self.extrap_base = float(extrap_base)
        self.max_extrap_slope = float(max_extrap_slope)
        n = math.floor((x_end - origin) / resolution + 0.5) + 1
        cap = max(capacity, 2 * n)
        self._x = np.full(cap, np.nan)
        self._z = np.full(cap, np.nan)
        self._count = np.zeros(cap, dtype=np.int64)
        self._x[:n] = self.origin + self.resolution * np.arange(n)
        self._z[:n] = z0
        self._n = n
        self._slope = 0.0
        self._raw = (self._x[n - 1].item(), z0)
        self.rejected = 0
        self._pair = np.empty(2)
        self._views_n = -1
        self._update_slope()

    @property
    def grid_size(self) -> int:
        """Number of regular grid cells from the origin to the last known vertex."""
        return int((self.x_last - self.origin) / self.resolution + 1e-9) + 1

    @property
    def vertices(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, z) vertices of the known profile (views, do not modify), m."""
        return self._x[: self._n], self._z[: self._n]

    @property
    def x_last(self) -> float:
        """x of the last known vertex, m."""
        return self._last[0]

    def add(self, x: float, z: float) -> bool:
        """Add one measured wheel-centre point; returns False (and counts it in
        ``rejected``) if it is not finite or lies behind the origin."""
        if not (math.isfinite(x) and math.isfinite(z)) or x < self.origin:
            self.rejected += 1
            return False
        n, res = self._n, self.resolution
        xl, zl = self._last
        if x < xl - 0.5 * res:
            i = int(np.searchsorted(self._x[:n], x))
            i = i - 1 if i > 0 and x - self._x[i - 1] < self._x[i] - x else i
            c = self._count[i]
            self._z[i] = z if c == 0 else self._z[i] + (z - self._z[i]) / (c + 1)
            self._count[i] = c + 1
        elif math.hypot(x - xl, z - zl) < res:
            xs, counts = self._x, self._count
            c = counts.item(n - 1)
            prev = xs.item(n - 2) if n >= 2 else None
            if c == 0:
                xp = prev if prev is not None else xs.item(0)
                xn, zn = max(x, xp), z
            else:
                xp = prev if prev is not None else xs.item(n - 2)
                xn, zn = max(xl + (x - xl) / (c + 1), xp), zl + (z - zl) / (c + 1)
            xs[n - 1], self._z[n - 1] = xn, zn
            counts[n - 1] = c + 1
            self._raw = (x, z)
            self._update_slope(float(xn), zn)
            return True
        else:
            rx, rz = self._raw
            if self._count[n - 1] > 1 and math.hypot(x - rx, z - rz) >= res:
                self._append(rx, rz)
            self._append(x, z)
        self._raw = (x, z)
        self._update_slope()
        return True

    def _append(self, x: float, z: float) -> None:
        n = self._n
        self._reserve(n + 2)
        self._x[n], self._z[n], self._count[n] = max(x, self._x[n - 1]), z, 1
        self._n = n + 1

    def query(self, x):
        """Profile height at ``x`` (scalar or array), m."""
        n = self._n
        xs, zs = self._x[:n], self._z[:n]
        if isinstance(x, np.ndarray) and x.dtype == np.float64:
            z = _interp(x, xs, zs)
            if self._slope != 0.0:
                z += self._slope * np.maximum(x - xs[-1], 0.0)
            return z
        z = np.interp(x, xs, zs)
        return z + self._slope * np.maximum(np.subtract(x, xs[-1]), 0.0)

    @property
    def extended(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, z) vertices plus one sentinel vertex ``SENTINEL`` m past the last one on
        the extrapolation line (views, do not modify): plain linear interpolation on them
        equals :meth:`query` up to rounding for x < x_last + SENTINEL."""
        return self._xe, self._ze

    def slope(self, x: float) -> float:
        """dz/dx at ``x`` by a central secant over one cell, extrapolation slope ahead."""
        h = 0.5 * self.resolution
        pair = self._pair
        pair[0], pair[1] = x - h, x + h
        za, zb = _interp(pair, self._xe, self._ze).tolist()
        return (zb - za) / (2.0 * h)

    def on_grid(self, n: int | None = None) -> np.ndarray:
        """Heights at the first ``n`` regular grid points ``origin + i*resolution``
        (default: up to the last known vertex), NaN beyond the last known vertex."""
        n = self.grid_size if n is None else n
        xg = self.origin + self.resolution * np.arange(n)
        xs, zs = self.vertices
        z = np.interp(xg, xs, zs)
        z[xg > xs[-1] + 1e-12] = np.nan
        return z

    def _update_slope(self, xl: float | None = None, zl: float = 0.0) -> None:
        # (xl, zl): the last vertex, if the caller knows it
        n, x, z = self._n, self._x, self._z
        if self._views_n != n:  # n or the arrays changed
            self._xe, self._ze, self._views_n = x[: n + 1], z[: n + 1], n
        if xl is None:
            xl, zl = x.item(n - 1), z.item(n - 1)
        self._last = (xl, zl)
        base = self.extrap_base
        xb = xl - base
        if xb < x.item(0):
            slope = 0.0
        else:  # (xb < xl: the sentinel does not matter here)
            s = (zl - _interp(xb, self._xe, self._ze).item()) / base
            m = self.max_extrap_slope
            slope = min(max(s, -m), m)
        self._slope = slope
        x[n], z[n] = xl + SENTINEL, zl + slope * SENTINEL

    def _reserve(self, n: int) -> None:
        cap = self._x.size
        if n <= cap:
            return
        while cap < n:
            cap *= 2
        for name in ("_x", "_z", "_count"):
            old = getattr(self, name)
            new = np.full(cap, np.nan) if old.dtype.kind == "f" else np.zeros(cap, old.dtype)
            new[: old.size] = old
            setattr(self, name, new)
        self._views_n = -1
