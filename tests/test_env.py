"""The dm_env environment: dm_env's own conformance suite, an episode equal to a run,
determinism, observations inside their specs and never sharing memory."""

import dataclasses
import itertools
import unittest

import numpy as np
import pytest
from dm_env import StepType, test_utils

from rover_sim import env as rover_env
from rover_sim.scene import scenario_file
from rover_sim.sim.runner import run
from smac.measurement import Measurement

QUICK = ["controller.estimator=false"]
SHORT = [*QUICK, "duration=0.2"]  # 10 control steps


def fixed_command(env: rover_env.RoverEnv) -> np.ndarray:
    return np.full(6, env.scenario.rover.speed / env.geometry.wheel_radius)


def episode(env, actions):
    """Timesteps of one episode from reset, taking ``actions`` (a function of the
    timestep) until the episode ends."""
    steps = [env.reset()]
    while not steps[-1].last():
        steps.append(env.step(actions(steps[-1])))
    return steps


class ConformanceTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return rover_env.load("step_carpet", overrides=SHORT)

    def make_action_sequence(self):
        # 25 steps of a 10-step episode: two ends of episode and the automatic reset.
        return itertools.repeat(np.full(6, 0.5), 25)


class CameraConformanceTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        small = ["camera.width=320", "camera.height=180"]
        return rover_env.load("step_carpet", overrides=[*SHORT, *small], camera=True)

    def make_action_sequence(self):
        return itertools.repeat(np.full(6, 0.5), 12)


@pytest.mark.parametrize("estimator", ["false", "true"])
def test_fixed_policy_episode_is_the_fixed_run(estimator):
    scenario = scenario_file.load(
        "step_carpet", [f"controller.estimator={estimator}", "duration=9"]
    )
    ref = run(scenario)
    env = rover_env.load(scenario)
    steps = episode(env, lambda ts: fixed_command(env))
    result = env.result()
    assert steps[-1].step_type is StepType.LAST and steps[-1].discount == 1.0  # truncated
    assert len(steps) - 1 == scenario.n_control_steps
    for key in ("slip_distance_m", "energy_J", "max_abs_pitch_rad", "distance_m"):
        assert result.summary[key] == pytest.approx(ref.summary[key], rel=1e-12, abs=1e-12), key
    assert result.summary["success"] == ref.summary["success"]
    if estimator == "true":
        assert result.summary["loc_rmse_m"] == ref.summary["loc_rmse_m"]
    for key in ("meas_pitch", "meas_bogie", "meas_wheel_angle", "wheel_center_true", "torque"):
        np.testing.assert_array_equal(result.log[key], ref.log[key], err_msg=key)
    # The observations are the measurement record the run logged.
    pitch = [float(ts.observation["pitch"]) for ts in steps[:-1]]
    np.testing.assert_array_equal(pitch, ref.log["meas_pitch"])
    angles = np.array([ts.observation["wheel_angle"] for ts in steps[:-1]])
    np.testing.assert_array_equal(angles, ref.log["meas_wheel_angle"])


def test_episode_terminates_when_the_back_wheels_clear_the_step():
    scenario = scenario_file.load("step_carpet", QUICK)
    ref = run(scenario)
    env = rover_env.load(scenario)
    steps = episode(env, lambda ts: fixed_command(env))
    result = env.result()
    assert steps[-1].step_type is StepType.LAST and steps[-1].discount == 0.0
    k = len(steps) - 1
    assert k < scenario.n_control_steps
    assert result.summary["success"] and ref.summary["success"]
    assert result.summary["traverse_time_s"] == ref.summary["traverse_time_s"]
    # The last logged instant is the first with the back wheels a radius past the step.
    back = ref.log["wheel_center_true"][:, [2, 5], 0].min(axis=1)
    clear = result.summary["obstacle_extent_m"][1] + env.geometry.wheel_radius
    assert np.flatnonzero(back >= clear)[0] == k - 1
    np.testing.assert_array_equal(result.log["wheel_center_true"], ref.log["wheel_center_true"][:k])


