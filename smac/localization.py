"""1-D grid Markov localization of a middle wheel's x (paper eqs 5-8).

The belief is a vector of probability masses on the cells ``origin + i*dx`` of a window
that follows the wheel. Small pure functions state the maths (:func:`motion_kernel`,
:func:`predict`, :func:`log_likelihood`, :func:`update`) and :class:`GridBelief` is the
plain one-side filter built from them: they are the readable reference that the tests
check against brute force. :class:`BeliefBatch` runs both sides of the estimator in one
(2, W) array with the same arithmetic, checked against :class:`GridBelief`.

Motion is split in two so the grid adds no numerical diffusion: the window origin moves by
the nominal displacement ``d`` exactly (sub-cell), and the belief is convolved with the
kernel of the *deviation* from ``d`` on whole cells (:func:`motion_kernel`). Mass that a
convolution or a recentring pushes past an edge of the window is folded onto that edge
cell, so no probability is ever lost.
"""

from __future__ import annotations

import math

import numpy as np

try:  # the compiled kernel of np.correlate(a, v, "valid"), without the Python wrapper
    from numpy._core.multiarray import correlate as _correlate
except ImportError:  # pragma: no cover

    def _correlate(a, v, mode):
        return np.correlate(a, v, "valid")


def gaussian_cells(sigma: float, dx: float) -> np.ndarray:
    """Zero-mean discrete normal on cells of width ``dx``, odd length, sum 1, whose
    variance equals ``sigma**2``: sampled pdf for sigma >= 0.7 dx (variance exact to
    ~1e-4), else the 3-tap kernel [a, 1-2a, a] with a = sigma^2 / (2 dx^2)."""
    if sigma >= 0.7 * dx:
        m = math.ceil(4.0 * sigma / dx)
        u = np.arange(-m, m + 1) * (dx / sigma)
        w = np.exp(-0.5 * u * u)
        return w / w.sum()
    a = 0.5 * (sigma / dx) ** 2
    return np.array([a, 1.0 - 2.0 * a, a])


def slip_cells(d: float, dx: float, edge: float) -> tuple[np.ndarray, int]:
    """Deviation kernel of the slip hypothesis: the wheel moved anywhere between 0 and
    ``d`` (deviation from ``d`` in [-d, 0]), a uniform with sigmoid edges of width
    ``edge`` (pdf (sig((v-lo)/edge) - sig((v-hi)/edge)) / d, eq 7). Returns (kernel, n0):
    ``kernel[k]`` is the mass of a deviation of ``(n0 + k)*dx``; the kernel sums to 1.

    If the distribution is narrower than the cells (the usual case: d ~ 0.6 mm per update
    on 2 mm cells) it is the 3-point kernel with its exact mean -d/2 and variance
    d^2/12 + (pi*edge)^2/3; otherwise the exact cell masses (CDF differences).
    """
    mu = -0.5 * d
    var = d * d / 12.0 + (math.pi * edge) ** 2 / 3.0
    n = round(mu / dx)
    u = mu / dx - n
    s2 = var / (dx * dx)
    if s2 + u * u <= 1.0:
        a = 0.5 * (s2 + u * u)
        return np.array([a - 0.5 * u, 1.0 - 2.0 * a, a + 0.5 * u]), n - 1
    lo, hi = min(-d, 0.0), max(-d, 0.0)
    n0 = math.floor((lo - 8.0 * edge) / dx)
    n1 = math.ceil((hi + 8.0 * edge) / dx)
    ve = (np.arange(n0, n1 + 2) - 0.5) * dx
    cdf = np.logaddexp(0.0, (ve - lo) / edge) - np.logaddexp(0.0, (ve - hi) / edge)
    k = np.diff(cdf)
    return k / k.sum(), n0


