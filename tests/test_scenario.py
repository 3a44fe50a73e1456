"""Scenario loading: defaults, validation errors, overrides, resolved round trip."""

import dataclasses
import math
import tomllib
import typing
from pathlib import Path

import numpy as np
import pytest

from rover_sim.scene import config, materials, rover_model, scenario_file, terrain
from rover_sim.scene.config import ScenarioError
from rover_sim.scene.terrain import MAX_PROFILE_POINTS

SHIPPED = [scenario_file.SCENARIO_DIR / f"{name}.toml" for name in scenario_file.shipped_names()]
PAPER_RUNS = {
    "step_carpet",
    "hill_wood",
    "smooth_step_wood",
    "step_sand",
    "hill_sand",
    "stones_sand",
    "step_slack_sand",
}


def test_paper_scenarios_are_shipped():
    assert PAPER_RUNS <= {p.stem for p in SHIPPED}


def test_spec_example_loads(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "x"\nduration = 40.0\nseed = 0\n[terrain]\ntype = "step"\nx = 1.0\nheight = 0.08\n'
        '[ground]\nmaterial = "carpet"\n[rover]\nspeed = 0.03\n[controller]\ntype = "fixed"\n'
        "rate = 50.0\n"
    )
    s = scenario_file.load(f)
    assert s.terrain.height == 0.08 and s.substeps == 10 and s.n_control_steps == 2000


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_resolved_scenario_round_trips(path, tmp_path):
    s = scenario_file.load(path)
    out = tmp_path / "resolved.toml"
    out.write_text(scenario_file.dumps(s))
    again = scenario_file.load(out)
    assert scenario_file.to_dict(again) == scenario_file.to_dict(s)
    # The resolved file spells out every ground value and the model's chassis values, and
    # keeps the [randomize] table with its dotted keys quoted.
    resolved = tomllib.loads(out.read_text())
    surface, ground = s.ground.surface(), resolved["ground"]
    for f in dataclasses.fields(s.ground):
        if f.name == "soil":
            assert ground.get("soil", {}) == (surface.soil.as_table() if surface.soil else {})
        elif hasattr(surface, f.name):
            assert ground[f.name] == getattr(surface, f.name), f.name
        else:
            assert ground[f.name], f.name  # the material names, the obstacle's filled in
    mass, com_x = rover_model.chassis_inertial()
    rover = s.rover
    assert resolved["rover"]["chassis_mass"] == (
        mass if math.isnan(rover.chassis_mass) else rover.chassis_mass
    )
    assert resolved["rover"]["chassis_com_x"] == (
        com_x if math.isnan(rover.chassis_com_x) else rover.chassis_com_x
    )
    assert resolved["randomize"] == scenario_file.to_dict(s)["randomize"]
    assert '\n"rover.chassis_mass" = "5%"\n' in out.read_text()


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            "[terrain]\ntype = 'volcano'",
            "terrain.type: unknown terrain 'volcano'; allowed: flat, step",
        ),
        (
            "[terrain]\ntype = 'step'\nheigth = 0.1",
            "terrain.heigth: unknown key; allowed: x, height",
        ),
        (
            "[terrain]\ntype = 'step'\nheight = 'tall'",
            "terrain.height: expected a number, got 'tall'",
        ),
        ("[terrain]\ntype = 'step'\nheight = -0.1", "terrain.height: expected a value in [0, 0.2]"),
        ("[ground]\nmaterial = 'ice'", "ground.material: expected one of 'carpet', 'wood'"),
        ("duration = -1.0", "duration: expected a value in"),
        ("seed = 1.5", "seed: expected an integer"),
        ("colour = 'red'", "colour: unknown key"),
        ("[rover]\nspeed = true", "rover.speed: expected a number, got True"),
        ("[controller]\ntype = 'pid'", "controller.type: expected one of 'fixed'"),
        ("[controller]\nrate = 33.0", "controller.rate: the control period"),
        ("[terrain]\ntype = 'profile'\npoints = [[0.0, 0.0], [-1.0, 0.1]]", "x must not decrease"),
        ("[terrain]\ntype = 'profile'\npoints = [[0.0, 0.0]]", "2 to 10000 [x, z] pairs"),
        ("[terrain]\ntype = 'profile'\npoints = 'flat'", "terrain.points: expected an array"),
        ("rover = 3", "rover: expected a table"),
        ("[rover]\nchassis_mass = 0.1", "rover.chassis_mass: expected a value in [0.5, 50]"),
        ("[randomize]\nterrain.heigth = 0.01", "randomize.terrain.heigth: unknown key; allowed:"),
        ("[randomize]\nseed = 1", "randomize.seed: an integer field, which cannot be"),
        ("name = [", "not valid TOML"),
    ],
)
def test_bad_scenarios_name_file_key_and_allowed(tmp_path, text, fragment):
    assert fragment in _load_error(tmp_path, text)


