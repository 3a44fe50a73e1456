"""The physics: owns MjModel/MjData, every MuJoCo read, and the health checks.

Named readouts are resolved once to index arrays at construction (names come from
``rover_sim.names``), so the per-step reads are plain numpy slicing.
"""

from __future__ import annotations

import mujoco
import numpy as np

from rover_sim import arena, names
from rover_sim.scenario import Scenario
from smac.geometry import RoverGeometry


class SimulationError(RuntimeError):
    """The simulation went unstable; the message names the simulated time and cause."""


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, element_names) -> np.ndarray:
    ids = [mujoco.mj_name2id(model, kind, names.scoped(n)) for n in element_names]
    missing = [n for n, i in zip(element_names, ids) if i < 0]
    if missing:
        raise KeyError(f"model lacks {kind.name} {missing}")
    return np.array(ids)


class Simulation:
    """One scene: the rover on the scenario's terrain."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        scene = arena.build(scenario)
        self.model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        body, joint, sensor = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_SENSOR
        self.chassis_id = _ids(m, body, [names.CHASSIS])[0]
        self.wheel_body = _ids(m, body, names.WHEEL_JOINTS)
        self.wheel_dof = m.jnt_dofadr[_ids(m, joint, names.WHEEL_JOINTS)]
        self.bogie_joint = _ids(m, joint, names.BOGIES)
        self.actuator = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, names.MOTORS)
        root = mujoco.mj_name2id(m, joint, names.ROOT_ATTACHED)
        self.root_qpos = m.jnt_qposadr[root]

        def sensor_slice(sensor_names) -> np.ndarray:
            ids = _ids(m, sensor, sensor_names)
            return np.concatenate([np.arange(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i]) for i in ids])

        self.s_quat = sensor_slice([names.SENSOR_QUAT])
        self.s_bogie = sensor_slice(names.SENSOR_BOGIE)
        self.s_wheel_angle = sensor_slice(names.SENSOR_WHEEL_ANGLE)
        self.s_wheel_rate = sensor_slice(names.SENSOR_WHEEL_RATE)
        self.s_torque = sensor_slice(names.SENSOR_TORQUE)
        self.geometry = self._geometry()
        self._warnings = np.zeros(len(self.data.warning), dtype=int)
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _geometry(self) -> RoverGeometry:
        """Side-plane geometry read off the compiled model at zero joint angles."""
        m, d = self.model, mujoco.MjData(self.model)
        mujoco.mj_kinematics(m, d)
        origin = d.xpos[self.chassis_id]
        rot = d.xmat[self.chassis_id].reshape(3, 3)

        def local(p):
            return rot.T @ (p - origin)

        pivot = local(d.xanchor[self.bogie_joint[0]])
        rear = local(d.xanchor[self.bogie_joint[2]])
        front, middle, back = (local(d.xpos[i]) for i in self.wheel_body[:3])
        wheel_geom = m.body_geomadr[self.wheel_body[0]]
        return RoverGeometry(
            wheel_radius=float(m.geom_size[wheel_geom][0]),
            pivot=(float(pivot[0]), float(pivot[2])),
            front=(float(front[0]), float(front[2])),
            middle=(float(middle[0]), float(middle[2])),
            rear_pivot=(float(rear[0]), float(rear[2])),
            back_dy=float(back[1] - rear[1]),
            back_dz=float(back[2] - rear[2]),
        )

    def reset(self) -> None:
        """Put the rover at its start on the ground, wheels just touching."""
        mujoco.mj_resetData(self.model, self.data)
        x0 = self.scenario.rover.start_x
        ground_z = float(np.interp(x0, *arena.ground_polyline(self.scenario).T))
        q = self.data.qpos
        q[self.root_qpos : self.root_qpos + 3] = [x0, 0.0, ground_z + 1e-3]
        mujoco.mj_forward(self.model, self.data)
        self._warnings[:] = [w.number for w in self.data.warning]

    # ------------------------------------------------------------------ stepping
    def step(self, ctrl: np.ndarray, nstep: int) -> None:
        """Apply wheel-speed commands (rad/s) and advance ``nstep`` physics steps."""
        d = self.data
        d.ctrl[self.actuator] = ctrl
        mujoco.mj_step(self.model, d, nstep=nstep)
        self.check()

    def check(self) -> None:
        """Raise :class:`SimulationError` on any new MuJoCo warning or non-finite state."""
        d = self.data
        counts = np.array([w.number for w in d.warning])
        new = np.flatnonzero(counts > self._warnings)
        if new.size:
            kinds = ", ".join(mujoco.mjtWarning(i).name for i in new)
            raise SimulationError(f"simulation unstable at t = {d.time:.3f} s: MuJoCo warning {kinds}")
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise SimulationError(f"simulation unstable at t = {d.time:.3f} s: non-finite state")

    # ------------------------------------------------------------------ readouts
    @property
    def time(self) -> float:
        return float(self.data.time)

    def sensor(self, index: np.ndarray) -> np.ndarray:
        return self.data.sensordata[index]

    def pitch(self) -> float:
        """True chassis pitch from the IMU orientation, rad, positive nose-up."""
        w, x, y, z = self.data.sensordata[self.s_quat]
        # World z component of the body x axis, against its horizontal length.
        fz = 2.0 * (x * z - w * y)
        fx = 1.0 - 2.0 * (y * y + z * z)
        fy = 2.0 * (x * y + w * z)
        return float(np.arctan2(fz, np.hypot(fx, fy)))

    def wheel_centres(self) -> np.ndarray:
        """(6, 3) true wheel centre positions, world, m."""
        return self.data.xpos[self.wheel_body]

    def wheel_centre_velocities(self) -> np.ndarray:
        """(6, 3) true wheel centre linear velocities, world, m/s."""
        d = self.data
        # cvel is [angular, linear] about the centre of mass of the body's kinematic tree.
        cvel = d.cvel[self.wheel_body]
        offset = d.xpos[self.wheel_body] - d.subtree_com[self.model.body_rootid[self.wheel_body]]
        return cvel[:, 3:] + np.cross(cvel[:, :3], offset)

    def chassis_pose(self) -> np.ndarray:
        """(x, z, pitch) of the chassis, m, m, rad."""
        p = self.data.xpos[self.chassis_id]
        return np.array([p[0], p[2], self.pitch()])