def motion_kernel(
    d: float, sigma: float, p_slip: float, dx: float, edge: float
) -> tuple[np.ndarray, int]:
    """Discretised motion model (eqs 6-7) of the deviation from the nominal x
    displacement ``d`` (m): (1 - p_slip) N(0, sigma) + p_slip * smoothed uniform on
    [-d, 0] (the wheel rolled less than measured, down to not at all).

    ``d`` is the encoder distance projected on x (d_x = d cos(atan(slope))). Returns
    (kernel, n0), kernel summing to 1, ``kernel[k]`` the mass of deviation (n0+k)*dx; the
    caller moves the grid origin by ``d`` (see :class:`GridBelief`).
    """
    g = gaussian_cells(sigma, dx)
    mg = g.size // 2
    if p_slip <= 0.0:
        return g, -mg
    s, ns = slip_cells(d, dx, edge)
    if g.size == 3 and s.size == 3 and -2 <= ns <= 0:  # the usual case, in plain floats
        k = [0.0] * 5
        for j in range(3):
            k[j + 1] += (1.0 - p_slip) * float(g[j])
            k[j + ns + 2] += p_slip * float(s[j])
        return np.array(k), -2
    n0 = min(-mg, ns)
    n1 = max(mg, ns + s.size - 1)
    k = np.zeros(n1 - n0 + 1)
    k[-mg - n0 : mg - n0 + 1] += (1.0 - p_slip) * g
    k[ns - n0 : ns - n0 + s.size] += p_slip * s
    return k, n0


def motion_kernel5(
    d: float, sigma: float, p_slip: float, dx: float, edge: float
) -> list[float] | None:
    """The usual case of :func:`motion_kernel` in plain floats: its 5-tap kernel (n0 =
    -2) as a list, identical to it, or None if the kernel is not of that form."""
    if not (sigma < 0.7 * dx and p_slip > 0.0):
        return None
    a = 0.5 * (sigma / dx) ** 2
    mu = -0.5 * d
    var = d * d / 12.0 + (math.pi * edge) ** 2 / 3.0
    n = round(mu / dx)
    u = mu / dx - n
    s2 = var / (dx * dx)
    ns = n - 1
    if not (s2 + u * u <= 1.0 and -2 <= ns <= 0):
        return None
    b = 0.5 * (s2 + u * u)
    k = [0.0] * 5
    q = 1.0 - p_slip
    k[1] += q * a
    k[2] += q * (1.0 - 2.0 * a)
    k[3] += q * a
    k[ns + 2] += p_slip * (b - 0.5 * u)
    k[ns + 3] += p_slip * (1.0 - 2.0 * b)
    k[ns + 4] += p_slip * (b + 0.5 * u)
    return k


def predict(belief: np.ndarray, kernel: np.ndarray, n0: int) -> np.ndarray:
    """Motion update: ``out[i] = sum_k belief[i - n0 - k] * kernel[k]`` (mass moves by
    ``n0 + k`` cells with probability ``kernel[k]``); mass pushed past an edge is folded
    onto the edge cell, so ``out.sum() == belief.sum() * kernel.sum()``."""
    w = belief.size
    full = np.convolve(belief, kernel)
    a, b = -n0, w - n0
    if a >= 0 and b <= full.size:
        out = full[a:b].copy()
        out[0] += full[:a].sum()
        out[-1] += full[b:].sum()
        return out
    cells = np.clip(np.arange(full.size) + n0, 0, w - 1)
    return np.bincount(cells, full, w)


def shift(belief: np.ndarray, cells: int) -> np.ndarray:
    """Belief expressed on a window moved forward by ``cells`` whole cells:
    ``out[i] = belief[i + cells]``; cells that fall off are folded onto the edge."""
    if cells == 0:
        return belief.copy()
    w = belief.size
    idx = np.clip(np.arange(w) - cells, 0, w - 1)
    return np.bincount(idx, belief, w)


def _cell_gap(gap: np.ndarray) -> np.ndarray:
    """Smallest |gap| within each cell from its values at the n+1 cell edges, assuming
    the gap linear between edges (0 where it changes sign)."""
    lo, hi = gap[:-1], gap[1:]
    return np.where(lo * hi <= 0.0, 0.0, np.minimum(np.abs(lo), np.abs(hi)))


