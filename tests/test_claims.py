"""The claim measurements on synthetic logs whose answers are known."""

import numpy as np
import pytest

from rover_sim.analysis import claims
from rover_sim.scene import scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.terrain import StepTerrain

R, SPEED, DT = 0.065, 0.03, 0.02
STEP = claims.Step(x_up=0.5, height=0.04)
BRICK = claims.Step(x_up=0.5, height=0.04, x_down=0.74)


def ramp(t: np.ndarray, start: float, duration: float = 1.0) -> np.ndarray:
    """0 before ``start``, 1 after ``start + duration``, linear between."""
    return np.clip((t - start) / duration, 0.0, 1.0)


def driving_log(duration: float = 30.0, sink: float = 0.012) -> dict:
    """A rover driving at SPEED on flat ground, its true wheel centres ``sink`` below the
    rigid path and its estimated ones on it (the offset sand gives), nothing rising yet."""
    t = np.arange(0.0, duration, DT)
    x0 = np.array([0.243, 0.003, -0.237] * 2)
    true = np.zeros((len(t), 6, 2))
    true[..., 0] = x0 + SPEED * t[:, None]
    true[..., 1] = R - sink
    est = true.copy()
    est[..., 1] = R
    vel = np.zeros_like(true)
    vel[..., 0] = SPEED
    return {
        "t": t,
        "wheel_radius": np.array(R),
        "wheel_center_true": true,
        "wheel_center_est": est,
        "wheel_center_vel": vel,
        "wheel_speed": np.full((len(t), 6), SPEED / R),
        "slip_velocity": np.zeros((len(t), 6)),
        "ground": np.array([[-1.0, 0.0], [2.0, 0.0]]),
    }


def test_a_lag_of_half_a_second_is_measured_from_each_curves_own_baseline():
    log = driving_log()
    t = log["t"]
    # Truth from 12 mm down, the estimate from the rigid path: both rise by 5 cm, the
    # estimate exactly 0.5 s later. On absolute heights the estimate would look early.
    for w, when in ((1, 12.0), (4, 12.0), (2, 20.0), (5, 20.0)):
        log["wheel_center_true"][:, w, 1] += 0.05 * ramp(t, when)
        log["wheel_center_est"][:, w, 1] += 0.05 * ramp(t, when + 0.5)
    lags = claims.height_lags(log, STEP)
    np.testing.assert_allclose(lags[:, 1:], 0.5, atol=1e-9)
    assert np.isnan(lags[:, 0]).all()  # the front wheels never rose


def test_passages_up_and_down_a_block():
    log = driving_log()
    z = log["wheel_center_true"][:, 0, 1]
    arrive = (BRICK.x_up - R - claims.CONTACT_MARGIN - 0.243) / SPEED  # 6.07 s
    edge = (BRICK.x_down - 0.243) / SPEED  # 16.57 s
    z += BRICK.height * (ramp(log["t"], 8.0) - ramp(log["t"], 16.6))
    found = claims.passages(log, BRICK, 0)
    assert set(found) == {("front", "up"), ("front", "down")}
    assert found["front", "up"] == pytest.approx((arrive, 8.5, 8.9), abs=1.5 * DT)
    assert found["front", "down"] == pytest.approx((edge, 17.1, 17.5), abs=1.5 * DT)
    assert found["front", "up"].distance(8.0) == 0.0
    assert found["front", "up"].distance(9.9) == pytest.approx(1.0, abs=1.5 * DT)


def test_a_change_belongs_to_the_passage_whose_wheel_is_on_the_face():
    # The back wheel waits 2.9 s at the face: the need changes as it arrives, long before
    # it is half way up, and still belongs to its climb.
    found = {
        ("middle", "up"): claims.Passage(15.0, 16.9, 17.3),
        ("back", "up"): claims.Passage(24.9, 27.8, 28.3),
    }
    assert claims.nearest_passage(24.72, found) == ("back", "up")
    assert claims.nearest_passage(21.0, found) is None


def test_rise_width_from_the_own_baseline():
    t = np.arange(0.0, 10.0, DT)
    x = 0.3 + SPEED * t
    z = 0.05 + 0.04 * ramp(t, 5.0, 2.0)  # rises over 2 s: 6 cm of x
    base = t < 4.0
    assert claims.rise_width(x, z, base, 0.04) == pytest.approx(0.8 * 0.06, abs=SPEED * DT)


