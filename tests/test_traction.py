"""The torque controllers (smac.traction): each contact-angle source against an analytic
case, the distribution's torques in equilibrium, and the shipped names through a run."""

import math

import numpy as np
import pytest

from rover_sim.scene import scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.sim.runner import run
from smac.estimator import Estimate, SideEstimate
from smac.measurement import Measurement
from smac.traction import KinematicAngles, ProfileAngles, _solve_link


@pytest.mark.parametrize("g1, g2, a", [(0.6, 0.1, 0.3), (1.4, 0.0, 0.5), (-0.2, 0.3, 0.05)])
def test_the_link_relations_give_back_the_contact_angles_they_were_made_from(g1, g2, a):
    # Two wheels on a link at angle a rolling at v1 along their contact tangents: the
    # speed of the second and the link's turn rate (times its length) follow.
    v1 = 0.03
    v2 = v1 * math.cos(g1 - a) / math.cos(g2 - a)
    w = v1 * math.sin(g1 - a) - v2 * math.sin(g2 - a)
    first, second = _solve_link(v1, v2, w, min_turn=0.01)
    assert first == pytest.approx(g1 - a, abs=1e-9)
    assert second == pytest.approx(g2 - a, abs=1e-9)
    assert _solve_link(v1, v1, 0.0, min_turn=0.01) is None  # no turn: nothing known


def test_kinematic_angles_return_to_the_links_slope_once_the_link_translates():
    # The left bogie turns for a second, its front wheel faster than its middle one (a
    # front wheel climbing), then stops turning while every wheel rolls on at one speed.
    # The relations solved a steep angle for the front wheel while the link turned; once
    # it only translates, both its wheels move along one line: they are at the link's
    # slope, not at the angle the face gave (the overspeed of issue 24 on the smooth step).
    geometry = rover_geometry()
    r, dt, speed = geometry.wheel_radius, 0.02, 0.03
    angles = KinematicAngles(geometry, rolling=0.5 * speed)
    wheel, phi = np.zeros(6), 0.0
    for k in range(300):
        turning = k < 50
        rate = 0.2 if turning else 0.0
        ground = np.full(6, speed)
        ground[0] = 2.0 * speed if turning else speed
        # Joint angles: the absolute rotation (ground speed over r) plus the mount's pitch.
        wheel[[0, 1]] += geometry.mount_phi * rate * dt
        wheel += ground / r * dt
        phi += rate * dt
        meas = Measurement(0.0 + k * dt, 0.0, np.array([phi, 0.0, 0.0]), wheel.copy(), ground / r)
        gamma = angles.update(meas)
        slope = 0.0 + phi + geometry.alpha0  # the left bogie link's world angle
        if k == 49:
            assert gamma[0] - slope > 0.1  # solved: steeper than the link
    np.testing.assert_allclose(gamma[:2], slope, atol=1e-9)


def side(profile, front, middle, back, slope):
    return SideEstimate(0.0, 0.0, front, middle, back, profile, slope, "MEASURED", 1, 1, 0)


def test_profile_angles_are_the_profiled_paths_slope_under_each_wheel():
    geometry = rover_geometry()
    r = geometry.wheel_radius
    # A path rising at 0.2 everywhere; and one with a 5 cm vertical face at x = 0.3,
    # the front wheel half-way up it.
    px = np.array([-1.0, 0.3, 0.3, 1.0])
    pz = np.array([r, r, r + 0.05, r + 0.05])
    slope = side(
        (np.array([-1.0, 1.0]), np.array([-0.2, 0.2])), (0.5, 0.1), (0.25, 0.05), (0.0, 0.0), 0.2
    )
    face = side((px, pz), (0.3, r + 0.02), (0.06, r), (-0.18, r), 0.0)
    gamma = ProfileAngles(geometry, 0.03).path_angles(Estimate(0.0, (slope, face)))
    np.testing.assert_allclose(gamma[:3], math.atan(0.2), atol=1e-9)
    np.testing.assert_allclose(gamma[3:], [math.pi / 2, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("controller", ["torque_dist", "torque_dist_smac", "rtc"])
def test_the_shipped_torque_controllers_hold_the_speed_on_flat_ground(controller):
    scenario = scenario_file.load(
        "step_carpet", ["terrain.type=flat", "duration=4", f"controller.type={controller}"]
    )
    result = run(scenario)
    assert result.summary["control_mode"] == "torque"
    speed = np.diff(result.log["chassis_pose"][:, 0]) / scenario.control_dt
    # After a second to get going, within a third of the commanded 0.03 m/s on average.
    assert abs(speed[50:].mean() - scenario.rover.speed) < scenario.rover.speed / 3
    assert np.isfinite(result.log["wheel_torque_cmd"]).all()


@pytest.mark.parametrize("controller", ["torque_dist_smac", "rtc"])
def test_off_the_top_of_a_face_the_torque_controllers_hold_the_speed(controller):
    # The front wheels meet the 8 cm face after about a second and are pushed up it: the
    # force that did it must not race the rover on from the top (issue 24: 0.1 m/s on
    # average over these 8 s, ten times the command at its peak, before the speed loop
    # knew the mass its wheels accelerate and dropped its integral as the wheels ran ahead).
    scenario = scenario_file.load(
        "step_carpet", ["terrain.x=0.35", "duration=8", f"controller.type={controller}"]
    )
    log = run(scenario).log
    assert log["wheel_center_true"][-1, 0, 1] > 0.1  # the front wheel is up
    t, x = log["t"], log["chassis_pose"][:, 0]
    moving = t > 1.0
    mean = (x[-1] - x[moving][0]) / (t[-1] - t[moving][0])
    assert 0.5 * scenario.rover.speed < mean < 1.5 * scenario.rover.speed
