"""SmacEstimator on synthetic truth from an exact kinematic rover (no physics): odometry
from the absolute wheel rotation, robustness to missing, glitched and coarse readings,
independence from the control rate, and the parameters' limits."""

import dataclasses
import math
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from rover_sim.scene import arena
from rover_sim.scene.config import RoverConfig
from rover_sim.scene.geometry import read_geometry, rover_geometry
from smac.estimator import EstimatorParams, SmacEstimator, WheelOdometry
from smac.kinematics import absolute_wheel_angle, mount_pitch, path_z, place_on_path
from smac.localization import motion_kernel
from smac.measurement import POSITIONS, Measurement

GEOM = rover_geometry()
HINGE = dataclasses.replace(GEOM, mount_phi=1.0)  # motors on the side bogies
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


def rover_readings(path, distance=0.9, rate=RATE, slip=None, noise=0.0, seed=0, geom=GEOM):
    """Roll the exact rover (middle wheel at SPEED along its path) and yield (true middle
    x, measurement): pitch and bogie angles (with white noise of std ``noise`` rad), the
    encoders' joint angles, which are the wheels' absolute rotation plus the pitch of
    their mount (SPEC section 5), and the joint rates. ``slip=(t0, t1)`` makes every
    encoder over-read by 30 % in between."""
    rng = np.random.default_rng(seed)
    px, pz = path
    s_cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(px), np.diff(pz)))]
    s0 = float(np.interp(0.0, px, s_cum))
    rotation, prev, prev_joint, beta = np.zeros(6), None, None, 0.0
    for i in range(int(distance / SPEED * rate) + 1):
        t = i / rate
        xm, zm = (float(np.interp(s0 + SPEED * t, s_cum, p)) for p in path)
        pl = place_on_path(geom, path, xm, beta_hint=beta, z_middle=zm)  # (up a face too)
        beta = pl.beta
        cur = np.array([pl.front, pl.middle, pl.back])
        if prev is not None:
            gain = 1.3 if slip is not None and slip[0] <= t < slip[1] else 1.0
            rotation += np.tile(np.hypot(*(cur - prev).T), 2) * gain / R
        prev = cur
        joint = rotation + np.tile([mount_pitch(geom, pl.beta, pl.phi, p) for p in POSITIONS], 2)
        rates = np.zeros(6) if prev_joint is None else (joint - prev_joint) * rate
        prev_joint = joint
        pitch, bogie = pl.beta, np.array([pl.phi, pl.phi, 0.0])
        if noise:
            pitch, bogie = pitch + noise * rng.standard_normal(), bogie + noise * rng.normal(size=3)
        yield xm, Measurement(t, pitch, bogie, joint, rates)


def drive(path, params=None, faults=None, geom=GEOM, **kw):
    """Feed ``rover_readings`` to an estimator; ``faults(i, meas) -> meas`` may corrupt
    them. Returns (middle x error (T, 2), profile RMSE over the front wheel's path,
    estimator, per-update middle x estimates (T, 2))."""
    est = SmacEstimator(geom, params)
    errs, xs = [], []
    for i, (xm, meas) in enumerate(rover_readings(path, geom=geom, **kw)):
        if faults is not None:
            meas = faults(i, meas)
        xs.append(est.update(meas).mw_x)
        errs.append(xs[-1] - xm)
    xq = np.arange(geom.front[0] - geom.middle[0], est.profiles[0].x_last, 1e-3)
    rmse = max(
        float(np.sqrt(np.mean((pr.query(xq) - path_z(path, xq)) ** 2))) if xq.size else np.nan
        for pr in est.profiles
    )
    return np.array(errs), rmse, est, np.array(xs)


@pytest.mark.parametrize(
    "path", [step_path(), hill_path(), pwl_path()], ids=["step", "hill", "pwl"]
)
def test_synthetic_truth_profile_and_localization(path):
    errs, rmse, est, _ = drive(path)
    assert rmse <= 2e-3
    # (joint-angle odometry would be centimetres off at the step, see below). The worst
    # error, at the step: 7.2 mm with the parallelogram's geometry (bogie pivot at axle
    # height), under 6 mm with the plain hinges' (pivot 2 cm higher).
    assert np.abs(errs).max() <= 8e-3 and np.sqrt(np.mean(errs**2)) <= 2e-3
    assert all(v == (0, 0) for v in est.counters.values())
    assert not est.degraded


