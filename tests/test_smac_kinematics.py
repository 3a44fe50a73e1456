"""Kinematics: signs, rigid-body consistency and path placement."""

import math

import numpy as np
import pytest

from smac.geometry import RoverGeometry
from smac.kinematics import (
    back_relative,
    front_relative,
    path_z,
    place_on_path,
    point_at_distance,
)

GEOM = RoverGeometry(0.065, (0.12, -0.03), (0.24, -0.05), (0.0, -0.05), (-0.24, 0.0), 0.18, -0.05)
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
