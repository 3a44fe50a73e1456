"""The parallelogram bogies (issue 17): how the closed chains are closed, their kinematics
against smac.kinematics, the carriers staying parallel, and the load transfer under
traction against the plain-hinge variant."""

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from rover_sim.scene import arena, config, names, scenario_file
from rover_sim.scene.geometry import follow_couplings, read_geometry
from rover_sim.sim.simulation import Simulation
from smac.kinematics import back_relative, front_relative, mount_pitch
from smac.measurement import POSITIONS

SUSPENSIONS = ("parallel", "hinge")
CARRIERS = tuple(f"carrier_{w}" for w in ("front_left", "middle_left", "back_left"))
CARRIERS += tuple(f"carrier_{w}" for w in ("front_right", "middle_right", "back_right"))
LINKS = ("link_left", "link_right", "link_rear")
_JOINT_EQ = mujoco.mjtEq.mjEQ_JOINT
_EQ_ROWS = mujoco.mjtConstraint.mjCNSTR_EQUALITY


def _config(suspension: str, **rover) -> config.Scenario:
    return scenario_file.from_dict(
        {
            "duration": 1.0,
            "rover": {"suspension": suspension, **rover},
            "controller": {"estimator": False},
        }
    )


def _rover_model(suspension: str, ground: float | None = None) -> mujoco.MjModel:
    """The rover alone with its chassis welded to the world (held), optionally with a
    frictionless block under the front wheels whose top is ``ground`` m above their
    lowest point at zero angles."""
    root = mjcf.RootElement()
    root.option.timestep = 0.002
    root.option.integrator = "implicitfast"
    root.attach(arena.load_rover(_config(suspension).rover))
    if ground is not None:
        top = read_geometry(_compile(root), names.PREFIX)
        chassis_z = root.find("body", names.scoped(names.CHASSIS)).pos[2]
        z = chassis_z + top.front[1] - top.wheel_radius + ground
        x = top.front[0]
        root.worldbody.add(
            "geom",
            type="box",
            size=[0.05, 0.3, 0.05],
            pos=[x, 0, z - 0.05],
            conaffinity=1,
            priority=1,  # its zero friction governs the contact
            friction=[0, 0, 0],
        )
    return _compile(root)


def _compile(root: mjcf.RootElement) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())


def _equality_residual(d: mujoco.MjData) -> np.ndarray:
    return d.efc_pos[: d.nefc][d.efc_type[: d.nefc] == _EQ_ROWS]


def test_each_bogie_is_one_degree_of_freedom_closed_without_redundant_constraints():
    m = _rover_model("parallel")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = set(map(names.scoped, names.BOGIES + names.WHEEL_JOINTS))
    coupled = {m.joint(i).name for i in range(m.njnt)} - spec
    assert coupled == set(map(names.scoped, CARRIERS + LINKS))
    bogies = {m.joint(names.scoped(b)).id for b in names.BOGIES}
    for e in range(m.neq):
        assert m.eq_type[e] == _JOINT_EQ and m.eq_obj2id[e] in bogies
    assert sorted(m.joint(i).name for i in m.eq_obj1id) == sorted(coupled)
    # Only the bogie joints carry limits: a limit on a coupled joint would double one.
    for i in range(m.njnt):
        assert bool(m.jnt_limited[i]) == (i in bogies)
    rows = d.efc_J[: d.nefc * m.nv].reshape(d.nefc, m.nv)[d.efc_type[: d.nefc] == _EQ_ROWS]
    assert len(rows) == m.neq == np.linalg.matrix_rank(rows)
    assert m.nv - m.neq == len(names.BOGIES) + len(names.WHEEL_JOINTS)


def _capsule_ends(m: mujoco.MjModel, d: mujoco.MjData, body: str) -> np.ndarray:
    g = m.body_geomadr[m.body(names.scoped(body)).id]  # the body's structure capsule
    axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
    return np.array([d.geom_xpos[g] - axis, d.geom_xpos[g] + axis])


def test_links_and_carriers_form_parallelograms_at_every_coupled_pose():
    """The couplings are exact for this geometry: each carrier's top stays on its upper
    link's end, whatever the bogie angles."""
    m = _rover_model("parallel")
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    pairs = []
    for link, carriers in zip(LINKS, (CARRIERS[:2], CARRIERS[3:5], CARRIERS[2::3])):
        ends = _capsule_ends(m, d, link)
        for c in carriers:
            top = _capsule_ends(m, d, c)[np.argmax(_capsule_ends(m, d, c)[:, 2])]
            k = int(np.argmin(np.linalg.norm(ends - top, axis=1)))
            assert np.linalg.norm(ends[k] - top) < 1e-12
            pairs.append((link, c, k))
    rng = np.random.default_rng(3)
    for _ in range(20):
        for b in names.BOGIES:
            d.qpos[m.jnt_qposadr[m.joint(names.scoped(b)).id]] = rng.uniform(-0.5, 0.5)
        follow_couplings(m, d)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(_equality_residual(d), 0.0, atol=1e-12)  # MuJoCo agrees
        for link, c, k in pairs:
            top = _capsule_ends(m, d, c)
            gap = np.linalg.norm(top - _capsule_ends(m, d, link)[k], axis=1).min()
            assert gap < 1e-12, (link, c)