def test_rewards_add_up_to_the_run_integrals():
    scenario = scenario_file.load("step_carpet", [*QUICK, "duration=9"])
    env = rover_env.load(scenario)
    start = env.reset()
    x0 = env.ground_truth().wheel_center[[1, 4], 0].mean()
    assert env.ground_truth().t == 0.0 and not env.ground_truth().slip_distance.any()
    rewards, ts = [], start
    while not ts.last():
        ts = env.step(fixed_command(env))
        rewards.append(ts.reward)
    s = env.result().summary
    progress = env.ground_truth().wheel_center[[1, 4], 0].mean() - x0
    w = scenario.reward
    expected = progress - w.slip * s["slip_distance_m"] - w.energy * s["energy_J"]
    assert sum(rewards) == pytest.approx(expected, abs=1e-12)
    assert env.ground_truth().slip_distance.sum() == pytest.approx(s["slip_distance_m"], 1e-12)
    assert env.ground_truth().t == pytest.approx(scenario.duration)


def test_custom_reward_gets_the_step_terms():
    env = rover_env.load("step_carpet", overrides=[*QUICK, "duration=1"], reward=lambda t: t.energy)
    steps = episode(env, lambda ts: fixed_command(env))
    total = sum(ts.reward for ts in steps[1:])
    assert total == pytest.approx(env.result().summary["energy_J"], rel=1e-12)
    # each step's own work, not a lump when the log catches up: the motors drive every step
    assert all(ts.reward > 0 for ts in steps[1:])


def test_same_seed_same_episode_and_episodes_take_successive_seeds():
    overrides = ["controller.estimator=false", "duration=1", "sensors.rate_noise=0.01"]
    rng = np.random.default_rng(1)
    actions = rng.uniform(0.0, 2.0, (60, 6))

    def observations(env):
        it = iter(actions)
        return [ts.observation for ts in episode(env, lambda ts: next(it))]

    a, b = (rover_env.load("step_carpet", seed=5, overrides=overrides) for _ in range(2))
    first_a, first_b = observations(a), observations(b)
    second_a = observations(a)  # episode 1: seed 6
    fresh_6 = observations(rover_env.load("step_carpet", seed=6, overrides=overrides))
    for x, y in zip(first_a, first_b):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
    for x, y in zip(second_a, fresh_6):
        np.testing.assert_array_equal(x["wheel_rate"], y["wheel_rate"])
    assert not np.array_equal(first_a[5]["wheel_rate"], second_a[5]["wheel_rate"])


def test_observations_are_finite_inside_their_specs_and_never_share_memory():
    small = ["camera.width=320", "camera.height=180"]
    env = rover_env.load("step_carpet", overrides=[*SHORT, *small], camera=True)
    spec = env.observation_spec()
    steps = episode(env, lambda ts: fixed_command(env))
    arrays = []
    for ts in steps:
        assert list(ts.observation) == list(spec)
        for key, value in ts.observation.items():
            spec[key].validate(value)
            assert np.isfinite(value).all(), key
            arrays.append(value)
        # No ground-speed sensor in this scenario: its two elements are 0 and invalid.
        assert env.ground_speed_sensor is None
        np.testing.assert_array_equal(ts.observation["ground_speed"], 0.0)
        np.testing.assert_array_equal(ts.observation["valid"], [1] * 16 + [0, 0] + [1, 1])
    assert steps[-1].observation["side_camera"].std() > 0  # an image, not a blank
    for x, y in itertools.combinations(arrays, 2):
        assert not np.shares_memory(x, y)
    before = steps[0].observation["wheel_angle"].copy()
    steps[1].observation["wheel_angle"][:] = 99.0  # a policy scribbling on its input
    np.testing.assert_array_equal(steps[0].observation["wheel_angle"], before)
    truth = env.ground_truth()
    truth.wheel_center[:] = 0.0
    assert env.ground_truth().wheel_center.any()


