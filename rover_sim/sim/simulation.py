"""The physics: owns MjModel/MjData, every MuJoCo read, the wheel drives and the health
checks.

Callers read the simulator through named readouts (:class:`Readouts`: wheel centers,
absolute wheel rates, chassis pose, ...), never through sensordata indices; the indices
are resolved once from ``rover_sim.scene.names``. A control step is :meth:`Simulation.sense`
(MuJoCo's ``mj_step1``: positions, velocities and sensors at the control instant)
followed by :meth:`Simulation.act`, which runs the physics steps of the control interval
one by one: each step updates the wheel drives' PI loops, finishes the step and keeps
that step's sensordata, so integrals (slip distance, energy) are taken at the physics
rate, not sampled at the control rate.
"""

from __future__ import annotations

import math
import time
from functools import cached_property

import mujoco
import numpy as np

from rover_sim.scene import arena, names, readouts
from rover_sim.scene.geometry import element_id, read_geometry
from rover_sim.sim import soil_forces, stepping
from rover_sim.sim.motors import WheelDrive
from rover_sim.sim.soil_forces import no_soil, soil_step
from smac.jit import compiled

_OBJ = mujoco.mjtObj


class SimulationError(RuntimeError):
    """The simulation went unstable; the message names the simulated time and cause."""


