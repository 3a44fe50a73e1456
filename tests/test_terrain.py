"""Terrains and the true wheel-center path."""

import numpy as np
import pytest

from rover_sim.scene import scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.terrain import MAX_PROFILE_POINTS, TERRAINS, StepTerrain, WheelCenterPath
from rover_sim.sim.runner import run

R = rover_geometry().wheel_radius  # m, the model's, as a run uses


def analytic_step_path(x, x_step, h, r):
    """SPEC section 1: flat at r, wall at x_step - r up to h, quarter arc, flat at h + r."""
    z = np.full_like(x, r)
    arc = (x >= x_step - r) & (x <= x_step)
    z[arc] = h + np.sqrt(r**2 - (x[arc] - x_step) ** 2)
    z[x > x_step] = h + r
    return z


def test_sharp_step_path_equals_analytic():
    path = WheelCenterPath(StepTerrain(x=0.5, height=0.08).polyline(-1, 2), R)
    x = np.linspace(-0.5, 1.5, 4001)
    np.testing.assert_allclose(path.height(x), analytic_step_path(x, 0.5, 0.08, R), atol=1e-12)
    wall = path.points[np.abs(path.points[:, 0] - (0.5 - R)) < 1e-12]
    assert wall[:, 1].min() == pytest.approx(R) and wall[:, 1].max() >= 0.08 - 1e-9
    # The polyline is ordered along the curve: arclength grows, x never decreases.
    assert np.all(np.diff(path.points[:, 0]) >= -1e-12)


def test_brick_path_climbs_and_falls_off():
    # A 4 cm brick 12 cm long (h < r): arcs of radius r around both top corners, down to
    # the flat wheel-center height where each arc meets it.
    h, length = 0.04, 0.12
    brick = StepTerrain(x=0.5, height=h, length=length)
    np.testing.assert_array_equal(
        brick.ground_points(), [[0.5, 0.0], [0.5, h], [0.62, h], [0.62, 0.0]]
    )
    path = WheelCenterPath(brick.polyline(-1, 2), R)
    x = np.linspace(-0.5, 1.5, 4001)
    up, down = (h + np.sqrt(np.maximum(R**2 - (x - c) ** 2, 0.0)) for c in (0.5, 0.62))
    top = np.where((x >= 0.5) & (x <= 0.62), h + R, -np.inf)
    expected = np.maximum.reduce([np.full_like(x, R), np.where(x <= 0.5, up, -np.inf), top])
    expected = np.maximum(expected, np.where(x >= 0.62, down, -np.inf))
    np.testing.assert_allclose(path.height(x), expected, atol=1e-12)
    assert StepTerrain(x=0.5, height=h).span() == (0.5, 0.5)  # no length: a step up only
    with pytest.raises(ValueError, match="length"):
        StepTerrain(x=99.0, length=2.0)


@pytest.mark.parametrize("kind", sorted(TERRAINS))
def test_path_keeps_distance_r_from_ground(kind, tmp_path):
    cls = TERRAINS[kind]
    if kind == "profile":
        terrain = cls(points=((0.0, 0.0), (0.5, 0.0), (0.5, 0.04), (0.8, 0.1), (1.2, 0.02)))
    elif kind == "heightmap":
        np.save(tmp_path / "map.npy", np.random.default_rng(3).uniform(0, 0.05, (9, 40)))
        terrain = cls(file=str(tmp_path / "map.npy"), x0=0.5, length=0.8, width=0.6)
    else:
        terrain = cls(x=0.5)
    ground = terrain.polyline(-0.5, 2.0, seed=3)
    path = WheelCenterPath(ground, R)
    # Every path point is at distance >= r from every ground point, and == r from one.
    seg_a, seg_b = ground[:-1], ground[1:]
    pts = path.points[::7]
    ab = seg_b - seg_a
    u = np.clip(np.einsum("pk,sk->ps", pts, ab) - np.einsum("sk,sk->s", seg_a, ab), 0, None)
    u = np.clip(u / np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-18), 0, 1)
    proj = seg_a[None] + u[..., None] * ab[None]
    dist = np.linalg.norm(pts[:, None] - proj, axis=2).min(axis=1)
    # Chords of the 1 mm sampling deviate from the arcs by a few micrometres.
    np.testing.assert_allclose(dist, R, atol=1e-5)


