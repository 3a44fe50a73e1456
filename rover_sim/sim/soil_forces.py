"""The wheel–soil model of SPEC section 8 (:mod:`rover_sim.scene.soil`) applied to a MuJoCo
model at every physics step, in compiled code.

:class:`SoilForces` holds what a step needs (the wheels, where the ground is soil, the
model's tabulated integrals) as arrays; :func:`soil_step` reads MjData's positions,
velocities and frames and writes the wheels' wrenches. It runs inside the compiled
control interval (:mod:`rover_sim.sim.stepping`), or alone through
:meth:`SoilForces.apply`. Its arithmetic is :meth:`rover_sim.scene.soil.WheelSoil.wrench`
(the reference, in numpy) one wheel at a time, and sums run in a fixed order: numpy's
matrix products leave their order to the BLAS library, which picks it, and fused
multiply-adds, by CPU. tests/test_soil_forces.py checks it against the reference to
1e-9 and its wheel velocities against MuJoCo's own.

Integration at the physics step (the implicit slip drags, the fade at rest, the normal
damping) is described in :mod:`rover_sim.scene.soil`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rover_sim.scene import arena
from rover_sim.scene.geometry import tyre_width
from rover_sim.scene.soil import EPS_SPEED, SoilSurface, WheelSoil
from smac.jit import compiled


class SoilForces:
    """The soil's action on the wheel bodies of a MuJoCo model, once per physics step.

    ``surfaces``: the sides' :class:`~rover_sim.scene.soil.SoilSurface`, for the first
    and second half of the wheels (one surface: all of them). ``model`` is the
    ``MjModel`` (read for the tree structure; its ``dof_damping`` is written every step,
    on top of the values it has here), ``body`` (N,) the wheel bodies' ids, left side
    first (SPEC's wheel order). A step goes between ``mj_step1`` and ``mj_step2``: it
    reads ``xpos``, ``xmat``, ``subtree_com``, ``cdof`` and ``qvel`` and writes
    ``xfrc_applied`` of the wheel bodies (force at the body origin, the axle and center
    of mass; torque about the body's y axis, the axle) and all of ``qfrc_applied`` (the
    damping's compensation; nothing else may use it). :attr:`sinkage`, :attr:`slip`
    and :attr:`pull` hold the last step's values of the model per wheel (m, the slip
    ratio in the direction of travel, and the drawbar pull DP in N).
    """

    def __init__(self, wheels: WheelSoil, surfaces: Sequence[SoilSurface], model, body: np.ndarray):
        self.wheels = wheels
        body = np.asarray(body, dtype=np.intp)
        self._model = model
        self._base_damping = np.array(model.dof_damping)
        # moves[i, k]: degree of freedom k moves wheel i (its body or an ancestor's).
        parent = np.asarray(model.body_parentid)
        dof_body = np.asarray(model.dof_bodyid)
        moves = np.zeros((len(body), model.nv))
        for i, b in enumerate(body):
            while b > 0:
                moves[i, dof_body == b] = 1.0
                b = parent[b]
        side = len(body) // len(surfaces)
        self._last = np.zeros((len(body), 3))  # sinkage, slip, pull
        steady = wheels.steady
        p = wheels.params
        self._state = (
            body,
            np.asarray(model.body_rootid, dtype=np.intp)[body],
            moves,
            np.arange(len(body)) // side,  # each wheel's surface
            *_surface_arrays(surfaces),
            steady.coef,
            np.array([steady.sinkage_cells, steady.slip_cells], dtype=np.intp),
            np.array([wheels.radius, p.fade_speed, p.damping]),
            np.zeros(model.nv),  # the soil's part of dof_damping now
            self._last,
        )

    @property
    def sinkage(self) -> np.ndarray:
        return self._last[:, 0]

    @property
    def slip(self) -> np.ndarray:
        return self._last[:, 1]

    @property
    def pull(self) -> np.ndarray:
        return self._last[:, 2]

    def reset(self) -> None:
        """Restore the model's own damping (after ``mj_resetData``)."""
        self._state[-2][:] = 0.0
        self._model.dof_damping[:] = self._base_damping

    def views(self, data) -> tuple:
        """The MjData and MjModel arrays a step reads and writes, for :func:`soil_step`."""
        return (
            data.xpos,
            data.xmat,
            data.subtree_com,
            data.cdof,
            data.qvel,
            data.xfrc_applied,
            data.qfrc_applied,
            self._model.dof_damping,
            self._base_damping,
        )

    @property
    def state(self) -> tuple:
        """The step's constants and state, for :func:`soil_step`."""
        return self._state

    def apply(self, data) -> None:
        """One physics step's soil wrenches (between ``mj_step1`` and ``mj_step2``)."""
        soil_step(self.views(data), self._state)


def build(scenario, grounds: Sequence[np.ndarray], model, body: np.ndarray, radius: float):
    """The :class:`SoilForces` of a scene where its ground is soil, else None: the wheel
    bodies ``body`` (left side first) of ``radius`` (m) and the tyre width the model gives
    them (:func:`~rover_sim.scene.geometry.tyre_width`) on the ``grounds`` polylines (one
    per side, or one for all), each segment soil where its material has a soil model
    (:func:`~rover_sim.scene.arena.soil_segments`). One soil model serves the track: the
    ground's, or the obstacle's if only it is soil. The rover's simulation and the
    single-wheel rig both build theirs here."""
    masks = [arena.soil_segments(scenario, g) for g in grounds]
    if not any(mask.any() for mask in masks):
        return None
    params = scenario.ground.surface().soil or scenario.ground.obstacle_surface().soil
    width = tyre_width(model, body[0])
    return SoilForces(
        WheelSoil(params, radius, width),
        [SoilSurface(g, mask) for g, mask in zip(grounds, masks)],
        model,
        body,
    )


def no_soil() -> tuple[tuple, tuple]:
    """:func:`soil_step`'s arguments for a rover with no wheel on soil: a step that does
    nothing (the compiled interval calls it either way)."""
    none, rows = np.zeros(0), np.zeros((0, 0))
    index = np.zeros(0, dtype=np.intp)
    views = (np.zeros((0, 3)), np.zeros((0, 9)), np.zeros((0, 3)), np.zeros((0, 6)))
    views += (none, np.zeros((0, 6)), none, none, none)
    state = (index, index, rows, index, rows, rows, rows, np.zeros((0, 4, 3)))
    state += (np.zeros(2, dtype=np.intp), np.zeros(3), none, rows)
    return views, state


def _surface_arrays(surfaces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The surfaces' segments (start x, height there or NaN, slope), padded to one length
    (x: +inf past the end, so that a lookup never lands there)."""
    rows = [(s.x, s.z, s.slope) for s in surfaces]
    m = max(len(x) for x, _, _ in rows)
    out = np.full((3, len(rows), m), np.nan)
    out[0] = np.inf
    for s, row in enumerate(rows):
        for a, values in zip(out, row):
            a[s, : len(values)] = values
    return out[0], out[1], out[2]


@compiled
def soil_step(views, state):
    """One physics step of :class:`SoilForces` (its docstring says what it reads and
    writes)."""
    xpos, xmat, subtree_com, cdof, qvel, xfrc, qfrc, dof_damping, base_damping = views
    body, root, moves, surface, sx, sz, sslope, coef, cells, wheel, damping, last = state
    n, nv = moves.shape
    jac = np.empty((2 * n, nv))  # rows: each wheel's x velocity, then each wheel's spin
    drag = np.empty(2 * n)
    for i in range(n):
        b = body[i]
        ax, ay, az = xmat[b, 1], xmat[b, 4], xmat[b, 7]  # the body y axis (the axle)
        arm0 = xpos[b, 0] - subtree_com[root[i], 0]
        arm1 = xpos[b, 1] - subtree_com[root[i], 1]
        arm2 = xpos[b, 2] - subtree_com[root[i], 2]
        # The wheel center's velocity and the spin about the axle, from each dof's motion
        # (cdof: rotation, then translation at the tree's center of mass).
        vx, vz, omega = 0.0, 0.0, 0.0
        for k in range(nv):
            c = cdof[k]
            jx = (c[3] + c[1] * arm2 - c[2] * arm1) * moves[i, k]
            jz = (c[5] + c[0] * arm1 - c[1] * arm0) * moves[i, k]
            js = (ax * c[0] + ay * c[1] + az * c[2]) * moves[i, k]
            jac[i, k], jac[n + i, k] = jx, js
            vx += jx * qvel[k]
            vz += jz * qvel[k]
            omega += js * qvel[k]
        s = surface[i]
        x = xpos[b, 0]
        j = max(np.searchsorted(sx[s], x, side="right") - 1, 0)
        slope = sslope[s, j]
        ground_z = sz[s, j] + slope * (x - sx[s, j])
        fx, fz, torque, drag[i], drag[n + i], last[i, 0], last[i, 1], last[i, 2] = wheel_wrench(
            x, xpos[b, 2], vx, vz, omega, ground_z, slope, coef, cells, wheel
        )
        xfrc[b, 0], xfrc[b, 1], xfrc[b, 2] = fx, 0.0, fz
        xfrc[b, 3], xfrc[b, 4], xfrc[b, 5] = torque * ax, torque * ay, torque * az
    # MuJoCo's passive force of this step used the damping set at the last one.
    for k in range(nv):
        qfrc[k] = damping[k] * qvel[k]
    # A diagonal D >= sum_i drag_i J_i^T J_i (Gershgorin: D_k = sum_i drag_i |J_ik|
    # sum_l |J_il|), so that MuJoCo's implicit step with D stays stable however stiff the
    # drags: each wheel's drag has the eigenvalue 1 against D, below the explicit limit
    # of 2. The exact diagonal of J^T C J is not enough: a bogie and its wheel share one
    # drag and ring.
    damping[:] = 0.0
    for i in range(2 * n):
        row = 0.0
        for k in range(nv):
            row += abs(jac[i, k])
        weight = drag[i] * row
        for k in range(nv):
            damping[k] += weight * abs(jac[i, k])
    for k in range(nv):
        dof_damping[k] = base_damping[k] + damping[k]


@compiled
def wheel_wrench(x, z, vx, vz, omega, ground_z, slope, coef, cells, wheel):
    """One wheel of :meth:`rover_sim.scene.soil.WheelSoil.wrench` (its docstring has the
    frames and signs), with the integrals of its :class:`~rover_sim.scene.soil.SteadyTable`
    (``coef`` and ``cells``) and ``wheel`` = (radius, fade_speed, damping): the world force
    (Fx, Fz), N, the torque about the axle, N·m, the drags ``drag_x`` and ``drag_spin``,
    and the model's sinkage (m), slip and drawbar pull (N)."""
    r, fade, normal_damping = wheel[0], wheel[1], wheel[2]
    cos_a = 1.0 / math.sqrt(1.0 + slope * slope)
    sin_a = slope * cos_a
    v_t = vx * cos_a + vz * sin_a
    v_n = vz * cos_a - vx * sin_a
    rim = omega * r
    sinkage = r - (z - ground_z) * cos_a
    if not sinkage > 0.0:  # out of the soil, or no soil there (NaN)
        sinkage = 0.0
    direction = math.copysign(1.0, rim + v_t)
    speed = max(max(abs(rim), abs(v_t)), EPS_SPEED)
    slip = min(max((rim - v_t) * direction / speed, -1.0), 1.0)
    # SteadyTable.__call__: bilinear in u = sqrt(sinkage / r) and slip
    nz, ns = cells[0], cells[1]
    u = math.sqrt(min(sinkage * (1.0 / r), 1.0)) * nz
    iu = min(int(u), nz - 1)
    v = (slip + 1.0) * (0.5 * ns)
    iv = min(int(v), ns - 1)
    c = coef[iu * ns + iv]
    fu = u - iu
    fv = v - iv
    values = np.empty(3)
    slopes = np.empty(3)
    for q in range(3):
        per_cell = c[2, q] + c[3, q] * fu
        values[q] = c[0, q] + c[1, q] * fu + per_cell * fv
        slopes[q] = per_cell * (0.5 * ns)
    load, pull, torque = values[0], values[1], values[2]
    gain = min(speed * (1.0 / fade), 1.0)
    normal = max(load - (normal_damping * (sinkage > 0.0)) * v_n, 0.0)
    along = (gain * direction) * pull
    per_speed = min(1.0 / speed, 1.0 / fade)
    slow = (speed < fade) * (1.0 / fade)
    drag_x = (max(slopes[1] * (1.0 + min(slip, 0.0)) * per_speed, 0.0) + abs(pull) * slow) * (
        cos_a * cos_a
    )
    drag_spin = r * (max(slopes[2] * (1.0 - max(slip, 0.0)) * per_speed, 0.0) + abs(torque) * slow)
    return (
        along * cos_a - normal * sin_a,
        along * sin_a + normal * cos_a,
        -(gain * direction) * torque,
        drag_x,
        drag_spin,
        sinkage,
        slip,
        pull,
    )
