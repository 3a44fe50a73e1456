"""Heightmap terrains (a MuJoCo hfield) and the wheels' cylinder colliders on them; the map
read once, a run's id following its contents, and hostile map files refused in one line."""

import os
import struct
import time
import zlib

import cli_runner
import mujoco
import numpy as np
import pytest

from rover_sim.scene import arena, names, scenario_file
from rover_sim.scene.geometry import rover_geometry
from rover_sim.scene.terrain import MAX_HEIGHTMAP_CELLS, HeightmapTerrain, WheelCenterPath
from rover_sim.sim.runner import run

R = rover_geometry().wheel_radius  # m, the model's, as a run uses


def _ray_heights(model: mujoco.MjModel, data: mujoco.MjData, xy: np.ndarray) -> np.ndarray:
    """Ground height under each (x, y), m: a ray cast down onto the scene's static geoms."""
    out = []
    geom = np.zeros(1, np.int32)
    for x, y in xy:
        start, down = np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0])
        dist = mujoco.mj_ray(model, data, start, down, None, 1, -1, geom)
        out.append(2.0 - dist)
    return np.array(out)


def _write(path, heights) -> str:
    np.save(path, np.asarray(heights, dtype=float))
    return str(path)


def test_the_hfield_is_the_array_row_0_on_the_right(tmp_path):
    """MuJoCo's triangles pass through every grid node: row i at y = -width/2 + i dy."""
    rng = np.random.default_rng(1)
    heights = rng.uniform(-0.02, 0.05, (7, 30))
    file = _write(tmp_path / "map.npy", heights)
    terrain = {"type": "heightmap", "file": file, "x0": 0.6, "length": 1.2, "width": 0.9}
    scene = arena.build(scenario_file.from_dict({"terrain": terrain}))
    model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    x = np.linspace(0.6, 1.8, 30)
    y = np.linspace(-0.45, 0.45, 7)
    # Interior nodes (a ray exactly on the map's border may hit the flat ground beside it).
    ii, jj = np.meshgrid(np.arange(1, 6), np.arange(1, 29), indexing="ij")
    xy = np.column_stack([x[jj.ravel()], y[ii.ravel()]])
    expected = heights[1:6, 1:29].ravel()
    np.testing.assert_allclose(_ray_heights(model, data, xy), expected, atol=1e-6)
    # Before the map and beside it the ground is flat at 0 ...
    off_map = [[0.3, 0.0], [1.0, 0.48], [2.6, 0.48]]
    np.testing.assert_allclose(_ray_heights(model, data, off_map), 0.0, atol=1e-9)
    # ... and past its end it goes on at its last column's heights, to the track's end.
    beyond = [[x_beyond, y[i]] for x_beyond in (1.9, 2.6) for i in range(1, 6)]
    expected = np.tile(heights[1:6, -1], 2)
    np.testing.assert_allclose(_ray_heights(model, data, beyond), expected, atol=1e-6)


def test_a_one_sided_step_built_as_a_heightmap_is_crossed(tmp_path):
    """A map that ends high is a step up, not a cliff: the ground stays at its top past
    the map, the obstacle ends at the step (not at the map's end) and the run succeeds,
    as on the step terrain of the same height."""
    x = np.linspace(0.4, 1.0, 61)  # a 4 cm step at x = 0.6 m, 1 cm long
    file = _write(tmp_path / "map.npy", np.tile(np.where(x > 0.6 + 1e-9, 0.04, 0.0), (41, 1)))
    terrain = {"type": "heightmap", "file": file, "x0": 0.4, "length": 0.6, "width": 0.8}
    scenario = scenario_file.from_dict(
        {
            "duration": 18.0,
            "terrain": terrain,
            "rover": {"speed": 0.08},
            "controller": {"type": "fixed", "estimator": False},
            "randomize": {"enabled": False},
        }
    )
    summary = run(scenario).summary
    assert summary["obstacle_extent_m"] == pytest.approx([0.6, 0.61])
    assert summary["success"], summary["obstacle_extent_m"]
    assert summary["traverse_time_s"] is not None


