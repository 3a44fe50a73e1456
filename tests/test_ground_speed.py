"""The optical ground-speed sensor model (rover_sim.sim.ground_speed): its ray to the ground
against geometry worked by hand, and its readings in short runs against the simulator's
own chassis motion, with each failure mode switched on."""

import math

import numpy as np
import pytest

from rover_sim.scene import scenario_file
from rover_sim.sim.ground_speed import INCH, ray_heights
from rover_sim.sim.runner import run

STEP = np.array([[-1.0, 0.0], [0.5, 0.0], [0.5, 0.08], [3.0, 0.08]])


def test_ray_heights_by_hand():
    flat = np.array([[-1.0, 0.0], [3.0, 0.0]])
    for beta in (0.0, 0.2, -0.3):
        h = ray_heights(flat, np.array([0.3, 0.1]), np.array(beta))
        assert h == pytest.approx(0.1 / math.cos(beta))
    # straight down onto the step top, and tilted nose-up from before the face onto it
    assert ray_heights(STEP, np.array([0.6, 0.2]), np.array(0.0)) == pytest.approx(0.12)
    t = float(ray_heights(STEP, np.array([0.45, 0.2]), np.array(0.5)))
    assert 0.45 + t * math.sin(0.5) >= 0.5  # it lands past the face
    assert 0.2 - t * math.cos(0.5) == pytest.approx(0.08)
    # onto the face itself: nose-up, low, just before it
    t = float(ray_heights(STEP, np.array([0.49, 0.04]), np.array(0.4)))
    assert 0.49 + t * math.sin(0.4) == pytest.approx(0.5)
    assert ray_heights(STEP, np.array([0.6, 0.05]), np.array(0.0)) == 0.0  # under ground
    assert ray_heights(STEP, np.array([5.0, 0.2]), np.array(0.0)) == math.inf  # off the end


def flat_run(*overrides, seed=0):
    """3 s on the flat carpet before step_carpet's step, the sensor on."""
    scenario = scenario_file.load(
        "step_carpet",
        ["duration=3.0", "controller.estimator=false", "sensors.ground_speed=true", *overrides],
    )
    return run(scenario, seed=seed)


def test_readings_track_the_chassis_within_counts_and_noise():
    res = flat_run()
    log = res.log
    v, q = log["meas_ground_speed"], log["meas_ground_quality"]
    assert np.isfinite(v).all() and (q >= 0.1).all() and (q <= 1.0).all()
    count = INCH / 100.0  # m per count at the default 100 cpi
    np.testing.assert_allclose(v * 0.02 / count, np.round(v * 0.02 / count), atol=1e-9)
    travel = np.sum(v[1:]) * 0.02
    truth = log["chassis_pose"][-1, 0] - log["chassis_pose"][0, 0]
    # 3 % noise per reading, independent: sqrt(150) * 3 % of 0.6 mm, plus a count
    assert travel == pytest.approx(truth, abs=3 * math.sqrt(150) * 0.03 * 6e-4 + count)


def test_height_calibrated_in_place_or_set():
    """Calibrated in place, the readings are right on the ground the rover stands on; a
    nominal height 10 % above the true one reads 10 % long, a height error."""
    right = flat_run()
    wrong = flat_run("sensors.ground_speed_height=0.1265")  # clearance 0.115 m, + 10 %
    ratio = np.sum(wrong.log["meas_ground_speed"]) / np.sum(right.log["meas_ground_speed"])
    assert ratio == pytest.approx(1.1, abs=0.02)
    # and the quality falls with the height error (focus), on the same noise (full
    # scale clips it)
    qw, qr = wrong.log["meas_ground_quality"], right.log["meas_ground_quality"]
    assert (qw <= qr).all() and (qw < qr)[qr < 1].all() and (qw < 1).any()


def test_low_texture_reports_zero_motion():
    res = flat_run("sensors.ground_speed_texture=0.05")
    assert (res.log["meas_ground_quality"] < 0.1).all()
    assert (res.log["meas_ground_speed"] == 0.0).all()  # a stopped rover, not noise


def test_dropouts_are_nan_and_lose_their_motion():
    full = flat_run()
    res = flat_run("sensors.ground_speed_dropout=0.3")
    v, q = res.log["meas_ground_speed"], res.log["meas_ground_quality"]
    lost = np.isnan(v)
    assert np.array_equal(lost, np.isnan(q))
    assert 0.2 < lost.mean() < 0.4
    kept = np.sum(v[~lost]) / np.sum(full.log["meas_ground_speed"])
    assert kept == pytest.approx(1 - lost.mean(), abs=0.05)


def test_too_fast_loses_tracking():
    res = flat_run("sensors.ground_speed_max_flow=0.1")  # 0.26 rad/s at 3 cm/s
    q = res.log["meas_ground_quality"][5:]  # (once the rover rolls)
    assert (q == 0).all() and (res.log["meas_ground_speed"][5:] == 0).all()


def test_the_sensor_leaves_the_other_readings_and_noise_as_they_were():
    on = flat_run()
    off = run(scenario_file.load("step_carpet", ["duration=3.0", "controller.estimator=false"]))
    for key in ("meas_pitch", "meas_bogie", "meas_wheel_angle", "wheel_center_true"):
        np.testing.assert_array_equal(on.log[key], off.log[key])
    assert np.isnan(off.log["meas_ground_speed"]).all()
    again = flat_run()
    np.testing.assert_array_equal(on.log["meas_ground_speed"], again.log["meas_ground_speed"])
