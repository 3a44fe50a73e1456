"""Ground truth checked against MuJoCo's own quantities and analytic cases (issue 8):
absolute wheel rates, slip, kinematics, the wheel drives, energy, health checks and the
localization metrics."""

import mujoco
import numpy as np
import pytest

from rover_sim.scene import arena, names, scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.terrain import SidePaths, WheelCenterPath
from rover_sim.sim import metrics
from rover_sim.sim.controllers import make_controller
from rover_sim.sim.runner import ClosedLoop, command, run
from rover_sim.sim.simulation import Simulation, SimulationError
from smac.kinematics import back_relative, front_relative

FLAT = ["terrain.type=flat", "terrain.x=5", "controller.estimator=false"]


@pytest.fixture(scope="module")
def sim():
    return Simulation(scenario_file.load("step_carpet", ["duration=1"]))


def _qpos(sim, joint: str) -> int:
    return sim.model.jnt_qposadr[sim.model.joint(names.scoped(joint)).id]


def _dof(sim, joint: str) -> int:
    return sim.model.jnt_dofadr[sim.model.joint(names.scoped(joint)).id]


def _pose(sim, rng):
    """Random chassis pitch and bogie angles; returns them."""
    beta, phi_l, phi_r, theta = rng.uniform(-0.5, 0.5, 4)
    q = sim.data.qpos
    q[sim.root_qpos + 3 : sim.root_qpos + 7] = [np.cos(beta / 2), 0, -np.sin(beta / 2), 0]
    q[_qpos(sim, "bogie_left")], q[_qpos(sim, "bogie_right")] = phi_l, phi_r
    q[_qpos(sim, "bogie_rear")] = theta
    return beta, (phi_l, phi_r), theta


def test_kinematics_place_wheel_centers_where_mujoco_does(sim):
    rng = np.random.default_rng(1)
    for _ in range(50):
        beta, phis, theta = _pose(sim, rng)
        mujoco.mj_forward(sim.model, sim.data)
        r = sim.readouts()
        assert r.chassis[2] == pytest.approx(beta, abs=1e-12)
        c = r.wheel_center
        for k, phi in enumerate(phis):
            front = front_relative(sim.geometry, beta, phi)
            back = back_relative(sim.geometry, beta, phi, theta, k)
            np.testing.assert_allclose(c[3 * k] - c[3 * k + 1], front, atol=1e-9)
            np.testing.assert_allclose(c[3 * k + 2] - c[3 * k + 1], back, atol=1e-9)


def test_wheel_rolling_over_a_tilting_bogie_does_not_slip(sim):
    """A front wheel on flat ground whose bogie pitches up while the wheel rolls without
    slip: its contact point is at rest. The encoder rate alone would report phi_rate * r
    of slip; the absolute rate reports none."""
    d, m = sim.data, sim.model
    sim.reset()
    d.qvel[:] = 0.0
    phi_rate = 0.8
    d.qvel[_dof(sim, "bogie_left")] = phi_rate
    mujoco.mj_forward(m, d)
    r = sim.readouts()
    vx = r.wheel_velocity[0, 0]  # the bogie's rotation moves the center forward
    radius = sim.geometry.wheel_radius
    omega_abs = vx / radius  # rolling without slip on flat ground
    d.qvel[_dof(sim, "wheel_front_left")] = omega_abs + phi_rate  # the encoder's rate
    mujoco.mj_forward(m, d)
    r = sim.readouts()
    # MuJoCo's own check: the velocity of the wheel's material point at the ground is zero
    body = sim.wheel_body[0]
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
    contact = d.xpos[body] - [0, 0, radius]
    point_velocity = vel[3:] + np.cross(vel[:3], contact - d.xpos[body])
    assert abs(point_velocity[0]) < 1e-9
    paths = SidePaths(*(WheelCenterPath(g, radius) for g in sim.grounds))
    v_s, _ = metrics.slip_velocity(r.wheel_center, r.wheel_velocity, r.wheel_rate_world, paths)
    assert abs(v_s[0]) < 1e-3  # m/s
    joint_based = r.wheel_rate[0] * radius - vx
    assert joint_based == pytest.approx(phi_rate * radius, rel=1e-6)


def _load_step_response(corner: float) -> np.ndarray:
    overrides = [*FLAT, "duration=5", f"rover.drive.speed_corner={corner}"]
    scenario = scenario_file.load("step_carpet", [*overrides, "sensors.encoder_ticks=0"])
    loop = ClosedLoop(scenario)
    controller = make_controller(scenario, loop.sim, loop.paths)
    dof = _dof(loop.sim, "wheel_middle_left")
    while not loop.done:
        if loop.k == 150:  # t = 3 s: a 0.5 N m load on the middle left wheel
            loop.sim.data.qfrc_applied[dof] = -0.5
        loop.advance(command(controller, *loop.observe()))
    log = loop.result().log
    rate, cmd = log["wheel_speed"][:, 1], log["wheel_speed_cmd"][:, 1]
    return np.abs(rate - cmd) / cmd


