"""Grid Markov localization: fast code against brute-force references, mass conservation."""

import math

import numpy as np
import pytest

from smac.localization import (
    BeliefBatch,
    GridBelief,
    cell_log_likelihood,
    gaussian_cells,
    likelihood,
    log_likelihood,
    motion_kernel,
    motion_kernel5,
    predict,
    shift,
    slip_cells,
    update,
)
from smac.profile import TerrainProfile


def brute_predict(belief, kernel, n0):
    w = belief.size
    out = np.zeros(w)
    for i in range(w):
        for k in range(kernel.size):
            out[min(max(i + n0 + k, 0), w - 1)] += belief[i] * kernel[k]
    return out


@pytest.mark.parametrize("seed", range(6))
def test_predict_matches_double_loop(seed):
    rng = np.random.default_rng(seed)
    w = int(rng.integers(5, 40))
    b = rng.random(w)
    b /= b.sum()
    k = rng.random(int(rng.integers(1, 12)))
    n0 = int(rng.integers(-15, 15))
    out = predict(b, k, n0)
    assert np.allclose(out, brute_predict(b, k, n0))
    assert out.sum() == pytest.approx(b.sum() * k.sum())


def test_predict_shifts_the_right_way():
    b = np.zeros(11)
    b[5] = 1.0
    assert np.argmax(predict(b, np.array([1.0]), 3)) == 8


