"""Kinematics: signs, rigid-body consistency, path placement, and MuJoCo's own bodies."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from rover_sim.scene import arena, names
from rover_sim.scene.config import RoverConfig
from rover_sim.scene.geometry import follow_couplings, read_geometry, rover_geometry
from smac.kinematics import (
    absolute_wheel_angle,
    back_relative,
    front_relative,
    mount_pitch,
    path_z,
    place_on_path,
    point_at_distance,
)
from smac.measurement import POSITIONS, SIDES, WHEELS

GEOM = rover_geometry()
R = GEOM.wheel_radius


def step_path(xs=0.55, h=0.08, r=R):
    a = np.linspace(np.pi, np.pi / 2, 65)
    return np.r_[-2.0, xs - r, xs + r * np.cos(a), 5.0], np.r_[r, r, h + r * np.sin(a), h + r]


def test_zero_angles_match_geometry():
    dx, dz = front_relative(GEOM, 0.0, 0.0)
    assert (dx, dz) == pytest.approx((0.24, 0.0))
    dx, dz = back_relative(GEOM, 0.0, 0.0, 0.0, "left")
    assert (dx, dz) == pytest.approx((-0.24, 0.0))


def test_signs():
    assert front_relative(GEOM, 0.0, 0.1)[1] > 0  # phi > 0: front rises
    assert back_relative(GEOM, 0.1, 0.0, 0.0, "left")[1] < 0  # nose up: back lower
    assert back_relative(GEOM, 0.0, 0.0, 0.1, "left")[1] > 0  # theta > 0: left back rises
    assert back_relative(GEOM, 0.0, 0.0, 0.1, "right")[1] < 0
    # phi > 0 lowers the middle wheel relative to the chassis: back wheel relatively higher
    assert back_relative(GEOM, 0.0, 0.1, 0.0, "left")[1] > 0


def test_rigid_distances_and_vectorized():
    rng = np.random.default_rng(0)
    b, p, t = rng.uniform(-0.5, 0.5, (3, 50))
    fx, fz = front_relative(GEOM, b, p)
    assert np.allclose(np.hypot(fx, fz), GEOM.l_front)
    bx, bz = back_relative(GEOM, b, p, t, "right")
    for i in range(5):
        sx, sz = back_relative(GEOM, float(b[i]), float(p[i]), float(t[i]), 1)
        assert (sx, sz) == pytest.approx((bx[i], bz[i]))
    # beta rotates the whole side rigidly: the back offset's length does not depend on it
    l0 = np.hypot(*back_relative(GEOM, 0.0, p, t, "left"))
    assert np.allclose(np.hypot(*back_relative(GEOM, b, p, t, "left")), l0)


def test_point_at_distance_on_step_and_backwards():
    path = step_path()
    x, z = point_at_distance(path, 0.0, R, 0.24, 1)
    assert (x, z) == pytest.approx((0.24, R))
    x, z = point_at_distance(path, 0.0, R, 0.24, -1)
    assert (x, z) == pytest.approx((-0.24, R))
    # front wheel on the vertical face of the step
    xv = 0.55 - R
    x, z = point_at_distance(path, xv - 0.2396, R, 0.24, 1)
    assert x == pytest.approx(xv)
    assert math.hypot(x - (xv - 0.2396), z - R) == pytest.approx(0.24)
    # beyond the end: the last segment is extended
    x, z = point_at_distance((np.array([0.0, 1.0]), np.array([0.0, 1.0])), 0.5, 0.5, 2.0, 1)
    assert (x, z) == pytest.approx((0.5 + math.sqrt(2), 0.5 + math.sqrt(2)))


@pytest.mark.parametrize("xm", [0.0, 0.2, 0.26, 0.4, 0.485, 0.6, 0.72, 0.75, 1.0])
def test_place_on_path_puts_all_wheels_on_the_step_path(xm):
    path = step_path()
    pl = place_on_path(GEOM, path, xm)
    for x, z in (pl.front, pl.middle, pl.back):
        # on the path: vertical gap 0, or on the vertical face
        assert abs(z - path_z(path, x)) < 1e-6 or abs(x - (0.55 - R)) < 1e-6
    fx, fz = front_relative(GEOM, pl.beta, pl.phi)
    assert (pl.middle[0] + fx, pl.middle[1] + fz) == pytest.approx(pl.front)
    bx, bz = back_relative(GEOM, pl.beta, pl.phi, 0.0, "left")
    assert (pl.middle[0] + bx, pl.middle[1] + bz) == pytest.approx(pl.back, abs=1e-9)


def test_place_on_flat_is_level():
    flat = (np.array([-5.0, 5.0]), np.array([R, R]))
    pl = place_on_path(GEOM, flat, 0.3)
    assert (pl.beta, pl.phi) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_absolute_wheel_angle_removes_the_mount_pitch():
    """SPEC section 5: a wheel that keeps its world orientation while its mount pitches
    nose-up by p reads +p on its encoder (the mount turns backward around it). The front
    and middle mounts pitch with the bogie on plain hinges, with the chassis on the
    parallelogram's carriers."""
    beta, phi = 0.07, -0.03
    hinge, parallel = (dataclasses.replace(GEOM, mount_phi=m) for m in (1.0, 0.0))
    for geom, bogie in ((hinge, beta + phi), (parallel, beta)):
        for position, pitch in (("front", bogie), ("middle", bogie), ("back", beta)):
            assert mount_pitch(geom, beta, phi, position) == pytest.approx(pitch)
            angle = absolute_wheel_angle(geom, 1.0 + pitch, beta, phi, position)
            assert angle == pytest.approx(1.0)
    assert math.isnan(absolute_wheel_angle(GEOM, 1.0, math.nan, 0.0, "middle"))
    with pytest.raises(ValueError):
        mount_pitch(GEOM, 0.0, 0.0, "rear")


