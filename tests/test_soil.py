"""The wheel–soil model (SPEC section 8) against adaptive quadrature, its contract, and
its integration into a MuJoCo scene."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import quad

from rover_sim.scene import arena, materials, names, scenario_file, soil
from rover_sim.scene.config import ScenarioError
from rover_sim.scene.materials import SAND, SLACK_SAND
from rover_sim.sim.simulation import Simulation
from rover_sim.studies.rig import rover_wheel

WHEEL, WEIGHT, _ = rover_wheel()
R, B = WHEEL.radius, WHEEL.width
LOAD = WEIGHT / 6
# Soils beyond the presets: a cohesive one with n < 1, a firm one with small K.
CLAY = soil.SoilParams(n=0.5, kc=13.19e3, kphi=692.15e3, c=4.14e3, phi=math.radians(13), K=0.006)
FIRM = dataclasses.replace(SAND, K=0.003, phi=0.66)
SOILS = {"sand": SAND, "slack_sand": SLACK_SAND, "clay": CLAY, "firm": FIRM}


def reference(p, z, s):
    """(W, DP, T) of SPEC section 8 by adaptive quadrature, written from the SPEC."""
    t1 = math.acos(1 - z / R)
    tm = (p.a0 + p.a1 * s) * t1
    n = p.n + p.n1 * s

    def sigma(t):
        ts = t if t >= tm else t1 - t / tm * (t1 - tm)
        return (p.kc / B + p.kphi) * R**n * max(math.cos(ts) - math.cos(t1), 0.0) ** n

    def tau(t):
        j = R * ((t1 - t) - (1 - s) * (math.sin(t1) - math.sin(t)))
        return (p.c + sigma(t) * math.tan(p.phi)) * math.copysign(1 - math.exp(-abs(j) / p.K), j)

    kw = {"points": [tm], "limit": 200, "epsabs": 0.0, "epsrel": 1e-10}
    w = R * B * quad(lambda t: sigma(t) * math.cos(t) + tau(t) * math.sin(t), 0, t1, **kw)[0]
    dp = R * B * quad(lambda t: tau(t) * math.cos(t) - sigma(t) * math.sin(t), 0, t1, **kw)[0]
    torque = R * R * B * quad(tau, 0, t1, **kw)[0]
    return np.array([w, dp, torque])


def relative_error(got, want):
    """Per output; where DP and T cross zero they are compared to 5 % of W and of r W."""
    scale = np.maximum(np.abs(want), [0.0, 0.05 * abs(want[0]), 0.05 * R * abs(want[0])])
    return np.abs(np.asarray(got) - want) / scale


@pytest.mark.parametrize("name", SOILS)
def test_quadrature_matches_adaptive_quadrature(name):
    """Within 0.5 % driving (the reference model); braking (the signed-shear extension),
    where the shear changes sign inside the contact and its kink falls between nodes,
    within 3 %."""
    p = SOILS[name]
    rng = np.random.default_rng(1)
    for z, s in zip(rng.uniform(2e-4, 0.05, 12), rng.uniform(-0.9, 0.95, 12)):
        got = np.array(soil.steady_wheel(p, R, B, np.array([z]), np.array([s])))[:, 0]
        tolerance = 5e-3 if s >= 0 else 3e-2
        assert relative_error(got, reference(p, z, s)).max() < tolerance, (z, s)


@pytest.mark.parametrize("name", SOILS)
def test_table_matches_adaptive_quadrature(name):
    """What a physics step uses, for sinkage from 0.5 mm to the axle."""
    p = SOILS[name]
    table = soil.SteadyTable(p, R, B)
    rng = np.random.default_rng(2)
    z, s = rng.uniform(5e-4, R, 12), rng.uniform(-1.0, 1.0, 12)
    values, _ = table(z, s)
    for k in range(len(z)):
        tolerance = 5e-3 if s[k] >= 0 else 3e-2
        assert relative_error(values[k], reference(p, z[k], s[k])).max() < tolerance, (z[k], s[k])


def test_table_slopes_are_the_derivative_in_slip():
    table = soil.SteadyTable(SAND, R, B)
    z, s, h = np.full(3, 0.011), np.array([-0.29, 0.11, 0.61]), 1e-4  # mid-cell slips
    _, slopes = table(z, s)
    ahead, _ = table(z, s + h)
    behind, _ = table(z, s - h)
    np.testing.assert_allclose(slopes, (ahead - behind) / (2 * h), rtol=1e-6)


def test_slip_ratio_is_spec_section_5():
    rim, v = (
        np.array([1.0, 0.8, 1.0, -1.0, 0.0, 0.0, 1.0]),
        np.array([0.8, 1.0, 0.0, -0.8, 1.0, 0, -1]),
    )
    np.testing.assert_allclose(soil.slip_ratio(rim, v), [0.2, -0.2, 1.0, -0.2, -1.0, 0.0, 1.0])


def wrench(center_z, vx, omega, vz=0.0, ground_z=0.0, slope=0.0, p=SAND):
    w = soil.WheelSoil(p, R, B)
    force, torque = w.wrench(
        np.array([[0.0, center_z]]),
        np.array([[vx, vz]]),
        np.array([omega]),
        np.array([ground_z]),
        np.array([slope]),
    )
    return force[0], torque[0], w


def test_driving_wheel_signs_and_values():
    """Driving forward at 30 % slip: pulled forward, held up, its rotation resisted; the
    force is the model's W and DP."""
    z, s, v = 0.011, 0.3, 0.03
    force, torque, w = wrench(R - z, v, v / (R * (1 - s)))
    want = reference(SAND, z, s)
    assert force[0] > 0 and force[1] > 0 and torque < 0
    np.testing.assert_allclose([force[1], force[0], -torque], want, rtol=5e-3)
    assert w.slip[0] == pytest.approx(s) and w.sinkage[0] == pytest.approx(z)