def test_observations_are_the_measurement_record():
    names = [f.name for f in dataclasses.fields(Measurement)]
    assert list(rover_env.OBSERVATIONS) == names
    assert list(rover_env.load("step_carpet", overrides=SHORT).observation_spec()) == [
        *names,
        "valid",
    ]
    env = rover_env.load("step_carpet", overrides=SHORT)
    obs = env.reset().observation
    meas = rover_env.measurement(obs)
    assert meas.t == 0.0 and meas.wheel_angle.shape == (6,) and meas.bogie.shape == (3,)
    assert meas.ground_speed is None
    env = rover_env.load("step_carpet", overrides=[*SHORT, "sensors.ground_speed=true"])
    step = env.step(np.full(6, 0.46))
    meas = rover_env.measurement(step.observation, env.ground_speed_sensor)
    assert meas.ground_speed.sensor == env.ground_speed_sensor
    assert np.isfinite([meas.ground_speed.velocity, meas.ground_speed.quality]).all()


def test_action_spec_is_six_wheel_rates_bounded_by_the_drives_top_speed():
    spec = rover_env.load("step_carpet", overrides=SHORT).action_spec()
    assert spec.shape == (6,)
    # The RE 25's no-load speed at 12 V (12 V x 407 rpm/V) through the 111:1 gear, rad/s
    top = 12.0 * 407.0 * 2.0 * np.pi / 60.0 / 111.0
    np.testing.assert_allclose(spec.maximum, top, rtol=0.01)
    np.testing.assert_array_equal(spec.minimum, -spec.maximum)


@pytest.mark.parametrize(
    "action, fragment",
    [
        (np.ones(5), "shape (5,)"),
        (np.full(6, np.nan), "non-finite"),
        (None, "None"),
        (np.ones(6) * (1 + 1j), "real wheel rates"),  # not its real part, silently
        (["1.0"] * 6, "real wheel rates"),  # not parsed
    ],
)
def test_bad_actions_are_one_clear_error(action, fragment):
    env = rover_env.load("step_carpet", overrides=SHORT)
    env.reset()
    with pytest.raises(ValueError, match="the action is") as err:
        env.step(action)
    assert fragment in str(err.value)
    assert env.step(np.zeros(6)).step_type is StepType.MID  # the episode goes on


def test_result_before_any_step_is_one_clear_error():
    env = rover_env.load("step_carpet", overrides=SHORT)
    env.reset()
    with pytest.raises(RuntimeError, match="at least one control step"):
        env.result()
    env.step(np.zeros(6))
    assert env.result().summary["sim_time_s"] > 0


def test_dropouts_are_zero_and_invalid_and_the_record_gets_its_nan_back():
    """A missing reading is 0 with its validity flag 0, never NaN; :func:`measurement`
    turns it back into the NaN the rover's own record holds, so a controller driven by
    the observations sees what it sees in a run."""
    overrides = [*SHORT, "sensors.dropout=0.3", "sensors.ground_speed=true"]
    env = rover_env.load("step_carpet", overrides=overrides)
    steps = episode(env, lambda ts: fixed_command(env))
    log = env.result().log
    flags = np.array([ts.observation["valid"] for ts in steps[:-1]])
    assert 0 < flags.mean() < 1  # some readings dropped
    for k, ts in enumerate(steps[:-1]):
        obs = ts.observation
        assert all(np.isfinite(v).all() for v in obs.values())
        meas = rover_env.measurement(obs, env.ground_speed_sensor)
        np.testing.assert_array_equal(meas.wheel_angle, log["meas_wheel_angle"][k])
        np.testing.assert_array_equal(meas.bogie, log["meas_bogie"][k])
        np.testing.assert_array_equal(meas.pitch, log["meas_pitch"][k])
        np.testing.assert_array_equal(meas.ground_speed.velocity, log["meas_ground_speed"][k])
        missing = np.isnan(np.r_[meas.pitch, meas.bogie, meas.wheel_angle, meas.wheel_rate])
        np.testing.assert_array_equal(missing, obs["valid"][:16] == 0)
