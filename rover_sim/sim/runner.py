"""The closed loop: sensors -> estimator -> controller -> wheel drives -> physics, logged
at the control rate, integrated at the physics rate.

A run is a pure function of (scenario, seed): :func:`run` builds everything it needs, so
many runs can go in parallel worker processes. Ground truth is logged beside what the
controller saw and never reaches it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from rover_sim.scene import readouts, scenario_file
from rover_sim.scene.config import SNAPSHOT_DT, Scenario
from rover_sim.scene.terrain import SidePaths, WheelCenterPath
from rover_sim.sim import log_schema, metrics, provenance
from rover_sim.sim.contacts import WheelContacts
from rover_sim.sim.controllers import make_controller, make_estimator
from rover_sim.sim.noise import noise_stream
from rover_sim.sim.progress import bar as progress_bar
from rover_sim.sim.sensors import NoisySensors
from rover_sim.sim.simulation import Simulation
from smac.control import Controller
from smac.estimator import Estimate, SmacEstimator
from smac.heading import HeadingHold
from smac.measurement import Measurement


@dataclass
class RunResult:
    """A run: ``scenario`` as given (its ``[randomize]`` table included: what reruns it and
    what its folder's scenario.toml holds), its log and summary, and ``sampled``, the
    scenario the seed ran (``scenario`` with the values of ``summary["randomized"]``;
    ``scenario`` itself when nothing is randomized)."""

    scenario: Scenario
    log: dict[str, np.ndarray]
    summary: dict
    sampled: Scenario
    qpos_names: tuple[str, ...] = ()  # the log's qpos columns (log_schema.qpos_names)


class Log:
    """One row per control step k, in two kinds of arrays (SPEC section 7 names):

    - instant arrays hold the state at the control instant t_k, when the controller saw
      the measurements and issued its command: ``t``, ``wheel_center_true``,
      ``wheel_center_vel``, ``chassis_pose``, ``bogie_true``, ``qpos``, the ``meas_*``
      arrays and the command: ``wheel_speed_cmd`` (rad/s) in rate mode,
      ``wheel_torque_cmd`` (N m) in torque mode, the other one NaN;
    - interval arrays hold the response to that command: means over the physics steps of
      the interval [t_k, t_k + 1/rate) that follows it: ``wheel_speed`` (encoder rate),
      ``wheel_rate_world``, ``torque``, ``power``, ``slip_velocity``, ``slip_ratio``.

    So a command and the torque and rates it caused are read in the same row. The run's
    integrals (slip distance, energy) are summed over every physics step. Intervals are
    processed :attr:`BLOCK` at a time, and whatever is pending when the integrals or the
    arrays are read, so they are always up to date.
    """

    BLOCK = 50  # intervals processed together (one interval: about 1 kB per physics step)

    def __init__(self, sim: Simulation, paths: SidePaths, n: int):
        self.sim, self.paths = sim, paths
        m = sim.model
        self.h = m.opt.timestep
        self.t = np.zeros(n)
        self.sensordata = np.zeros((n, m.nsensordata))
        self.qpos = np.zeros((n, m.nq))
        self.cmd = np.full((n, 6), np.nan)
        self.torque_cmd = np.full((n, 6), np.nan)
        self.meas = np.zeros((n, 18))  # pitch, 3 bogies, 6 angles, 6 rates, roll, yaw rate
        self.ground_speed = np.full((n, 2), np.nan)  # velocity, quality; NaN: no reading
        self.response = {
            k: np.zeros((n, 6))
            for k in ("wheel_speed", "wheel_rate_world", "torque", "power", "slip_velocity")
        }
        self.response["slip_ratio"] = np.zeros((n, 6))
        self._slip_distance = np.zeros(6)
        self._energy = 0.0
        self._abs_ratio_sum = 0.0
        self._physics_steps = 0
        self._pending: list[tuple[int, np.ndarray]] = []  # intervals not yet in the above

    def record(self, k: int, sensordata: np.ndarray, meas: Measurement, cmd: np.ndarray) -> None:
        """The control instant: what the controller saw and what it commanded."""
        self.t[k] = meas.t
        self.sensordata[k] = sensordata
        self.qpos[k] = self.sim.data.qpos
        (self.cmd if self.sim.drive.mode == "rate" else self.torque_cmd)[k] = cmd
        row = self.meas[k]
        row[0] = meas.pitch
        row[1:4] = meas.bogie
        row[4:10] = meas.wheel_angle
        row[10:16] = meas.wheel_rate
        row[16:] = meas.roll, meas.yaw_rate
        if meas.ground_speed is not None:
            self.ground_speed[k] = meas.ground_speed.velocity, meas.ground_speed.quality

    def record_interval(self, k: int, interval: np.ndarray) -> None:
        """The physics steps that followed command k (``Simulation.interval``)."""
        self._pending.append((k, interval))
        if len(self._pending) >= self.BLOCK:
            self._flush()

    def _flush(self) -> None:
        """Response means and integrals of the pending intervals, in one vectorized pass
        (per control step, the path query and the readouts cost more than the physics):
        the same arithmetic per row as one interval at a time, and the integrals summed
        in the same order, so the figures do not depend on the block size."""
        if not self._pending:
            return
        ks = [k for k, _ in self._pending]
        r = self.sim.readouts(np.stack([rows for _, rows in self._pending]))
        self._pending = []
        v_s, ratio = metrics.slip_velocity(
            r.wheel_center, r.wheel_velocity, r.wheel_rate_world, self.paths
        )
        power = r.torque * r.wheel_rate
        out = self.response
        out["wheel_speed"][ks] = r.wheel_rate.mean(axis=1)
        out["wheel_rate_world"][ks] = r.wheel_rate_world.mean(axis=1)
        out["torque"][ks] = r.torque.mean(axis=1)
        out["power"][ks] = power.mean(axis=1)
        out["slip_velocity"][ks] = v_s.mean(axis=1)
        out["slip_ratio"][ks] = ratio.mean(axis=1)
        b, nstep = power.shape[:2]
        slip = np.abs(v_s).sum(axis=1) * self.h
        self._slip_distance = _running_sum(self._slip_distance, slip)
        energy = np.maximum(power, 0.0).reshape(b, -1).sum(axis=1) * self.h
        self._energy = float(_running_sum(self._energy, energy))
        abs_ratio = np.abs(ratio).reshape(b, -1).sum(axis=1)
        self._abs_ratio_sum = float(_running_sum(self._abs_ratio_sum, abs_ratio))
        self._physics_steps += b * nstep

    @property
    def slip_distance(self) -> np.ndarray:
        """(6,) integral of |v_s| dt per wheel so far, m."""
        self._flush()
        return self._slip_distance

    @property
    def energy(self) -> float:
        """Integral of sum max(tau w_joint, 0) dt so far, J."""
        self._flush()
        return self._energy

    def integrals(self) -> metrics.Integrals:
        self._flush()
        return metrics.Integrals(
            slip_distance=self._slip_distance.copy(),
            energy=self._energy,
            duration=self._physics_steps * self.h,
            slip_ratio_mean_abs=self._abs_ratio_sum / max(6 * self._physics_steps, 1),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        self._flush()
        r = self.sim.readouts(self.sensordata)
        return {
            "t": self.t,
            "wheel_center_true": r.wheel_center,
            "wheel_center_vel": r.wheel_velocity,
            "chassis_pose": r.chassis,
            "chassis_rpy": r.chassis_rpy,
            "bogie_true": r.bogie,
            "wheel_speed_cmd": self.cmd,
            "wheel_torque_cmd": self.torque_cmd,
            **self.response,
            "meas_pitch": self.meas[:, 0],
            "meas_bogie": self.meas[:, 1:4],
            "meas_wheel_angle": self.meas[:, 4:10],
            "meas_wheel_rate": self.meas[:, 10:16],
            "meas_roll": self.meas[:, 16],
            "meas_yaw_rate": self.meas[:, 17],
            "meas_ground_speed": self.ground_speed[:, 0],
            "meas_ground_quality": self.ground_speed[:, 1],
            "qpos": self.qpos,
            **{t.log: r.truth(key) for key, t in readouts.TRUTH.items() if t.log},
        }


def _running_sum(start, terms: np.ndarray):
    """``start + terms[0] + terms[1] + ...``, added in that order, as when each interval
    was summed on its own."""
    for term in terms:
        start = start + term
    return start


class EstimateLog:
    """The estimator's outputs per control step, and snapshots of its beliefs and profile
    every ``SNAPSHOT_DT`` seconds (for the paper's figure 3)."""

    def __init__(self, estimator: SmacEstimator, n: int, dt: float):
        self.estimator = estimator
        # per step: x mean (left, right), x std (left, right), 6 wheel centers (x, z)
        self.rows = np.full((n, 16), np.nan)
        self.every = max(1, round(SNAPSHOT_DT / dt))
        self.snapshots: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []

    def record(self, k: int, est: Estimate) -> None:
        left, right = est.sides  # one row from plain floats: cheaper than three arrays
        self.rows[k] = (
            left.x_mean,
            right.x_mean,
            left.x_std,
            right.x_std,
            *left.front,
            *left.middle,
            *left.back,
            *right.front,
            *right.middle,
            *right.back,
        )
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
            "mw_x_est": self.rows[:, 0:2],
            "mw_x_std": self.rows[:, 2:4],
            "wheel_center_est": self.rows[:, 4:].reshape(-1, 6, 2),
            "profile_x": profile_x,
            "profile_z": profile_z,
            "profile_measured": self.estimator.profile_measured(),
            "belief_t": np.array([s[0] for s in self.snapshots]),
            "belief_x": np.array([s[1] for s in self.snapshots]),
            "belief_p": np.array([s[2] for s in self.snapshots]),
            "profile_snapshot_z": snap_z,
        }


class RunStop:
    """The ``[sim]`` stops that end a run once it has shown its outcome (searches run
    many short runs): ``stop_when_crossed``, both back wheel centers more than r past
    their side's obstacle, the crossing of :func:`metrics.traverse_side`; and
    ``stop_when_stalled`` = L, the chassis moved less than STALL_DISTANCE over the last
    L / speed seconds of control instants. Judged at each control instant, after its
    command is issued: the run ends with that command's interval."""

    STALL_DISTANCE = 0.005  # m

    def __init__(self, scenario: Scenario, paths: SidePaths, r: float):
        finish = tuple(t.x for t in scenario.side_terrains)
        self.clear_x = np.array([end + r for _, end in metrics.side_extents(paths, finish)])
        self.crossed = scenario.sim.stop_when_crossed
        travel = scenario.sim.stop_when_stalled
        self.window = round(travel / scenario.rover.speed / scenario.control_dt) if travel else 0
        self.active = self.crossed or self.window > 0
        self.chassis_x = np.zeros(scenario.n_control_steps)
        self.stopped = False

    def observe(self, k: int, readouts) -> None:
        """Control instant ``k``'s truth (``Simulation.readouts``)."""
        self.chassis_x[k] = x = readouts.chassis[0]
        back = readouts.wheel_center[[2, 5], 0]
        if self.crossed and (back >= self.clear_x).all():
            self.stopped = True
        m = self.window
        if m and k >= m and x - self.chassis_x[k - m + 1] < self.STALL_DISTANCE:
            self.stopped = True


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    return scenario if seed is None else dataclasses.replace(scenario, seed=seed)


class ClosedLoop:
    """One run's closed loop, one control step at a time: :meth:`observe` gives what the
    rover measures at the current control instant (and the SMAC estimate, if one runs),
    :meth:`advance` applies a wheel command for one control interval, :meth:`result`
    computes the ground-truth metrics. The runner and the environment API drive it the
    same way, so both give the same run. The estimator belongs to the loop, not to a
    controller: controllers that want it receive its estimate. So does the heading hold
    (:class:`smac.heading.HeadingHold`, ``controller.heading_hold``): every command,
    whichever controller or policy issued it, gets its correction in :meth:`advance`,
    and the log's ``wheel_speed_cmd`` is the corrected command the motors got, beside
    ``yaw_est`` (rad), ``mu_required`` (the friction the wheels' contacts need at each
    interval's end, :mod:`rover_sim.sim.contacts`; the summary's ``mu_required_max``) and
    ``heading_correction`` (rad/s, added to the left wheels and
    taken from the right ones; in torque mode it goes to the motors as a torque, times
    the drives' proportional gain ``wheel_kp``, as the speed loop would turn it into one).
    :attr:`mode` is the drives' (``"rate"`` or ``"torque"``, :mod:`rover_sim.sim.motors`),
    set before the first :meth:`advance` to the controller's.

    The loop runs :attr:`scenario`: the given one (:attr:`base`) with the values its
    ``[randomize]`` table draws for its seed (:attr:`randomized`, dotted key -> value;
    ``scene.randomize``), so every run, sweep and environment episode gets them. The draws
    come from streams of their own, apart from the sensors' and the start jitter's
    (``sim.noise``).
    """

    def __init__(self, scenario: Scenario, estimator: bool | None = None):
        """``estimator``: run the SMAC estimator (default: the scenario's
        :attr:`Scenario.runs_estimator`)."""
        self.base = scenario
        self.scenario, self.randomized = scenario_file.sample(scenario)
        scenario = self.scenario
        self.wall_start = time.perf_counter()
        seed = np.random.SeedSequence(scenario.seed)
        jitter = noise_stream(seed, "start_jitter").uniform(-1.0, 1.0) * scenario.rover.start_jitter
        self.sim = sim = Simulation(scenario, scenario.rover.start_x + jitter)
        self.n = n = scenario.n_control_steps
        self.sensors = NoisySensors(scenario.sensors, sim, n, seed)
        r = sim.geometry.wheel_radius
        self.paths = SidePaths(*(WheelCenterPath(g, r) for g in sim.grounds))
        if estimator is None:
            estimator = scenario.runs_estimator
        # The estimator starts at the wheel-center height under the rover, one height on
        # both sides (model_checks.check_start).
        self.estimator = make_estimator(scenario, sim, self.paths.left) if estimator else None
        self.est_log = EstimateLog(self.estimator, n, scenario.control_dt) if estimator else None
        sim.settle(int(round(scenario.sim.settle_time / scenario.control_dt)) * scenario.substeps)
        self.log = Log(sim, self.paths, n)
        c = scenario.controller
        gain = c.heading_gain if c.heading_hold else 0.0
        self.heading = HeadingHold(sim.geometry, gain, c.heading_deadband)
        self._heading = np.zeros((n, 2))  # yaw_est, heading_correction
        self.contacts = WheelContacts(sim.model, sim.wheel_body)
        self._mu_required = np.full(n, np.nan)  # per interval, at its last physics step
        self.k = 0
        self.stop = RunStop(scenario, self.paths, sim.geometry.wheel_radius)
        self._sensordata: np.ndarray | None = None
        self._meas: Measurement | None = None

    @property
    def mode(self) -> str:
        """What :meth:`advance` takes: ``"rate"`` (wheel joint rates, rad/s, the default)
        or ``"torque"`` (wheel torques, N m)."""
        return self.sim.drive.mode

    @mode.setter
    def mode(self, mode: str) -> None:
        if self.k:
            raise RuntimeError("the mode is set before the first advance()")
        # The settle before it held the wheels in rate mode, whatever the controller's.
        self.sim.drive.mode = mode

    @property
    def done(self) -> bool:
        """The run's steps are taken, or a ``[sim]`` stop ended it (:class:`RunStop`)."""
        return self.k >= self.n or self.stop.stopped

    def observe(self) -> tuple[Measurement, Estimate | None]:
        """The measurement record of this control instant and the estimate made from it."""
        sensordata = self.sim.sense()
        self._meas = meas = self.sensors.measure(self.k, self.sim.time, sensordata)
        self._sensordata = sensordata.copy()
        self.heading.update(meas)
        est = None
        if self.estimator is not None:
            est = self.estimator.update(meas)
            self.est_log.record(self.k, est)
        return meas, est

    def advance(self, cmd: np.ndarray) -> None:
        """Apply ``cmd`` (6,) wheel joint rates (rad/s), or torques (N m) in torque mode,
        for one control interval."""
        if self._meas is None:
            raise RuntimeError("observe() must come before advance()")
        self._heading[self.k] = self.heading.yaw, self.heading.correction
        scale = 1.0 if self.mode == "rate" else self.scenario.rover.drive.wheel_kp
        cmd = self.heading.correct(cmd, scale)
        self.log.record(self.k, self._sensordata, self._meas, cmd)
        if self.stop.active:
            self.stop.observe(self.k, self.sim.readouts(self._sensordata))
        self.sim.act(cmd, self.scenario.substeps)
        self.log.record_interval(self.k, self.sim.interval)
        self._mu_required[self.k] = self.contacts.required_friction(self.sim.data)
        self.k += 1
        self._meas = None

    def result(self) -> RunResult:
        """The run's logs and summary (SPEC section 7) over the steps taken so far."""
        scenario, sim, k = self.scenario, self.sim, self.k
        if k == 0:
            raise RuntimeError("result() needs at least one control step: advance() first")
        logs = {key: v[:k] for key, v in self.log.arrays().items()}
        logs["yaw_est"], logs["heading_correction"] = self._heading[:k].T
        logs["mu_required"] = mu = self._mu_required[:k]
        # Per side: "ground" and "path_true" are the left side's (the side the camera
        # sees), "ground_right" and "path_true_right" the right side's.
        logs["ground"], logs["ground_right"] = sim.grounds
        logs["path_true"], logs["path_true_right"] = (p.points for p in self.paths)
        logs["wheel_radius"] = np.array(sim.geometry.wheel_radius)
        finish = tuple(t.x for t in scenario.side_terrains)
        truth = metrics.summarize(
            logs,
            self.log.integrals(),
            self.paths,
            finish,
            scenario.rover.speed,
            scenario.control_dt,
        )
        summary = {
            "scenario": scenario.name,
            "controller": scenario.controller.type,
            "seed": scenario.seed,
            "control_mode": self.mode,
            "sim_time_s": float(k * scenario.control_dt),
            "start_x_m": sim.start_x,
            "randomized": dict(self.randomized),
            **truth,
            # None when no wheel ever touched rigid ground with MIN_NORMAL (soil only).
            "mu_required_max": float(np.nanmax(mu)) if np.isfinite(mu).any() else None,
            # The maximum is the ground's friction wherever a wheel slid once; the 95th
            # percentile over the intervals says what the run needed most of the time.
            "mu_required_p95": float(np.nanpercentile(mu, 95)) if np.isfinite(mu).any() else None,
        }
        if self.est_log is not None:
            logs |= {
                key: v[:k] if len(v) == self.n else v for key, v in self.est_log.arrays().items()
            }
            summary |= metrics.estimator_errors(logs, self.paths)
            summary["estimator_counters"] = {
                key: list(v) for key, v in self.estimator.counters.items()
            }
            summary["estimator_degraded"] = bool(self.estimator.degraded)
        wall = time.perf_counter() - self.wall_start
        summary["wall_time_s"] = wall
        # of which stepping the physics (settling included): Simulation.stepping_time
        summary["physics_time_s"] = sim.stepping_time
        summary["real_time_factor"] = summary["sim_time_s"] / wall
        summary["provenance"] = provenance.provenance()
        return RunResult(self.base, logs, summary, scenario, log_schema.qpos_names(sim.model))


def command(controller: Controller, meas: Measurement, est: Estimate | None) -> np.ndarray:
    """The controller's command; controllers that declare ``needs_estimate`` get the
    estimate too."""
    if getattr(controller, "needs_estimate", False):
        return controller.command(meas, est)
    return controller.command(meas)


def run(scenario: Scenario, seed: int | None = None, progress: bool = False) -> RunResult:
    """Simulate a scenario in closed loop and compute its ground-truth metrics.

    Raises ``SimulationError`` (naming the simulated time) if the physics goes unstable.
    """
    scenario = with_seed(scenario, seed)
    loop = ClosedLoop(scenario)
    controller = make_controller(loop.scenario, loop.sim, loop.paths)
    loop.mode = controller.mode
    bar = progress_bar(
        progress,
        total=loop.n,
        delay=2.0,
        mininterval=0.5,
        unit="step",
        desc=f"{scenario.name} [{scenario.controller.type}]",
        leave=False,
    )
    with bar:
        while not loop.done:
            meas, est = loop.observe()
            loop.advance(command(controller, meas, est))
            bar.update()
    return loop.result()
