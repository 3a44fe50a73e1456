"""Terrain profile of one side: the wheel-centre path z(x) built from front wheel points.

The x axis is cut into cells of width ``resolution`` centred on ``origin + i*resolution``.
Each cell holds one vertex, the running average (centroid) of every point measured in it:
consecutive front wheel points at 50 Hz and 0.03 m/s fall ~8 per 5 mm cell, so averaging
filters sensor noise, and because the vertex keeps the measured x (not the cell centre) a
straight slope is stored without discretisation error and a near-vertical rise keeps its
x. Cells skipped by a jump of the front wheel are filled by linear interpolation and
marked unmeasured (a later measurement replaces them). The initial flat cells are
unmeasured too. Storage is a preallocated array that doubles when full, so the length of
the track is unbounded and a query costs a binary search (O(log N)).

Query: linear interpolation between vertices, constant behind the first vertex (the flat
start assumption), and ahead of the last vertex a linear extrapolation with the slope of
the secant over the last ``extrap_base`` metres, clipped to +-``max_extrap_slope``.
"""

from __future__ import annotations

import math

import numpy as np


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
        """Flat at ``z0`` from ``origin`` to ``x_end`` (m); cells of ``resolution`` m."""
        if not resolution > 0 or not x_end >= origin:
            raise ValueError("need resolution > 0 and x_end >= origin")
        self.origin = float(origin)
        self.resolution = float(resolution)
        self.extrap_base = float(extrap_base)
        self.max_extrap_slope = float(max_extrap_slope)
        n = int(math.floor((x_end - origin) / resolution + 0.5)) + 1
        cap = max(capacity, 2 * n)
        self._x = np.full(cap, np.nan)
        self._z = np.full(cap, np.nan)
        self._count = np.zeros(cap, dtype=np.int64)
        self._x[:n] = self.origin + self.resolution * np.arange(n)
        self._z[:n] = z0
        self._n = n
        self._slope = 0.0
        self.rejected = 0

    @property
    def size(self) -> int:
        """Number of cells in use (from the origin to the last known one)."""
        return self._n

    @property
    def vertices(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, z) vertices of the known profile (views, do not modify), m."""
        return self._x[: self._n], self._z[: self._n]

    @property
    def measured(self) -> np.ndarray:
        """Per cell, how many points were averaged into it (0: assumed or interpolated)."""
        return self._count[: self._n]

    @property
    def x_last(self) -> float:
        """x of the last known vertex, m."""
        return float(self._x[self._n - 1])

    def add(self, x: float, z: float) -> bool:
        """Add one measured wheel-centre point; returns False (and counts it in
        ``rejected``) if it is not finite or lies behind the origin."""
        if not (math.isfinite(x) and math.isfinite(z)):
            self.rejected += 1
            return False
        i = int(math.floor((x - self.origin) / self.resolution + 0.5))
        if i < 0:
            self.rejected += 1
            return False
        n = self._n
        if i >= n:
            self._reserve(i + 1)
            if i > n:
                xl, zl = self._x[n - 1], self._z[n - 1]
                xs = self.origin + self.resolution * np.arange(n, i)
                self._x[n:i] = xs
                self._z[n:i] = zl + (z - zl) * (xs - xl) / (x - xl)
                self._count[n:i] = 0
            self._count[i] = 0
            self._n = i + 1
        c = self._count[i]
        if c == 0:
            self._x[i], self._z[i] = x, z
        else:
            self._x[i] += (x - self._x[i]) / (c + 1)
            self._z[i] += (z - self._z[i]) / (c + 1)
        self._count[i] = c + 1
        if i >= self._n - 1 - int(self.extrap_base / self.resolution) - 1:
            self._update_slope()
        return True

    def query(self, x):
        """Profile height at ``x`` (scalar or array), m."""
        xs, zs = self._x[: self._n], self._z[: self._n]
        z = np.interp(x, xs, zs)
        return z + self._slope * np.maximum(np.subtract(x, xs[-1]), 0.0)

    def slope(self, x: float) -> float:
        """dz/dx at ``x`` by a central secant over one cell, extrapolation slope ahead."""
        h = 0.5 * self.resolution
        za, zb = self.query(np.array([x - h, x + h]))
        return float((zb - za) / (2.0 * h))

    def on_grid(self, n: int | None = None) -> np.ndarray:
        """Heights at the first ``n`` cell centres (default: all in use), NaN beyond the
        last known vertex."""
        n = self._n if n is None else n
        xg = self.origin + self.resolution * np.arange(n)
        xs, zs = self.vertices
        z = np.interp(xg, xs, zs)
        z[xg > xs[-1] + 1e-12] = np.nan
        return z

    def _update_slope(self) -> None:
        xs, zs = self.vertices
        xl, zl = xs[-1], zs[-1]
        xb = xl - self.extrap_base
        if xb < xs[0]:
            self._slope = 0.0
            return
        s = (zl - float(np.interp(xb, xs, zs))) / self.extrap_base
        self._slope = min(max(s, -self.max_extrap_slope), self.max_extrap_slope)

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
