"""Roll and heading (issue 13): the IMU's roll and yaw rate against MuJoCo's own pose and
motion, their noise, and the side-plane kinematics with roll against MuJoCo's wheel
centers."""

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rover_sim.scene import config, names, scenario_file
from rover_sim.sim.runner import ClosedLoop
from rover_sim.sim.sensors import NoisySensors
from rover_sim.sim.simulation import Simulation, rpy_from_quat
from smac.kinematics import back_relative, path_z, solve_back
from smac.measurement import SIDES


@pytest.fixture(scope="module")
def sim():
    return Simulation(scenario_file.load("step_carpet", ["duration=1"]))


def _quat(roll, pitch, yaw):
    """(w, x, y, z) of the z-y-x Euler angles, SPEC signs (pitch nose-up), by scipy."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, -pitch, roll]).as_quat()
    return np.array([w, x, y, z])


def _qpos(sim, joint: str) -> int:
    return sim.model.jnt_qposadr[sim.model.joint(names.scoped(joint)).id]


def _pose(sim, rng, tilt=0.4):
    """A random pose: chassis roll, pitch, yaw and the three bogie angles."""
    roll, pitch = rng.uniform(-tilt, tilt, 2)
    yaw = rng.uniform(-np.pi, np.pi)
    phis, theta = rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.45, 0.45)
    q = sim.data.qpos
    q[sim.root_qpos : sim.root_qpos + 3] = rng.uniform(-1, 1, 3)
    q[sim.root_qpos + 3 : sim.root_qpos + 7] = _quat(roll, pitch, yaw)
    q[_qpos(sim, "bogie_left")], q[_qpos(sim, "bogie_right")] = phis
    q[_qpos(sim, "bogie_rear")] = theta
    return roll, pitch, yaw, phis, theta


def test_rpy_from_quat_inverts_the_euler_angles():
    rng = np.random.default_rng(0)
    rpy = np.column_stack([rng.uniform(-1.5, 1.5, (200, 2)), rng.uniform(-3.1, 3.1, 200)])
    quats = np.array([_quat(*a) for a in rpy])
    np.testing.assert_allclose(rpy_from_quat(quats), rpy, atol=1e-12)
    np.testing.assert_allclose(rpy_from_quat(-quats), rpy, atol=1e-12)  # the same rotation


def test_imu_roll_pitch_and_yaw_rate_match_mujoco_pose_and_motion(sim):
    """Roll and pitch against the pose set; the yaw rate against the yaw change MuJoCo's
    own integrator gives for the free joint's angular velocity over 1 us."""
    rng = np.random.default_rng(1)
    m, d = sim.model, sim.data
    dof = m.jnt_dofadr[m.joint(names.ROOT_ATTACHED).id]
    for _ in range(30):
        roll, pitch, yaw, *_ = _pose(sim, rng)
        d.qvel[:] = 0.0
        d.qvel[dof + 3 : dof + 6] = rng.uniform(-1, 1, 3)  # body-frame angular velocity
        mujoco.mj_forward(m, d)
        r = sim.readouts()
        assert r.imu_roll == pytest.approx(roll, abs=1e-9)
        assert r.imu_pitch == pytest.approx(pitch, abs=1e-9)
        h = 1e-6
        q = d.qpos.copy()
        mujoco.mj_integratePos(m, q, d.qvel, h)
        after = rpy_from_quat(q[sim.root_qpos + 3 : sim.root_qpos + 7])[2]
        rate = np.angle(np.exp(1j * (after - yaw))) / h
        assert r.imu_yaw_rate == pytest.approx(rate, rel=1e-4, abs=1e-5)


