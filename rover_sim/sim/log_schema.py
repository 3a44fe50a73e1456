"""What each array of a log.npz holds: its unit and the names of its axes, written beside
it as ``log_schema.json`` (SPEC section 7's keys and the extra ones), so that a reader
needs neither this code nor its docstrings. Axis names: ``time`` (one row per control
instant), ``wheel`` (SPEC's wheel order), ``side`` (left, right), ``bogie`` (left, right,
rear), ``xz`` (x, z), ``xz_pitch`` (x, z, pitch), ``rpy`` (roll, pitch, yaw), ``xyz`` and
``wxyz`` (a world vector's and a quaternion's components), ``point`` (a polyline's
points), ``grid`` (the profile grid), ``snapshot`` (belief snapshots, ``belief_t``),
``cell`` (belief cells), ``qpos`` (MuJoCo's generalized coordinates, named in
``qpos_names``), ``frame`` (tracked video frames)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from rover_sim.scene import readouts
from smac.measurement import SIDES, WHEELS

T, W = "time", "wheel"
# key -> (unit, axes); units as SI symbols, "1" dimensionless, "" for flags and codes.
SCHEMA: dict[str, tuple[str, tuple[str, ...]]] = {
    "t": ("s", (T,)),
    "wheel_center_true": ("m", (T, W, "xz")),
    "wheel_center_vel": ("m/s", (T, W, "xz")),
    "chassis_pose": ("m, m, rad", (T, "xz_pitch")),
    "chassis_rpy": ("rad", (T, "rpy")),
    "bogie_true": ("rad", (T, "bogie")),
    "qpos": ("m, rad, 1 (quaternion)", (T, "qpos")),
    "wheel_speed_cmd": ("rad/s", (T, W)),
    "wheel_torque_cmd": ("N*m", (T, W)),
    "wheel_speed": ("rad/s", (T, W)),
    "wheel_rate_world": ("rad/s", (T, W)),
    "torque": ("N*m", (T, W)),
    "power": ("W", (T, W)),
    "slip_velocity": ("m/s", (T, W)),
    "slip_ratio": ("1", (T, W)),
    "meas_pitch": ("rad", (T,)),
    "meas_bogie": ("rad", (T, "bogie")),
    "meas_wheel_angle": ("rad", (T, W)),
    "meas_wheel_rate": ("rad/s", (T, W)),
    "meas_roll": ("rad", (T,)),
    "meas_yaw_rate": ("rad/s", (T,)),
    "meas_ground_speed": ("m/s", (T,)),
    "meas_ground_quality": ("1", (T,)),
    "yaw_est": ("rad", (T,)),
    "heading_correction": ("rad/s", (T,)),
    "mu_required": ("1", (T,)),
    "ground": ("m", ("point", "xz")),
    "ground_right": ("m", ("point", "xz")),
    "path_true": ("m", ("point", "xz")),
    "path_true_right": ("m", ("point", "xz")),
    "wheel_radius": ("m", ()),
    "mw_x_est": ("m", (T, "side")),
    "mw_x_std": ("m", (T, "side")),
    "wheel_center_est": ("m", (T, W, "xz")),
    "profile_x": ("m", ("side", "grid")),
    "profile_z": ("m", ("side", "grid")),
    "profile_measured": ("", ("side", "grid")),
    "belief_t": ("s", ("snapshot",)),
    "belief_x": ("m", ("snapshot", "side", "cell")),
    "belief_p": ("1", ("snapshot", "side", "cell")),
    "profile_snapshot_z": ("m", ("snapshot", "side", "grid")),
    "t_tracked": ("s", ("frame",)),
    "wheel_center_tracked": ("m", ("frame", W, "xz")),
    "tracking_status": ("", ("frame", W)),
}
# The readout table's logged ground truth (its ``log`` keys), instant arrays.
SCHEMA |= {t.log: (t.unit, (T, *t.axes)) for t in readouts.TRUTH.values() if t.log}
LABELS = {
    W: list(WHEELS),
    "side": list(SIDES),
    "bogie": ["left", "right", "rear"],
    "xz": ["x", "z"],
    "xz_pitch": ["x", "z", "pitch"],
    "rpy": ["roll", "pitch", "yaw"],
    "xyz": ["x", "y", "z"],
    "wxyz": ["w", "x", "y", "z"],
}
_QPOS = {
    int(mujoco.mjtJoint.mjJNT_FREE): (".x", ".y", ".z", ".qw", ".qx", ".qy", ".qz"),
    int(mujoco.mjtJoint.mjJNT_BALL): (".qw", ".qx", ".qy", ".qz"),
}


def qpos_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The name of every qpos entry: the joint's name, with ``.x`` ... ``.qz`` for the
    entries of a free joint (position, then orientation quaternion w, x, y, z)."""
    names = [""] * model.nq
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        name = name.rstrip("/")  # PyMJCF names the attached rover's free joint "rover/root/"
        parts = _QPOS.get(int(model.jnt_type[j]), ("",))
        for i, part in enumerate(parts):
            names[model.jnt_qposadr[j] + i] = name + part
    return tuple(names)


def schema(log: Mapping[str, np.ndarray], qpos: Sequence[str] = ()) -> dict:
    """The schema of ``log``: per key its unit, axes and shape (unit and axes None for a
    key this table does not know), the labels of the named axes, and ``qpos_names``."""
    arrays = {}
    for key, value in log.items():
        unit, axes = SCHEMA.get(key, (None, None))
        arrays[key] = {"unit": unit, "axes": list(axes) if axes is not None else None}
        arrays[key]["shape"] = list(np.shape(value))
    return {"arrays": arrays, "axis_labels": LABELS, "qpos_names": list(qpos)}