def log_likelihood(
    x: np.ndarray,
    profile,
    front: tuple[float, float] | None,
    back: tuple[float, float] | None,
    sigma_front: float,
    sigma_back: float,
    front_until: float = math.inf,
    cell: float = 0.0,
) -> np.ndarray:
    """Log of eq 8 (up to a constant) for candidate middle wheel positions ``x``.

    The middle wheel is put on the profile, z = profile(x); ``front`` and ``back`` are the
    measured (dx, dz) offsets of the front and back wheel centres from it (from beta, phi,
    theta), or None to skip a term. Each term is a normal of the gap between the profile
    at the predicted wheel x and the predicted wheel z; ``profile`` is a vectorized
    callable. With ``cell > 0``, ``x`` are centres of cells of that width and each term
    uses the smallest gap within the cell (gap evaluated at the cell edges, linear in
    between): a sharp step in the profile, narrower than a cell, is not missed between
    two samples. The front term is skipped (log term 0) for candidates whose front wheel
    lands beyond ``front_until``: there the profile is unknown, or so fresh that it was
    drawn from the current estimate itself, and scoring against it (even extrapolated)
    would only confirm the estimate and, on a climb, ratchet it forward.
    """
    x = np.asarray(x, dtype=float)
    xe = np.append(x - 0.5 * cell, x[-1] + 0.5 * cell) if cell > 0.0 else x
    terms = [(w, sig) for w, sig in ((front, sigma_front), (back, sigma_back)) if w is not None]
    m = xe.size
    z = profile(np.concatenate([xe] + [xe + w[0] for w, _ in terms]))
    zm = z[:m]
    ll = np.zeros(x.shape)
    for j, (w, sig) in enumerate(terms, 1):
        gap = z[j * m : (j + 1) * m] - zm - w[1]
        e = (_cell_gap(gap) if cell > 0.0 else gap) / sig
        if w is front:
            ll -= np.where(x + 0.5 * cell + w[0] <= front_until, 0.5 * e * e, 0.0)
        else:
            ll -= 0.5 * e * e
    return ll


def likelihood(log_lik: np.ndarray) -> np.ndarray:
    """exp(log_lik - max), non-finite entries -> 0; all zero if nothing is finite."""
    ll = np.where(np.isfinite(log_lik), log_lik, -np.inf)
    top = ll.max()
    if not np.isfinite(top):
        return np.zeros_like(ll)
    return np.exp(ll - top)


def update(belief: np.ndarray, lik: np.ndarray) -> tuple[np.ndarray, bool]:
    """Sensor update: belief * likelihood, normalized. Returns (posterior, True), or
    (belief, False) if the product underflows or is not finite (fallback to the prior)."""
    post = belief * lik
    s = post.sum()
    if not (s > 1e-300 and math.isfinite(s)):
        return belief, False
    return post / s, True