def test_each_sides_ground_is_the_envelope_of_the_rows_under_its_wheels(tmp_path):
    heights = np.zeros((51, 5))  # rows 2 cm apart, row k at y = -0.5 + 0.02 k
    heights[34, 2] = 0.03  # y = 0.18: under the left wheels only
    heights[32, 1] = 0.05  # y = 0.14: beside them (their footprint is 0.155 to 0.205 m)
    file = _write(tmp_path / "map.npy", heights)
    terrain = HeightmapTerrain(file=file, x0=1.0, length=0.4, width=1.0)
    left, right = arena.wheel_bands()
    assert left == pytest.approx((0.155, 0.205)) and right == pytest.approx((-0.205, -0.155))
    # At y = 0.155 the surface between the rows at 0.14 and 0.16 still holds a quarter of
    # the 5 cm: the envelope takes it.
    np.testing.assert_allclose(terrain.section(left)[:, 1], [0, 0.0125, 0.03, 0, 0])
    np.testing.assert_allclose(terrain.section(right)[:, 1], 0.0)


def _wheel_scene(kind: str, size, heights: np.ndarray, length: float, width: float) -> str:
    """A lone wheel of the rover's collider ``kind``/``size`` pushed along +x at 5 cm/s
    (free in y, z and spin) over an hfield of ``heights`` from x = 0."""
    elevation = " ".join(f"{v:.6f}" for v in np.flipud(heights / heights.max()).ravel())
    axis = 'zaxis="0 1 0"' if kind == "cylinder" else ""
    return f"""<mujoco><option timestep="0.002" integrator="implicitfast" cone="elliptic"
      impratio="10"/>
    <asset><hfield name="map" nrow="{heights.shape[0]}" ncol="{heights.shape[1]}"
      size="{length / 2} {width / 2} {heights.max()} 0.1" elevation="{elevation}"/></asset>
    <worldbody><geom type="hfield" hfield="map" pos="{length / 2} 0 0" friction="1 0.005 0"/>
    <body pos="0.05 0 {R + 1e-3}">
      <joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/><joint name="spin" type="hinge" axis="0 1 0"/>
      <geom type="{kind}" size="{" ".join(map(str, size))}" {axis} mass="1"/>
    </body></worldbody>
    <actuator><velocity joint="x" kv="200"/></actuator></mujoco>"""


def _drive(xml: str, seconds: float) -> np.ndarray:
    """(T, 3) x, y, z of the wheel center while pushed along x."""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[0] = 0.05
    out = []
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        out.append(data.xpos[1].copy())
    return np.array(out)


@pytest.fixture(scope="module")
def collider():
    """The type and size of the rover's wheel collider, read off its compiled MJCF."""
    model = mujoco.MjModel.from_xml_path(str(arena.MODEL_PATH))
    geom = model.geom(names.WHEEL_JOINTS[0])
    kind = mujoco.mjtGeom(geom.type[0]).name.removeprefix("mjGEOM_").lower()
    return kind, geom.size[: 2 if kind == "cylinder" else 1].tolist()


def _ridge(y_lo: float, y_hi: float, height: float):
    """A 1.2 x 0.2 m map with a ridge of ``height`` between y_lo and y_hi (2 mm rows),
    rising over x = 0.2 to 0.3 m, level to 0.8 m, falling by 0.9 m."""
    x = np.linspace(0.0, 1.2, 241)
    y = np.linspace(-0.1, 0.1, 101)
    profile = np.interp(x, [0.2, 0.3, 0.8, 0.9], [0, height, height, 0])
    heights = np.where(((y >= y_lo) & (y <= y_hi))[:, None], profile[None, :], 0.0)
    return x, y, heights


def test_the_wheel_collider_is_a_cylinder_of_the_wheel(collider):
    assert collider == ("cylinder", pytest.approx([R, 0.025]))


