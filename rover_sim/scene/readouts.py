"""The rover's readouts in one table: every ``sensordata`` row a run reads, by key.

Each entry names its MJCF sensors. The rover's own sensors (IMU, encoders, torques) are in
its model file; the scene adds the ground-truth ones (``truth_*``: no real rover has them)
from this table (``rover_sim.scene.arena``), ``rover_sim.sim.simulation`` indexes
``sensordata`` by it (``Readouts.truth``, and named readings derived from it), and an
entry with a ``log`` key is logged as it is at every control instant, its unit and axes in
``log_schema.json``: a new truth readout is one entry here (and its test).
"""

from __future__ import annotations

from dataclasses import dataclass

from rover_sim.scene import names

# Each MJCF frame sensor kind's components (world frame), named as the log's axis for them.
COMPONENTS = {
    "framepos": "xyz",
    "framelinvel": "xyz",
    "frameangvel": "xyz",
    "frameyaxis": "xyz",
    "framequat": "wxyz",
}


@dataclass(frozen=True)
class Truth:
    """Ground-truth sensors of one ``kind`` (an MJCF sensor element) on rover ``bodies``,
    named ``truth_<body>_<what>``; ``objtype`` "xbody" is a body's own frame (for a wheel:
    origin on the axle, y along it), not its inertial frame, whose axes a cylinder's
    inertia permutes. ``log``: the log.npz key of its values at each control instant
    (none: not logged), in ``unit``."""

    kind: str
    what: str
    bodies: tuple[str, ...]
    objtype: str = "xbody"
    log: str | None = None
    unit: str = ""

    @property
    def axes(self) -> tuple[str, ...]:
        """The axes of one instant's values: ``wheel`` for the six wheels (``body`` for
        other bodies, none for one), then the components."""
        per_body = () if len(self.bodies) == 1 else ("body",)
        if self.bodies == names.WHEEL_JOINTS:
            per_body = ("wheel",)
        return (*per_body, COMPONENTS[self.kind])

    @property
    def sensors(self) -> tuple[str, ...]:
        return tuple(f"truth_{body}_{self.what}" for body in self.bodies)


# key -> ground-truth sensors the scene adds. The wheel's absolute rate is its world angular
# velocity about its own axle (the body y axis): the encoder alone misses its mount's rotation.
TRUTH = {
    "pos": Truth("framepos", "pos", names.WHEEL_JOINTS),
    "vel": Truth("framelinvel", "vel", names.WHEEL_JOINTS),
    "angvel": Truth("frameangvel", "angvel", names.WHEEL_JOINTS),
    "axle": Truth("frameyaxis", "axle", names.WHEEL_JOINTS),
    "chassis_pos": Truth("framepos", "pos", (names.CHASSIS,), "body"),
    "chassis_quat": Truth("framequat", "quat", (names.CHASSIS,), "body"),
    # What the IMU's gyro would read without noise, in the world frame.
    "chassis_angvel": Truth(
        "frameangvel", "angvel", (names.CHASSIS,), "body", "chassis_angvel_true", "rad/s"
    ),
}
# key -> the rover's own sensors, by their names in its model file.
ROVER = {
    "quat": (names.SENSOR_QUAT,),
    "gyro": (names.SENSOR_GYRO,),
    "bogie": names.SENSOR_BOGIE,
    "angle": names.SENSOR_WHEEL_ANGLE,
    "rate": names.SENSOR_WHEEL_RATE,
    "torque": names.SENSOR_TORQUE,
}
# key -> the sensors' names in the scene (the rover's carry its prefix there).
SCENE_SENSORS = {key: tuple(map(names.scoped, sensors)) for key, sensors in ROVER.items()} | {
    key: truth.sensors for key, truth in TRUTH.items()
}