def test_nearest_tangent_on_wall_points_up():
    path = WheelCenterPath(StepTerrain(x=0.5, height=0.08).polyline(-1, 2), R)
    d, t, _ = path.nearest(np.array([[0.5 - R, 0.07], [0.0, R]]))
    np.testing.assert_allclose(d, 0, atol=1e-9)
    np.testing.assert_allclose(t, [[0, 1], [1, 0]], atol=1e-9)


def test_stones_are_seeded_and_irregular():
    stones = TERRAINS["stones"](x=0.4, count=3)
    a, b = stones.ground_points(1), stones.ground_points(2)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, stones.ground_points(1))
    pinned = TERRAINS["stones"](x=0.4, count=3, seed=7)
    np.testing.assert_array_equal(pinned.ground_points(1), pinned.ground_points(2))


def test_simulated_wheel_follows_true_path_where_not_slipping():
    scenario = scenario_file.load("step_carpet", ["duration=14"])  # the front wheels climb the step
    result = run(scenario)
    log = result.log
    path = WheelCenterPath(log["ground"], R)
    dist, _, _ = path.nearest(log["wheel_center_true"])
    rolling = np.abs(log["slip_ratio"]) < 0.05
    assert rolling[:, 0].sum() > 100
    assert dist[rolling].max() < 0.002
    # The front wheel did go over the step.
    assert log["wheel_center_true"][-1, 0, 1] > 0.08 + R - 0.003


def brute_force_height(ground, r, x):
    """The upper envelope by definition: the highest point within r of any point of the
    polyline, over every vertex's whole circle and every segment's offset."""
    best = np.full(x.shape, -np.inf)
    for px, pz in ground:
        inside = np.abs(x - px) <= r
        best[inside] = np.maximum(best[inside], pz + np.sqrt(r * r - (x[inside] - px) ** 2))
    for (ax, az), (bx, bz) in zip(ground[:-1], ground[1:]):
        d = np.array([bx - ax, bz - az])
        length = np.hypot(*d)
        if bx - ax <= 0 or length == 0:
            continue
        nx, nz = -d[1] / length * r, d[0] / length * r
        inside = (x >= ax + nx) & (x <= bx + nx)
        z = az + nz + (bz - az) * (x[inside] - ax - nx) / (bx - ax)
        best[inside] = np.maximum(best[inside], z)
    best[x < ground[0, 0]] = ground[0, 1] + r
    best[x > ground[-1, 0]] = ground[-1, 1] + r
    return best


@pytest.mark.parametrize("seed", range(12))
def test_height_equals_brute_force_on_random_polylines(seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(2, 60)
    x = np.sort(rng.uniform(0.0, 1.0, n))
    x[rng.random(n) < 0.2] = x[0]  # walls, repeated points
    x.sort()
    z = rng.choice([rng.uniform(-0.1, 0.1, n), np.cumsum(rng.normal(0, 0.02, n))])
    ground = np.column_stack([x, z])
    ground[rng.random(n) < 0.1] = ground[0]
    ground = ground[np.argsort(ground[:, 0], kind="stable")]
    path = WheelCenterPath(ground, R)
    q = np.concatenate([rng.uniform(-0.2, 1.2, 4000), path.points[:, 0] + 1e-7])
    np.testing.assert_allclose(path.height(q), brute_force_height(ground, R, q), atol=1e-12)
    # Shapes are kept.
    assert path.height(q[:4000].reshape(2, -1)).shape == (2, 2000)


def test_long_rough_profile_path_is_exact():
    """10,000 points, one per mm, a random walk: most corners turn."""
    x = 0.5 + 0.001 * np.arange(MAX_PROFILE_POINTS)
    z = np.cumsum(np.random.default_rng(0).choice([-5e-4, 5e-4], x.size))
    ground = TERRAINS["profile"](points=tuple(zip(x, z))).polyline(-1.0, 12.0)
    path = WheelCenterPath(ground, R)
    q = np.random.default_rng(1).uniform(-0.5, 11.5, 300)
    np.testing.assert_allclose(path.height(q), brute_force_height(ground, R, q), atol=1e-12)
    assert np.all(np.diff(path.points[:, 0]) >= -1e-12)