def test_reversing_mirrors_the_model():
    ahead, t_ahead, _ = wrench(R - 0.011, 0.03, 0.6)
    back, t_back, _ = wrench(R - 0.011, -0.03, -0.6)
    np.testing.assert_allclose(back, [-ahead[0], ahead[1]])
    assert t_back == pytest.approx(-t_ahead)


def test_out_of_soil_and_over_rigid_ground_give_nothing():
    for kwargs in ({"center_z": R + 0.001}, {"center_z": R - 0.01, "ground_z": np.nan}):
        force, torque, w = wrench(vx=0.03, omega=0.6, **kwargs)
        assert not force.any() and torque == 0.0
        assert w.drag_x[0] == 0.0 and w.drag_spin[0] == 0.0


def test_wheel_at_rest_is_held_up_without_shear():
    """Slip is defined (0) at rest; drawbar pull and torque have faded out."""
    force, torque, w = wrench(R - 0.011, 0.0, 0.0)
    assert np.isfinite([*force, torque]).all()
    assert abs(force[0]) < 1e-5 and abs(torque) < 1e-6 and w.slip[0] == 0.0
    assert force[1] == pytest.approx(reference(SAND, 0.011, 0.0)[0], rel=5e-3)


def test_normal_damping_acts_only_while_sinkage_changes():
    still, _, _ = wrench(R - 0.011, 0.03, 0.6)
    sinking, _, _ = wrench(R - 0.011, 0.03, 0.6, vz=-0.01)
    assert sinking[1] - still[1] == pytest.approx(SAND.damping * 0.01)
    rising, _, _ = wrench(R - 0.0005, 0.03, 0.6, vz=1.0)
    assert rising[1] == 0.0  # the soil never pulls the wheel down


def test_slope_rotates_the_wrench():
    """On a slope the model acts along its normal and tangent, with the sinkage measured
    along the normal."""
    a = math.radians(15)
    flat, t_flat, _ = wrench(R - 0.011, 0.03, 0.6)
    # The same wheel state in the slope's frame: center at normal distance r − z.
    center_z = (R - 0.011) / math.cos(a)
    tilted, t_tilted, _ = wrench(
        center_z, 0.03 * math.cos(a), 0.6, vz=0.03 * math.sin(a), slope=math.tan(a)
    )
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(tilted, rot @ flat, rtol=1e-9, atol=1e-12)
    assert t_tilted == pytest.approx(t_flat)


@pytest.mark.parametrize(("vx", "rim"), [(0.03, 0.04), (0.03, 0.02), (-0.05, -0.06), (0.01, 0.011)])
def test_drags_are_the_derivatives_above_fade_speed(vx, rim):
    _, _, w = wrench(R - 0.011, vx, rim / R)
    h = 1e-6
    f0, t0, _ = wrench(R - 0.011, vx, rim / R)
    f1, _, _ = wrench(R - 0.011, vx + h, rim / R)
    _, t2, _ = wrench(R - 0.011, vx, (rim + h) / R)
    assert w.drag_x[0] == pytest.approx(-(f1[0] - f0[0]) / h, rel=1e-3)
    assert w.drag_spin[0] == pytest.approx(-(t2 - t0) / (h / R), rel=1e-3)