def rpy_from_quat(quat: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw (rad) of the body from (..., 4) quaternions (w, x, y, z):
    the z-y-x Euler angles of the body frame (yaw about world z, then pitch, then roll
    about the body x axis), with SPEC section 1 signs: roll positive when the left side
    (body +y) rises, pitch positive nose-up, yaw positive turning left (CCW from above)."""
    quat = np.asarray(quat, dtype=float)
    flat = np.ascontiguousarray(quat.reshape(-1, 4))
    return _rpy(flat).reshape(*quat.shape[:-1], 3)


@compiled
def _rpy(quat):
    # Compiled: a control step reads one or a few quaternions, where numpy's per-call cost
    # was a tenth of the run.
    out = np.empty((quat.shape[0], 3))
    for i in range(quat.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = quat_rpy(quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3])
    return out


@compiled
def quat_rpy(w, x, y, z):
    """:func:`rpy_from_quat` of one quaternion, for compiled callers: (roll, pitch, yaw)."""
    fz = 2.0 * (x * z - w * y)  # world z component of the body x axis
    fx = 1.0 - 2.0 * (y * y + z * z)
    fy = 2.0 * (x * y + w * z)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return roll, math.atan2(fz, math.hypot(fx, fy)), math.atan2(fy, fx)


def yaw_rate(rpy: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """(...,) rate of the yaw of :func:`rpy_from_quat`, rad/s, from the roll and pitch
    (..., 3) and the body-frame angular velocity (..., 3) a gyro reads, rad/s (the z-y-x
    Euler rate relation: yaw rate = (w_y sin(roll) + w_z cos(roll)) / cos(pitch))."""
    rpy, gyro = np.asarray(rpy, dtype=float), np.asarray(gyro, dtype=float)
    flat = (np.ascontiguousarray(a.reshape(-1, 3)) for a in (rpy, gyro))
    return _yaw_rates(*flat).reshape(rpy.shape[:-1])


@compiled
def _yaw_rates(rpy, gyro):
    out = np.empty(rpy.shape[0])
    for i in range(rpy.shape[0]):
        out[i] = body_yaw_rate(rpy[i, 0], rpy[i, 1], gyro[i, 1], gyro[i, 2])
    return out


@compiled
def body_yaw_rate(roll, pitch, wy, wz):
    """:func:`yaw_rate` of one reading, for compiled callers."""
    return (wy * math.sin(roll) + wz * math.cos(roll)) / math.cos(pitch)


class Readouts:
    """Named readouts of sensordata rows, for one instant (arrays as below) or many (a
    leading axis). World frame, SI units, SPEC section 1 signs. Each is computed when
    first read (a control step reads a few of them, and at the control rate computing all
    of them cost more than the physics step); the rows are a copy taken at creation.

    Attributes:
      imu_pitch: chassis pitch from the IMU's orientation, rad, positive nose-up.
      imu_roll: chassis roll from the IMU's orientation, rad, positive when the left side
        rises (:func:`rpy_from_quat`).
      imu_yaw_rate: rate of the chassis yaw, rad/s, positive turning left: the IMU's gyro
        turned into the yaw rate with its roll and pitch (:func:`yaw_rate`), as an
        attitude filter does.
      bogie: (3,) bogie joint angles (left, right, rear), rad.
      wheel_angle: (6,) wheel joint (encoder) angles, rad.
      wheel_rate: (6,) wheel joint (encoder) rates, rad/s: relative to the wheel's mount.
      torque: (6,) motor torques of the physics step that follows the instant, N m.
      wheel_center: (6, 2) true wheel centers (x, z), m.
      wheel_velocity: (6, 2) true wheel-center velocities (vx, vz), m/s.
      wheel_rate_world: (6,) absolute wheel rates about their axles, rad/s, positive
        rolling forward (SPEC section 5): MuJoCo's world angular velocity of the wheel
        body projected on its axle.
      chassis: (3,) true chassis (x, z, pitch), m and rad.
      chassis_rpy: (3,) true chassis roll, pitch, yaw (:func:`rpy_from_quat`), rad.

    Every ground-truth readout of the table is also there as it is: :meth:`truth`.
    """

    def __init__(self, sensordata: np.ndarray, index: dict[str, np.ndarray]):
        self._sd, self._index = np.array(sensordata, dtype=float), index

    def _read(self, key: str) -> np.ndarray:
        return self._sd[..., self._index[key]]

    def truth(self, key: str) -> np.ndarray:
        """The ground-truth readout ``key`` of ``readouts.TRUTH`` as MuJoCo evaluates it:
        (..., components) for one body, (..., bodies, components) for more."""
        values = self._read(key)
        n = len(readouts.TRUTH[key].bodies)
        return values if n == 1 else values.reshape(*values.shape[:-1], n, -1)

    @cached_property
    def _imu_rpy(self) -> np.ndarray:
        return rpy_from_quat(self._read("quat"))

    @cached_property
    def imu_pitch(self) -> np.ndarray:
        return self._imu_rpy[..., 1]

    @cached_property
    def imu_roll(self) -> np.ndarray:
        return self._imu_rpy[..., 0]

    @cached_property
    def imu_yaw_rate(self) -> np.ndarray:
        return yaw_rate(self._imu_rpy, self._read("gyro"))

    @cached_property
    def bogie(self) -> np.ndarray:
        return self._read("bogie")

    @cached_property
    def wheel_angle(self) -> np.ndarray:
        return self._read("angle")

    @cached_property
    def wheel_rate(self) -> np.ndarray:
        return self._read("rate")

    @cached_property
    def torque(self) -> np.ndarray:
        return self._read("torque")

    @cached_property
    def wheel_center(self) -> np.ndarray:
        return self.truth("pos")[..., ::2]

    @cached_property
    def wheel_velocity(self) -> np.ndarray:
        return self.truth("vel")[..., ::2]

    @cached_property
    def wheel_rate_world(self) -> np.ndarray:
        return np.einsum("...k,...k->...", self.truth("angvel"), self.truth("axle"))

    @cached_property
    def chassis(self) -> np.ndarray:
        position = self._read("chassis_pos")
        return np.stack([position[..., 0], position[..., 2], self.chassis_rpy[..., 1]], axis=-1)

    @cached_property
    def chassis_rpy(self) -> np.ndarray:
        return rpy_from_quat(self._read("chassis_quat"))


@compiled
def _fallen(sensordata, wheel_pos, chassis_pos, grounds, radius):
    """(wheel, depth): the wheel deepest below the (left, right) ground plus a wheel
    radius and by how much (m), 6 if instead the chassis origin is below the ground, -1
    if neither. Compiled: it runs at every control step."""
    deepest, depth = -1, 0.0
    for k in range(6):
        ground = grounds[k // 3]
        x, z = sensordata[wheel_pos[3 * k]], sensordata[wheel_pos[3 * k + 2]]
        below = np.interp(x, ground[:, 0], ground[:, 1]) - radius - z
        if below > 0.0 and (deepest < 0 or below > depth):
            deepest, depth = k, below
    if deepest >= 0:
        return deepest, depth
    cx, cz = sensordata[chassis_pos[0]], sensordata[chassis_pos[2]]
    for ground in grounds:
        if cz < np.interp(cx, ground[:, 0], ground[:, 1]):
            return 6, 0.0
    return -1, 0.0


class Simulation:
    """One scene: the rover on the scenario's terrain, driven by its wheel drives
    (``[rover.drive]``: DC motors under current-limited PI speed loops)."""

    def __init__(self, scenario, start_x: float | None = None):
        """``start_x``: the middle wheel x at the start (default: the scenario's)."""
        self.scenario = scenario
        self.start_x = scenario.rover.start_x if start_x is None else float(start_x)
        # The run's ground, built once: the (left, right) ground polylines under each
        # side's wheels; ``ground`` is the left one, the side the camera sees and the
        # ground-speed sensor reads. (Contiguous: the compiled fall check reads them.)
        self.track = arena.build_track(scenario)
        self.grounds = tuple(np.ascontiguousarray(g, float) for g in self.track.grounds)
        self.ground = self.grounds[0]
        scene = arena.build(scenario, self.track)
        self.model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        scoped = names.scoped
        self.chassis_id = self._id(_OBJ.mjOBJ_BODY, scoped(names.CHASSIS))
        self.wheel_body = np.array(
            [self._id(_OBJ.mjOBJ_BODY, scoped(n)) for n in names.WHEEL_JOINTS]
        )
        actuators = [self._id(_OBJ.mjOBJ_ACTUATOR, scoped(n)) for n in names.MOTORS]
        self.actuator = np.array(actuators)
        self.root_qpos = m.jnt_qposadr[self._id(_OBJ.mjOBJ_JOINT, names.ROOT_ATTACHED)]
        wheel_joints = [self._id(_OBJ.mjOBJ_JOINT, scoped(n)) for n in names.WHEEL_JOINTS]
        self.drive = WheelDrive(scenario.rover.drive, m.jnt_dofadr[wheel_joints], self.actuator)
        self._index = {key: self._sensor(n) for key, n in readouts.SCENE_SENSORS.items()}
        self.geometry = read_geometry(m, names.PREFIX)
        self.soil = soil_forces.build(
            scenario, self.grounds, m, self.wheel_body, self.geometry.wheel_radius
        )
        self._interval = np.zeros((0, m.nsensordata))
        self._sense_time = 0.0
        # Wall time spent stepping the physics (MuJoCo's steps, with the drives and the
        # soil compiled between them), s: the benchmarks' physics-only reference in a run.
        self.stepping_time = 0.0
        # MjData's arrays the physics steps read and write, as views taken once.
        d = self.data
        self._views = (d.qvel, d.ctrl, d.sensordata, d.warning.number)
        self._soil = no_soil() if self.soil is None else (self.soil.views(d), self.soil.state)
        # Called at every physics step once its positions, velocities and contacts are
        # evaluated and the drives and soil have set their forces, before the forces are
        # integrated: probes go here (they step the interval in Python: slower).
        self.step_hooks: list = []
        self.reset()

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        return element_id(self.model, kind, name)

    def _sensor(self, sensor_names) -> np.ndarray:
        m = self.model
        ids = [self._id(_OBJ.mjOBJ_SENSOR, n) for n in sensor_names]
        return np.concatenate(
            [np.arange(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i]) for i in ids]
        )

    def reset(self) -> None:
        """Put the rover at its start on the ground, wheels just touching."""
        mujoco.mj_resetData(self.model, self.data)
        x0 = self.start_x
        ground_z = max(float(np.interp(x0, *g.T)) for g in self.grounds)
        q = self.data.qpos
        # The free joint sits on the attachment frame, whose origin is the chassis body
        # origin: put the middle wheels at x0.
        q[self.root_qpos : self.root_qpos + 3] = [
            x0 - self.geometry.middle[0],
            0.0,
            ground_z + 1e-3,
        ]
        if self.soil is not None:
            self.soil.reset()
        mujoco.mj_forward(self.model, self.data)
        self.drive.reset()
        self._warnings = int(self.data.warning.number.sum())

    # ------------------------------------------------------------------ readouts
    def readouts(self, sensordata: np.ndarray | None = None) -> Readouts:
        """Named readouts of ``sensordata`` rows (default: the current sensordata)."""
        return Readouts(self.data.sensordata if sensordata is None else sensordata, self._index)

    @property
    def interval(self) -> np.ndarray:
        """(nstep, nsensordata): the sensordata of every physics step of the last
        :meth:`act` or :meth:`step`. Row j holds the positions and velocities at the start
        of physics step j and the motor torques applied during it."""
        return self._interval

    # ------------------------------------------------------------------ stepping
    def settle(self, nstep: int) -> None:
        """Let the rover come to rest on the ground with its wheels held still; the clock
        runs from -settle time, so t = 0 is the start of the run."""
        self.data.time = -nstep * self.model.opt.timestep
        self.sense()
        self.act(np.zeros(len(self.actuator)), nstep)
        self.data.time = 0.0  # exactly, not the sum of nstep rounded timesteps
        self.drive.reset()

    def step(self, ctrl: np.ndarray, nstep: int) -> None:
        """Apply wheel-speed commands (rad/s) and advance ``nstep`` physics steps."""
        self.sense()
        self.act(ctrl, nstep)

    def sense(self) -> np.ndarray:
        """Evaluate the state and sensors at the current instant; returns ``sensordata``
        (read it through :meth:`readouts`).

        Position- and velocity-stage sensors (all of the rover's but the motor torques)
        are exact for this instant; torques are those of the last physics step.
        """
        self._sense_time = self.data.time
        start = time.perf_counter()
        mujoco.mj_step1(self.model, self.data)
        self.stepping_time += time.perf_counter() - start
        return self.data.sensordata

    def act(self, cmd: np.ndarray, nstep: int) -> None:
        """After :meth:`sense`: drive the wheels at the commanded joint rates (rad/s) for
        ``nstep`` physics steps, keeping each step's sensordata in :attr:`interval`."""
        m, d = self.model, self.data
        cmd = np.asarray(cmd, dtype=float)
        if not np.isfinite(cmd).all():
            raise SimulationError(
                f"non-finite wheel command at t = {d.time:.3f} s: {np.round(cmd, 3).tolist()}"
            )
        rows = np.empty((nstep, m.nsensordata))
        start = time.perf_counter()
        if self.step_hooks:
            done = self._act_hooked(cmd, rows)
        else:
            done = stepping.interval(
                stepping.step_functions(),
                m._address,
                d._address,
                self._views,
                self.drive.state,
                self._soil,
                cmd,
                m.opt.timestep,
                rows,
                self._warnings,
            )
        self.stepping_time += time.perf_counter() - start
        self._interval = rows[:done]
        if self._views[3].sum() > self._warnings:  # (in the last step done, the last one too)
            self._raise_warning(self._sense_time + (done - 1) * m.opt.timestep)
        self.check_ground(d.time)

    def _act_hooked(self, cmd: np.ndarray, rows: np.ndarray) -> int:
        """:meth:`act`'s physics steps in Python, calling the step hooks at each: the same
        steps as ``stepping.interval``, bit for bit (tests/test_stepping.py)."""
        m, d = self.model, self.data
        h = m.opt.timestep
        qvel, ctrl, sensordata, warnings = self._views
        for j in range(len(rows)):
            if j:
                mujoco.mj_step1(m, d)
            self.drive.servo(cmd, qvel, ctrl, h)
            soil_step(*self._soil)
            for hook in self.step_hooks:
                hook(self)
            mujoco.mj_step2(m, d)
            rows[j] = sensordata
            if warnings.sum() > self._warnings:
                return j + 1
        return len(rows)

    def _raise_warning(self, t: float) -> None:
        # MuJoCo's own checks flag NaN, Inf or huge values in qpos, qvel and qacc at every
        # step (and reset the state and its clock), so the time is the step's start.
        counts = self.data.warning.number
        kinds = ", ".join(mujoco.mjtWarning(i).name for i in np.flatnonzero(counts))
        raise SimulationError(f"simulation unstable at t = {t:.3f} s: MuJoCo warning {kinds}")

    def check_ground(self, t: float) -> None:
        """Raise :class:`SimulationError` if a wheel center is more than a wheel radius
        below the ground, or the chassis origin below it: the rover fell through."""
        idx = self._index
        fell, depth = _fallen(
            self.data.sensordata,
            idx["pos"],
            idx["chassis_pos"],
            self.grounds,
            self.geometry.wheel_radius,
        )
        if fell == 6:
            raise SimulationError(
                f"simulation unstable at t = {t:.3f} s: the chassis fell below the ground"
            )
        if fell >= 0:
            raise SimulationError(
                f"simulation unstable at t = {t:.3f} s: wheel {names.WHEEL_JOINTS[fell]} fell "
                f"{1000 * depth:.0f} mm below the ground plus a wheel radius"
            )

    @property
    def time(self) -> float:
        return float(self.data.time)
