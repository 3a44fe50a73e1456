"""The rover's side-plane geometry, read off its compiled MJCF model: what the estimator and
the scenario checks know of the rover, never copied as constants."""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from rover_sim.scene import arena, names
from rover_sim.scene.config import RoverConfig
from smac.geometry import RoverGeometry
from smac.statics import PointMass

_OBJ = mujoco.mjtObj


def element_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """The id of a named model element; KeyError naming it if the model lacks it."""
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise KeyError(f"the model has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return i


def read_geometry(model: mujoco.MjModel, prefix: str = "") -> RoverGeometry:
    """Side-plane geometry of the rover read off a compiled model at zero joint angles,
    in the chassis frame (``prefix``: the rover's names prefix in that model)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)

    def find(kind: mujoco.mjtObj, name: str) -> int:
        return element_id(model, kind, prefix + name)

    chassis = find(_OBJ.mjOBJ_BODY, names.CHASSIS)
    origin, rot = d.xpos[chassis], d.xmat[chassis].reshape(3, 3)

    def local(p):
        return rot.T @ (p - origin)

    pivot = local(d.xanchor[find(_OBJ.mjOBJ_JOINT, names.BOGIES[0])])
    rear = local(d.xanchor[find(_OBJ.mjOBJ_JOINT, names.BOGIES[2])])
    wheels = [find(_OBJ.mjOBJ_BODY, n) for n in names.WHEEL_JOINTS[:3]]
    front, middle, back = (local(d.xpos[i]) for i in wheels)
    return RoverGeometry(
        wheel_radius=float(model.geom_size[model.body_geomadr[wheels[0]]][0]),
        pivot=(float(pivot[0]), float(pivot[2])),
        front=(float(front[0]), float(front[2])),
        middle=(float(middle[0]), float(middle[2])),
        rear_pivot=(float(rear[0]), float(rear[2])),
        back_dy=float(back[1] - rear[1]),
        back_dz=float(back[2] - rear[2]),
        mount_phi=_mount_phi(model, find),
        side_dy=float(middle[1]),
    )


def tyre_width(model: mujoco.MjModel, wheel_body: int) -> float:
    """A wheel's tyre width (m), the soil model's b: the length of the widest-radius
    cylinder on the wheel body (the marker discs on it are smaller)."""
    geoms = range(
        model.body_geomadr[wheel_body],
        model.body_geomadr[wheel_body] + model.body_geomnum[wheel_body],
    )
    cylinders = [g for g in geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER]
    tire = max(cylinders, key=lambda g: model.geom_size[g][0])
    return 2.0 * float(model.geom_size[tire][1])


def follow_couplings(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Set every joint a joint equality couples (the parallelograms' carriers and links)
    from the joint it follows, position and rate, as MuJoCo defines the coupling:
    q1 - q1_0 = sum_k c_k (q2 - q2_0)^k. (A pose set by hand on the bogie joints alone
    would otherwise bend the linkages.)"""
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
            continue
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        a, b = model.jnt_qposadr[j1], model.jnt_qposadr[j2]
        poly = np.polynomial.Polynomial(model.eq_data[e, :5])
        dq = data.qpos[b] - model.qpos0[b]
        data.qpos[a] = model.qpos0[a] + poly(dq)
        data.qvel[model.jnt_dofadr[j1]] = poly.deriv()(dq) * data.qvel[model.jnt_dofadr[j2]]


def _mount_phi(model: mujoco.MjModel, find) -> float:
    """Pitch of the left front and middle wheels' mounts (their wheel bodies' parents)
    relative to the chassis per unit of the left bogie angle, with the coupled joints
    following their joint equalities: 1 on plain hinges, 0 on the parallelogram's
    carriers. ValueError if the two mounts disagree (RoverGeometry has one value)."""
    d = mujoco.MjData(model)
    step = 0.1  # rad; the linkages are exact at any angle
    d.qpos[model.jnt_qposadr[find(_OBJ.mjOBJ_JOINT, names.BOGIES[0])]] += step
    follow_couplings(model, d)
    mujoco.mj_kinematics(model, d)
    chassis = d.xmat[find(_OBJ.mjOBJ_BODY, names.CHASSIS)].reshape(3, 3)
    ratios = []
    for wheel in names.WHEEL_JOINTS[:2]:
        mount = d.xmat[model.body_parentid[find(_OBJ.mjOBJ_BODY, wheel)]].reshape(3, 3)
        rel = chassis.T @ mount
        ratios.append(math.atan2(rel[2, 0], rel[0, 0]) / step)  # nose-up about -y
    if abs(ratios[0] - ratios[1]) > 1e-9:
        raise ValueError(f"the front and middle wheel mounts pitch differently: {ratios}")
    return ratios[0]


@functools.cache
def rover_geometry(config: RoverConfig = RoverConfig()) -> RoverGeometry:  # noqa: B008
    """The geometry of the rover ``config`` builds (default: a default scenario's), from
    its model alone: for checks and replays that need no scene."""
    rover = arena.load_rover(config)
    model = mujoco.MjModel.from_xml_string(rover.to_xml_string(), rover.get_assets())
    return read_geometry(model)


def read_masses(model: mujoco.MjModel, prefix: str = "") -> tuple[PointMass, ...]:
    """Every rover body's mass at its center of mass, in the chassis frame at zero joint
    angles, grouped by what it moves with (``smac.statics.GROUPS``): a side bogie's or
    the rear bogie's subtree, else the chassis (the parallelograms' links among them)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    chassis = element_id(model, _OBJ.mjOBJ_BODY, prefix + names.CHASSIS)
    origin, rot = d.xpos[chassis], d.xmat[chassis].reshape(3, 3)
    groups = {
        element_id(model, _OBJ.mjOBJ_BODY, prefix + bogie): group
        for bogie, group in zip(names.BOGIES, ("bogie_left", "bogie_right", "rear"))
    }
    out = []
    for body in range(model.nbody):
        if model.body_rootid[body] != model.body_rootid[chassis] or model.body_mass[body] <= 0:
            continue
        group, b = "chassis", body
        while b not in groups and b != chassis:
            b = model.body_parentid[b]
        group = groups.get(b, "chassis")
        x, y, z = rot.T @ (d.xipos[body] - origin)
        out.append(PointMass(group, float(model.body_mass[body]), (float(x), float(y), float(z))))
    return tuple(out)
