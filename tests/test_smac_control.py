"""SMAC wheel-speed kinematics on an exact rover rolling without slip (no MuJoCo)."""

import numpy as np
import pytest

from smac.control import SmacController, side_displacements
from smac.geometry import RoverGeometry
from smac.kinematics import place_on_path
from smac.measurement import Measurement

GEOM = RoverGeometry(0.065, (0.12, -0.03), (0.24, -0.05), (0.0, -0.05), (-0.24, 0.0), 0.18, -0.05)
R, V, RATE = GEOM.wheel_radius, 0.03, 50.0
RAMP = (0.55, 0.85)  # x range of a ramp of slope 0.5 in the wheel-centre path
SLOPE = 0.5


def ramp_path():
    x = np.array([-1.0, RAMP[0], RAMP[1], 3.0])
    z = R + np.array([0.0, 0.0, SLOPE * (RAMP[1] - RAMP[0]), SLOPE * (RAMP[1] - RAMP[0])])
    return x, z


def drive(path, distance=1.1):
    """Roll the exact rover (middle wheel at V), feed the controller noise-free
    measurements. Returns wheel x (T, 3), SMAC commands (T, 6) and the true no-slip
    speeds (T, 3) of front, middle, back when the front wheel moves at V."""
    px, pz = path
    s_cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(px), np.diff(pz)))]
    s0 = float(np.interp(0.0, px, s_cum))
    ctrl = SmacController(GEOM, V, 1.0 / RATE)
    angle, beta, prev = np.zeros(6), 0.0, None
    cmds, wheels = [], []
    for i in range(int(distance / V * RATE)):
        pl = place_on_path(
            GEOM, path, float(np.interp(s0 + V * i / RATE, s_cum, px)), beta_hint=beta
        )
        beta = pl.beta
        cur = np.array([pl.front, pl.middle, pl.back])
        if prev is not None:
            angle += np.tile(np.hypot(*(cur - prev).T), 2) / R
        prev = cur
        meas = Measurement(
            i / RATE, pl.beta, np.array([pl.phi, pl.phi, 0.0]), angle.copy(), np.zeros(6)
        )
        cmds.append(ctrl.command(meas))
        wheels.append(cur)
    wheels = np.array(wheels)
    step = np.hypot(*np.moveaxis(np.diff(wheels, axis=0), -1, 0))  # (T-1, 3) path displacements
    ideal = V * step / step[:, :1] / R  # the front wheel at V, the others in proportion
    return wheels[:-1, :, 0], np.array(cmds)[:-1], ideal


@pytest.fixture(scope="module")
def ramp_run():
    return drive(ramp_path())


def test_commands_match_no_slip_speeds_on_flat_ground(ramp_run):
    x, cmd, ideal = ramp_run
    flat = (x[:, 0] < RAMP[0] - R) & (np.arange(len(x)) > 10)
    assert flat.sum() > 200
    np.testing.assert_allclose(cmd[flat][:, :3], ideal[flat], rtol=0.01)
    np.testing.assert_allclose(cmd[flat][:, 3:], ideal[flat], rtol=0.01)


def test_commands_match_no_slip_speeds_on_slopes_of_the_known_profile(ramp_run):
    x, cmd, ideal = ramp_run
    near_kink = np.any([(np.abs(x - k) < 0.03) for k in RAMP], axis=0).any(axis=1)
    sloped = (x[:, 0] > RAMP[0] + 0.03) & ~near_kink  # the front wheel is on the ramp
    assert sloped.sum() > 300
    # While the front climbs and the others are still on the flat, their speeds differ.
    assert np.ptp(ideal[sloped][:, 1]) > 0.1 * V / R
    np.testing.assert_allclose(cmd[sloped][:, 1:3], ideal[sloped][:, 1:], rtol=0.05)


def test_side_displacements_follow_a_vertical_face():
    path = (np.array([-1, 0.435, 0.435, 3.0]), np.array([R, R, R + 0.08, R + 0.08]))
    d = side_displacements(GEOM, path, (0.435, 0.1), 0.0006, beta_hint=0.05)
    # The front wheel climbing the face drags the middle wheel only a little forward.
    assert d.front == 0.0006 and 0 < d.middle < 0.2 * d.front
    flat = side_displacements(GEOM, path, (0.3, R), 0.0006)
    assert flat.middle == pytest.approx(0.0006) and flat.back == pytest.approx(0.0006)
