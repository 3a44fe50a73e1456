"""SmacEstimator on synthetic truth from an exact kinematic rover (no MuJoCo)."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from smac.estimator import EstimatorParams, SmacEstimator
from smac.geometry import RoverGeometry
from smac.kinematics import path_z, place_on_path
from smac.measurement import Measurement

GEOM = RoverGeometry(0.065, (0.12, -0.03), (0.24, -0.05), (0.0, -0.05), (-0.24, 0.0), 0.18, -0.05)
R = GEOM.wheel_radius
RATE, SPEED = 50.0, 0.03


def step_path(xs=0.55, h=0.08):
    a = np.linspace(np.pi, np.pi / 2, 65)
    return np.r_[-2.0, xs - R, xs + R * np.cos(a), 5.0], np.r_[R, R, h + R * np.sin(a), h + R]


def hill_path(x0=0.45, length=0.4, height=0.05):
    x = np.linspace(-2.0, 5.0, 7001)
    inside = (x > x0) & (x < x0 + length)
    return x, R + np.where(inside, 0.5 * height * (1 - np.cos(2 * np.pi * (x - x0) / length)), 0.0)


def pwl_path():
    x = np.array([-2.0, 0.4, 0.6, 0.8, 1.0, 5.0])
    return x, R + np.array([0.0, 0.0, 0.06, 0.06, 0.02, 0.02])


def drive(path, distance=0.9, slip=None, params=None):
    """Roll the exact rover (middle wheel at SPEED along its path), feed noise-free
    measurements; ``slip=(t0, t1)`` makes all encoders over-read by 30 % in between.
    Returns (middle x error (T, 2), profile RMSE, estimator)."""
    px, pz = path
    s_cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(px), np.diff(pz)))]
    s0 = float(np.interp(0.0, px, s_cum))
    est = SmacEstimator(GEOM, params)
    angle, prev, beta, errs, fronts = np.zeros(6), None, 0.0, [], []
    for i in range(int(distance / SPEED * RATE) + 1):
        t = i / RATE
        xm = float(np.interp(s0 + SPEED * t, s_cum, px))
        pl = place_on_path(GEOM, path, xm, beta_hint=beta)
        beta = pl.beta
        cur = np.array([pl.front, pl.middle, pl.back])
        if prev is not None:
            gain = 1.3 if slip is not None and slip[0] <= t < slip[1] else 1.0
            angle += np.tile(np.hypot(*(cur - prev).T), 2) * gain / R
        prev = cur
        meas = Measurement(t, pl.beta, np.array([pl.phi, pl.phi, 0.0]), angle.copy(), np.zeros(6))
        errs.append(est.update(meas).mw_x - xm)
        fronts.append(pl.front[0])
    xq = np.arange(fronts[0], fronts[-1], 1e-3)
    rmse = max(
        float(np.sqrt(np.mean((pr.query(xq) - path_z(path, xq)) ** 2))) for pr in est.profiles
    )
    return np.array(errs), rmse, est


@pytest.mark.parametrize(
    "path", [step_path(), hill_path(), pwl_path()], ids=["step", "hill", "pwl"]
)
def test_synthetic_truth_profile_and_localization(path):
    errs, rmse, est = drive(path)
    assert rmse <= 2e-3
    assert np.abs(errs).max() <= 5e-3
    assert all(v == (0, 0) for v in est.counters.values())


def test_recovers_from_slip_at_the_step():
    # the front wheel reaches the step at t ~ 8.2 s; the middle wheel climbs at t ~ 16.2 s
    errs, _, _ = drive(step_path(), slip=(8.2, 9.2))
    t = np.arange(len(errs)) / RATE
    assert np.abs(errs[(t > 9.2) & (t < 16.0)]).max() > 5e-3  # the slip did mislead it
    assert np.abs(errs[t > 16.5]).max() < 1e-2


def test_outputs_and_profile_arrays():
    est = SmacEstimator(GEOM)
    e = est.update(Measurement(0.0, 0.0, np.zeros(3), np.zeros(6), np.zeros(6)))
    assert e.mw_x == pytest.approx([0.0, 0.0], abs=1e-9)
    wc = e.wheel_centres
    assert wc.shape == (6, 2)
    assert wc[0] == pytest.approx([0.24, R]) and wc[2] == pytest.approx([-0.24, R])
    px, pz = est.profile_arrays()
    assert px.shape == pz.shape and px.shape[0] == 2
    assert np.array_equal(px[0], px[1]) and np.all(np.diff(px[0]) > 0)
    assert np.all(np.isfinite(pz[:, px[0] <= 0.24]))
    assert est.beliefs[0].grid.shape == est.beliefs[0].values.shape


def test_nan_readings_are_skipped_and_counted():
    est = SmacEstimator(GEOM)
    rng = np.random.default_rng(0)
    angle = 0.0
    for i in range(200):
        angle += SPEED / RATE / R
        enc = np.full(6, angle)
        bog = np.zeros(3)
        pitch = 0.0
        if i % 7 == 3:
            enc[[1, 4]] = np.nan
        if i % 11 == 5:
            pitch = np.nan
        if i % 13 == 6:
            bog[2] = np.nan
        if i % 17 == 8:
            enc[1] = 1e9  # glitch
        bog[0] = rng.choice([0.0, np.inf])
        e = est.update(Measurement(i / RATE, pitch, bog, enc, np.full(6, SPEED / R)))
        for s in e.sides:
            assert np.isfinite(s.x_mean) and np.isfinite(s.x_std)
        for b in est.beliefs:
            assert b.values.sum() == pytest.approx(1.0)
    c = est.counters
    assert c["encoder_missing"][0] > c["encoder_missing"][1] > 0
    assert c["front_skipped"][0] > c["front_skipped"][1] > 0
    assert c["back_skipped"][1] > 0 and c["profile_skipped"][0] > 0
    # the rate fallback keeps it on track: 200 updates at 0.6 mm
    assert e.mw_x == pytest.approx([200 * SPEED / RATE - SPEED / RATE] * 2, abs=5e-3)


@pytest.mark.parametrize(
    "change",
    [
        {"sigma_front": 0.0},
        {"sigma_back": float("inf")},
        {"sigma_motion": float("nan")},
        {"p_slip": 1.5},
        {"resolution": -1.0},
        {"window_factor": "wide"},
    ],
)
def test_params_reject_bad_values(change):
    with pytest.raises(ValueError):
        EstimatorParams(**change)


def test_params_metadata_for_the_scenario_loader():
    for f in dataclasses.fields(EstimatorParams):
        assert f.metadata["doc"]
        assert "min" in f.metadata or "max" in f.metadata
        lo, hi = f.metadata.get("min", -np.inf), f.metadata.get("max", np.inf)
        assert lo <= f.default <= hi


def test_import_isolation():
    code = (
        "import sys, smac, smac.estimator, smac.kinematics, smac.localization, smac.profile;"
        "bad = [m for m in ('mujoco', 'cv2') if m in sys.modules];"
        "sys.exit(1 if bad else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