def test_known_behaviour_of_the_presets():
    """Drawbar pull rises with slip; sinkage grows with slip only with slip-sinkage."""
    slips = np.linspace(0.0, 0.9, 10)
    for p in (SAND, SLACK_SAND):
        z = np.array([soil.equilibrium_sinkage(p, R, B, LOAD, s) for s in slips])
        w, dp, _ = soil.steady_wheel(p, R, B, z, slips)
        np.testing.assert_allclose(w, LOAD, rtol=1e-9)
        assert (np.diff(dp) > 0).all()
        if p.n1 > 0:
            assert (np.diff(z) > 0).all()
    # Slack sand is worse: less pull at every slip.
    zs = [[soil.equilibrium_sinkage(p, R, B, LOAD, s) for s in slips] for p in (SAND, SLACK_SAND)]
    pulls = [
        soil.steady_wheel(p, R, B, np.array(z), slips)[1] for p, z in zip((SAND, SLACK_SAND), zs)
    ]
    assert (pulls[1] < pulls[0]).all()


def test_soil_surface_marks_soil_segments():
    ground = np.array([[-1.0, 0.0], [0.5, 0.0], [0.5, 0.06], [0.8, 0.06], [0.8, 0.0], [2.0, 0.0]])
    surface = soil.SoilSurface(ground, np.array([True, False, False, False, True]))
    z, slope = surface.at(np.array([0.0, 0.6, 1.0, 5.0]))
    assert z[0] == 0.0 and np.isnan(z[1]) and z[2] == 0.0 and z[3] == 0.0
    assert not slope.any()


def test_soil_segments_of_the_scenarios():
    scenario = scenario_file.load("step_sand")
    ground = arena.build_track(scenario).grounds[0]
    mask = arena.soil_segments(scenario, ground)
    kinds = arena.segment_kinds(ground)
    assert mask.any()
    assert all(m == (k == "ground") for m, k in zip(mask, kinds))
    assert not arena.soil_segments(scenario_file.load("step_carpet"), ground).any()
    coulomb = scenario_file.load("step_sand", ["ground.material=coulomb_sand"])
    assert not arena.soil_segments(coulomb, ground).any()
    # A wall of soil cannot be climbed: a sand step with a sand top is refused.
    sand_step = scenario_file.load("step_carpet", ["ground.material=sand"])
    with pytest.raises(ScenarioError, match="rises onto soil"):
        arena.soil_segments(sand_step, arena.build_track(sand_step).grounds[0])


def compiled(scenario):
    scene = arena.build(scenario)
    return mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())


def test_wheels_have_no_contact_with_soil_but_with_rigid_obstacles():
    model = compiled(scenario_file.load("step_sand"))
    soil_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "soil")
    wheels = {
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.scoped(w))
        for w in names.WHEEL_JOINTS
    }
    excluded = {
        frozenset(p) for p in zip(model.exclude_signature >> 16, model.exclude_signature & 0xFFFF)
    }
    assert excluded == {frozenset((soil_body, w)) for w in wheels}
    geom_body = model.geom_bodyid
    terrain = [g for g in range(model.ngeom) if (model.geom_conaffinity[g] & 1)]
    assert {geom_body[g] for g in terrain} == {0, soil_body}  # the brick is a world geom
    # Nothing is soil on carpet: no soil body, no exclusions.
    carpet = compiled(scenario_file.load("step_carpet"))
    assert carpet.nexclude == 0


def rover_on_soil(scenario):
    """The rover on soil as a run steps it (``Simulation``: the soil's wrench applied
    between mj_step1 and mj_step2 of every physics step, the PI wheel drives); ``run``
    returns qvel at every physics step."""
    sim = Simulation(scenario)
    rows = []
    sim.step_hooks.append(lambda s: rows.append(s.data.qvel.copy()))

    def run(seconds, rate):
        rows.clear()
        sim.step(np.full(6, rate), int(round(seconds / sim.model.opt.timestep)))
        return np.array(rows)

    return sim.model, sim.data, sim.soil, run


