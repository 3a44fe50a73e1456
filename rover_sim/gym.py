"""The run's closed loop as Gymnasium environments (Gymnasium is an optional extra:
``pip install 'smac-rover-testbed[gym]'``).

Importing this module registers ``RoverSim/<scenario>-v0`` for every shipped scenario::

    import gymnasium
    import rover_sim.gym

    env = gymnasium.make("RoverSim/step_carpet-v0")  # kwargs: overrides=, reward=, ...
    observation, info = env.reset(seed=0)

An episode is the :mod:`rover_sim.env` (dm_env) episode of the same scenario and seed,
which is the run's closed loop: the same actions give the same observations, rewards and
end. ``reset(seed=s)`` starts an episode with seed ``s``; a ``reset()`` without a seed
starts the next seed, as the dm_env environment's episodes do. ``terminated`` is the
dm_env episode's termination (the back wheels past the obstacle, or the rover flipped),
``truncated`` the end of the scenario's duration. Ground truth is in ``info``
(:class:`rover_sim.env.GroundTruth`'s fields), never in the observation.

Action: ``Box((6,), float64)``, the wheel joint-rate commands in rad/s, SPEC's wheel
order, bounded by the drives' top speed (the dm_env action table).

Observation: ``Box((41,), float64)``, the dm_env observations flattened in this order
(units, signs and the ``valid`` flags as in the dm_env observation table; always finite):

=======  ================  =====  ====================================================
index    dm_env key        unit   what
=======  ================  =====  ====================================================
0        ``t``             s      time since the start of the run
1        ``pitch``         rad    chassis pitch, nose-up positive
2-4      ``bogie``         rad    bogie angles left, right, rear
5-10     ``wheel_angle``   rad    cumulative encoder angles, wheel order
11-16    ``wheel_rate``    rad/s  encoder rates, wheel order
17-18    ``ground_speed``  m/s,1  optical ground speed: velocity, quality
19       ``roll``          rad    chassis roll, left side up positive
20       ``yaw_rate``      rad/s  chassis yaw rate, turning left positive
21-40    ``valid``         1      1 where the reading at index 1-20 is one, 0 missing
=======  ================  =====  ====================================================

``render_mode="rgb_array"``: :meth:`RoverGymEnv.render` returns the side camera's image
(the dm_env environment's ``camera=True``), rendered off-screen (``MUJOCO_GL``).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import dm_env
import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:
    raise ImportError(
        "rover_sim.gym needs gymnasium: pip install 'smac-rover-testbed[gym]'"
    ) from None

from rover_sim import env as rover_env
from rover_sim.scene import scenario_file
from rover_sim.scene.config import Scenario

NAMESPACE = "RoverSim"
# The dm_env observation keys the Box holds, in its order.
KEYS = (*rover_env.OBSERVATIONS, rover_env.VALID)


def env_id(name: str) -> str:
    """The Gymnasium id of a shipped scenario."""
    return f"{NAMESPACE}/{name}-v0"


class RoverGymEnv(gymnasium.Env):
    """A scenario's closed loop, one control step per :meth:`step` (module docstring)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scenario: str | Path | Scenario,
        overrides: Iterable[str] = (),
        reward: rover_env.Reward | None = None,
        render_mode: str | None = None,
    ):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}: allowed None or 'rgb_array'")
        if isinstance(scenario, Scenario):
            scenario = scenario_file.replace(scenario, overrides)
        else:
            scenario = scenario_file.load(scenario, overrides)
        self.render_mode = render_mode
        self._reward = reward
        self._env = self._dm_env(scenario)
        self.metadata = {**self.metadata, "render_fps": scenario.controller.rate}
        action = self._env.action_spec()
        self.action_space = spaces.Box(action.minimum, action.maximum, action.shape, np.float64)
        specs = self._env.observation_spec()
        size = sum(int(np.prod(specs[k].shape)) for k in KEYS)
        low, high = np.full(size, -np.inf), np.full(size, np.inf)
        low[-rover_env.VALID_SIZE :], high[-rover_env.VALID_SIZE :] = 0.0, 1.0
        low[0], high[0] = 0.0, scenario.duration  # t
        self.observation_space = spaces.Box(low, high, (size,), np.float64)
        self._image: np.ndarray | None = None
        self._over = True

    @property
    def dm_env(self) -> rover_env.RoverEnv:
        """The dm_env environment that runs the episodes (``result()``, ``estimate``)."""
        return self._env

    def _dm_env(self, scenario: Scenario) -> rover_env.RoverEnv:
        camera = self.render_mode == "rgb_array"
        return rover_env.RoverEnv(scenario, camera=camera, reward=self._reward)

    def _out(self, timestep: dm_env.TimeStep) -> tuple[np.ndarray, dict]:
        obs = timestep.observation
        self._image = obs.get(rover_env.CAMERA)
        flat = np.concatenate([np.ravel(obs[k]) for k in KEYS])
        return flat, self._env.ground_truth()._asdict()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # a fresh environment: its first episode has this seed
            self._env.close()
            base = self._env.scenario
            self._env = self._dm_env(scenario_file.replace(base, [f"seed={seed}"]))
        self._over = False
        return self._out(self._env.reset())

    def step(self, action):
        if self._over:
            raise RuntimeError("the episode is over (or not started): call reset()")
        timestep = self._env.step(action)
        observation, info = self._out(timestep)
        last = timestep.last()
        self._over = last
        terminated = last and timestep.discount == 0.0
        truncated = last and not terminated
        return observation, float(timestep.reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The side camera's image at the latest observation (``rgb_array`` mode)."""
        return None if self._image is None else self._image.copy()

    def close(self) -> None:
        self._env.close()


def register() -> list[str]:
    """Register ``RoverSim/<scenario>-v0`` for every shipped scenario; the ids."""
    ids = []
    for name in scenario_file.shipped_names():
        ids.append(env_id(name))
        if ids[-1] not in gymnasium.registry:
            gymnasium.register(ids[-1], entry_point=RoverGymEnv, kwargs={"scenario": name})
    return ids


IDS = register()