def _load_error(tmp_path, text: str) -> str:
    """The error loading a scenario file of ``text`` raises: one printable line that
    starts with the file's path."""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as err:
        scenario_file.load(f)
    message = str(err.value)
    assert message.startswith(f"{f}: ") and message.isprintable()
    return message[len(f"{f}: ") :]


def test_overrides_are_validated_like_the_file():
    s = scenario_file.load(
        "step_carpet", ["terrain.height=0.05", "controller.rate=100", "name=short"]
    )
    assert (s.terrain.height, s.controller.rate, s.name) == (0.05, 100.0, "short")
    s = scenario_file.load("step_carpet", ["ground.material=sand"])
    assert s.ground.surface().friction == materials.MATERIALS["sand"].friction
    with pytest.raises(ScenarioError, match="terrain.height: expected a value in"):
        scenario_file.load("step_carpet", ["terrain.height=5"])
    with pytest.raises(ScenarioError, match="expected key=value"):
        scenario_file.load("step_carpet", ["height"])


def test_ground_overrides_replace_preset_values():
    s = scenario_file.from_dict({"ground": {"material": "sand", "friction": 0.3}})
    assert s.ground.surface().friction == 0.3
    assert s.ground.surface().timeconst == materials.MATERIALS["sand"].timeconst
    assert s.ground.obstacle_surface().friction == 0.3
    s = scenario_file.from_dict({"ground": {"material": "sand", "obstacle_material": "brick"}})
    assert s.ground.obstacle_surface() == materials.MATERIALS["brick"]


def test_unknown_scenario_name_lists_shipped():
    with pytest.raises(ScenarioError, match="shipped: .*step_carpet"):
        scenario_file.resolve_path("no_such_scenario")


def test_missing_file_is_a_scenario_error():
    with pytest.raises(ScenarioError):
        scenario_file.load(Path("/nonexistent/dir/x.toml"))


# Issue 13: one-sided and 3-D ground.
ASYMMETRIC_RUNS = {"step_left_carpet", "stones_sand_asym", "heightmap_demo"}