@pytest.mark.parametrize("speed", [0.01, 0.03])
def test_rover_rolls_smoothly_on_firm_soil(speed):
    """A firm soil (K = 3 mm) makes the slip drags stiff: without the implicit treatment a
    bogie and its wheels ring at the step rate. With it the flat run settles to a steady
    roll, at the slip where the wheels' drawbar pulls cancel. On the plain hinges: the
    parallelogram's coupled carrier joints chatter at about 0.02 rad/s on firm soil (their
    couplings are soft equality constraints against stiff drags), which would hide what
    this test is about."""
    overrides = ["ground.soil.K=0.003", "ground.soil.phi=0.66", "rover.suspension=hinge"]
    # the brick 10 cm further on than the scenario's: the front wheel stays on the flat
    scenario = scenario_file.load("step_sand", [*overrides, "terrain.x=0.5"])
    model, data, forces, run = rover_on_soil(scenario)
    run(1.5, 0.0)  # put down on soil and held, the rover sinks in and rocks to rest
    x0 = data.qpos[0]
    at_rest = run(2.0, 0.0)
    # ... and stays: it may rock by a tenth of a millimetre (the chassis' center of mass
    # sits ahead of the middle axles) but not creep: under 0.1 mm/s on average, and under
    # 1 mm/s (a tenth of the slowest speed) at any time.
    assert abs(data.qpos[0] - x0) < 2e-4 and np.abs(at_rest[-50:, 0]).max() < 1e-3
    qvel = run(4.0, speed / R)
    tail = qvel[-250:]
    assert np.ptp(tail, axis=0).max() < 1e-3  # no ringing, steady
    assert tail[-1, 0] > 0.5 * speed
    assert abs(forces.pull.sum()) < 0.05 * LOAD  # the pulls balance on the flat
    assert np.isfinite(model.dof_damping).all()


def test_ground_soil_table_overrides_the_preset_key_by_key(tmp_path):
    scenario = scenario_file.load("step_sand", ["ground.soil.K=0.02", "ground.soil.n1=0.2"])
    model = scenario.ground.surface().soil
    assert (model.K, model.n1) == (0.02, 0.2)
    assert dataclasses.replace(model, K=SAND.K, n1=SAND.n1) == SAND
    # The resolved file spells out the whole table and reloads to the same scenario.
    out = tmp_path / "resolved.toml"
    out.write_text(scenario_file.dumps(scenario))
    assert "[ground.soil]" in out.read_text()
    assert scenario_file.to_dict(scenario_file.load(out)) == scenario_file.to_dict(scenario)
    # No soil, no table.
    assert "[ground.soil]" not in scenario_file.dumps(scenario_file.load("step_carpet"))


def test_a_full_soil_table_makes_any_ground_soil():
    table = {k: v for k, v in SAND.as_table().items() if k in ("n", "kc", "kphi", "c", "phi", "K")}
    scenario = scenario_file.from_dict({"ground": {"material": "wood", "soil": table}})
    assert scenario.ground.surface().soil == SAND
    assert scenario.ground.surface().friction == materials.MATERIALS["wood"].friction


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        (["ground.soil.phi=3"], "ground.soil.phi: expected a value in [0, 1.2]"),
        (["ground.soil.K=true"], "ground.soil.K: expected a number"),
        (["ground.soil.kappa=1"], "ground.soil.kappa: unknown key; allowed: n, kc, kphi"),
        (["ground.soil=3"], "ground.soil: expected a table"),
        (["ground.material=carpet", "ground.soil.phi=0.5"], "'carpet' has no soil model"),
    ],
)
def test_bad_soil_tables_name_the_key(overrides, fragment):
    with pytest.raises(ScenarioError) as err:
        scenario_file.load("step_sand", overrides)
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_coulomb_presets_are_kept_for_comparison():
    for name in ("coulomb_sand", "coulomb_slack_sand"):
        coulomb, soil_ground = materials.MATERIALS[name], materials.MATERIALS[name[8:]]
        assert coulomb.soil is None and soil_ground.soil is not None
        assert dataclasses.replace(soil_ground, soil=None) == coulomb


def test_reset_restores_the_model_damping():
    model, data, forces, run = rover_on_soil(scenario_file.load("step_sand"))
    base = model.dof_damping.copy()
    run(0.2, 0.3 / R)
    assert (model.dof_damping > base).any()
    forces.reset()
    np.testing.assert_array_equal(model.dof_damping, base)
