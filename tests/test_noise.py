"""Each random source of a run draws from its own stream of the seed: turning one sensor
on, or changing how much one source draws, leaves every other source's draws as they were."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rover_sim.scene import config, scenario_file
from rover_sim.sim.noise import STREAMS, noise_stream
from rover_sim.sim.sensors import NoisySensors
from rover_sim.sim.simulation import Simulation

N = 500


@pytest.fixture(scope="module")
def sim():
    return Simulation(scenario_file.load("step_carpet"))


def _noise(sensors: NoisySensors) -> dict[str, np.ndarray]:
    return {
        "pitch": sensors.pitch_noise,
        "bogie": sensors.bogie_noise,
        "rate": sensors.rate_noise,
        "imu": sensors.imu_noise,
    }


@pytest.mark.parametrize(
    "change",
    [
        {"dropout": 0.2},
        {"ground_speed": True},
        {"bogie_noise": 0.0},
        {"roll_noise": 0.0, "yaw_rate_noise": 0.0},
    ],
)
def test_one_source_changed_leaves_the_others_noise_as_it_was(sim, change):
    base = dataclasses.replace(
        config.SensorConfig(), pitch_noise=1e-3, bogie_noise=1e-3, rate_noise=0.01,
        roll_noise=1e-3, yaw_rate_noise=1e-3,
    )  # fmt: skip
    before = _noise(NoisySensors(base, sim, N, np.random.SeedSequence(7)))
    after = _noise(
        NoisySensors(dataclasses.replace(base, **change), sim, N, np.random.SeedSequence(7))
    )
    touched = {"bogie_noise": "bogie", "roll_noise": "imu"}.get(next(iter(change)))
    for name in before:
        if name != touched:
            assert np.array_equal(before[name], after[name]), name
    if touched:
        assert not np.array_equal(before[touched], after[touched])


def test_streams_are_distinct_seeded_and_keyed_by_name():
    seed = np.random.SeedSequence(3)
    draws = np.array([noise_stream(seed, name).standard_normal(2000) for name in STREAMS])
    corr = np.corrcoef(draws)
    assert np.abs(corr[~np.eye(len(STREAMS), dtype=bool)]).max() < 0.1
    again = noise_stream(np.random.SeedSequence(3), "pitch").standard_normal(2000)
    assert np.array_equal(again, draws[STREAMS.index("pitch")])
    other = noise_stream(np.random.SeedSequence(4), "pitch").standard_normal(2000)
    assert not np.array_equal(other, again)
    # a child seed's streams are not the root's
    child = noise_stream(np.random.SeedSequence(3, spawn_key=(0,)), "pitch").standard_normal(2000)
    assert not np.array_equal(child, again)