def test_a_ridge_beside_the_tire_is_not_touched_but_a_sphere_rolls_onto_it(collider):
    """A 3 cm ridge 4 mm wide, 3.5 to 3.9 cm from the wheel plane: outside the 2.5 cm
    half-width, inside the sphere's reach."""
    _, _, heights = _ridge(0.035, 0.039, 0.03)
    cylinder = _drive(_wheel_scene(*collider, heights, 1.2, 0.2), 16.0)
    on_ridge = (cylinder[:, 0] > 0.35) & (cylinder[:, 0] < 0.75)
    assert on_ridge.sum() > 1000
    assert np.abs(cylinder[on_ridge, 2] - R).max() < 1e-3  # on the flat, not on the ridge
    assert np.abs(cylinder[:, 1]).max() < 1e-4
    sphere = _drive(_wheel_scene("sphere", [R], heights, 1.2, 0.2), 16.0)
    on_ridge = (sphere[:, 0] > 0.35) & (sphere[:, 0] < 0.75)
    # The ridge meets the ball on its flank: it rises off the ground or is shoved sideways.
    assert (sphere[on_ridge, 2] - R).max() > 5e-3 or np.abs(sphere[:, 1]).max() > 5e-3


def test_a_narrow_ridge_under_the_tire_lifts_it_by_the_envelope(collider):
    """A 2 cm ridge 6 mm wide, 1.8 to 2.4 cm off the wheel plane, inside the tire: the
    cylinder rides on it at the height of its true path (the upper envelope of the rows
    under the tire, offset by r) and is not pushed aside; a sphere meets it on its flank,
    2.5 mm lower, or is pushed aside."""
    _, _, heights = _ridge(0.018, 0.024, 0.02)
    terrain_path = _envelope_path(heights, (-0.025, 0.025))
    cylinder = _drive(_wheel_scene(*collider, heights, 1.2, 0.2), 16.0)
    np.testing.assert_allclose(cylinder[:, 2], terrain_path.height(cylinder[:, 0]), atol=1.5e-3)
    assert np.abs(cylinder[:, 1]).max() < 1e-3
    sphere = _drive(_wheel_scene("sphere", [R], heights, 1.2, 0.2), 16.0)
    on_ridge = (sphere[:, 0] > 0.35) & (sphere[:, 0] < 0.75)
    error = np.abs(sphere[on_ridge, 2] - (0.02 + R)).max()
    assert error > 1.5e-3 or np.abs(sphere[:, 1]).max() > 5e-3


def _envelope_path(heights: np.ndarray, band) -> WheelCenterPath:
    """The true wheel-center path over the ridge map (as ``HeightmapTerrain.section``)."""
    x, y, _ = _ridge(0, 0, 0)
    inside = (y >= band[0]) & (y <= band[1])
    ground = np.column_stack([x, heights[inside].max(axis=0)])
    ground = np.vstack([[-1.0, 0.0], ground, [3.0, 0.0]])
    return WheelCenterPath(ground, R)


def test_the_map_is_read_once_and_a_swapped_file_changes_nothing(tmp_path):
    """heights() and the built scene use the copy read when the terrain was made: a map
    rewritten (or replaced by garbage) during a run neither changes nor breaks it."""
    heights = np.linspace(0.0, 0.03, 5 * 6).reshape(5, 6)
    file = _write(tmp_path / "map.npy", heights)
    scenario = scenario_file.from_dict(
        {"terrain": {"type": "heightmap", "file": file, "width": 0.6}}
    )
    _write(tmp_path / "map.npy", np.full((3, 3), 0.5))
    np.testing.assert_array_equal(scenario.terrain.heights(), heights)
    (tmp_path / "map.npy").write_bytes(b"not a map")
    np.testing.assert_array_equal(scenario.terrain.heights(), heights)
    assert scenario.terrain.section((-0.3, 0.3))[:, 1].max() == pytest.approx(0.03)
    arena.build(scenario)  # reads no file: a garbage map.npy would fail it otherwise


cli = cli_runner.run


@pytest.mark.slow
def test_a_rewritten_map_makes_a_new_run_in_a_sweep(tmp_path):
    """The run id hashes the map's bytes, not its path: the same sweep rerun skips its run
    while the map is unchanged and runs it again once map.npy is rewritten."""
    _write(tmp_path / "map.npy", np.zeros((5, 6)))
    (tmp_path / "scenario.toml").write_text(
        'name = "hmap"\nduration = 0.5\n[terrain]\ntype = "heightmap"\nfile = "map.npy"\n'
        "x0 = 0.5\nlength = 0.5\nwidth = 0.6\n"
    )
    (tmp_path / "study.toml").write_text(
        f'scenarios = ["{tmp_path / "scenario.toml"}"]\ncontrollers = ["fixed"]\nseeds = 1\n'
    )
    args = ("sweep", "study.toml", "--out", "out", "--jobs", "1")
    first = cli(*args, cwd=tmp_path)
    assert first.returncode == 0 and "1 ran now, 0 already in" in first.stdout, first.stderr
    same = cli(*args, cwd=tmp_path)
    assert same.returncode == 0 and "0 ran now, 1 already in" in same.stdout, same.stderr
    _write(tmp_path / "map.npy", np.full((5, 6), 0.01))
    rewritten = cli(*args, cwd=tmp_path)
    assert rewritten.returncode == 0, rewritten.stderr
    assert "1 ran now, 0 already in" in rewritten.stdout


