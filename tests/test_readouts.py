"""The readout table (rover_sim.scene.readouts) is what the scene has: each of its sensors
is in the built scene, the scene adds no truth sensor it lacks, every truth readout is the
value MuJoCo's own functions give for its bodies, and the logged ones are in the log."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from rover_sim.scene import names, readouts, scenario_file
from rover_sim.sim.runner import run
from rover_sim.sim.simulation import Simulation


@pytest.fixture(scope="module")
def moving():
    """A simulation in a state with every joint moving (random rates from the start)."""
    sim = Simulation(scenario_file.load("step_carpet", ["duration=1"]))
    m, d = sim.model, sim.data
    d.qvel[:] = np.random.default_rng(0).uniform(-0.5, 0.5, m.nv)
    mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    return sim


def test_the_table_is_the_scenes_sensors():
    m = Simulation(scenario_file.load("step_carpet", ["duration=1"])).model
    scene = {m.sensor(i).name for i in range(m.nsensor)}
    table = {n for sensors in readouts.SCENE_SENSORS.values() for n in sensors}
    assert table <= scene
    truth = {n for t in readouts.TRUTH.values() for n in t.sensors}
    assert {n for n in scene if n.startswith("truth_")} == truth


def reference(m, d, truth: readouts.Truth, body: int) -> np.ndarray:
    """What MuJoCo's own functions give for one body's readout (world frame): the body's
    frame for objtype "xbody", its inertial frame for "body"."""
    inertial = truth.objtype == "body"
    if truth.kind == "framepos":
        return (d.xipos if inertial else d.xpos)[body]
    if truth.kind == "framequat":
        if not inertial:
            return d.xquat[body]
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, d.xquat[body], m.body_iquat[body])
        return quat
    if truth.kind == "frameyaxis":
        return (d.ximat if inertial else d.xmat)[body].reshape(3, 3)[:, 1]
    velocity = np.empty(6)  # (angular, linear)
    kind = mujoco.mjtObj.mjOBJ_BODY if inertial else mujoco.mjtObj.mjOBJ_XBODY
    mujoco.mj_objectVelocity(m, d, kind, body, velocity, 0)
    return velocity[:3] if truth.kind == "frameangvel" else velocity[3:]


@pytest.mark.parametrize("key", readouts.TRUTH)
def test_each_truth_readout_is_mujocos_value(moving, key):
    m, d = moving.model, moving.data
    truth = readouts.TRUTH[key]
    bodies = [m.body(names.scoped(b)).id for b in truth.bodies]
    expected = np.array([reference(m, d, truth, b) for b in bodies])
    got = moving.readouts().truth(key).reshape(expected.shape)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert np.abs(expected).max() > 1e-3  # a state where the readout is not zero


def test_named_readings_read_the_table(moving):
    r, d = moving.readouts(), moving.data
    np.testing.assert_allclose(r.wheel_center, d.xpos[moving.wheel_body][:, [0, 2]], atol=1e-12)
    np.testing.assert_array_equal(r.chassis[:2], r.truth("chassis_pos")[[0, 2]])


@pytest.fixture(scope="module")
def climb():
    return run(scenario_file.load("step_carpet", ["duration=14"])).log


def test_logged_readouts_are_in_the_log(climb, moving):
    logged = {k: t for k, t in readouts.TRUTH.items() if t.log}
    assert logged
    for key, truth in logged.items():
        one = moving.readouts().truth(key)
        assert climb[truth.log].shape == (len(climb["t"]), *one.shape)
        assert np.isfinite(climb[truth.log]).all()


def test_chassis_angular_velocity_integrates_to_the_pitch():
    """Over the carpet step the chassis pitches up and down by about 0.11 rad: minus its
    angular velocity about world y (pitch is positive nose-up), integrated over every
    physics step, is the pitch it turned through (to 2e-4 rad measured)."""
    scenario = scenario_file.load("step_carpet", ["duration=14"])
    sim = Simulation(scenario)
    rate = scenario.rover.speed / sim.geometry.wheel_radius
    rows = []
    for _ in range(scenario.n_control_steps):
        sim.sense()
        sim.act(np.full(6, rate), scenario.substeps)
        rows.append(sim.interval)
    r = sim.readouts(np.concatenate(rows))
    pitch = r.chassis[:, 2]
    turned = cumulative_trapezoid(-r.truth("chassis_angvel")[:, 1], dx=sim.model.opt.timestep)
    assert np.ptp(pitch) > 0.05
    np.testing.assert_allclose(turned, pitch[1:] - pitch[0], atol=1e-3)