def test_odometry_counts_the_absolute_rotation_not_the_joint_angle():
    """A wheel that stays put while its bogie pitches nose-up turns on its joint by the
    pitch: the odometry must not count that as rolling; a wheel rolling at a fixed joint
    angle on a pitching bogie does roll."""
    odo = WheelOdometry(R, max_speed=0.5)
    total = 0.0
    for i in range(51):
        pitch = 0.2 * i / 50  # bogie pitch, rad, nose-up
        joint = pitch  # wheel fixed in the world: the mount turns around it
        angle = absolute_wheel_angle(HINGE, joint, 0.05, pitch - 0.05, "middle")
        d, source = odo.step(i / 50, angle, 0.0)
        assert source == "measured"
        total += d
    assert total == pytest.approx(0.0, abs=1e-15)
    assert absolute_wheel_angle(HINGE, 1.0, 0.1, 0.2, "back") == pytest.approx(0.9)
    assert absolute_wheel_angle(HINGE, 1.0, 0.1, 0.2, "front") == pytest.approx(0.7)


def test_joint_odometry_would_fail_on_the_step():
    """The synthetic test above is sharp: the joint angle over-reads the middle wheel's
    travel at the step by centimetres (the bogie pitch), which the estimator removes."""
    readings = list(rover_readings(step_path()))
    joint = np.array([m.wheel_angle[1] for _, m in readings])
    x_true = np.array([x for x, _ in readings])
    over_read = R * (joint - joint[0]) - (x_true - x_true[0])
    assert np.abs(over_read).max() > 0.015


def test_recovers_from_slip_at_the_step():
    # the front wheel reaches the step at t ~ 8.2 s; the middle wheel climbs at t ~ 16.2 s
    errs, *_ = drive(step_path(), slip=(8.2, 9.2))
    t = np.arange(len(errs)) / RATE
    assert np.abs(errs[(t > 9.2) & (t < 16.0)]).max() > 5e-3  # the slip did mislead it
    assert np.abs(errs[t > 16.5]).max() < 1e-2


def test_localization_does_not_depend_on_the_control_rate():
    """Unit-level check of the closed-loop target (hill_wood at 25 and 100 Hz within
    10 %): noisy angles and a slip, the same truth sampled at both rates."""
    rmse = {}
    for rate in (25.0, 100.0):
        errs, *_ = drive(hill_path(), rate=rate, noise=1e-3, slip=(9.0, 10.0), distance=1.1)
        rmse[rate] = float(np.sqrt(np.mean(errs**2)))
    assert rmse[25.0] > 1e-3  # the slip leaves an error to compare
    assert rmse[100.0] == pytest.approx(rmse[25.0], rel=0.1)


def test_one_gross_reading_barely_moves_the_belief():
    """One bogie reading off by enough to put the front wheel 5 cm off, while the middle
    wheel climbs the hill, leaves the belief within 2 mm of the run without it; without
    the outlier term (at its weakest setting) it would not. On the plain hinges' geometry:
    with the parallelogram's (pivot at axle height) even the pure normal moves it by
    only 1.4 mm, which would not show the outlier term at work."""
    rover = arena.load_rover(RoverConfig(suspension="hinge"))
    geom = read_geometry(mujoco.MjModel.from_xml_string(rover.to_xml_string(), rover.get_assets()))
    dphi = 0.05 / geom.l_front

    def glitch(i, meas):
        if i != 900:  # the middle wheel at x = 0.54 on the hill
            return meas
        return dataclasses.replace(meas, bogie=meas.bogie + np.array([dphi, dphi, 0.0]))

    weakest = EstimatorParams(p_outlier=1e-6, outlier_range=10.0)
    for params, bound in ((None, 2e-3), (weakest, math.inf)):
        clean = drive(hill_path(), distance=0.6, params=params, geom=geom)[3]
        hit = drive(hill_path(), distance=0.6, params=params, faults=glitch, geom=geom)[3]
        moved = np.abs(hit - clean).max()
        assert moved < bound
    assert moved > 2e-3  # (the pure normal)


