"""A run's closed loop as a ``dm_env`` environment: an episode IS a run.

Each episode is one :class:`rover_sim.sim.runner.ClosedLoop`: the same physics, sensors,
noise, seeding and control rate as ``rover-sim run``, one control step per
:meth:`RoverEnv.step`. A policy that commands what the fixed controller commands
reproduces the fixed run's summary exactly. ::

    env = rover_sim.env.load("step_carpet", seed=0)
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policy(timestep.observation))
    env.result().summary          # the run's summary.json figures

Episode ``i`` (counting resets from 0) runs with seed ``seed + i``, the seeds ``compare``
gives its runs. Ground truth never enters the observation: :meth:`RoverEnv.ground_truth`
gives it for analysis.

Actions (``action_spec()``, a ``BoundedArray`` (6,) float64): the wheel joint-rate
commands, in SPEC's wheel order, bounded by the drives' top speed (``[rover.drive]``: the
no-load speed at full voltage through the gear, V / (k_t N); 4.62 rad/s by default):

=====  =====================  ======  ============  ==========================
index  wheel                  unit    range         MJCF actuator
=====  =====================  ======  ============  ==========================
0      front left             rad/s   [-4.62, 4.62] ``motor_front_left``
1      middle left            rad/s   [-4.62, 4.62] ``motor_middle_left``
2      back left              rad/s   [-4.62, 4.62] ``motor_back_left``
3      front right            rad/s   [-4.62, 4.62] ``motor_front_right``
4      middle right           rad/s   [-4.62, 4.62] ``motor_middle_right``
5      back right             rad/s   [-4.62, 4.62] ``motor_back_right``
=====  =====================  ======  ============  ==========================

With ``mode="torque"`` (``load(..., mode="torque")``, for a torque-level policy) the
actions are the six wheel torques instead, N m, positive driving forward, bounded by the
torque the drives' current limit gives (``[rover.drive]``: eta N k_t i_max; 1.51 N m by
default), action spec name ``wheel_torque_cmd``; the drives clip them further to what
the supply gives against the back-EMF (``rover_sim.sim.motors``).

As every controller's commands, an action passes through the heading hold before it
reaches the motors (``controller.heading_hold``, :class:`smac.heading.HeadingHold`): a
small left/right correction from the integrated IMU yaw rate (in torque mode as a
torque, ``runner.ClosedLoop``), so that an episode and a run commanded the same stay the
same run.

Observations (``observation_spec()``, an ordered dict of float64 arrays, always finite):
the measurement record the rover's controllers get (:class:`smac.measurement.Measurement`,
SPEC section 1 signs), noise and encoder ticks included. A missing reading (a dropout, or
a sensor the rover does not have) is 0, with 0 at its place in ``valid``; the record
holds NaN there, and :func:`measurement` gives it back:

=================  =====  ======  ===================================================
key                shape  unit    what (MJCF sensor)
=================  =====  ======  ===================================================
``t``              ()     s       time since the start of the run
``pitch``          ()     rad     chassis pitch from the IMU, nose-up positive
                                  (``imu_quat``)
``bogie``          (3,)   rad     bogie angles left, right, rear (``bogie_*_angle``)
``wheel_angle``    (6,)   rad     cumulative encoder angles (``wheel_*_angle``)
``wheel_rate``     (6,)   rad/s   encoder rates (``wheel_*_rate``)
``ground_speed``   (2,)   m/s, 1  optical ground-speed sensor: velocity, quality (0
                                  and invalid without the sensor, ``[sensors]
                                  ground_speed``, or on a dropout)
``roll``           ()     rad     chassis roll from the IMU, left side up positive
                                  (``imu_quat``)
``yaw_rate``       ()     rad/s   chassis yaw rate from the IMU, turning left
                                  positive (``imu_gyro`` with ``imu_quat``)
``valid``          (20,)  1       1 where a reading is one, 0 where it is missing:
                                  ``pitch``, ``bogie`` (3), ``wheel_angle`` (6),
                                  ``wheel_rate`` (6), ``ground_speed`` (2), ``roll``,
                                  ``yaw_rate``, in that order
``side_camera``    (H,    0-255   only with ``camera=True``: the side camera's RGB
                   W, 3)          image (uint8; size from the scenario's [camera])
=================  =====  ======  ===================================================

Reward (per step, configurable with ``reward=``; the default's weights are the
scenario's ``[reward]`` section):

==================  =====  ===================================================
term                unit   what
==================  =====  ===================================================
progress            m      + mean x of the two middle wheel centers, this
                           instant minus the previous one
slip distance       m      - ``reward.slip`` x sum over wheels of the integral
                           of the slip speed over the step (SPEC section 5)
energy              J      - ``reward.energy`` (m/J) x the motors' positive work
                           over the step
==================  =====  ===================================================

Summed over an episode the slip and energy terms are the run's ``slip_distance_m`` and
``energy_J``.

Episode end: it terminates (discount 0) with the step that follows the first control
instant at which the back wheel centers are a wheel radius past the obstacle (each side
past its own: ``metrics.side_extents``; on flat ground the terrain's ``x``), or the
chassis is pitched or rolled beyond ``metrics.FLIP_PITCH``: the instant a run's metrics
decide success on is then in the episode's log, so ``result()`` counts the episode
exactly as the run's summary would. It is truncated (discount 1) at the scenario's
duration. The terminal observation of a truncated episode (t = duration, an instant no
run measures) draws its sensor noise from its own stream of the seed, so the run's noise
stays the same.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import NamedTuple

import dm_env
import numpy as np
from dm_env import specs

from rover_sim.optics.imaging import Renderer
from rover_sim.scene import scenario_file
from rover_sim.scene.config import RewardConfig, Scenario
from rover_sim.sim import metrics
from rover_sim.sim.controllers import as_command
from rover_sim.sim.motors import MODES
from rover_sim.sim.noise import STREAMS
from rover_sim.sim.runner import ClosedLoop, RunResult, with_seed
from rover_sim.sim.sensors import NoisySensors
from rover_sim.sim.simulation import Readouts, SimulationError
from smac.estimator import Estimate
from smac.geometry import RoverGeometry
from smac.measurement import SIDES, WHEELS, GroundSpeed, GroundSpeedSensor, Measurement

# The measurement record's fields as observations: name -> shape (units in the docstring).
OBSERVATIONS: dict[str, tuple[int, ...]] = {
    "t": (),
    "pitch": (),
    "bogie": (3,),
    "wheel_angle": (6,),
    "wheel_rate": (6,),
    "ground_speed": (2,),
    "roll": (),
    "yaw_rate": (),
}
# The readings that may be missing, in the order of the ``valid`` observation.
READINGS = tuple(k for k in OBSERVATIONS if k != "t")
VALID = "valid"
VALID_SIZE = sum(int(np.prod(OBSERVATIONS[k])) for k in READINGS)
CAMERA = "side_camera"
MIDDLE = [WHEELS.index(f"middle_{side}") for side in SIDES]
BACK = [WHEELS.index(f"back_{side}") for side in SIDES]


class StepTerms(NamedTuple):
    """What one control step did, from the simulator's truth, for rewards."""

    progress: float  # m, mean x of the middle wheel centers, this instant minus the last
    slip_distance: np.ndarray  # (6,) m, integral of |v_s| over the step's physics steps
    energy: float  # J, the motors' positive work over the step