@pytest.mark.parametrize("suspension", SUSPENSIONS)
def test_kinematics_place_wheel_centers_where_mujoco_does(suspension):
    """smac.kinematics from the measured angles against MuJoCo's wheel centers over random
    poses (the coupled joints follow their couplings)."""
    sim = Simulation(_config(suspension))
    m, d = sim.model, sim.data
    rng = np.random.default_rng(1)
    bogie_qpos = [m.jnt_qposadr[m.joint(names.scoped(b)).id] for b in names.BOGIES]
    for _ in range(50):
        beta, phi_l, phi_r, theta = rng.uniform(-0.5, 0.5, 4)
        d.qpos[sim.root_qpos + 3 : sim.root_qpos + 7] = [np.cos(beta / 2), 0, -np.sin(beta / 2), 0]
        d.qpos[bogie_qpos] = phi_l, phi_r, theta
        follow_couplings(m, d)
        mujoco.mj_forward(m, d)
        r = sim.readouts()
        c = r.wheel_center
        for k, phi in enumerate(r.bogie[:2]):
            front = front_relative(sim.geometry, beta, float(phi))
            back = back_relative(sim.geometry, beta, float(phi), float(r.bogie[2]), k)
            np.testing.assert_allclose(c[3 * k] - c[3 * k + 1], front, atol=1e-9)
            np.testing.assert_allclose(c[3 * k + 2] - c[3 * k + 1], back, atol=1e-9)