def test_dropouts_leave_a_finite_flagged_estimate():
    rng = np.random.default_rng(7)

    def drop(i, meas):
        keep = rng.random(16) >= 0.99
        v = np.r_[meas.pitch, meas.bogie, meas.wheel_angle, meas.wheel_rate]
        v = np.where(keep | (i == 0), v, np.nan)
        return Measurement(meas.t, v[0], v[1:4], v[4:10], v[10:])

    errs, _, est, _ = drive(step_path(), faults=drop)
    assert np.all(np.isfinite(errs))
    assert np.abs(errs).max() < 0.1  # the distance travelled is 0.9 m
    assert est.degraded
    assert min(est.counters["encoder_missing"]) > 0.95 * len(errs)


def test_a_coarse_encoder_injects_no_phantom_motion():
    """One tick per turn (0.41 m of travel): between ticks the encoder says the wheel
    stands still, and each tick is a jump no wheel can make in one update. No jump is
    carried into the estimate, which is flagged."""
    tick = 2 * np.pi

    def coarse(i, meas):
        return dataclasses.replace(meas, wheel_angle=np.floor(meas.wheel_angle / tick) * tick)

    errs, _, est, xs = drive(step_path(), faults=coarse, distance=1.5)
    assert min(est.counters["encoder_rejected"]) >= 1
    assert np.abs(np.diff(xs, axis=0)).max() < 0.5 * tick * R  # no tick is taken as motion
    assert np.all(np.isfinite(errs)) and est.degraded


def test_one_encoder_glitch_is_rejected():
    def glitch(i, meas):
        if i == 300:
            return dataclasses.replace(meas, wheel_angle=meas.wheel_angle + 1e9)
        return meas

    clean = drive(hill_path(), distance=0.4)[3]
    errs, _, est, hit = drive(hill_path(), distance=0.4, faults=glitch)
    assert est.counters["encoder_rejected"] == (1, 1)
    assert np.abs(hit - clean).max() < 1e-3
    assert est.degraded  # any rejected reading is flagged


def test_outputs_and_profile_arrays():
    est = SmacEstimator(GEOM)
    e = est.update(Measurement(0.0, 0.0, np.zeros(3), np.zeros(6), np.zeros(6)))
    assert e.mw_x == pytest.approx([0.0, 0.0], abs=1e-9)
    wc = e.wheel_centers
    assert wc.shape == (6, 2)
    assert wc[0] == pytest.approx([0.24, R]) and wc[2] == pytest.approx([-0.24, R])
    px, pz = est.profile_arrays()
    assert px.shape == pz.shape and px.shape[0] == 2
    assert np.array_equal(px[0], px[1]) and np.all(np.diff(px[0]) > 0)
    assert np.all(np.isfinite(pz[:, px[0] <= 0.24]))
    assert est.beliefs[0].grid.shape == est.beliefs[0].values.shape


