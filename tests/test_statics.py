"""The quasi-static model (smac.statics) against MuJoCo's contact forces on the rover, at
rest and rolling slowly, on a slope and at a step, on both suspensions; its optimal torque
distribution against a brute-force bisection."""

import math

import numpy as np
import pytest

from rover_sim.scene import scenario_file
from rover_sim.scene.geometry import read_masses
from rover_sim.scene.names import PREFIX
from rover_sim.sim.contacts import WheelContacts
from rover_sim.sim.runner import ClosedLoop
from rover_sim.sim.simulation import Simulation
from smac.statics import Configuration, QuasiStatic

TOLERANCE = 0.05  # of the rover's weight: the figure for the normal forces


def tilt(sim: Simulation, angle: float) -> None:
    """A slope of ``angle`` rising ahead: flat ground under gravity tilted by it."""
    sim.model.opt.gravity[:] = 9.81 * np.array([-math.sin(angle), 0.0, -math.cos(angle)])


def measured(sim: Simulation, angle: float = 0.0):
    """The model's inputs and MuJoCo's normal forces, in the frame where gravity is -z
    (the world turned by the slope ``angle``): the configuration, each wheel's contact
    angle and traction, and its normal force. A wheel touching at two points (a step's
    edge and face) gets the one contact angle at which its resultant force and the
    moment about its axle are N n + T t with T = moment / r."""
    force, traction = WheelContacts(sim.model, sim.wheel_body).wheel_forces(sim.data)
    c, s = math.cos(angle), math.sin(angle)
    force = force @ np.array([[c, s], [-s, c]])  # rotated by +angle
    normal = np.sqrt(np.maximum((force**2).sum(axis=1) - traction**2, 0.0))
    gamma = np.arctan2(force[:, 1], force[:, 0]) - np.arctan2(normal, traction)
    r = sim.readouts()
    bogie = r.bogie
    config = Configuration(float(r.chassis[2]) + angle, (bogie[0], bogie[1]), bogie[2])
    return config, gamma, traction, normal


def model(sim: Simulation) -> QuasiStatic:
    return QuasiStatic(sim.geometry, read_masses(sim.model, PREFIX))


def worst_error(sim: Simulation, angle: float = 0.0) -> float:
    """The largest |model - MuJoCo| normal force over the wheels, over the weight."""
    config, gamma, traction, normal = measured(sim, angle)
    qs = model(sim)
    predicted, _ = qs.normals_for(config, gamma, traction)
    return float(np.abs(predicted - normal).max() / qs.weight)


@pytest.mark.parametrize("suspension", ["parallel", "hinge"])
@pytest.mark.parametrize("angle", [0.0, 0.25])
def test_at_rest_on_a_slope_the_model_gives_mujocos_normal_forces(suspension, angle):
    sim = Simulation(scenario_file.load("step_carpet", [f"rover.suspension={suspension}"]))
    tilt(sim, angle)
    sim.settle(1500)
    assert worst_error(sim, angle) < TOLERANCE


def rolling(overrides: list[str], angle: float, seconds: float):
    """A fixed-speed run's loop, on a slope of ``angle``, after every control step until
    ``seconds``: its simulation (the forces of the step just taken)."""
    loop = ClosedLoop(scenario_file.load("step_carpet", ["controller.estimator=false", *overrides]))
    tilt(loop.sim, angle)
    cmd = np.full(6, loop.scenario.rover.speed / loop.sim.geometry.wheel_radius)
    while loop.sim.time < seconds:
        loop.observe()
        loop.advance(cmd)
        yield loop.sim


@pytest.mark.parametrize("suspension", ["parallel", "hinge"])
def test_rolling_slowly_up_a_slope_the_model_gives_mujocos_normal_forces(suspension):
    sets = ["terrain.type=flat", f"rover.suspension={suspension}"]
    errors = [worst_error(sim, 0.2) for sim in rolling(sets, 0.2, 3.0) if sim.time > 1.0]
    assert max(errors) < TOLERANCE