def _npy_header_only(path, shape) -> None:
    """An .npy header claiming ``shape`` float64, with no data after it."""
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": shape}
        )


def _png_header_only(path, width: int, height: int) -> None:
    """A PNG signature and a 16-bit grayscale IHDR chunk of ``width`` x ``height``."""
    ihdr = b"IHDR" + struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    chunk = struct.pack(">I", 13) + ihdr + struct.pack(">I", zlib.crc32(ihdr))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk)


def _npz(path) -> None:
    with open(path, "wb") as f:
        np.savez(f, heights=np.zeros((5, 6)))


def _pickled(path) -> None:
    np.save(path, np.array([[{}, {}], [{}, {}]], dtype=object), allow_pickle=True)


HOSTILE = {
    # name: (file name, maker, what the line says)
    "npz_as_npy": ("map.npy", _npz, "as an .npy array"),
    "text_as_npy": ("map.npy", lambda p: p.write_text("0 0\n0 0\n"), "as an .npy array"),
    "object_npy": ("map.npy", _pickled, "expected real numbers, got dtype object"),
    "fifo": ("map.npy", os.mkfifo, "is a FIFO, not a regular file"),
    "directory": ("map.npy", os.mkdir, "is a directory, not a regular file"),
    "huge_npy": ("map.npy", lambda p: _npy_header_only(p, (20_000, 20_000)), "400000000 cells"),
    "huge_png": ("map.png", lambda p: _png_header_only(p, 20_000, 20_000), "400000000 cells"),
    "big_png": ("map.png", lambda p: _png_header_only(p, 12_000, 12_000), "144000000 cells"),
    "jpeg_as_png": ("map.png", lambda p: p.write_bytes(b"\xff\xd8\xff" + bytes(64)), "not a PNG"),
}


@pytest.mark.parametrize("case", HOSTILE)
def test_a_hostile_map_file_is_one_line_exit_2_before_any_allocation(tmp_path, case):
    """Each is refused from its file type or header, with no read of a FIFO (it would
    block) and no decoding of a grid beyond the cap: at once, in one line naming the file,
    and through the CLI with exit 2, no traceback and no run folder."""
    name, make, reason = HOSTILE[case]
    make(tmp_path / name)
    start = time.perf_counter()
    with pytest.raises(ValueError) as err:
        HeightmapTerrain(file=str(tmp_path / name), width=0.6, max_height=0.05)
    assert time.perf_counter() - start < 0.2
    assert reason in str(err.value) and str(tmp_path / name) in str(err.value)
    assert "\n" not in str(err.value)
    (tmp_path / "scenario.toml").write_text(
        f'[terrain]\ntype = "heightmap"\nfile = "{name}"\nwidth = 0.6\nmax_height = 0.05\n'
    )
    p = cli("run", "scenario.toml", "--out", "out", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and reason in lines[0] and name in lines[0], p.stderr
    assert not (tmp_path / "out").exists()


def test_the_cap_is_the_hfield_cap_and_a_map_at_it_loads(tmp_path):
    """The header check refuses one cell past MAX_HEIGHTMAP_CELLS, not fewer."""
    side = int(np.sqrt(MAX_HEIGHTMAP_CELLS))
    _npy_header_only(tmp_path / "over.npy", (side, side + 1))
    with pytest.raises(ValueError, match=f"at most {MAX_HEIGHTMAP_CELLS}"):
        HeightmapTerrain(file=str(tmp_path / "over.npy"))
    _write(tmp_path / "at.npy", np.zeros((side, side)))
    assert HeightmapTerrain(file=str(tmp_path / "at.npy")).heights().shape == (side, side)