def profile(dent_depth: float, sigma: float = 2e-4, top_noise: float = 0.0, seed: int = 0):
    """A profile over a step at STEP.x_up: noise of RMS ``sigma`` (alternating signs) on the
    flat, the top at h + r with ``top_noise`` (normal) and a 4 cm wide dent 15 cm past
    the edge."""
    x = np.arange(0.0, 1.2, 0.005) + 0.0025
    z = np.where(x < STEP.x_up - R, R, STEP.height + R)
    flat = x < STEP.x_up - R
    z[flat] += sigma * np.where(np.arange(flat.sum()) % 2, 1.0, -1.0)
    z[~flat] += top_noise * np.random.default_rng(seed).standard_normal((~flat).sum())
    z[(x >= STEP.x_up + 0.15) & (x < STEP.x_up + 0.19)] -= dent_depth
    return x, z, np.ones(len(x), bool)


@pytest.mark.parametrize("sigmas, flagged", [(3.0, True), (1.0, False), (0.0, False)])
def test_a_dent_is_judged_against_the_profiles_noise_on_the_flat(sigmas, flagged):
    sigma = 2e-4
    x, z, measured = profile(sigmas * sigma, sigma)
    d = claims.dent(x, z, measured, STEP, R)
    assert d.noise == pytest.approx(sigma, rel=0.01)
    assert d.sigmas == pytest.approx(sigmas, rel=0.02, abs=0.01)
    assert d.flagged is flagged
    if sigmas:
        assert 0.15 <= d.x <= 0.19


def test_noise_alone_is_no_dent():
    # Normal noise of the flat's RMS on the top too: single cells dip 2 sigma and more,
    # the 2 cm running mean does not.
    x, z, measured = profile(0.0, 2e-4, top_noise=2e-4, seed=4)
    assert (z[x > STEP.x_up] < STEP.height + R - 2 * 2e-4).any()
    assert not claims.dent(x, z, measured, STEP, R).flagged


def test_a_profile_that_never_reaches_the_top_has_no_dent():
    x, z, measured = profile(0.0)
    z = np.minimum(z, R + 0.01)
    assert np.isnan(claims.dent(x, z, measured, STEP, R).depth)


def dip(t: np.ndarray, start: float, depth: float) -> np.ndarray:
    """A dip of ``depth``: down over 0.5 s from ``start``, held 1 s, back up over 0.5 s."""
    return depth * (ramp(t, start, 0.5) - ramp(t, start + 1.5, 0.5))


def test_a_deceleration_of_30_percent_commanded_0_4_s_late():
    t = np.arange(0.0, 20.0, DT)
    nominal = SPEED / R
    need = np.full((len(t), 1), nominal) - dip(t, 8.0, 0.4)[:, None]
    command = np.full((len(t), 1), nominal) - dip(t, 8.4, 0.3 * 0.4)[:, None]
    (change,) = claims.speed_changes(t, need, command, nominal)
    assert change.direction == -1
    assert change.ratio == pytest.approx(0.3)
    assert change.lag == pytest.approx(0.4, abs=1e-9)


def test_an_early_acceleration_and_a_missing_response():
    t = np.arange(0.0, 20.0, DT)
    nominal = SPEED / R
    need = np.full((len(t), 2), nominal) + dip(t, 8.0, 0.4)[:, None]
    command = np.full((len(t), 2), nominal)
    command[:, 0] += dip(t, 7.0, 0.4)  # a full acceleration, 1 s early
    first, second = claims.speed_changes(t, need, command, nominal)
    assert (first.direction, first.ratio) == (1, pytest.approx(1.0))
    assert first.lag == pytest.approx(-1.0, abs=1e-9)
    assert second.ratio == 0.0 and np.isnan(second.lag)  # no commanded change to time


def test_changes_shorter_than_the_minimum_are_not_events():
    t = np.arange(0.0, 10.0, DT)
    nominal = SPEED / R
    need = np.full((len(t), 1), nominal)
    need[200:203] = 0.0  # 0.06 s
    assert claims.speed_changes(t, need, need, nominal) == []