def windows(sim: Simulation, seconds: float, every: int = 50):
    """Fixed speed, one physics step at a time, for ``seconds``: per window of ``every``
    steps (0.1 s), the contact angles and the largest error of the model's normal forces
    against MuJoCo's, over the weight, from the means of both's inputs. The means, because at
    a step's face a wheel chatters, its contact forces anything from zero to twice their
    mean from one step to the next, while over 0.1 s they hold the rover."""
    contacts = WheelContacts(sim.model, sim.wheel_body)
    qs = model(sim)
    cmd = np.full(6, sim.scenario.rover.speed / sim.geometry.wheel_radius)
    while sim.time < seconds:
        force, traction, pose = np.zeros((6, 2)), np.zeros(6), np.zeros(4)
        for _ in range(every):
            sim.step(cmd, 1)
            f, t = contacts.wheel_forces(sim.data)
            r = sim.readouts()
            force, traction, pose = force + f, traction + t, pose + [r.chassis[2], *r.bogie]
        force, traction, pose = force / every, traction / every, pose / every
        normal = np.sqrt(np.maximum((force**2).sum(axis=1) - traction**2, 0.0))
        gamma = np.arctan2(force[:, 1], force[:, 0]) - np.arctan2(normal, traction)
        config = Configuration(pose[0], (pose[1], pose[2]), pose[3])
        predicted, _ = qs.normals_for(config, gamma, traction)
        yield gamma, float(np.abs(predicted - normal).max() / qs.weight)


def test_at_the_step_the_model_gives_mujocos_normal_forces():
    # The front wheels pushed up the 8 cm face, their contact angles from 90 degrees down.
    sim = Simulation(
        scenario_file.load("step_carpet", ["rover.start_jitter=0", "rover.start_x=0.15"])
    )
    sim.settle(500)
    errors = [error for gamma, error in windows(sim, 5.0) if min(gamma[0], gamma[3]) > 0.3]
    assert len(errors) > 25  # 0.1 s windows with the front wheels on the face
    assert max(errors) < TOLERANCE


def test_traction_optimal_needs_the_least_friction_a_bisection_finds():
    sim = Simulation(scenario_file.load("step_carpet", ["rover.suspension=hinge"]))
    qs = model(sim)
    config = Configuration(0.1, (0.3, -0.05), 0.02)
    gamma = np.array([0.9, 0.1, 0.1, 0.6, 0.1, 0.0])  # the front wheels at faces
    best = qs.traction_optimal(config, gamma, forward=2.0)
    a, b = qs.equations(config, gamma, 2.0)
    u = np.concatenate([best.normal, best.traction])
    np.testing.assert_allclose(a @ u, b, atol=1e-6 * qs.weight)
    assert best.ratio == pytest.approx(np.max(np.abs(best.traction) / best.normal))
    # Brute force: the least mu for which |T_i| <= mu N_i is feasible, bisected.
    low, high = 0.0, 5.0
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if feasible(a, b, mid) else (mid, high)
    assert best.ratio == pytest.approx(high, abs=1e-8)
    # Spending less friction than the optimum is infeasible, and any other equilibrium
    # (the least-torque one) needs at least as much.
    power = qs.power_optimal(config, gamma, 2.0, mu_limit=10.0)
    assert power is not None and power.ratio >= best.ratio - 1e-9


def feasible(a, b, mu) -> bool:
    from scipy.optimize import linprog

    eye = np.eye(6)
    a_ub = np.vstack([np.hstack([-mu * eye, eye]), np.hstack([-mu * eye, -eye])])
    bounds = [(1e-3 * b[1], None)] * 6 + [(None, None)] * 6
    res = linprog(np.zeros(12), a_ub, np.zeros(12), a, b, bounds, method="highs")
    return res.status == 0


def test_the_kept_program_answers_as_a_fresh_one_after_other_problems():
    # traction_optimal keeps its HiGHS model between calls and changes only its
    # coefficients: after a different problem, and after one with no solution (a torque
    # limit too low to hold the rover on the slope), it must still give a fresh model's.
    qs = model(Simulation(scenario_file.load("step_carpet")))
    config = Configuration(0.1, (0.3, -0.05), 0.02)
    faces = np.array([0.9, 0.1, 0.1, 0.6, 0.1, 0.0])
    fresh = model(Simulation(scenario_file.load("step_carpet"))).traction_optimal(
        config, faces, 2.0, 1.5
    )
    qs.traction_optimal(config, np.zeros(6), 0.0, 1.5)
    assert qs.traction_optimal(config, faces, 2.0, 0.01) is None
    kept = qs.traction_optimal(config, faces, 2.0, 1.5, start=fresh)
    assert kept.ratio == pytest.approx(fresh.ratio, abs=1e-9)
    a, b = qs.equations(config, faces, 2.0)  # the optimum's forces need not be unique
    np.testing.assert_allclose(a @ np.r_[kept.normal, kept.traction], b, atol=1e-6 * qs.weight)