Reward = Callable[[StepTerms], float]


def weighted_reward(weights: RewardConfig) -> Reward:
    """The default reward: progress - slip * slip distance - energy * energy."""

    def reward(terms: StepTerms) -> float:
        slip = float(terms.slip_distance.sum())
        return terms.progress - weights.slip * slip - weights.energy * terms.energy

    return reward


class GroundTruth(NamedTuple):
    """The simulator's truth at the latest observation's instant (world frame, SI, SPEC
    section 1 and 5 signs); never part of the observation."""

    t: float  # s
    wheel_center: np.ndarray  # (6, 2) wheel centers (x, z), m
    wheel_velocity: np.ndarray  # (6, 2) their velocities (vx, vz), m/s
    wheel_rate_world: np.ndarray  # (6,) absolute wheel rates about the axles, rad/s
    slip_velocity: np.ndarray  # (6,) v_s = omega r - v_t, m/s
    chassis: np.ndarray  # (3,) chassis x, z (m) and pitch (rad)
    bogie: np.ndarray  # (3,) true bogie angles left, right, rear, rad
    slip_distance: np.ndarray  # (6,) integral of |v_s| dt since t = 0, m
    energy: float  # the motors' positive work since t = 0, J


def _middle_x(truth: Readouts) -> float:
    """Mean x of the two middle wheel centers, m (scalar arithmetic: this is per step)."""
    x = truth.wheel_center[:, 0]
    return 0.5 * float(x[MIDDLE[0]] + x[MIDDLE[1]])