def test_controller_speeds_remove_the_heading_correction():
    cmd = np.full((3, 6), 0.46)
    correction = np.array([0.0, 0.01, -0.02])
    log = {"wheel_speed_cmd": cmd + correction[:, None] * np.repeat([1.0, -1.0], 3)}
    log["heading_correction"] = correction
    np.testing.assert_allclose(claims.controller_speeds(log), cmd)


@pytest.mark.slow
def test_kinematic_speeds_on_flat_ground_are_nominal():
    log = driving_log(duration=1.0, sink=0.0)
    n = len(log["t"])
    log |= {
        "ground_right": log["ground"],
        "bogie_true": np.zeros((n, 3)),
        "chassis_rpy": np.zeros((n, 3)),
    }
    need = claims.kinematic_speeds(log, rover_geometry(), SPEED)
    np.testing.assert_allclose(need, SPEED / R, rtol=1e-6)


def test_dig_in_is_the_sinkage_increase_at_the_face():
    log = driving_log()
    t, true = log["t"], log["wheel_center_true"]
    arrive = (STEP.x_up - R - claims.CONTACT_MARGIN - 0.243) / SPEED  # front at the face
    # The middle wheel sinks 2 mm more while the front wheel waits at the face, then the
    # front wheel climbs.
    true[:, 1, 1] -= 0.002 * (ramp(t, arrive + 0.2, 0.3) - ramp(t, arrive + 1.5, 0.3))
    true[:, 0, 1] += STEP.height * ramp(t, arrive + 1.5)
    climbs, flat = claims.dig_in(log, STEP, 0)
    assert climbs == {"front": pytest.approx(0.002)}
    assert flat == pytest.approx(0.0)


def test_down_peaks_relative_to_the_commanded_speed():
    log = driving_log()
    t, true, vel = log["t"], log["wheel_center_true"], log["wheel_center_vel"]
    true[:, 0, 1] += BRICK.height * (ramp(t, 8.0) - ramp(t, 16.0, 0.2))
    vel[:, 0, 0] += 2 * SPEED * ((t > 16.0) & (t < 16.2))  # three times SPEED while falling
    log["slip_velocity"][:, 0] = 0.5 * SPEED * ((t > 16.0) & (t < 16.2))
    peaks, flat = claims.down_peaks(log, BRICK, 0, SPEED)
    assert peaks["front"] == pytest.approx(
        {"centre_speed": 3.0, "wheel_rate": 1.0, "slip_speed": 0.5}
    )
    assert flat == pytest.approx({"centre_speed": 1.0, "wheel_rate": 1.0, "slip_speed": 0.0})


def test_step_from_the_logged_ground():
    brick = claims.Step.from_ground(StepTerrain(x=0.4, height=0.04, length=0.24).polyline(-1, 2))
    assert (brick.x_up, brick.height, brick.x_down) == pytest.approx((0.4, 0.04, 0.64))
    step = claims.Step.from_ground(StepTerrain(x=0.5, height=0.08).polyline(-1, 2))
    assert (step.x_up, step.height, step.x_down) == (0.5, 0.08, None)
    with pytest.raises(ValueError, match="flat"):
        claims.Step.from_ground(np.array([[-1.0, 0.0], [2.0, 0.0]]))


@pytest.mark.slow
def test_control_step_times_of_a_short_smac_run():
    scenario = scenario_file.load("step_carpet", ["duration=0.2", "controller.type=smac"])
    times = claims.control_step_times(scenario)
    assert times.shape == (scenario.n_control_steps, 2)
    assert (times >= 0).all() and times.sum() > 0
    with pytest.raises(ValueError, match="smac"):
        claims.control_step_times(scenario_file.load("step_carpet", ["duration=0.2"]))


def test_half_way_of_a_change_that_never_went_its_way_is_nan():
    """A command that only moved against the needed change has no half-way time (its
    maximum, at the last sample, used to index past the end)."""
    t = np.linspace(0.0, 1.0, 5)
    extreme, when = claims.half_way(t, np.array([-0.5, -0.4, -0.3, -0.2, -0.1]))
    assert extreme == -0.1 and np.isnan(when)
    assert claims.half_way(t, np.array([0.0, 0.1, 0.4, 1.0, 0.8])) == (1.0, 0.75)
