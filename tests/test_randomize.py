"""Model uncertainty per seed (``[randomize]``, SPEC section 10): the table's forms and
validation, the draws' streams and bounds, the runs they make (reproducible, and the
unrandomized run bit for bit when off), what a run writes, the store and the sweep, and
the chassis mass and center of mass in the compiled model."""

import contextlib
import dataclasses
import io
import json
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rover_sim import cli
from rover_sim.scene import arena, config, materials, names, randomize, scenario_file
from rover_sim.scene.config import ScenarioError
from rover_sim.sim.runner import ClosedLoop, run
from rover_sim.studies import outputs, sweep
from rover_sim.studies.store import Store

# A short run without the estimator (its compilation would dominate): enough to move the
# rover, so that friction, mass and drives show in the figures.
QUICK = ["duration=2", "controller.estimator=false"]
TIMING = {
    "wall_time_s",
    "physics_time_s",
    "real_time_factor",
    "provenance",
}  # differ between equal runs


def figures(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


def write(tmp_path: Path, table: str, base: str = "step_carpet") -> Path:
    """The shipped ``base`` scenario with its [randomize] table replaced by ``table``."""
    text = scenario_file.resolve_path(base).read_text().split("\n[randomize]")[0]
    path = tmp_path / "case.toml"
    path.write_text(f"{text}\n{table}\n")
    return path


def test_dotted_keys_quoted_or_nested_are_the_same_entry(tmp_path):
    quoted = write(
        tmp_path, '[randomize]\n"ground.friction" = "5%"\n"ground.soil.kc" = 2.0', "step_sand"
    )
    a = scenario_file.load(quoted).randomize
    nested = write(
        tmp_path, '[randomize]\nground.friction = "5%"\nground.soil.kc = 2.0', "step_sand"
    )
    b = scenario_file.load(nested).randomize
    assert (
        a
        == b
        == config.Randomize(
            True,
            (
                config.Spread("ground.friction", 5.0, True),
                config.Spread("ground.soil.kc", 2.0, False),
            ),
        )
    )


def test_a_table_without_enabled_is_on_and_no_table_is_none(tmp_path):
    assert scenario_file.load(write(tmp_path, "[randomize]")).randomize == config.Randomize()
    assert scenario_file.load(write(tmp_path, "")).randomize is None


def test_relative_is_a_share_of_the_resolved_value_absolute_is_in_units():
    scenario = scenario_file.load("step_carpet", ["randomize.terrain.x=0.03"])
    spreads = {s.key: s for s in scenario.randomize.spreads}
    friction = randomize.fields(scenario)["ground.friction"][0]  # carpet's preset: not in the file
    assert friction == materials.MATERIALS["carpet"].friction
    assert spreads["ground.friction"].width(friction) == pytest.approx(0.05 * friction)
    assert spreads["terrain.x"].width(0.5) == 0.03
    # A share of nothing is nothing: a P-only drive stays P-only.
    p_only = scenario_file.load("step_carpet", ["rover.drive.speed_corner=0"])
    assert scenario_file.sample(p_only)[1]["rover.drive.speed_corner"] == 0.0


@pytest.mark.parametrize(
    ("entry", "fragment"),
    [
        (
            '"ground.frictio" = "5%"',
            "randomize.ground.frictio: unknown key; allowed: ground.friction",
        ),
        ('"terrain.x" = -0.01', "randomize.terrain.x: a half-width must be >= 0, got -0.01"),
        ('"terrain.x" = "-2%"', "randomize.terrain.x: a half-width must be >= 0, got '-2%'"),
        ('"terrain.x" = "two"', "randomize.terrain.x: expected a half-width: a number >= 0"),
        ('"terrain.x" = true', "randomize.terrain.x: expected a half-width"),
        ('"terrain.x" = nan', "randomize.terrain.x: expected a half-width"),
        ('"ground.material" = 1', "randomize.ground.material: not a number (a string)"),
        ('"controller.heading_hold" = 1', "not a number (a switch)"),
        ('"seed" = 1', "randomize.seed: an integer field, which cannot be randomized"),
        ('"sensors.encoder_ticks" = 1', "an integer field"),
        ('"duration" = 1', "randomize.duration: cannot be randomized: the run's length"),
        ('"controller.rate" = "1%"', "randomize.controller.rate: cannot be randomized"),
        ('"sim.timestep" = "1%"', "randomize.sim.timestep: cannot be randomized"),
        ('"reward.slip" = 0.1', "randomize.reward.slip: cannot be randomized"),
        ('"ground.soil.kc" = "5%"', "has no value in this scenario: ground.material 'carpet'"),
        (
            '"ground.friction" = "200%"',
            "randomize.ground.friction: 1.1 +- 2.2 can leave ground.friction's limits "
            "[0.01, 3]; allowed: a half-width up to 99.0909%",
        ),
        (
            '"terrain.height" = 0.2',
            "0.08 +- 0.2 can leave terrain.height's limits [0, 0.2]; allowed: a half-width "
            "up to 0.08",
        ),
        ('enabled = "yes"', "randomize.enabled: expected true or false, got 'yes'"),
        ('"terrain.x" = 0.01\nterrain.x = 0.02', "randomize.terrain.x: given twice"),
    ],
)
def test_bad_entries_name_the_file_the_key_and_what_is_allowed(tmp_path, entry, fragment):
    path = write(tmp_path, f"[randomize]\n{entry}")
    with pytest.raises(ScenarioError) as err:
        scenario_file.load(path)
    assert str(err.value).startswith(f"{path}: randomize."), str(err.value)
    assert fragment in str(err.value)


def test_a_table_that_is_not_one_is_refused(tmp_path):
    path = write(tmp_path, "")
    path.write_text("randomize = 3\n" + path.read_text())
    with pytest.raises(ScenarioError, match=r": randomize: expected a table, got 3$"):
        scenario_file.load(path)


def test_set_gives_and_replaces_entries_in_either_spelling(tmp_path):
    path = write(tmp_path, '[randomize]\n"ground.friction" = "5%"')  # quoted in the file
    scenario = scenario_file.load(
        path, ["randomize.ground.friction=10%", "randomize.terrain.x=0.01"]
    )
    assert {s.key: s.text() for s in scenario.randomize.spreads} == {
        "ground.friction": "10%",
        "terrain.x": 0.01,
    }
    off = scenario_file.load("step_carpet", ["randomize.enabled=false"]).randomize
    assert not off.enabled and off.spreads  # the entries stay, not drawn
    with pytest.raises(ScenarioError, match=r"^--set randomize.ground.friction: a half-width"):
        scenario_file.load("step_carpet", ["randomize.ground.friction=-1%"])
    # A --set that carries the value to its limit is named: it is the cause.
    with pytest.raises(ScenarioError, match=r"^--set randomize.ground.friction: 2.9 \+- 0.145"):
        scenario_file.load("step_carpet", ["ground.friction=2.9"])


def test_an_entry_whose_field_a_set_removes_is_left_out():
    flat = scenario_file.load("step_carpet", ["terrain.type=flat"])
    assert "terrain.height" not in {s.key for s in flat.randomize.spreads}
    assert "terrain.x" in {s.key for s in flat.randomize.spreads}
    rigid = scenario_file.load("step_sand", ["ground.material=coulomb_sand"])
    assert not [s for s in rigid.randomize.spreads if s.key.startswith("ground.soil.")]
    with pytest.raises(ScenarioError, match=r"^--set randomize.terrain.height: unknown key"):
        scenario_file.load("step_carpet", ["terrain.type=flat", "randomize.terrain.height=0.01"])
    # Disabled, the limits do not hold the values back; the keys are still checked.
    scenario_file.load("step_carpet", ["randomize.enabled=false", "ground.friction=3.0"])
    with pytest.raises(ScenarioError, match=r"^--set randomize.terrain.ramp: unknown key"):
        scenario_file.load("step_carpet", ["randomize.enabled=false", "randomize.terrain.ramp=1"])


def test_cli_refuses_a_bad_entry_with_one_line_and_exit_2(tmp_path):
    err = io.StringIO()
    argv = ["run", "step_carpet", "--set", "randomize.terrain.x=-1", "--out", str(tmp_path / "o")]
    with contextlib.redirect_stderr(err):
        assert cli.main(argv) == 2
    assert err.getvalue() == (
        "rover-sim: error: --set randomize.terrain.x: a half-width must be >= 0, got -1\n"
    )
    assert not (tmp_path / "o").exists()


def test_each_key_draws_from_its_own_stream():
    """Adding, removing or reordering entries leaves the others' draws as they were; the
    draws depend on the seed and the key only."""
    sets = ["randomize.terrain.x=0.02"]
    few = scenario_file.load("step_carpet", [*sets, "randomize.enabled=true"])
    more = scenario_file.load("step_carpet", [*sets, "randomize.rover.speed=1%"])
    _, a = scenario_file.sample(few)
    _, b = scenario_file.sample(more)
    assert set(b) == set(a) | {"rover.speed"}
    assert {k: b[k] for k in a} == a
    assert randomize.draw(3, "terrain.x") == randomize.draw(3, "terrain.x")
    draws = {randomize.draw(s, k) for s in range(3) for k in ("terrain.x", "ground.friction")}
    assert len(draws) == 6


def test_draws_stay_within_their_bands_and_fill_them():
    base = scenario_file.load("step_sand")
    targets = randomize.fields(base)
    values = {s.key: [] for s in base.randomize.spreads}
    seeds = range(300)
    for seed in seeds:
        scenario, drawn = scenario_file.sample(dataclasses.replace(base, seed=seed))
        assert scenario.randomize is None and list(drawn) == sorted(values)
        for key, value in drawn.items():
            values[key].append(value)
        assert scenario.terrain.x == drawn["terrain.x"]
        assert scenario.ground.surface().soil.kphi == drawn["ground.soil.kphi"]
        assert scenario.rover.chassis_mass == drawn["rover.chassis_mass"]
    for spread in base.randomize.spreads:
        center = targets[spread.key][0]
        width = spread.width(center)
        u = (np.array(values[spread.key]) - center) / width
        assert u.min() >= -1.0 and u.max() <= 1.0, spread.key
        # 300 uniform draws: the extremes within 5 % of the ends, the mean near 0.
        assert u.min() < -0.95 and u.max() > 0.95, spread.key
        assert abs(u.mean()) < 0.12, spread.key
    # Independent entries: no two keys' draws correlate.
    corr = np.corrcoef([values[k] for k in sorted(values)])
    assert np.abs(corr[np.triu_indices_from(corr, 1)]).max() < 0.25


def test_a_seed_whose_draws_break_a_check_is_a_scenario_error(tmp_path):
    """The obstacle drawn under the rover's start: refused per seed. A sweep's plan checks
    its first seed's draws whole (planning stays O(runs): a seed's draws cost 2 ms); a
    later seed's bad draw is that run's failed row, naming the seed and the check, before
    any of its physics."""
    sets = ["terrain.x=0.34", "randomize.terrain.x=0.04"]
    scenario = scenario_file.load("step_carpet", sets)
    errors = []
    for seed in range(10):
        try:
            scenario_file.sample(dataclasses.replace(scenario, seed=seed))
        except ScenarioError as err:
            errors.append(str(err))
    assert errors and errors[0].startswith("step_carpet [randomize, seed ")
    assert "is not flat" in errors[0]
    bad = int(errors[0].split("seed ")[1].split("]")[0])
    study = sweep.Study(("step_carpet",), ("fixed",), bad + 1, overrides=tuple(sets))
    if bad == 0:
        with pytest.raises(sweep.StudyError, match=r"\[randomize, seed 0\]: terrain: "):
            sweep.plan(study)
    else:
        outcome = sweep.execute(sweep.plan(study)[bad])
        assert outcome.status == "sim_error" and outcome.summary is None
        assert outcome.error.startswith(f"seed {bad}: ") and "is not flat" in outcome.error


def test_disabled_or_no_table_is_the_unrandomized_run_bit_for_bit(tmp_path):
    raw = tomllib.loads(scenario_file.resolve_path("step_carpet").read_text())
    del raw["randomize"]
    bare = scenario_file.from_dict(scenario_file.apply_overrides(raw, QUICK), "step_carpet")
    off = scenario_file.load("step_carpet", [*QUICK, "randomize.enabled=false"])
    runs = [run(bare), run(off)]
    assert figures(runs[0].summary) == figures(runs[1].summary)
    assert runs[0].summary["randomized"] == {}
    for key in ("qpos", "torque", "meas_pitch", "wheel_speed"):
        np.testing.assert_array_equal(runs[0].log[key], runs[1].log[key])
    on = run(scenario_file.load("step_carpet", QUICK))
    assert on.summary["energy_J"] != runs[0].summary["energy_J"]  # the draws do act
    # and leave the run's own stream alone: the start jitter is the same draw.
    assert on.summary["start_x_m"] == runs[0].summary["start_x_m"]


def test_a_seed_reruns_bit_for_bit_and_its_folder_reruns_to_its_summary(tmp_path):
    scenario = scenario_file.load("step_carpet", [*QUICK, "seed=3"])
    first = run(scenario)
    assert figures(run(scenario).summary) == figures(first.summary)
    drawn = first.summary["randomized"]
    assert sorted(drawn) == sorted(s.key for s in scenario.randomize.spreads)
    assert first.sampled.ground.friction == drawn["ground.friction"]
    assert first.scenario is scenario
    outputs.write_run(first, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["randomized"] == drawn
    # scenario.toml holds the base values and the table, not the drawn values
    written = tomllib.loads((tmp_path / "scenario.toml").read_text())
    assert written["ground"]["friction"] == materials.MATERIALS["carpet"].friction
    assert written["randomize"]["ground.friction"] == "5%" and written["randomize"]["enabled"]
    again = run(scenario_file.load(tmp_path / "scenario.toml"))
    assert figures(again.summary) == figures(first.summary)


def test_the_environment_draws_per_episode():
    from rover_sim import env as rover_env

    env = rover_env.load("step_carpet", overrides=["duration=0.1", "controller.estimator=false"])
    drawn = []
    for _ in range(2):
        env.reset()
        env.step(np.zeros(6))
        drawn.append(env.result().summary["randomized"])
    assert drawn[0].keys() == drawn[1].keys() and drawn[0] != drawn[1]
    assert drawn[0] == scenario_file.sample(env.scenario)[1]  # episode 0: the scenario's seed


def test_the_store_keeps_each_drawn_value_as_a_column(tmp_path):
    store = Store(tmp_path / "results.sqlite")
    summary = {"success": True, "randomized": {"ground.friction": 1.08, "terrain.x": 0.51}}
    store.add({"run_id": "a", "scenario": "s", "controller": "fixed", "seed": 0}, summary)
    row = store.rows()["a"]
    assert row["randomized.ground.friction"] == 1.08 and row["randomized.terrain.x"] == 0.51


def test_a_changed_half_width_is_a_new_run_id():
    def ids(*sets: str) -> list[str]:
        study = sweep.Study(("step_carpet",), ("fixed",), 2, overrides=sets)
        return [job.run_id for job in sweep.plan(study)]

    base = ids()
    assert ids() == base
    assert not set(ids("randomize.ground.friction=6%")) & set(base)
    assert not set(ids("randomize.enabled=false")) & set(base)
    grid = sweep.Study(
        ("step_carpet",), ("fixed",), 1, grid=(("randomize.terrain.x", (0.01, 0.02)),)
    )
    assert len({job.run_id for job in sweep.plan(grid)}) == 2


def chassis(scenario: config.Scenario) -> tuple[float, np.ndarray, np.ndarray]:
    scene = arena.build(scenario)
    model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.scoped(names.CHASSIS))
    return float(model.body_mass[body]), model.body_ipos[body].copy(), model.body_inertia[body]


def test_chassis_mass_and_center_of_mass_reach_the_compiled_model():
    own = mujoco.MjModel.from_xml_path(str(arena.MODEL_PATH))
    body = mujoco.mj_name2id(own, mujoco.mjtObj.mjOBJ_BODY, names.CHASSIS)
    default = scenario_file.load("step_carpet", ["randomize.enabled=false"])
    mass, ipos, inertia = chassis(default)
    # NaN: the model's own values, which the resolved file spells out
    assert (mass, ipos[0]) == (own.body_mass[body], own.body_ipos[body][0])
    assert (default.rover.resolved().chassis_mass, default.rover.resolved().chassis_com_x) == (
        mass,
        ipos[0],
    )
    moved = scenario_file.load(
        "step_carpet",
        ["randomize.enabled=false", "rover.chassis_mass=4.5", "rover.chassis_com_x=0.0"],
    )
    mass2, ipos2, inertia2 = chassis(moved)
    assert mass2 == 4.5 and ipos2[0] == 0.0
    np.testing.assert_array_equal(ipos2[1:], ipos[1:])
    np.testing.assert_allclose(inertia2, inertia * 4.5 / mass, rtol=1e-12)
    # A loop draws them into its model.
    loop = ClosedLoop(scenario_file.load("step_carpet", ["duration=0.02", "seed=4"]))
    model = loop.sim.model
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.scoped(names.CHASSIS))
    assert model.body_mass[body] == pytest.approx(loop.randomized["rover.chassis_mass"])
    assert model.body_ipos[body][0] == pytest.approx(loop.randomized["rover.chassis_com_x"])
    assert model.body_mass[body] != mass


def test_every_shipped_scenario_draws_within_its_fields_limits():
    for name in scenario_file.shipped_names():
        base = scenario_file.load(name)
        assert base.randomize.enabled and base.randomize.spreads, name
        for seed in range(20):
            scenario_file.sample(dataclasses.replace(base, seed=seed))  # validated like a file