@pytest.mark.parametrize("suspension", ("parallel", "hinge"))
def test_kinematics_and_absolute_angles_match_mujoco_over_random_poses(suspension):
    """Wheel centers placed by smac from (beta, phi, theta), and the absolute wheel angles
    from the joint angles, against the compiled model's own bodies (the coupled joints
    following their couplings), with the geometry read off that model."""
    rover = arena.load_rover(RoverConfig(suspension=suspension))
    rover.find("body", names.CHASSIS).add("freejoint", name=names.ROOT)
    model = mujoco.MjModel.from_xml_string(rover.to_xml_string(), rover.get_assets())
    data = mujoco.MjData(model)
    geom = read_geometry(model)
    adr = {n: model.joint(n).qposadr[0] for n in (names.ROOT, *names.BOGIES, *names.WHEEL_JOINTS)}
    body = {w: model.body(f"wheel_{w}").id for w in WHEELS}

    def pose(beta, bogies, wheels):
        data.qpos[:] = 0.0
        q = adr[names.ROOT] + 3  # nose-up beta is a turn about -y
        data.qpos[q : q + 4] = (math.cos(beta / 2), 0.0, -math.sin(beta / 2), 0.0)
        for name, v in zip(names.BOGIES + names.WHEEL_JOINTS, (*bogies, *wheels), strict=True):
            data.qpos[adr[name]] = v
        follow_couplings(model, data)
        mujoco.mj_kinematics(model, data)

    def turn_about_y(wheel):
        rot = data.xmat[body[wheel]].reshape(3, 3)
        return math.atan2(rot[0, 2], rot[0, 0])

    rng = np.random.default_rng(0)
    for trial in range(60):
        beta, theta = rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4) * (trial % 3 > 0)
        phi = rng.uniform(-0.6, 0.6, 2)
        wheels = rng.uniform(-20.0, 20.0, 6)
        pose(beta, (*phi, theta), wheels)
        for k, side in enumerate(SIDES):
            xz = {p: data.xpos[body[f"{p}_{side}"]][[0, 2]] for p in POSITIONS}
            front = front_relative(geom, beta, phi[k])
            back = back_relative(geom, beta, phi[k], theta, side)
            np.testing.assert_allclose(xz["front"] - xz["middle"], front, atol=1e-9)
            np.testing.assert_allclose(xz["back"] - xz["middle"], back, atol=1e-9)
            for i, p in enumerate(POSITIONS):
                if p == "back" and theta != 0.0 and suspension == "hinge":
                    continue  # the rear bogie's roll tilts the back axles off y
                ours = absolute_wheel_angle(geom, wheels[3 * k + i], beta, phi[k], p)
                gap = math.remainder(ours - turn_about_y(f"{p}_{side}"), 2 * math.pi)
                assert gap == pytest.approx(0.0, abs=1e-9)