def test_profile_measured_marks_only_what_the_front_wheel_profiled():
    est = SmacEstimator(GEOM)
    est.update(Measurement(0.0, 0.0, np.zeros(3), np.zeros(6), np.zeros(6)))
    px, _ = est.profile_arrays()
    assert est.profile_measured().shape == px.shape
    assert not est.profile_measured()[:, px[0] < 0.2].any()  # the flat start assumption
    _, _, est, _ = drive(hill_path(), distance=0.5)
    px, pz = est.profile_arrays()
    measured = est.profile_measured()
    assert measured.shape == pz.shape and np.all(np.isfinite(pz[measured]))
    x_front0 = GEOM.front[0] - GEOM.middle[0]
    assert not measured[:, px[0] < x_front0 - 1e-3].any()
    assert measured[:, (px[0] > x_front0 + 0.01) & (px[0] < x_front0 + 0.49)].all()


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
        bog[0] = rng.choice([0.0, np.inf])
        e = est.update(Measurement(i / RATE, pitch, bog, enc, np.full(6, SPEED / R)))
        for s in e.sides:
            assert np.isfinite(s.x_mean) and np.isfinite(s.x_std)
        for b in est.beliefs:
            assert b.values.sum() == pytest.approx(1.0)
    c = est.counters
    assert c["encoder_missing"] == (29, 29) and c["encoder_rejected"] == (0, 0)
    assert c["front_skipped"][0] > c["front_skipped"][1] > 0
    assert c["back_skipped"][1] > 0 and c["profile_skipped"][0] > 0
    assert est.degraded  # the left side had no sensor update half of the time
    # the rate keeps it on track while the encoder is missing: 199 steps of 0.6 mm
    assert e.mw_x == pytest.approx([199 * SPEED / RATE] * 2, abs=2e-3)


@pytest.mark.parametrize(
    "change",
    [
        {"sigma_front": 0.0},
        {"sigma_back": float("inf")},
        {"sigma_motion": float("nan")},
        {"p_slip": 1.5},
        {"resolution": -1.0},
        {"window_factor": "wide"},
        {"max_speed": True},
    ],
)
def test_params_reject_bad_values(change):
    with pytest.raises(ValueError):
        EstimatorParams(**change)


def test_params_metadata_for_the_scenario_loader():
    for f in dataclasses.fields(EstimatorParams):
        assert f.metadata["doc"]
        assert f.metadata["min"] <= f.default <= f.metadata["max"]


def test_motion_kernel_is_non_negative_at_every_allowed_parameter():
    """Sweep every parameter that shapes the kernel over its limits (and the default),
    with distances and intervals from standing still to a long gap."""
    fields = {f.name: f for f in dataclasses.fields(EstimatorParams)}

    def levels(name):
        f = fields[name]
        return sorted({f.metadata["min"], f.default, f.metadata["max"]})

    worst = math.inf
    for res in levels("resolution"):
        for p_slip in levels("p_slip"):
            for edge in levels("slip_edge"):
                for sm, st, sd in (
                    (levels("sigma_motion")[0], 0.0, levels("sigma_dead_reckoning")[0]),
                    (fields["sigma_motion"].default, 7e-4, 0.014),
                    (levels("sigma_motion")[-1], 1.0, levels("sigma_dead_reckoning")[-1]),
                ):
                    params = EstimatorParams(
                        resolution=res,
                        p_slip=p_slip,
                        slip_edge=edge,
                        sigma_motion=sm,
                        sigma_motion_time=st,
                        sigma_dead_reckoning=sd,
                    )
                    for d in (0.0, 1e-7, 3e-4, 0.5 * res, -0.7 * res, 6e-4, 0.05, -0.2):
                        for dt, dead in ((0.01, False), (0.04, True), (2.0, True)):
                            sigma = params.motion_std(d, dt, dead)
                            k, _ = motion_kernel(d, sigma, p_slip, res, edge)
                            assert k.sum() == pytest.approx(1.0)
                            worst = min(worst, float(k.min()))
    assert worst >= 0.0


def test_import_isolation():
    code = (
        "import sys, smac, smac.estimator, smac.kinematics, smac.localization, smac.profile,"
        " smac.control;"
        "bad = [m for m in ('mujoco', 'cv2', 'rover_sim') if m in sys.modules];"
        "sys.exit(1 if bad else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_runs_without_a_writable_compile_cache():
    """numba finds no place to cache (as in a read-only install without a writable
    home): smac compiles in memory instead of failing at import."""
    code = (
        "import smac.estimator, smac.control; from smac.jit import compiled;"
        "from smac.localization import moments;"
        "assert type(moments._cache).__name__ == 'NullCache';"
        "twice = compiled(lambda x: 2 * x); assert twice(2.0) == 4.0"
    )
    env = dict(os.environ, NUMBA_CACHE_LOCATOR_CLASSES="IPythonCacheLocator")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