def test_shipped_names_are_the_package_data():
    assert scenario_file.shipped_names() == sorted(PAPER_RUNS | ASYMMETRIC_RUNS)
    assert scenario_file.SCENARIO_DIR.parent.name == "rover_sim"


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("duration = " + "[" * 600 + "]" * 600, "not valid TOML: nested too deeply"),
        ("x = " + "{a = " * 600 + "1" + "}" * 600, "not valid TOML: nested too deeply"),
        ("seed = " + "1" * 4400, "an integer with too many digits"),
        ("[rover]\nspeed = " + "9" * 400, "rover.speed: expected a value in [0.001, 0.5], got <an"),
        ("[terrain]\ntype = 'profile'\npoints = [[0, 0], [1" + "0" * 400 + ", 0]]", "finite"),
        ("[terrain]\ntype = [1]", "terrain.type: unknown terrain [1]; allowed: flat"),
        ("[terrain]\ntype = {a = 1}", "terrain.type: unknown terrain {'a': 1}"),
        ("[terrain]\ntype = 'profile'\npoints = [['1', '0'], [2, 0]]", "an array of numbers"),
        ("[terrain]\ntype = 'profile'\npoints = [[true, 0], [2, 0]]", "an array of numbers"),
        ("[terrain]\ntype = 'profile'\npoints = [[1, 0, 2], [2, 0]]", "[x, z] pairs"),
        ('name = "a\\u0000b"', "name: expected printable characters, got 'a\\x00b'"),
        ('name = "\\u001b[31mred"', "got '\\x1b[31mred'"),
        ('name = ""', "name: expected 1 to 80 characters"),
        ('description = "' + "x" * 1_000_000 + '"', "description: expected 0 to 2000 characters"),
        ('description = "a\\rb"', "description: expected printable characters, newlines"),
        ('"\\u001b[2J" = 1', "'\\x1b[2J': unknown key"),
        ("[terrain]\ntype = 'step'\nx = 1e300", "terrain.x: expected a value in [-10, 100]"),
        ("[terrain]\ntype = 'profile'\npoints = [[-1e6, 0], [1, 0]]", "x must lie within"),
        ("[terrain]\ntype = 'profile'\npoints = [[1, 0], [1.00000003, 0.1]]", "1e-05 m apart"),
        ("duration = 0.01\n[controller]\nrate = 1.0", "makes 0 control steps"),
        ("duration = 3600.0\n[controller]\nrate = 100.0", "makes 360000 control steps"),
        ("duration = 3000.0\n[rover]\nspeed = 0.5", "the track would be"),
        ("[estimator]\nwindow_factor = 500.0", "the belief window would hold"),
        ("duration = 3600.0", "the estimator's snapshots"),
        ("[ground]\ndmax = 0.5", "ground.dmin: expected at most ground.dmax = 0.5, got 0.95"),
        ("[camera]\nwidth = 1281", "camera.width: expected an even number, got 1281"),
        ("[camera]\nheight = 16", "camera.height: expected a value in [180, 4096]"),
        ("[camera]\nwidth = 720\nheight = 1280", "camera.width: expected at least camera.height"),
        ("[terrain]\ntype = 'stones'\nseed = " + "9" * 40, "terrain.seed: expected a value in"),
    ],
)
def test_hostile_values_are_one_line_errors(tmp_path, text, fragment):
    message = _load_error(tmp_path, text)
    assert fragment in message and len(message) < 200


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("seed=" + "1" * 4400, "--set seed: '111"),
        ("terrain.type=[1]", "--set terrain.type: unknown terrain [1]"),
        ("terrain.type={a=1}", "--set terrain.type: unknown terrain {'a': 1}"),
        ("terrain.points=" + "[" * 600 + "]" * 600, "--set terrain.points: the value is nested"),
        ("terrain.height=5", "--set terrain.height: expected a value in [0, 0.2], got 5"),
        ("rover=3", "--set rover: expected a table, got 3"),
        ("rover.speed.x=1", "--set rover.speed: is a value, not a table"),
        ("rover.sped=1", "--set rover.sped: unknown key"),
        ("name=" + "\x1b" * 10, "--set name: expected printable characters"),
        ("terrain.x=0", "--set terrain: the ground under the rover at its start"),
        ("camera.height=1440", "--set camera.width: expected at least camera.height"),
        ("controller.rate=33", "--set controller.rate: the control period"),
    ],
)
def test_override_errors_name_the_override(override, fragment):
    with pytest.raises(ScenarioError) as err:
        scenario_file.load("step_carpet", [override])
    assert str(err.value).startswith(fragment) and len(str(err.value)) < 250


def test_start_on_the_obstacle_names_the_file_not_the_scenario_name(tmp_path):
    f = tmp_path / "start.toml"
    f.write_text('name = "elsewhere"\n[terrain]\ntype = "step"\nx = 0.1')
    with pytest.raises(ScenarioError, match="the ground under the rover at its start") as err:
        scenario_file.load(f)
    assert str(err.value).startswith(f"{f}: terrain: ")