def test_pi_drive_settles_a_load_step_within_one_percent_in_half_a_second():
    error = _load_step_response(corner=20.0)
    assert error[150:175].max() > 0.01  # the load is felt
    assert error[175:].max() < 0.01  # and rejected 0.5 s later
    assert _load_step_response(corner=0.0)[175:].max() > 0.01  # a P-only drive sags


@pytest.mark.parametrize("speed", [0.01, 0.03, 0.10])
def test_fixed_speed_rover_climbs_the_carpet_step_at_every_speed(speed):
    """The rover as the model is (not drawn): seed 0's draws (carpet friction 2.5 % low
    among them) put the fixed rover on its tipping point, where the 50 s run at 0.03 m/s
    stalls at the face and the 35 s one climbs (issue 21: the model's margin)."""
    duration = 1.2 / speed + 10.0
    scenario = scenario_file.load(
        "step_carpet",
        [
            "controller.estimator=false",
            f"rover.speed={speed}",
            f"duration={duration:.1f}",
            "randomize.enabled=false",
        ],
    )
    assert run(scenario).summary["success"]


def test_energy_equals_work_against_a_constant_pull():
    """Steady driving on flat carpet while a constant force F pulls the chassis back: the
    motors' work is F times the distance plus what the wheel-joint damping dissipates."""
    pull, speed = 6.0, 0.03
    scenario = scenario_file.load("step_carpet", [*FLAT, "duration=6", f"rover.speed={speed}"])
    loop = ClosedLoop(scenario)
    sim = loop.sim
    controller = make_controller(scenario, sim, loop.paths)
    sim.data.xfrc_applied[sim.chassis_id, 0] = -pull
    c, h = sim.model.dof_damping[sim.drive.dof], sim.model.opt.timestep
    damping = 0.0
    while not loop.done:
        loop.advance(command(controller, *loop.observe()))
        damping += float((c * sim.readouts(sim.interval).wheel_rate ** 2).sum()) * h
    log = loop.result()
    distance = log.log["chassis_pose"][-1, 0] - log.log["chassis_pose"][0, 0]
    expected = pull * distance + damping
    assert log.summary["energy_J"] == pytest.approx(expected, rel=0.03)


def test_log_rows_pair_a_command_with_the_torque_it_caused():
    """A command step at row k shows its torque response in row k, not k + 1."""
    scenario = scenario_file.load("step_carpet", [*FLAT, "duration=2"])
    loop = ClosedLoop(scenario)
    while not loop.done:
        loop.observe()
        loop.advance(np.full(6, 3.0 if loop.k == 60 else 0.0))
    torque = loop.result().log["torque"]
    assert torque[60].min() > 0.3
    assert np.abs(torque[59]).max() < 0.1


def test_rover_falling_through_soft_ground_is_a_simulation_error():
    soft = ["ground.dmin=0.01", "ground.dmax=0.01", "controller.estimator=false"]
    # The wheel cylinders sink so deep while the rover settles (t < 0) that MuJoCo flags
    # the accelerations before a wheel is a radius under.
    with pytest.raises(SimulationError, match=r"t = -?\d+\.\d+ s"):
        run(scenario_file.load("step_carpet", [*soft, "duration=3"]))


def test_a_wheel_below_the_ground_is_a_simulation_error(sim):
    sim.reset()
    sim.data.qpos[sim.root_qpos + 2] -= 0.3  # the whole rover under the surface
    below = r"t = 0\.002 s: wheel wheel_front_left fell .* below the ground"
    with pytest.raises(SimulationError, match=below):
        sim.step(np.zeros(6), 1)


def test_failure_while_settling_names_its_negative_time():
    soft = ["ground.dmin=0.01", "ground.dmax=0.01", "controller.estimator=false"]
    scenario = scenario_file.load("step_carpet", [*soft, "sim.settle_time=6"])
    with pytest.raises(SimulationError, match=r"t = -\d\.\d+ s"):
        run(scenario)


def test_obstacle_extent_is_where_the_ground_leaves_and_regains_its_level():
    ground = np.array([[-1, 0.0], [1.0, 0.0], [1.0, 0.04], [1.2, 0.04], [1.4, 0.0], [9, 0]])
    assert metrics.obstacle_extent(ground) == (1.0, 1.4)
    assert metrics.obstacle_extent(np.array([[0, 0.0], [3, 0.0]])) is None