def _carrier_angles(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Rotation of each wheel's mount relative to the chassis, rad."""
    chassis = d.xquat[m.body(names.scoped(names.CHASSIS)).id]
    angles = []
    for w in names.WHEEL_JOINTS:
        mount = d.xquat[m.body_parentid[m.body(names.scoped(w)).id]]
        rel = np.zeros(4)
        mujoco.mju_negQuat(rel, chassis)
        mujoco.mju_mulQuat(rel, rel, mount)
        angles.append(2 * np.arctan2(np.linalg.norm(rel[1:]), abs(rel[0])))
    return np.array(angles)


def test_raised_front_wheels_lower_the_middle_wheels_and_the_carriers_stay_parallel():
    """Chassis held, front wheels pressed onto a block delta above them, middle wheels
    hanging, every motor braking a 1 N m torque on its wheel (the carriers carry it)."""
    delta = 0.02
    m = _rover_model("parallel", ground=delta)
    d = mujoco.MjData(m)
    geom = read_geometry(m, names.PREFIX)
    wheels = [m.body(names.scoped(w)).id for w in names.WHEEL_JOINTS]
    mujoco.mj_forward(m, d)
    home = d.xpos[wheels].copy()
    for i, b in enumerate(wheels):
        d.xfrc_applied[b, 2] = -10.0 if i in (0, 3) else 0.0  # press the front wheels down
        d.xfrc_applied[b, 4] = 1.0  # about the axle; the motor (ctrl 0) holds against it
    for _ in range(1500):
        mujoco.mj_step(m, d)
    assert not d.warning.number.any()
    rise = d.xpos[wheels, 2] - home[:, 2]
    a_f, a_m = geom.front[0] - geom.pivot[0], geom.pivot[0] - geom.middle[0]
    for front, middle in ((0, 1), (3, 4)):
        assert 0.018 < rise[front] < delta  # on the block (less its soft-contact sinkage)
        assert rise[middle] == pytest.approx(-rise[front] * a_m / a_f, abs=1e-6)
    torque = d.actuator_force
    assert np.abs(torque).min() > 0.99  # the carriers carry the braking torque
    assert _carrier_angles(m, d).max() < 1e-3
    # smac.kinematics from the measured angles (chassis held level: beta = 0)
    s = {n: d.sensordata[m.sensor_adr[m.sensor(names.scoped(n)).id]] for n in names.SENSOR_BOGIE}
    phis, theta = [s["bogie_left_angle"], s["bogie_right_angle"]], s["bogie_rear_angle"]
    c = d.xpos[wheels][:, [0, 2]]
    for k, phi in enumerate(phis):
        np.testing.assert_allclose(
            c[3 * k] - c[3 * k + 1], front_relative(geom, 0.0, phi), atol=1e-9
        )
        back = back_relative(geom, 0.0, phi, theta, k)
        np.testing.assert_allclose(c[3 * k + 2] - c[3 * k + 1], back, atol=1e-9)


@pytest.mark.parametrize("suspension", SUSPENSIONS)
def test_absolute_wheel_rate_is_encoder_rate_minus_the_mount_pitch_rate(suspension):
    """SPEC section 5 against MuJoCo's world angular velocity of the wheel bodies, at
    random poses and rates of the chassis and bogies: omega = joint rate - d/dt(mount
    pitch), the mount pitch from smac.kinematics.mount_pitch with the geometry read off
    the model (the front and middle motors pitch with the bogie on plain hinges, with the
    chassis on the parallelogram's carriers). On plain hinges the rear bogie's roll theta
    tilts the back axles, which then see the chassis pitch rate times cos(theta); the
    parallelogram's back carriers keep them level (SPEC's formula is exact there)."""
    sim = Simulation(_config(suspension))
    m, d, geom = sim.model, sim.data, sim.geometry
    assert geom.mount_phi == pytest.approx(1.0 if suspension == "hinge" else 0.0, abs=1e-12)
    rng = np.random.default_rng(2)
    root_dof = m.jnt_dofadr[m.joint(names.ROOT_ATTACHED).id]
    bogies = [m.joint(names.scoped(n)) for n in names.BOGIES]
    wheel_dofs = [m.jnt_dofadr[m.joint(names.scoped(n)).id] for n in names.WHEEL_JOINTS]
    for _ in range(20):
        beta, phi_l, phi_r, theta = rng.uniform(-0.5, 0.5, 4)
        d.qpos[sim.root_qpos + 3 : sim.root_qpos + 7] = [np.cos(beta / 2), 0, -np.sin(beta / 2), 0]
        d.qvel[:] = 0.0
        beta_rate = rng.uniform(-1, 1)
        d.qvel[root_dof + 4] = -beta_rate  # world angular velocity about -y: nose up
        phi_rate = rng.uniform(-1, 1, 2)
        for joint, q, v in zip(bogies, (phi_l, phi_r, theta), (*phi_rate, rng.uniform(-1, 1))):
            d.qpos[joint.qposadr[0]], d.qvel[joint.dofadr[0]] = q, v
        follow_couplings(m, d)
        joint = rng.uniform(-3, 3, 6)
        d.qvel[wheel_dofs] = joint
        mujoco.mj_forward(m, d)
        back_tilt = np.cos(theta) if suspension == "hinge" else 1.0
        mount = [  # mount_pitch is linear in (beta, phi): its rate is mount_pitch of the rates
            mount_pitch(geom, beta_rate, rate, p) * (back_tilt if p == "back" else 1.0)
            for rate in phi_rate
            for p in POSITIONS
        ]
        np.testing.assert_allclose(sim.readouts().wheel_rate_world, joint - mount, atol=1e-9)


def _wheel_contact_forces(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """(normal, traction) world z and x force of the ground on each wheel, N, from
    MuJoCo's contacts."""
    m, d = sim.model, sim.data
    normal, traction = np.zeros(6), np.zeros(6)
    f = np.zeros(6)
    for c in range(d.ncon):
        con = d.contact[c]
        bodies = m.geom_bodyid[[con.geom1, con.geom2]]
        for i, b in enumerate(sim.wheel_body):
            if b in bodies:
                mujoco.mj_contactForce(m, d, c, f)
                # mj_contactForce gives the force on geom2 in the contact frame (rows).
                world = con.frame.reshape(3, 3).T @ f[:3] * (1.0 if bodies[1] == b else -1.0)
                normal[i] += world[2]
                traction[i] += world[0]
    return normal, traction


def _load_transfer(suspension: str):
    """The rover on flat carpet driving at its speed, pulled back on the chassis by F:
    slopes over F of (N_front - N_middle) and of (T_front + T_middle), per side."""
    scenario = _config(suspension)
    sim = Simulation(scenario)
    sim.settle(250)
    cmd = np.full(6, scenario.rover.speed / sim.geometry.wheel_radius)
    pulls = np.array([0.0, 6.0, 12.0])
    rows = []
    for pull in pulls:
        sim.data.xfrc_applied[sim.chassis_id, 0] = -pull
        samples = []
        for k in range(int(1.5 / scenario.control_dt)):
            sim.step(cmd, scenario.substeps)
            if k * scenario.control_dt >= 0.75:  # past the transient
                samples.append(_wheel_contact_forces(sim))
        rows.append(np.mean(samples, axis=0))
    normal, traction = np.array(rows).transpose(1, 0, 2)  # (2, pulls, 6)
    assert traction.sum(axis=1) == pytest.approx(pulls, abs=0.05)  # the wheels pull F
    split = np.polyfit(pulls, normal[:, [0, 3]] - normal[:, [1, 4]], 1)[0]
    bogie_traction = np.polyfit(pulls, traction[:, [0, 3]] + traction[:, [1, 4]], 1)[0]
    return sim, split, bogie_traction


def test_parallel_bogie_does_not_transfer_load_under_traction():
    _, split, _ = _load_transfer("parallel")
    assert np.abs(split).max() <= 0.05


def test_hinge_bogie_transfers_load_as_its_pivot_height_predicts():
    """Moment balance of a hinged bogie about its pivot, at height H above the contacts and
    wheelbase L: (L/2)(N_f - N_m) = -H (T_f + T_m), so the split changes by
    -(2H/L) d(T_f + T_m)/dF (about -0.26 N/N per side here)."""
    sim, split, bogie_traction = _load_transfer("hinge")
    g = sim.geometry
    height = g.pivot[1] - (g.front[1] - g.wheel_radius)
    predicted = -2 * height / g.l_front * bogie_traction
    np.testing.assert_allclose(split, predicted, rtol=0.03)
    assert (-0.3 < split).all() and (split < -0.2).all()