def test_values_in_messages_are_short():
    with pytest.raises(ScenarioError) as err:
        scenario_file.load("step_carpet", ["name=" + "y" * 100_000])
    assert len(str(err.value)) < 120 and "yyy...yyy" in str(err.value)


def test_every_numeric_field_is_bounded():
    """Memory and time of a run stay bounded only if every number has both limits."""
    classes = [*config.SECTIONS.values(), *terrain.TERRAINS.values()]
    unbounded = [
        f"{cls.__name__}.{f.name}"
        for cls in classes
        for f in dataclasses.fields(cls)
        if typing.get_type_hints(cls)[f.name] in (int, float)
        and not {"min", "max"} <= set(f.metadata)
    ]
    unbounded += [k for k, meta in config.TOP_LIMITS.items() if meta.keys() == set()]
    assert not unbounded


def test_large_profile_loads_and_round_trips(tmp_path):
    x = np.linspace(0.5, 10.5, MAX_PROFILE_POINTS)
    points = np.column_stack([x, 0.02 * np.sin(x)]).tolist()
    s = scenario_file.from_dict({"terrain": {"type": "profile", "points": points}})
    f = tmp_path / "long.toml"
    f.write_text(scenario_file.dumps(s))
    assert scenario_file.to_dict(scenario_file.load(f)) == scenario_file.to_dict(s)
    with pytest.raises(ScenarioError, match="2 to 10000"):
        scenario_file.from_dict({"terrain": {"type": "profile", "points": points + [[11.0, 0.0]]}})


# ----------------------------------------------------------------------------- issue 13
def _load_text(tmp_path, text: str, sets=()):
    f = tmp_path / "s.toml"
    f.write_text(text)
    return scenario_file.load(f, sets)


def _one_line(tmp_path, text: str, sets=()) -> str:
    with pytest.raises(ScenarioError) as err:
        _load_text(tmp_path, text, sets)
    message = str(err.value)
    assert "\n" not in message
    return message


SIDES = '[terrain.left]\ntype = "step"\nx = 0.5\nheight = 0.06\n[terrain.right]\ntype = "flat"\n'


def test_side_tables_give_each_side_its_terrain(tmp_path):
    s = _load_text(tmp_path, SIDES)
    left, right = s.side_terrains
    assert (left.type, left.height, right.type) == ("step", 0.06, "flat")
    again = _load_text(tmp_path, scenario_file.dumps(s))
    assert scenario_file.to_dict(again) == scenario_file.to_dict(s)
    plain = _load_text(tmp_path, '[terrain]\ntype = "hill"\n')
    assert plain.side_terrains[0] is plain.side_terrains[1] is plain.terrain


BAD_SIDES = [
    (SIDES.replace("[terrain.left]", "[terrain]\nx = 1.0\n[terrain.left]"), "terrain.x: a terrain"),
    ('[terrain.left]\ntype = "step"\nx = 0.5\n', "terrain.right: missing"),
    (SIDES.replace('type = "flat"', 'type = "bumps"'), "terrain.right.type: unknown terrain"),
    (SIDES.replace("height = 0.06", "height = 0.9"), "terrain.left.height: expected a value"),
    (SIDES.replace('type = "flat"', 'type = "step"\nx = 0.1'), "the ground under the rover"),
    (
        SIDES.replace('type = "flat"', 'type = "profile"\npoints = [[-2, 0.02], [2, 0.02]]'),
        "different",
    ),
]


@pytest.mark.parametrize(("text", "fragment"), BAD_SIDES)
def test_bad_side_tables_are_one_line(tmp_path, text, fragment):
    assert fragment in _one_line(tmp_path, text)