def measurement(observation: dict, sensor: GroundSpeedSensor | None = None) -> Measurement:
    """The measurement record an observation holds: a controller's ``command`` input, so
    ``controller.command(measurement(timestep.observation, env.ground_speed_sensor))`` is
    a policy (``sensor``: the ground-speed sensor's mount and scale, if it has one). The
    readings ``valid`` marks missing are NaN in it, as in the rover's own record."""
    values = np.concatenate([np.ravel(observation[k]) for k in READINGS]).astype(float)
    values[np.asarray(observation[VALID]) == 0] = np.nan
    parts, start = {}, 0
    for k in READINGS:
        size = int(np.prod(OBSERVATIONS[k]))
        part = values[start : start + size]
        parts[k] = part if OBSERVATIONS[k] else float(part[0])
        start += size
    velocity, quality = (float(v) for v in parts["ground_speed"])
    ground = None if sensor is None else GroundSpeed(velocity, quality, sensor)
    return Measurement(
        t=float(observation["t"]),
        pitch=parts["pitch"],
        bogie=parts["bogie"],
        wheel_angle=parts["wheel_angle"],
        wheel_rate=parts["wheel_rate"],
        ground_speed=ground,
        roll=parts["roll"],
        yaw_rate=parts["yaw_rate"],
    )


