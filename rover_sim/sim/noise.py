"""The random streams of a run: one per random source, each a child of the run's seed.

A single generator shared by the sources would make each source's draws depend on how
much the sources before it drew: turning on a sensor, or adding one, would change the
noise of every reading after it. Here a source's draws depend only on the seed and its
name.
"""

from __future__ import annotations

import numpy as np

#: The run's random sources, each drawn from its own stream (:func:`noise_stream`). New
#: sources go at the end: a stream's key is its place here.
STREAMS = (
    "terminal",  # rover_sim.env's one extra measurement after an episode's last step
    "start_jitter",
    "pitch",
    "bogie",
    "rate",
    "roll",
    "yaw_rate",
    "dropout",  # one column per reading, in the order of _readings' output
    "ground_speed",
    "ground_speed_quality",
    "ground_speed_dropout",
)


def noise_stream(seed: np.random.SeedSequence, name: str) -> np.random.Generator:
    """The generator of one random source of the run seeded by ``seed``: the child of
    ``seed`` whose spawn key is the source's place in :data:`STREAMS`, so that what one
    source draws never depends on what, or how much, the others draw."""
    key = (*seed.spawn_key, STREAMS.index(name))
    return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=key))
