"""The rover model: SPEC section 2 names, SPEC section 3 geometry, every scenario steps."""

import mujoco
import numpy as np
import pytest

from rover_sim.scene import names, scenario_file
from rover_sim.scene.arena import MODEL_PATH
from rover_sim.scene.config import DriveConfig
from rover_sim.sim.simulation import Simulation
from smac.measurement import WHEELS

SCENARIOS = scenario_file.shipped_names()
SUSPENSIONS = ("parallel", "hinge")


@pytest.fixture(scope="module")
def rover():
    return mujoco.MjModel.from_xml_path(str(MODEL_PATH))


def _names(model, kind, count):
    return {mujoco.mj_id2name(model, kind, i) for i in range(count)}


def test_spec_names(rover):
    obj = mujoco.mjtObj
    bodies = _names(rover, obj.mjOBJ_BODY, rover.nbody)
    joints = _names(rover, obj.mjOBJ_JOINT, rover.njnt)
    hinges = {"bogie_left", "bogie_right", "bogie_rear"} | {f"wheel_{w}" for w in WHEELS}
    assert hinges | {"chassis"} <= bodies
    assert hinges | {"root"} <= joints
    # The others belong to the parallelogram linkages, each driven by a coupling.
    coupled = {rover.joint(i).name for i in rover.eq_obj1id}
    assert joints - hinges - {"root"} == coupled
    assert rover.jnt_type[rover.joint("root").id] == mujoco.mjtJoint.mjJNT_FREE
    assert rover.body(rover.joint("root").bodyid[0]).name == "chassis"
    assert _names(rover, obj.mjOBJ_ACTUATOR, rover.nu) == {f"motor_{w}" for w in WHEELS}
    sites = _names(rover, obj.mjOBJ_SITE, rover.nsite)
    assert {"imu"} | {f"marker_{w}" for w in WHEELS} <= sites
    # names.py mirrors the file: each motor drives its own wheel, in SPEC section 2's order,
    # and every sensor it names is there.
    order = ("front_left", "middle_left", "back_left", "front_right", "middle_right", "back_right")
    assert names.WHEEL_JOINTS == tuple(f"wheel_{w}" for w in order)
    for motor, wheel in zip(names.MOTORS, names.WHEEL_JOINTS, strict=True):
        assert rover.joint(rover.actuator(motor).trnid[0]).name == wheel
    sensors = _names(rover, obj.mjOBJ_SENSOR, rover.nsensor)
    named = (names.SENSOR_QUAT, names.SENSOR_GYRO, *names.SENSOR_BOGIE, *names.SENSOR_TORQUE)
    assert {*named, *names.SENSOR_WHEEL_ANGLE, *names.SENSOR_WHEEL_RATE} <= sensors


def test_motors_are_velocity_servos_with_the_default_drives_gain_and_inertia(rover):
    drive = DriveConfig()
    for i in range(rover.nu):
        joint = rover.joint(rover.actuator_trnid[i, 0])
        assert rover.actuator(i).name == "motor_" + joint.name.removeprefix("wheel_")
        assert rover.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE  # -kv * qvel
        # the drive limits the torque (rover_sim.sim.motors), not MuJoCo's clamp
        assert not rover.actuator_forcelimited[i] and not rover.actuator_ctrllimited[i]
        # the file alone is the default drive, as a scenario's [rover.drive] makes it
        assert rover.actuator_gainprm[i, 0] == pytest.approx(drive.wheel_kp, rel=1e-3)
        assert rover.dof_armature[joint.dofadr[0]] == pytest.approx(drive.reflected_inertia, 1e-3)


def test_every_element_that_tests_or_tools_use_has_a_name(rover):
    for i in range(rover.nsensor):
        assert rover.sensor(i).name
    for i in range(1, rover.nbody):
        assert rover.body(i).name


def test_wheels_collide_only_with_ground(rover):
    wheel_geoms = [
        g for g in range(rover.ngeom) if rover.geom_contype[g] or rover.geom_conaffinity[g]
    ]
    for a in wheel_geoms:
        for b in wheel_geoms:
            collide = (rover.geom_contype[a] & rover.geom_conaffinity[b]) or (
                rover.geom_contype[b] & rover.geom_conaffinity[a]
            )
            assert not collide, "rover parts must not collide with each other"


@pytest.mark.parametrize("suspension", SUSPENSIONS)
def test_geometry_is_read_from_model_and_matches_spec(suspension):
    sim = Simulation(
        scenario_file.from_dict({"duration": 1.0, "rover": {"suspension": suspension}})
    )
    g = sim.geometry
    assert g.wheel_radius == pytest.approx(0.065)
    assert g.l_front == pytest.approx(0.24)
    assert g.l_back == pytest.approx(0.24)
    assert g.alpha0 == pytest.approx(0.0)
    assert 2 * g.back_dy == pytest.approx(0.36)
    assert 5.5 < sim.model.body_subtreemass[sim.chassis_id] < 6.5


def test_hinge_variant_is_the_first_model():
    """Plain hinges 2 cm above the side axles and 5 cm above the back ones, wheels fixed on
    the bogies, no couplings; the same masses as the parallelogram."""
    models = {
        s: Simulation(scenario_file.from_dict({"duration": 1.0, "rover": {"suspension": s}}))
        for s in SUSPENSIONS
    }
    hinge, parallel = models["hinge"], models["parallel"]
    g = hinge.geometry
    axle = g.front[1]
    assert g.pivot == pytest.approx((0.12, axle + 0.02))
    assert g.rear_pivot == pytest.approx((-0.24, axle + 0.05))
    assert g.back_dz == pytest.approx(-0.05)
    assert parallel.geometry.pivot == pytest.approx((0.12, axle))
    m = hinge.model
    assert m.neq == 0
    assert m.njnt == 1 + len(names.BOGIES) + len(names.WHEEL_JOINTS)
    for wheel in names.WHEEL_JOINTS:
        mount = m.body_weldid[m.body_parentid[m.body(names.scoped(wheel)).id]]
        assert m.body(mount).name.removeprefix(names.PREFIX) in names.BOGIES

    def mass(sim, body):
        return sim.model.body_subtreemass[sim.model.body(names.scoped(body)).id]

    assert mass(hinge, names.CHASSIS) == pytest.approx(mass(parallel, names.CHASSIS))
    for bogie, link in zip(names.BOGIES, ("link_left", "link_right", "link_rear")):
        assert mass(hinge, bogie) == pytest.approx(mass(parallel, bogie) + mass(parallel, link))


@pytest.mark.parametrize("suspension", SUSPENSIONS)
@pytest.mark.parametrize("path", SCENARIOS)
def test_every_scenario_compiles_and_steps_under_random_controls(path, suspension):
    scenario = scenario_file.load(path, [f"rover.suspension={suspension}"])
    sim = Simulation(scenario)
    rng = np.random.default_rng(0)
    for _ in range(int(1.0 / scenario.control_dt)):
        sim.step(rng.uniform(-2, 2, 6), scenario.substeps)  # raises on any MuJoCo warning
    assert np.isfinite(sim.data.qpos).all()