class RoverEnv(dm_env.Environment):
    """The closed loop of a scenario, one control step per :meth:`step` (module
    docstring: actions, observations, reward and episode end)."""

    def __init__(
        self,
        scenario: Scenario,
        camera: bool = False,
        reward: Reward | None = None,
        mode: str = "rate",
    ):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.scenario = scenario
        self.camera = camera
        self.mode = mode
        self._reward = reward or weighted_reward(scenario.reward)
        self._episode = 0
        self._loop = self._new_loop()
        self._fresh = True  # the loop above is unused: reset() starts episode 0 on it
        self._ended = True  # step() on a fresh environment resets it
        drive = scenario.rover.drive
        top = np.full(6, drive.no_load_speed if mode == "rate" else drive.stall_torque)
        name = "wheel_rate_cmd" if mode == "rate" else "wheel_torque_cmd"
        self._action_spec = specs.BoundedArray((6,), float, -top, top, name=name)
        obs = OrderedDict(
            (k, specs.Array(shape, float, name=k)) for k, shape in OBSERVATIONS.items()
        )
        obs[VALID] = specs.BoundedArray((VALID_SIZE,), float, 0.0, 1.0, name=VALID)
        if camera:
            c = scenario.camera
            obs[CAMERA] = specs.BoundedArray((c.height, c.width, 3), np.uint8, 0, 255, name=CAMERA)
        self._observation_spec = obs
        self._renderer: Renderer | None = None
        self._truth: Readouts | None = None  # at the latest observation's instant
        self._estimate: Estimate | None = None

    # ------------------------------------------------------------------ dm_env
    def reset(self) -> dm_env.TimeStep:
        if not self._fresh:
            self._episode += 1
            self._loop = self._new_loop()
        self._fresh, self._ended = False, False
        loop = self._loop
        if self.camera:  # a new scene each episode (the terrain may depend on the seed)
            self.close()
            self._renderer = Renderer(loop.sim.model)  # the one call into the camera
        meas, self._estimate = loop.observe()
        self._truth = loop.sim.readouts(loop.sim.data.sensordata.copy())
        return dm_env.restart(self._observation(meas))

    def step(self, action) -> dm_env.TimeStep:
        if self._ended:
            return self.reset()
        loop = self._loop
        cmd = as_command(action, "the action is", self.mode)
        truth = self._truth  # at the instant the command was issued for
        slip0, energy0 = loop.log.slip_distance.copy(), loop.log.energy
        try:
            loop.advance(cmd)
            terminated = self._finished(truth)
            if loop.done and not terminated:
                meas = self._terminal_measurement()
                self._estimate = None
            else:
                meas, self._estimate = loop.observe()
        except SimulationError:
            self._ended = True  # the episode is over; the next step() starts another
            raise
        self._truth = loop.sim.readouts(loop.sim.data.sensordata.copy())
        progress = _middle_x(self._truth) - _middle_x(truth)
        terms = StepTerms(
            float(progress), loop.log.slip_distance - slip0, loop.log.energy - energy0
        )
        reward = float(self._reward(terms))
        observation = self._observation(meas)
        if terminated or loop.done:
            self._ended = True
            if terminated:
                return dm_env.termination(reward, observation)
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def action_spec(self) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self) -> OrderedDict:
        return self._observation_spec

    def reward_spec(self) -> specs.Array:
        return specs.Array((), float, name="reward")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ analysis
    @property
    def geometry(self) -> RoverGeometry:
        """The rover geometry read from the model (what controller factories get)."""
        return self._loop.sim.geometry

    @property
    def estimate(self) -> Estimate | None:
        """The SMAC estimate made from the latest observation (None without the
        estimator, and at a truncated episode's terminal instant): what a controller
        with ``needs_estimate`` gets."""
        return self._estimate

    def ground_truth(self) -> GroundTruth:
        """The simulator's truth at the latest observation's instant."""
        loop, r = self._loop, self._truth
        if r is None:
            raise RuntimeError("ground_truth() needs an observation: call reset() first")
        v_s, _ = metrics.slip_velocity(
            r.wheel_center, r.wheel_velocity, r.wheel_rate_world, loop.paths
        )
        return GroundTruth(
            t=float(loop.sim.time),
            wheel_center=r.wheel_center.copy(),  # the env's own copy decides the episode end
            wheel_velocity=r.wheel_velocity.copy(),
            wheel_rate_world=r.wheel_rate_world.copy(),
            slip_velocity=v_s,
            chassis=r.chassis.copy(),
            bogie=r.bogie.copy(),
            slip_distance=loop.log.slip_distance.copy(),
            energy=float(loop.log.energy),
        )

    def result(self) -> RunResult:
        """The episode's run: its log and summary (SPEC section 7) over the steps taken,
        the same as ``runner.run`` gives for a run commanded the same."""
        return self._loop.result()

    # ------------------------------------------------------------------ internals
    def _new_loop(self) -> ClosedLoop:
        loop = ClosedLoop(with_seed(self.scenario, self.scenario.seed + self._episode))
        loop.mode = self.mode
        finish = tuple(t.x for t in loop.scenario.side_terrains)  # this episode's terrain
        extents = metrics.side_extents(loop.paths, finish)
        # Per side, as metrics.traverse decides.
        self._clear_x = [end + loop.paths.radius for _, end in extents]
        return loop

    def _finished(self, truth: Readouts) -> bool:
        """The back wheels past the obstacle, or the rover flipped, at an instant."""
        x = truth.wheel_center[:, 0]
        cleared = x[BACK[0]] >= self._clear_x[0] and x[BACK[1]] >= self._clear_x[1]
        tilt = np.abs(truth.chassis_rpy[:2]).max()
        return bool(cleared or tilt >= metrics.FLIP_PITCH)

    def _terminal_measurement(self) -> Measurement:
        loop, scenario = self._loop, self._loop.scenario
        seed = np.random.SeedSequence(scenario.seed, spawn_key=(STREAMS.index("terminal"),))
        sensors = NoisySensors(scenario.sensors, loop.sim, 1, seed)
        return sensors.measure(0, loop.sim.time, loop.sim.sense())

    @property
    def ground_speed_sensor(self) -> GroundSpeedSensor | None:
        """The ground-speed sensor's mount and scale, or None without one."""
        ground = self._loop.sensors.ground
        return None if ground is None else ground.spec

    def _observation(self, meas: Measurement) -> OrderedDict:
        g = meas.ground_speed
        reading = (np.nan, np.nan) if g is None else (g.velocity, g.quality)
        obs = OrderedDict(
            (k, np.array(reading if k == "ground_speed" else getattr(meas, k), dtype=float))
            for k in OBSERVATIONS
        )
        valid = np.concatenate([np.isfinite(np.ravel(obs[k])) for k in READINGS])
        for k in READINGS:
            obs[k] = np.where(np.isfinite(obs[k]), obs[k], 0.0)
        obs[VALID] = valid.astype(float)
        if self._renderer is not None:
            obs[CAMERA] = self._renderer.render(self._loop.sim.data.qpos)
        return obs


def load(
    scenario: str | Path | Scenario,
    seed: int | None = None,
    overrides: Iterable[str] = (),
    camera: bool = False,
    reward: Reward | None = None,
    mode: str = "rate",
) -> RoverEnv:
    """The environment of a scenario (a shipped name, a path or a :class:`Scenario`),
    with ``--set``-style ``overrides`` and the first episode's ``seed`` (default: the
    scenario's). ``camera``: add the side camera's image to the observation. ``reward``:
    a function of :class:`StepTerms` (default: :func:`weighted_reward` with the
    scenario's weights). ``mode``: the actions are wheel joint rates (``"rate"``) or
    wheel torques (``"torque"``), as a controller's ``mode``. ScenarioError on bad
    input."""
    overrides = list(overrides) + ([] if seed is None else [f"seed={seed}"])
    if isinstance(scenario, Scenario):
        scenario = scenario_file.replace(scenario, overrides) if overrides else scenario
    else:
        scenario = scenario_file.load(scenario, overrides)
    return RoverEnv(scenario, camera=camera, reward=reward, mode=mode)
