"""The closed loop: sensors -> controller -> motors -> physics, logged at the control rate.

A run is a pure function of (scenario, seed): :func:`run` builds everything it needs, so
many runs can go in parallel worker processes. Ground truth is logged beside what the
controller saw and never reaches it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from rover_sim import arena, metrics
from rover_sim.controllers import make_controller, make_estimator
from rover_sim.scenario import Scenario
from rover_sim.sensors import SensorModel
from rover_sim.simulation import Simulation, pitch_from_quat
from rover_sim.terrain import WheelCentrePath
from smac.estimator import Estimate, SmacEstimator
from smac.measurement import Measurement


@dataclass
class RunResult:
    scenario: Scenario
    log: dict[str, np.ndarray]
    summary: dict


class Log:
    """One row per control step: the raw sensordata (rover and truth sensors), qpos, the
    command and the measurements the controller saw. :meth:`arrays` derives the SPEC
    section 7 arrays from it, vectorized, after the run."""

    def __init__(self, sim: Simulation, n: int):
        self.sim = sim
        m = sim.model
        self.t = np.zeros(n)
        self.sensordata = np.zeros((n, m.nsensordata))
        self.qpos = np.zeros((n, m.nq))
        self.cmd = np.zeros((n, 6))
        self.meas = np.zeros((n, 16))  # pitch, 3 bogies, 6 angles, 6 rates

    def record(self, k: int, sensordata: np.ndarray, meas: Measurement, cmd: np.ndarray) -> None:
        self.t[k] = meas.t
        self.sensordata[k] = sensordata
        self.qpos[k] = self.sim.data.qpos
        self.cmd[k] = cmd
        row = self.meas[k]
        row[0] = meas.pitch
        row[1:4] = meas.bogie
        row[4:10] = meas.wheel_angle
        row[10:] = meas.wheel_rate

    def arrays(self) -> dict[str, np.ndarray]:
        sim, sd = self.sim, self.sensordata
        n = len(self.t)
        pos = sd[:, sim.s_wheel_pos].reshape(n, 6, 3)
        vel = sd[:, sim.s_wheel_vel].reshape(n, 6, 3)
        chassis = sd[:, sim.s_chassis_pos]
        return {
            "t": self.t,
            "wheel_center_true": pos[..., ::2],
            "wheel_center_vel": vel[..., ::2],
            "chassis_pose": np.column_stack(
                [chassis[:, 0], chassis[:, 2], pitch_from_quat(sd[:, sim.s_chassis_quat])]
            ),
            "bogie_true": sd[:, sim.s_bogie],
            "wheel_speed_cmd": self.cmd,
            "wheel_speed": sd[:, sim.s_wheel_rate],
            "torque": sd[:, sim.s_torque],
            "meas_pitch": self.meas[:, 0],
            "meas_bogie": self.meas[:, 1:4],
            "meas_wheel_angle": self.meas[:, 4:10],
            "meas_wheel_rate": self.meas[:, 10:],
            "qpos": self.qpos,
        }


class EstimateLog:
    """The estimator's outputs per control step, and snapshots of its beliefs and profile
    every ``snapshot_dt`` seconds (for the paper's figure 3)."""

    def __init__(self, estimator: SmacEstimator, n: int, dt: float, snapshot_dt: float = 0.5):
        self.estimator = estimator
        self.mw_x = np.full((n, 2), np.nan)
        self.mw_std = np.full((n, 2), np.nan)
        self.centres = np.full((n, 6, 2), np.nan)
        self.every = max(1, round(snapshot_dt / dt))
        self.snapshots: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []

    def record(self, k: int, est: Estimate) -> None:
        self.mw_x[k] = est.mw_x
        self.mw_std[k] = [s.x_std for s in est.sides]
        self.centres[k] = est.wheel_centres
        if k % self.every == 0:
            beliefs = self.estimator.beliefs
            _, profile_z = self.estimator.profile_arrays()
            self.snapshots.append(
                (
                    est.t,
                    np.array([b.grid for b in beliefs]),
                    np.array([b.values for b in beliefs]),
                    profile_z,
                )
            )

    def arrays(self) -> dict[str, np.ndarray]:
        profile_x, profile_z = self.estimator.profile_arrays()
        n_prof = profile_x.shape[1]
        snap_z = np.full((len(self.snapshots), 2, n_prof), np.nan)
        for i, (*_, z) in enumerate(self.snapshots):
            snap_z[i, :, : z.shape[1]] = z[:, :n_prof]
        return {
            "mw_x_est": self.mw_x,
            "mw_x_std": self.mw_std,
            "wheel_center_est": self.centres,
            "profile_x": profile_x,
            "profile_z": profile_z,
            "belief_t": np.array([s[0] for s in self.snapshots]),
            "belief_x": np.array([s[1] for s in self.snapshots]),
            "belief_p": np.array([s[2] for s in self.snapshots]),
            "profile_snapshot_z": snap_z,
        }


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    return scenario if seed is None else dataclasses.replace(scenario, seed=seed)


def run(scenario: Scenario, seed: int | None = None, progress: bool = False) -> RunResult:
    """Simulate a scenario in closed loop and compute its ground-truth metrics.

    Raises ``SimulationError`` (naming the simulated time) if the physics goes unstable.
    """
    scenario = with_seed(scenario, seed)
    wall_start = time.perf_counter()
    rng = np.random.default_rng(scenario.seed)
    jitter = scenario.rover.start_jitter
    sim = Simulation(scenario, scenario.rover.start_x + rng.uniform(-jitter, jitter))
    n = scenario.n_control_steps
    sensors = SensorModel(scenario.sensors, sim, n, rng)
    ground = arena.ground_polyline(scenario)
    path = WheelCentrePath(ground, sim.geometry.wheel_radius)
    controller = make_controller(scenario, sim, path)
    substeps = scenario.substeps
    # The SMAC controller runs its own estimator; other controllers get one as an
    # observer if the scenario asks for it.
    estimator, estimate = getattr(controller, "estimator", None), None
    if estimator is not None:
        estimate = lambda meas: controller.last_estimate  # noqa: E731
    elif scenario.controller.estimator:
        estimator = make_estimator(scenario, sim)
        estimate = estimator.update
    est_log = EstimateLog(estimator, n, scenario.control_dt) if estimator else None

    sim.settle(int(round(scenario.sim.settle_time / scenario.control_dt)) * substeps)

    log = Log(sim, n)
    bar = tqdm(
        total=n,
        disable=not progress,
        delay=2.0,
        mininterval=0.5,
        unit="step",
        desc=f"{scenario.name} [{scenario.controller.type}]",
        leave=False,
    )
    with bar:
        for k in range(n):
            sensordata = sim.sense()
            meas = sensors.measure(k, sim.time, sensordata)
            cmd = controller.command(meas)
            log.record(k, sensordata, meas, cmd)
            if est_log is not None:
                est_log.record(k, estimate(meas))
            sim.act(cmd, substeps)
            bar.update()

    logs = log.arrays()
    logs["slip_velocity"], logs["slip_ratio"] = metrics.slip(logs, path)
    logs["power"] = logs["torque"] * logs["wheel_speed"]  # mechanical power per motor, W
    logs["ground"] = ground
    logs["path_true"] = path.points
    logs["wheel_radius"] = np.array(sim.geometry.wheel_radius)
    summary = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "seed": scenario.seed,
        "sim_time_s": float(n * scenario.control_dt),
        "start_x_m": sim.start_x,
        **metrics.summarize(logs, path, scenario.terrain.span(scenario.seed), scenario.control_dt),
    }
    if est_log is not None:
        logs |= est_log.arrays()
        summary |= metrics.estimator_errors(logs, path)
        summary["estimator_counters"] = {k: list(v) for k, v in est_log.estimator.counters.items()}
    wall = time.perf_counter() - wall_start
    summary["wall_time_s"] = wall
    summary["real_time_factor"] = summary["sim_time_s"] / wall
    return RunResult(scenario, logs, summary)