class GridBelief:
    """Belief over one middle wheel's x on a moving window of ``cells`` cells of ``dx`` m,
    initialised as a normal N(x0, sigma0)."""

    def __init__(self, x0: float, sigma0: float, cells: int, dx: float) -> None:
        if cells < 3 or not dx > 0:
            raise ValueError("need at least 3 cells and dx > 0")
        self.dx = float(dx)
        self.origin = float(x0) - 0.5 * (cells - 1) * self.dx
        self._arange = np.arange(cells, dtype=float)
        u = (self.origin + self.dx * self._arange - x0) / max(sigma0, 1e-9)
        p = np.exp(-0.5 * u * u)
        if not p.sum() > 0:
            p = np.zeros(cells)
            p[cells // 2] = 1.0
        self.values = p / p.sum()

    @property
    def grid(self) -> np.ndarray:
        """Cell centres x, m."""
        return self.origin + self.dx * self._arange

    @property
    def width(self) -> float:
        """Window width, m."""
        return self.values.size * self.dx

    def moments(self) -> tuple[float, float]:
        """(mean, std) of x, m."""
        p = self.values
        mi = float(p @ self._arange)
        var = float(p @ (self._arange - mi) ** 2)
        return self.origin + self.dx * mi, self.dx * math.sqrt(max(var, 0.0))

    def predict(self, d: float, sigma: float, p_slip: float, edge: float) -> None:
        """Motion update by a nominal x displacement ``d`` (m)."""
        k, n0 = motion_kernel(d, sigma, p_slip, self.dx, edge)
        self.origin += d
        self.values = predict(self.values, k, n0)

    def update(self, lik: np.ndarray) -> bool:
        """Sensor update; False if it fell back to the prior."""
        self.values, ok = update(self.values, lik)
        return ok

    def recenter(self, mean: float, tolerance: float) -> int:
        """Move the window by whole cells so that it is centred on ``mean`` when the mean
        is more than ``tolerance`` m off-centre; returns the shift in cells."""
        centre = self.origin + 0.5 * (self.values.size - 1) * self.dx
        if abs(mean - centre) <= tolerance:
            return 0
        cells = round((mean - centre) / self.dx)
        self.values = shift(self.values, cells)
        self.origin += cells * self.dx
        return cells


class _LLWork:
    """Scratch arrays of :func:`cell_log_likelihood` (never returned), flat so that every
    op is on contiguous memory; the views are made once. The squares and the products
    of neighbours come from one multiply: rows (g, g) times rows (g, g shifted by one)
    of the flat gap g (padded with one zero)."""

    def __init__(self, r: int, m: int) -> None:
        n = 2 * r * m
        buf = np.zeros(n + 1)
        self.flat = buf[:n]
        self.gap = self.flat.reshape(r, 2, m)
        self.gap_rows = tuple(self.gap)
        st = np.lib.stride_tricks.as_strided
        step = buf.strides[0]
        self.pair_a = st(buf, (2, n), (0, step), writeable=False)
        self.pair_b = st(buf, (2, n), (step, step), writeable=False)
        self.prod = np.empty((2, n))  # (squares, lo*hi)
        self.sq_lo, self.sq_hi = self.prod[0, :-1], self.prod[0, 1:]
        self.lohi = self.prod[1, :-1]  # (junk across row ends)
        self.cells = self.prod[1].reshape(r, 2, m)[:, :, : m - 1]
        self.e2 = np.empty(n - 1)
        self.zeros = np.zeros(n - 1)


_LL_WORK: dict[tuple[int, int], _LLWork] = {}


def cell_log_likelihood(zs, wz: np.ndarray, coef: np.ndarray, front_cells, out):
    """Batched cell-edge form of :func:`log_likelihood` for R rows (sides) at once.

    ``zs``: R flat (3*(n+1),) arrays, the profile heights at the n+1 cell edges of the
    middle wheel, then at the same edges shifted by the front and by the back wheel
    offset; ``wz`` (R, 2, 1): the measured dz of the front and back wheel centres;
    ``coef`` (R, 1, 2): ``-0.5 / sigma**2`` of the front and back term (0 skips a term);
    ``front_cells`` (R,): the front term counts only in the first that many cells;
    ``out`` (R, 1, n) receives the log-likelihood and is returned.

    The smallest squared gap within a cell is min(lo^2, hi^2) if lo and hi have the same
    sign, else 0; since min(lo^2, hi^2) <= lo*hi in the first case it is
    ``minimum(min(lo^2, hi^2), maximum(lo*hi, 0))``.
    """
    r, m = len(zs), out.shape[2] + 1
    w = _LL_WORK.get((r, m))
    if w is None:
        w = _LL_WORK[(r, m)] = _LLWork(r, m)
    gap = w.gap_rows
    for k in range(r):
        zk = zs[k].reshape(3, m)
        np.subtract(zk[1:], zk[:1], out=gap[k])
    np.subtract(w.gap, wz, out=w.gap)
    np.multiply(w.pair_a, w.pair_b, out=w.prod)  # squares, and lo*hi
    np.maximum(w.lohi, w.zeros, out=w.lohi)
    np.minimum(w.sq_lo, w.sq_hi, out=w.e2)
    np.minimum(w.e2, w.lohi, out=w.lohi)
    cells = w.cells
    for k in range(r):
        c = front_cells[k]
        if c < m - 1:
            cells[k, 0, max(c, 0) :] = 0.0
    return np.matmul(coef, cells, out=out)


class BeliefRow:
    """Row ``k`` of a :class:`BeliefBatch`, with the :class:`GridBelief` read interface
    (``grid``, ``values``, ``dx``, ``origin``, ``width``, ``moments``)."""

    def __init__(self, batch: BeliefBatch, k: int) -> None:
        self._batch, self._k = batch, k
        self.dx = batch.dx

    @property
    def origin(self) -> float:
        return self._batch.origins[self._k]

    @property
    def values(self) -> np.ndarray:
        """Probability masses (view of the batch row), sum 1."""
        return self._batch.values[self._k]

    @property
    def grid(self) -> np.ndarray:
        """Cell centres x, m."""
        return self.origin + self.dx * self._batch.arange

    @property
    def width(self) -> float:
        return self._batch.cells * self.dx

    def moments(self) -> tuple[float, float]:
        """(mean, std) of x, m."""
        return self._batch.moments()[self._k]


class BeliefBatch:
    """R :class:`GridBelief` windows of the same size and cell, held as one (R, cells)
    array so that the motion and sensor updates of all rows are single numpy calls.
    Same maths as :class:`GridBelief`; ``rows[k]`` is a light read-only view of row k."""

    def __init__(self, x0: float, sigma0: float, cells: int, dx: float, rows: int = 2) -> None:
        g = GridBelief(x0, sigma0, cells, dx)
        self.dx, self.cells, self.n_rows = g.dx, cells, rows
        self.origins = [g.origin] * rows
        self.arange = g._arange
        # three zero-padded buffers: the current belief, the motion update output and
        # the sensor update output rotate among them (no copies)
        self._bufs = [np.zeros((rows, cells + 4)) for _ in range(3)]
        self._vals = [b[:, 2 : cells + 2] for b in self._bufs]
        # per buffer: (full padded rows, value rows), for the correlation in predict
        self._rows = [(tuple(b), tuple(b[:, 2 : cells + 2])) for b in self._bufs]
        self._cur = 0
        # after a fast sensor update the current rows hold the unnormalized posterior
        # and _pending its per-row sums: predict folds 1/sum into its kernel, and
        # reading ``values`` divides (as the sensor update would have)
        self._pending: list[float] | None = None
        self._prev = 1  # any buffer other than the current one
        self._vals[0][:] = g.values
        u = self.arange - 0.5 * (cells - 1)
        self._u = np.ascontiguousarray(np.stack([np.ones(cells), u, u * u], axis=1))
        self._m = np.empty((rows, 3))
        self._half = 0.5 * (cells - 1)
        self._kconst = None  # constants of the inline motion_kernel5 in predict
        self.edges = dx * (np.arange(cells + 1) - 0.5)  # cell edges relative to origin
        self._q = np.empty((rows, 3, cells + 1))
        self._qoff = np.zeros((rows, 3, 1))
        self._tmp = np.empty((rows, cells))
        self._ll = np.empty((rows, 1, cells))
        self.rows = tuple(BeliefRow(self, k) for k in range(rows))

    @property
    def values(self) -> np.ndarray:
        """(R, cells) probability masses (a view; rows sum to 1)."""
        vals = self._vals[self._cur]
        if self._pending is not None:  # the division the last sensor update deferred
            np.divide(vals, np.array(self._pending)[:, None], out=vals)
            self._pending = None
        return vals

    def moments(self) -> list[tuple[float, float]]:
        """Per row (mean, std) of x, m."""
        return self._moments(np.matmul(self.values, self._u, out=self._m).tolist())

    def _moments(self, sums) -> list[tuple[float, float]]:
        # per row (sum p, sum p*u, sum p*u^2), u = cell index - centre
        out = []
        for k, (m0, m1, m2) in enumerate(sums):
            m1 /= m0
            var = max(m2 / m0 - m1 * m1, 0.0)
            out.append((self.origins[k] + self.dx * (self._half + m1), self.dx * math.sqrt(var)))
        return out

    def sensor_update(self, log_lik: np.ndarray, rows) -> tuple[list[bool], list]:
        """:meth:`update` with ``likelihood(log_lik)`` (``log_lik`` (R, cells), <= 0 or
        NaN) of the given rows, then :meth:`moments`. Returns (per listed row False if
        it fell back to the prior, per row (mean, std)).

        ``exp(log_lik)`` is used without subtracting the row maximum (the normalization
        cancels it) when the posterior mass stays above 1e-100, so no cell that matters
        can underflow; otherwise the row is redone exactly as :func:`likelihood` and
        :func:`update` do."""
        vals = self.values
        spare = 3 - self._cur - self._prev  # the buffer that is neither current nor prev
        post = np.exp(log_lik, out=self._vals[spare])
        np.multiply(post, vals, out=post)
        sums = np.matmul(post, self._u, out=self._m).tolist()
        fast = [sums[r][0] > 1e-100 and math.isfinite(sums[r][0]) for r in rows]
        if len(rows) == self.n_rows and all(fast):
            # the posterior becomes the belief; its division by the sums is deferred
            self._prev, self._cur = self._cur, spare
            self._pending = [m[0] for m in sums]
            return fast, self._moments(sums)
        ok = []
        for r, f in zip(rows, fast, strict=True):
            if f:
                np.divide(post[r], sums[r][0], out=vals[r])
                ok.append(True)
            else:
                new, good = update(vals[r], likelihood(log_lik[r]))
                vals[r] = new
                ok.append(good)
        return ok, self.moments()

    def predict(self, ds, sigmas, p_slip: float, edge: float) -> None:
        """Motion update of every row by its nominal x displacement ``ds[k]`` (m)."""
        dx, w = self.dx, self.cells
        pending, self._pending = self._pending, None
        old, new = self._cur, 3 - self._cur - self._prev
        src, dst = self._bufs[old], self._bufs[new]
        srows, drows = self._rows[old][0], self._rows[new][1]
        consts = self._kconst
        if consts is None or consts[0] != (p_slip, edge):
            consts = self._kconst = (
                (p_slip, edge),
                0.7 * dx,
                (math.pi * edge) ** 2 / 3.0,
                dx * dx,
                1.0 - p_slip,
            )
        _, sig_max, var_e, dx2, q = consts
        for r in range(self.n_rows):
            # motion_kernel5 inline (same arithmetic, same order)
            d, sigma = ds[r], sigmas[r]
            k = None
            if sigma < sig_max and p_slip > 0.0:
                a = 0.5 * (sigma / dx) ** 2
                mu = -0.5 * d
                var = d * d / 12.0 + var_e
                n = round(mu / dx)
                u = mu / dx - n
                s2 = var / dx2
                ns = n - 1
                if s2 + u * u <= 1.0 and -2 <= ns <= 0:
                    b = 0.5 * (s2 + u * u)
                    k = [0.0, q * a, q * (1.0 - 2.0 * a), q * a, 0.0]
                    k[ns + 2] += p_slip * (b - 0.5 * u)
                    k[ns + 3] += p_slip * (1.0 - 2.0 * b)
                    k[ns + 4] += p_slip * (b + 0.5 * u)
            if k is not None:  # the usual case: a 5-tap correlation
                k0, k1, k2, k3, k4 = k
                if pending is not None:  # the deferred normalization
                    s0 = pending[r]
                    k0, k1, k2, k3, k4 = k0 / s0, k1 / s0, k2 / s0, k3 / s0, k4 / s0
                srow = srows[r]
                b0, b1 = srow.item(2), srow.item(3)
                c0, c1 = srow.item(w), srow.item(w + 1)
                row = drows[r]
                row[:] = _correlate(srow, np.array((k4, k3, k2, k1, k0)), 0)
                row[0] = row.item(0) + (b0 * (k0 + k1) + b1 * k0)
                row[-1] = row.item(-1) + (c1 * (k3 + k4) + c0 * k4)
            else:
                km, n0 = motion_kernel(d, sigma, p_slip, dx, edge)
                v = src[r, 2 : w + 2]
                if pending is not None:
                    v = v / pending[r]
                dst[r, 2 : w + 2] = predict(v, km, n0)
            self.origins[r] += d
        self._prev, self._cur = old, new

    def update(self, lik: np.ndarray, rows) -> list[bool]:
        """Sensor update of the given rows with the (R, cells) likelihood (rows not
        listed are left alone); per listed row, False if it fell back to the prior."""
        vals = self.values
        post = np.multiply(vals, lik, out=self._tmp)
        sums = post.sum(axis=1, keepdims=True)
        s = sums.ravel().tolist()
        ok = [s[r] > 1e-300 and math.isfinite(s[r]) for r in rows]
        if len(ok) == self.n_rows and all(ok):
            np.divide(post, sums, out=vals)
        else:
            for r, good in zip(rows, ok, strict=True):
                if good:
                    np.divide(post[r], s[r], out=vals[r])
        return ok

    def recenter(self, k: int, mean: float, tolerance: float) -> int:
        """:meth:`GridBelief.recenter` of row ``k``."""
        centre = self.origins[k] + self._half * self.dx
        if abs(mean - centre) <= tolerance:
            return 0
        cells = round((mean - centre) / self.dx)
        vals = self.values
        vals[k] = shift(vals[k], cells)
        self.origins[k] += cells * self.dx
        return cells