@pytest.mark.parametrize("d", [0.0, 3e-4, 6e-4, 2e-3, 1e-2, -4e-3])
@pytest.mark.parametrize("sigma", [5e-5, 3e-4, 2e-3, 7e-3])
def test_motion_kernel_moments(d, sigma):
    dx, edge, p = 2e-3, 5e-4, 0.1
    k, n0 = motion_kernel(d, sigma, p, dx, edge)
    v = (n0 + np.arange(k.size)) * dx
    assert k.sum() == pytest.approx(1.0)
    assert np.all(k >= 0)
    assert k @ v == pytest.approx(p * (-d / 2), abs=1e-9)  # deviation mean, normal part 0
    g = gaussian_cells(sigma, dx)
    gv = (np.arange(g.size) - g.size // 2) * dx
    assert g @ gv**2 == pytest.approx(sigma**2, rel=1e-3)
    s, ns = slip_cells(d, dx, edge)
    sv = (ns + np.arange(s.size)) * dx
    assert s @ sv == pytest.approx(-d / 2, abs=1e-9)


def test_shift_and_recenter_keep_mass():
    rng = np.random.default_rng(1)
    b = rng.random(30)
    b /= b.sum()
    for cells in (-40, -7, 0, 3, 29, 100):
        out = shift(b, cells)
        assert out.sum() == pytest.approx(1.0)
        ref = np.zeros(30)
        for i in range(30):
            ref[min(max(i - cells, 0), 29)] += b[i]
        assert np.allclose(out, ref)
    g = GridBelief(0.0, 0.01, 51, 0.002)
    mean0, _ = g.moments()
    g.values = shift(g.values, 10)  # belief now sits off-centre
    g.origin -= 10 * g.dx
    mean1, _ = g.moments()
    moved = g.recenter(mean1, 0.0)
    assert moved != 0
    assert g.values.sum() == pytest.approx(1.0)
    assert g.moments()[0] == pytest.approx(mean1, abs=1e-3)
    assert abs(g.moments()[0] - (g.origin + 25 * g.dx)) <= g.dx


def test_grid_belief_predict_moves_by_d_without_diffusion():
    g = GridBelief(0.0, 0.003, 201, 0.002)
    _, s0 = g.moments()
    for _ in range(1000):
        g.predict(6e-4, 1e-5, 0.0, 5e-4)
    mean, std = g.moments()
    assert mean == pytest.approx(0.6, abs=1e-9)
    assert std == pytest.approx(math.hypot(s0, math.sqrt(1000) * 1e-5), rel=1e-3)


def brute_log_likelihood(x, prof, front, back, sf, sb, until, cell):
    out = np.zeros(x.size)
    for i, xi in enumerate(x):
        total = 0.0
        for w, sig, is_front in ((front, sf, True), (back, sb, False)):
            if w is None:
                continue
            if is_front and xi + 0.5 * cell + w[0] > until:
                continue

            def gap(xc, w=w):
                return (
                    float(prof.query(np.array([xc + w[0]]))[0] - prof.query(np.array([xc]))[0])
                    - w[1]
                )

            if cell > 0:
                lo, hi = gap(xi - 0.5 * cell), gap(xi + 0.5 * cell)
                e = 0.0 if lo * hi <= 0 else min(abs(lo), abs(hi))
            else:
                e = gap(xi)
            total -= 0.5 * (e / sig) ** 2
        out[i] = total
    return out


def random_profile(rng):
    prof = TerrainProfile(-1.0, 5e-3, 0.065, 0.3)
    x, z = 0.3, 0.065
    for _ in range(300):
        x += rng.uniform(0, 3e-3)
        z += rng.normal(0, 2e-3) + (0.02 if rng.random() < 0.01 else 0.0)
        prof.add(x, z)
    return prof


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("cell", [0.0, 2e-3])
def test_log_likelihood_matches_per_candidate_loop(seed, cell):
    rng = np.random.default_rng(seed)
    prof = random_profile(rng)
    x = 0.1 + 2e-3 * np.arange(120)
    front = (float(rng.uniform(0.2, 0.24)), float(rng.normal(0, 0.02)))
    back = (float(rng.uniform(-0.26, -0.2)), float(rng.normal(0, 0.02)))
    until = prof.x_last - 0.03
    for f, b in ((front, back), (front, None), (None, back)):
        fast = log_likelihood(x, prof.query, f, b, 4e-3, 5e-3, until, cell)
        ref = brute_log_likelihood(x, prof, f, b, 4e-3, 5e-3, until, cell)
        assert np.allclose(fast, ref)


def test_update_normalizes_and_falls_back():
    rng = np.random.default_rng(2)
    b = rng.random(50)
    b /= b.sum()
    post, ok = update(b, likelihood(rng.normal(0, 50, 50)))
    assert ok and post.sum() == pytest.approx(1.0) and np.all(np.isfinite(post))
    # the likelihood's peak where the prior is zero: underflow, fall back to the prior
    b2 = np.zeros(50)
    b2[:5] = 0.2
    lik = likelihood(np.r_[np.full(5, -1e6), np.zeros(45)])
    post, ok = update(b2, lik)
    assert not ok and post is b2
    post, ok = update(b, likelihood(np.full(50, np.nan)))
    assert not ok and np.allclose(post, b)


def test_belief_stays_normalized_under_adversarial_inputs():
    rng = np.random.default_rng(3)
    prof = random_profile(rng)
    g = GridBelief(0.2, 0.003, 181, 0.002)
    for _ in range(300):
        d = float(rng.choice([0.0, 6e-4, -0.02, 0.05, rng.normal(0, 0.01)]))
        g.predict(d, float(rng.uniform(1e-5, 0.02)), float(rng.uniform(0, 1)), 5e-4)
        f = (float(rng.uniform(-1, 1)), float(rng.normal(0, 10.0)))
        b = None if rng.random() < 0.3 else (float(rng.uniform(-1, 1)), float(rng.normal(0, 1e3)))
        ll = log_likelihood(g.grid, prof.query, f, b, 1e-5, 1e-5, prof.x_last, g.dx)
        g.update(likelihood(ll))
        mean, std = g.moments()
        g.recenter(mean, 0.01)
        assert np.all(np.isfinite(g.values)) and np.all(g.values >= 0)
        assert g.values.sum() == pytest.approx(1.0)
        assert math.isfinite(mean) and math.isfinite(std)


@pytest.mark.parametrize("d", [0.0, 3e-4, 6e-4, -6e-4, 2e-3, 1e-2])
@pytest.mark.parametrize("sigma", [5e-5, 1.5e-4, 2e-3])
@pytest.mark.parametrize("p", [0.0, 0.005, 0.5])
def test_motion_kernel5_equals_motion_kernel(d, sigma, p):
    k5 = motion_kernel5(d, sigma, p, 2e-3, 5e-4)
    k, n0 = motion_kernel(d, sigma, p, 2e-3, 5e-4)
    if k5 is None:
        assert not (k.size == 5 and n0 == -2 and sigma < 1.4e-3 and p > 0)
    else:
        assert n0 == -2 and k.tolist() == k5


@pytest.mark.parametrize("seed", range(3))
def test_cell_log_likelihood_matches_log_likelihood(seed):
    rng = np.random.default_rng(seed)
    profs = [random_profile(rng), random_profile(rng)]
    x = 0.1 + 2e-3 * np.arange(120)
    edges = np.append(x - 1e-3, x[-1] + 1e-3)
    rows, wz, coef, cut, refs = [], [], [], [], []
    for k, prof in enumerate(profs):
        f = (float(rng.uniform(0.2, 0.24)), float(rng.normal(0, 0.02)))
        b = None if k else (float(rng.uniform(-0.26, -0.2)), float(rng.normal(0, 0.02)))
        until = prof.x_last - 0.03
        bdx = b[0] if b else 0.0
        rows.append(prof.query(np.stack([edges, edges + f[0], edges + bdx])))
        wz.append((f[1], b[1] if b else 0.0))
        coef.append((-0.5 / 4e-3**2, -0.5 / 5e-3**2 if b else 0.0))
        cut.append(int(np.searchsorted(edges[1:] + f[0], until, "right")))
        refs.append(log_likelihood(x, prof.query, f, b, 4e-3, 5e-3, until, 2e-3))
    out = np.empty((2, 1, x.size))
    ll = cell_log_likelihood(
        [row.ravel() for row in rows],
        np.array(wz)[:, :, None],
        np.array(coef)[:, None, :],
        cut,
        out,
    )[:, 0]
    assert np.allclose(ll, np.array(refs), rtol=1e-9, atol=1e-9)


def test_belief_batch_follows_grid_belief():
    rng = np.random.default_rng(4)
    prof = random_profile(rng)
    ref = [GridBelief(0.2, 0.003, 181, 0.002) for _ in range(2)]
    bat = BeliefBatch(0.2, 0.003, 181, 0.002, 2)
    for _ in range(200):
        ds = [float(rng.choice([6e-4, 0.0, 0.01])) for _ in range(2)]
        sig = [float(rng.choice([1.5e-4, 3e-3])) for _ in range(2)]
        for g, d, s in zip(ref, ds, sig, strict=True):
            g.predict(d, s, 0.005, 5e-4)
        bat.predict(ds, sig, 0.005, 5e-4)
        f = (0.22, float(rng.normal(0, 0.01)))
        liks = [likelihood(log_likelihood(g.grid, prof.query, f, None, 4e-3, 4e-3)) for g in ref]
        oks = [g.update(lk) for g, lk in zip(ref, liks, strict=True)]
        assert bat.update(np.array(liks), [0, 1]) == oks
        for k, g in enumerate(ref):
            mean, std = g.moments()
            assert bat.rows[k].moments() == pytest.approx((mean, std), rel=1e-9, abs=1e-12)
            g.recenter(mean, 0.01)
            bat.recenter(k, mean, 0.01)
            assert bat.rows[k].origin == pytest.approx(g.origin, abs=1e-12)
            assert np.allclose(bat.rows[k].values, g.values, rtol=1e-9, atol=1e-15)
            assert np.allclose(bat.rows[k].grid, g.grid)


def test_interpolating_the_extended_profile_matches_query():
    rng = np.random.default_rng(5)
    prof = random_profile(rng)
    x = np.linspace(prof.origin - 0.5, prof.x_last + 2.0, 4001)
    assert np.allclose(np.interp(x, *prof.extended), prof.query(x), rtol=0, atol=1e-12)
    xs = float(rng.uniform(prof.x_last - 0.1, prof.x_last + 0.1))
    h = 0.5 * prof.resolution
    za, zb = prof.query(np.array([xs - h, xs + h]))
    assert prof.slope(xs) == pytest.approx((zb - za) / (2 * h), abs=1e-9)