def test_imu_noise_is_configurable_and_seeded(sim):
    mujoco.mj_forward(sim.model, sim.data)
    sd = sim.data.sensordata.copy()
    truth = sim.readouts(sd)
    n = 4000
    noise = dataclasses.replace(config.SensorConfig(), roll_noise=0.01, yaw_rate_noise=0.002)
    sensors = NoisySensors(noise, sim, n, np.random.SeedSequence(3))
    roll = np.array([sensors.measure(k, 0.0, sd).roll for k in range(n)]) - truth.imu_roll
    rate = np.array([sensors.measure(k, 0.0, sd).yaw_rate for k in range(n)])
    rate -= truth.imu_yaw_rate
    assert roll.std() == pytest.approx(0.01, rel=0.05) and abs(roll.mean()) < 1e-3
    assert rate.std() == pytest.approx(0.002, rel=0.05) and abs(rate.mean()) < 2e-4
    quiet = dataclasses.replace(noise, roll_noise=0.0, yaw_rate_noise=0.0, dropout=0.5)
    sensors = NoisySensors(quiet, sim, n, np.random.SeedSequence(3))
    meas = [sensors.measure(k, 0.0, sd) for k in range(n)]
    roll = np.array([m.roll for m in meas])
    dropped = np.isnan(roll)
    assert 0.45 < dropped.mean() < 0.55
    assert (roll[~dropped] == truth.imu_roll).all()


def test_run_logs_the_imu_roll_and_yaw_rate():
    """A rover turning left (right wheels faster): the logged yaw rate, integrated, is
    the true yaw MuJoCo's free joint took."""
    loop = ClosedLoop(scenario_file.load("step_carpet", ["duration=2", "sensors.yaw_rate_noise=0"]))
    while not loop.done:
        loop.observe()
        loop.advance(np.repeat([0.3, 0.6], 3))
    log = loop.result().log
    n = len(log["t"])
    assert log["meas_roll"].shape == (n,) and log["meas_yaw_rate"].shape == (n,)
    truth = rpy_from_quat(log["qpos"][:, 3:7])  # the rover's free joint comes first
    assert np.abs(log["meas_roll"] - truth[:, 0]).max() < 5e-3  # 1 mrad noise
    yaw = truth[:, 2] - truth[0, 2]
    assert yaw[-1] > 0.02  # it did turn left
    # each reading is the mean rate over the interval that ends at it
    integrated = np.concatenate([[0.0], np.cumsum(log["meas_yaw_rate"][1:]) * 0.02])
    np.testing.assert_allclose(integrated, yaw, rtol=0, atol=3e-3 * yaw[-1])


def _side_plane(sim, yaw):
    """(6, 2) wheel centers (x, z) in the heading frame (world turned by -yaw about z)."""
    c = sim.data.xpos[sim.wheel_body]
    x = np.cos(yaw) * c[:, 0] + np.sin(yaw) * c[:, 1]
    return np.column_stack([x, c[:, 2]])


def test_back_wheel_with_roll_is_where_mujoco_puts_it(sim):
    """Random poses with roll, pitch, yaw and bogie angles: each side's back wheel
    relative to its middle wheel, in that side's plane, to 1e-9 m."""
    rng = np.random.default_rng(2)
    without_roll = 0.0
    for _ in range(200):
        roll, pitch, yaw, phis, theta = _pose(sim, rng)
        mujoco.mj_kinematics(sim.model, sim.data)
        c = _side_plane(sim, yaw)
        for k, phi in enumerate(phis):
            got = back_relative(sim.geometry, pitch, phi, theta, SIDES[k], roll)
            np.testing.assert_allclose(c[3 * k + 2] - c[3 * k + 1], got, rtol=0, atol=1e-9)
            flat = back_relative(sim.geometry, pitch, phi, theta, SIDES[k])
            without_roll = max(without_roll, abs(flat[1] - got[1]))
    assert without_roll > 1e-3  # the roll term matters at these angles


def test_solve_back_with_roll_puts_the_back_wheel_on_the_path(sim):
    geom = sim.geometry
    path = (np.array([-1.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.04, 0.04]))
    for roll in (-0.2, 0.0, 0.15):
        for side in SIDES:
            beta, back = solve_back(geom, path, (0.1, 0.04), 0.05, 0.1, side, 0.0, roll)
            assert back[1] == pytest.approx(path_z(path, back[0]), abs=1e-9)
            offset = back_relative(geom, beta, 0.05 - geom.alpha0 - beta, 0.1, side, roll)
            np.testing.assert_allclose(np.subtract(back, (0.1, 0.04)), offset, atol=1e-12)