def test_profile_bump_far_before_the_end_of_its_points_can_succeed():
    pts = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.02], [0.6, 0.02], [0.6, 0.0], [4.0, 0.0]]
    scenario = scenario_file.from_dict(
        {
            "duration": 36.0,
            "terrain": {"type": "profile", "points": pts},
            "controller": {"estimator": False},
        }
    )
    s = run(scenario).summary
    assert s["obstacle_extent_m"] == [0.5, 0.6]
    assert s["success"]


def test_gauge_aware_localization_metrics_separate_offset_from_drift():
    rng = np.random.default_rng(0)
    true = np.linspace(0.0, 1.0, 501)
    noise = 0.002 * rng.standard_normal(true.size)
    est = true + 0.015 + noise
    assert metrics.relative_pose_error(true + 0.015, true, 0.1) == pytest.approx(0.0, abs=1e-12)
    rpe = metrics.relative_pose_error(est, true, 0.1)
    assert rpe == pytest.approx(0.002 * np.sqrt(2), rel=0.2)
    drift = true * 1.05  # 5 % odometry scale error: 5 mm per 10 cm
    assert metrics.relative_pose_error(drift, true, 0.1) == pytest.approx(0.005, rel=0.05)


def test_path_tangents_are_unit_vectors_everywhere_on_smooth_terrains():
    """The slip metric's v_t: a near-duplicate path vertex once gave a 0.02-long tangent
    at the hill's end, and 15 mm/s of slip where the contact points showed none."""
    for name in ("hill_wood", "smooth_step_wood", "stones_sand", "step_carpet"):
        scenario = scenario_file.load(name)
        path = WheelCenterPath(
            arena.build_track(scenario).grounds[0], rover_geometry().wheel_radius
        )
        x = np.linspace(path.points[0, 0], path.points[-1, 0], 200_001)
        pts = np.column_stack([x, path.height(x) + 1e-5])
        _, tangent, _ = path.nearest(pts)
        np.testing.assert_allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-9)


@pytest.fixture(scope="module")
def one_sided():
    """step_left_carpet until the left front wheel is up and the back wheels are not, its
    step where the file puts it (not drawn: the checks below name its height and face)."""
    sets = ["duration=16", "controller.type=oracle", "randomize.enabled=false"]
    return run(scenario_file.load("step_left_carpet", sets))


def test_each_side_follows_its_own_true_path(one_sided):
    log, r = one_sided.log, float(one_sided.log["wheel_radius"])
    left, right = (WheelCenterPath(log[k], r) for k in ("ground", "ground_right"))
    assert np.ptp(log["ground_right"][:, 1]) == 0.0  # the right ground is flat
    assert left.height(np.array([0.6]))[0] == pytest.approx(0.08 + r)
    center = log["wheel_center_true"]
    # The right wheels stay on flat ground; rolled up to 0.2 rad, a cylinder rests on
    # its rim's edge: the center rises by (b/2) sin(roll) - r (1 - cos(roll)), < 5 mm.
    np.testing.assert_allclose(center[:, 3:, 1], r, atol=5e-3)
    # The left front wheel climbed its step: on top, on its side's path.
    top = center[:, 0, 0] > STEP_TOP
    assert top.sum() > 50
    np.testing.assert_allclose(center[top, 0, 1], 0.08 + r, atol=5e-3)


STEP_TOP = 0.5 + 0.02  # m, past the left step's face


def test_roll_is_positive_with_the_left_side_up(one_sided):
    log = one_sided.log
    roll = log["chassis_rpy"][:, 0]
    up = log["wheel_center_true"][:, 0, 0] > STEP_TOP
    assert roll[up].min() > 0.05  # the left front wheel on the step lifts the left side
    assert one_sided.summary["max_abs_roll_rad"] == pytest.approx(np.abs(roll).max())
    # The pitch column is the chassis pose's (SPEC's nose-up pitch); yaw stays small.
    np.testing.assert_allclose(log["chassis_rpy"][:, 1], log["chassis_pose"][:, 2])
    # Roll from the world z of the chassis's y axis, another way: sin(roll) cos(pitch).
    quat = log["qpos"][:, 3:7]
    w, x, y, z = quat.T
    y_axis_z = 2 * (y * z + w * x)
    np.testing.assert_allclose(np.sin(roll) * np.cos(log["chassis_rpy"][:, 1]), y_axis_z, atol=1e-9)


def test_rpy_from_quat_inverts_a_z_y_x_rotation():
    from rover_sim.sim.simulation import rpy_from_quat

    roll, pitch_up, yaw = 0.3, 0.2, -0.4
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([roll, -pitch_up, yaw]), "XYZ")
    np.testing.assert_allclose(rpy_from_quat(quat), [roll, pitch_up, yaw], atol=1e-12)
