"""A study's [search]: the bisection protocol on fake outcomes, its checks, plan-time
errors, and one short real search with its resume."""

import random
from pathlib import Path

import pytest

from rover_sim.studies import search, sweep
from rover_sim.studies.store import StudyError

ROOT = Path(__file__).resolve().parents[1]
SPEC = search.Search("ground.friction", 0.05, 1.1, 0.01, 3.0, 0.1)


def brute_force(succeeds, spec: search.Search) -> int | None:
    """The lowest grid value from which every value up to ceiling succeeds."""
    top = spec.index(spec.ceiling)
    limit = None
    for k in range(top, spec.index(spec.low) - 1, -1):
        if not succeeds(k):
            break
        limit = k
    return limit


def test_monotone_threshold_is_found_with_its_bracket():
    for threshold in (0.05, 0.06, 0.37, 1.1, 1.11, 2.49, 3.0):
        found = search.run_line(SPEC, lambda v, t=threshold: v >= t - 1e-9)
        assert SPEC.value(found.limit) == threshold
        assert found.below == (None if threshold == 0.05 else found.limit - 1)
        assert found.lowest_success == found.limit


def test_never_succeeding_has_no_limit_and_raises_the_bracket_to_the_ceiling():
    found = search.run_line(SPEC, lambda v: False)
    assert found.limit is None
    raised = sorted(found.tested)
    assert raised[0] == SPEC.index(1.1) and raised[-1] == SPEC.index(3.0)
    assert len(raised) == 20  # 1.1, 1.2, ..., 3.0


def test_a_failure_above_the_result_restarts_the_bisection_above_it():
    # succeeds from 0.40, except at 0.45: the limit is 0.46, and 0.40 is its lowest success
    found = search.run_line(SPEC, lambda v: v >= 0.40 - 1e-9 and abs(v - 0.45) > 1e-9)
    assert SPEC.value(found.limit) == 0.46
    assert SPEC.value(found.below) == 0.45
    assert SPEC.value(found.lowest_success) == 0.40


def test_random_outcomes_agree_with_brute_force_where_every_value_was_checked():
    rng = random.Random(3)
    spec = search.Search("x", 0.0, 0.5, 0.05, 1.0, 0.1, checks=tuple(range(1, 21)))
    for _ in range(200):
        # low fails (a low that succeeds is the limit at once, unchecked: it has no
        # failed value under it to bracket it)
        threshold = rng.randint(1, 20)
        holes = {k for k in range(threshold, 21) if rng.random() < 0.15}
        table = {k: k >= threshold and k not in holes for k in range(21)}
        found = search.run_line(spec, lambda v, t=table: t[spec.index(v)])
        # checks reach every value above: the search's limit is the brute-force one
        assert found.limit == brute_force(table.__getitem__, spec)


def test_replay_asks_only_what_is_missing_and_ignores_values_it_never_asked():
    succeeds = {k: k >= 40 for k in range(301)}
    known = {}
    while isinstance(step := search.decide(SPEC, known), search.Pending):
        assert not set(step.values) & set(known)
        known |= {k: succeeds[k] for k in step.values}
    assert SPEC.value(step.limit) == 0.4 and 200 not in step.tested
    extra = known | {200: False}  # another study's row at a value this one never asked
    assert search.decide(SPEC, extra) == step


@pytest.mark.parametrize(
    "table, fragment",
    [
        ({"key": "ground.friction", "low": 0.05, "high": 1.1}, "search.resolution: missing"),
        ({"key": "g", "low": 1.0, "high": 0.5, "resolution": 0.1}, "low < high <= ceiling"),
        ({"key": "g", "low": 0, "high": 1, "resolution": 0.1, "step": 1}, "unknown key"),
        ({"key": "g", "low": 0, "high": 1, "resolution": 0.1, "checks": [0]}, "search.checks"),
        ({"key": "g", "low": 0, "high": 1, "resolution": 0.1, "criterion": "x"}, "criterion"),
        ({"key": "g", "low": 0, "high": 1, "resolution": 0.0}, "above 0"),
    ],
)
def test_bad_search_table_is_one_clear_error(table, fragment):
    with pytest.raises(StudyError, match=fragment):
        search.from_table(table, "s.toml")


STUDY = """
scenarios = ["{step}"]
controllers = ["fixed"]
seeds = 1
keep = "none"
[grid]
"rover.suspension" = ["parallel"]
[search]
{search}
"""
SMALL = 'key = "ground.friction"\nlow = 0.25\nhigh = 0.75\nresolution = 0.25\nchecks = [1]'


def study_file(tmp_path: Path, search_text: str, extra: str = "") -> Path:
    path = tmp_path / "study.toml"
    step = ROOT / "studies" / "mu_min_step.toml"
    path.write_text(STUDY.format(step=step, search=search_text) + extra)
    return path


@pytest.mark.parametrize(
    "search_text, fragment",
    [
        (SMALL.replace("ground.friction", "ground.frictio"), "frictio"),
        (SMALL + "\nceiling = 5.0", "friction"),  # past the key's range (3)
        (SMALL.replace("ground.friction", "rover.suspension"), "grid key too"),
        (SMALL.replace("ground.friction", "seed"), "seeds"),
    ],
)
def test_bad_search_fails_at_plan_time(tmp_path, search_text, fragment):
    """Before anything runs or is written (the CLI makes a StudyError one line, exit 2)."""
    with pytest.raises(StudyError, match=fragment) as err:
        sweep.run_study(sweep.load_study(study_file(tmp_path, search_text)), tmp_path / "out")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_short_real_search_stores_each_value_and_resumes(tmp_path):
    """0.25 to 0.75 in steps of 0.25 on a 3.25 cm step at 0.1 m/s: three short runs, each
    a row; run again, nothing runs and the limit is the same."""
    path = study_file(tmp_path, SMALL)
    sets = ["terrain.height=0.0325", "rover.speed=0.1"]
    study = sweep.load_study(path, sets)
    first = sweep.run_study(study, tmp_path / "out", progress=False)
    ((line, found),) = first.found
    assert found is not None and found.limit is not None
    assert first.ran == len(found.tested) == len(first.rows)
    values = {j.point[-1][1] for j in first.jobs}
    assert values == {study.search.value(k) for k in found.tested}
    assert set(found.tested.values()) == {True, False}
    for job in first.jobs:  # short runs (of 60 s): each ended once it climbed or stalled
        summary = first.rows[job.run_id]["summary"]
        assert summary["success"] == found.tested[study.search.index(job.point[-1][1])]
        assert summary["sim_time_s"] < 40.0
    again = sweep.run_study(study, tmp_path / "out", progress=False)
    assert again.ran == 0 and again.skipped == len(first.jobs)
    assert again.found == first.found
    rows = search.limits(study.search, again.found)
    assert rows[0]["limit"] == study.search.value(found.limit)