def test_set_reaches_into_side_tables(tmp_path):
    s = _load_text(tmp_path, SIDES, ["terrain.left.height=0.04", "terrain.right.type=hill"])
    assert s.side_terrains[0].height == 0.04 and s.side_terrains[1].type == "hill"
    assert "--set terrain.left.height" in _one_line(tmp_path, SIDES, ["terrain.left.height=-1"])
    assert s.side_terrains[1].height == 0.05  # a new type's defaults, not the old keys


def _map(tmp_path, heights, name="map.npy"):
    np.save(tmp_path / name, heights)
    return name


HEIGHTMAP = '[terrain]\ntype = "heightmap"\nfile = "{file}"\nx0 = 0.5\nlength = 0.5\nwidth = 0.6\n'


def test_a_relative_heightmap_file_is_relative_to_the_scenario_and_kept_absolute(tmp_path):
    _map(tmp_path, np.zeros((5, 6)))
    s = _load_text(tmp_path, HEIGHTMAP.format(file="map.npy"))
    assert s.terrain.file == str(tmp_path / "map.npy")
    assert f'file = "{tmp_path / "map.npy"}"' in scenario_file.dumps(s)


@pytest.mark.parametrize(
    ("heights", "fragment"),
    [
        (np.zeros(5), "expected a 2-D array"),
        (np.zeros((1, 5)), "at least 2 x 2"),
        (np.full((3, 3), np.nan), "NaN"),
        (np.full((3, 3), 2.0), "within [-1, 1] m"),
        (np.zeros((3, 3), dtype=complex), "real numbers"),
        (np.array([["a", "b"], ["c", "d"]]), "real numbers"),
    ],
)
def test_bad_heightmaps_are_one_line(tmp_path, heights, fragment):
    _map(tmp_path, heights)
    message = _one_line(tmp_path, HEIGHTMAP.format(file="map.npy"))
    assert "terrain.file" in message and fragment in message


def test_missing_or_foreign_heightmap_files_are_one_line(tmp_path):
    assert "cannot read" in _one_line(tmp_path, HEIGHTMAP.format(file="none.npy"))
    (tmp_path / "map.txt").write_text("1 2 3")
    assert "expected a .npy or a 16-bit .png" in _one_line(
        tmp_path, HEIGHTMAP.format(file="map.txt")
    )
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    assert "cannot read" in _one_line(tmp_path, HEIGHTMAP.format(file="bad.npy"))
    assert "terrain.file: missing" in _one_line(tmp_path, '[terrain]\ntype = "heightmap"\n')


def test_a_16_bit_png_heightmap_scales_to_max_height(tmp_path):
    from PIL import Image

    pixels = np.array([[0, 65535, 0], [0, 32768, 0]], dtype=np.uint16)
    Image.fromarray(pixels).save(tmp_path / "map.png")
    text = HEIGHTMAP.format(file="map.png")
    assert "needs max_height" in _one_line(tmp_path, text)
    s = _load_text(tmp_path, text + "max_height = 0.04\n")
    np.testing.assert_allclose(s.terrain.heights(), pixels * 0.04 / 65535)
    Image.fromarray(pixels.astype(np.uint8)).save(tmp_path / "map8.png")
    assert "16-bit" in _one_line(
        tmp_path, HEIGHTMAP.format(file="map8.png") + "max_height = 0.04\n"
    )


def test_a_heightmap_on_soil_is_one_line(tmp_path):
    _map(tmp_path, np.zeros((5, 6)))
    text = HEIGHTMAP.format(file="map.npy") + '[ground]\nmaterial = "sand"\n'
    assert "a heightmap is rigid ground" in _one_line(tmp_path, text)


def test_a_heightmap_in_a_side_table_needs_a_row_at_the_center_line(tmp_path):
    _map(tmp_path, np.zeros((4, 6)))
    text = SIDES.replace('type = "flat"', 'type = "heightmap"\nfile = "map.npy"\nwidth = 0.6')
    assert "odd number of rows" in _one_line(tmp_path, text)
