"""The quasi-static model of the six-wheel rover: the wheel-ground forces that hold it in
equilibrium, given its configuration and a contact angle per wheel (Lamon and Siegwart
2005, Krebs et al. 2010, Iagnemma and Dubowsky 2004, for this suspension).

Frames and signs (SPEC section 1): world x forward, z up, each wheel's forces in its
side's x-z plane; angles counter-clockwise in that plane seen from the right (x right, z
up), so nose-up pitch is positive. Wheel i touches the ground at contact angle gamma_i:
the ground's normal there is n_i = (-sin gamma_i, cos gamma_i) (gamma > 0: the contact
lies ahead of the axle, as on a rising slope or against a step's face) and its forward
tangent t_i = (cos gamma_i, sin gamma_i). The ground pushes on the wheel with
F_i = N_i n_i + T_i t_i: the normal force N_i >= 0 and the traction T_i, which the wheel's
motor holds with the torque tau_i = r T_i (positive driving forward). For a wheel rolling
on a wheel-center path the contact angle is the path's slope under the wheel center.

Unknowns u = (N_0..N_5, T_0..T_5) in SPEC's wheel order. Seven equations, linear in u
(:meth:`QuasiStatic.equations`), hold the rover still:

- the whole rover: forward force, vertical force (its weight), pitch moment and roll
  moment (about the chassis x axis); the weight acts at every body's center of mass, and
  the chosen forward force ``forward`` (what the wheels must push with beyond
  equilibrium: rolling resistance, acceleration) as a resistance at the center of mass;
- each side bogie's free joint: the virtual work of its wheels' forces and its masses'
  weights for a rotation phi about its pivot is zero. The wheel centers turn with phi
  about the pivot (on plain hinges and on the parallelogram alike, ``smac.kinematics``);
  a motor mounted on the bogie also turns its wheel with it (``mount_phi``), which adds
  the wheel's moment r T_i;
- the rear bogie's free roll: the back wheels' forces perpendicular to the chassis x
  axis balance about its hinge, which couples the two sides.

Lateral forces, and the yaw moment they balance, are left out (each side is a plane); so
are the wheels' own inertia and the joints' friction. Seven equations in twelve unknowns
leave five free: the torque distribution. :func:`traction_optimal` picks the one that
needs the least friction (minimize the largest |T_i| / N_i, a linear program), and
:func:`power_optimal` the one with the least sum of squared torques (the motors' copper
loss) within a friction bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import highspy
import numpy as np

from smac.geometry import RoverGeometry

GRAVITY = 9.81  # m/s^2
GROUPS = ("chassis", "bogie_left", "bogie_right", "rear")  # what a mass moves with
LEFT, RIGHT = (0, 1, 2), (3, 4, 5)  # wheel indices of the sides in SPEC's order
BACK = (2, 5)
MIN_LOAD = 1e-3  # the least normal force on any wheel, a fraction of the weight
MAX_ITERATIONS = 10  # Dinkelbach's steps: 2 from a warm start, 5 from a cold one, measured
TOLERANCE = 1e-9  # on mu between two steps


@dataclass(frozen=True)
class PointMass:
    """A body's mass (kg) at its center of mass (x, y, z, m, chassis frame at zero joint
    angles), and which part of the rover it moves with (:data:`GROUPS`)."""

    group: str
    mass: float
    position: tuple[float, float, float]


@dataclass(frozen=True)
class Configuration:
    """The rover's pose as its sensors give it: chassis pitch ``beta`` (rad, nose-up),
    side bogie angles ``phi`` (left, right; rad, front wheel up) and the rear bogie's
    roll ``theta`` (rad, left back wheel up), SPEC section 1."""

    beta: float
    phi: tuple[float, float]
    theta: float


@dataclass(frozen=True)
class Forces:
    """A solution: per wheel (SPEC order) normal forces ``normal`` and tractions
    ``traction`` (N), motor torques ``torque`` (N m) and ``ratio`` = max |T_i| / N_i,
    the friction the rover needs."""

    normal: np.ndarray
    traction: np.ndarray
    torque: np.ndarray
    ratio: float


def _rotate(angle: float, v) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


class QuasiStatic:
    """The model of one rover: its geometry and masses; ``equations`` for a configuration
    and contact angles, and the solvers below."""

    def __init__(self, geometry: RoverGeometry, masses: tuple[PointMass, ...]):
        for m in masses:
            if m.group not in GROUPS:
                raise ValueError(f"mass group {m.group!r}, expected one of {GROUPS}")
        self.geometry, self.masses = geometry, masses
        self.mass = sum(m.mass for m in masses)
        self.weight = self.mass * GRAVITY
        self._lp: _MinRatio | None = None  # traction_optimal's program, kept between calls

    def wheel_centers(self, config: Configuration) -> np.ndarray:
        """(6, 2) wheel centers (x, z) relative to the chassis origin in world axes, m."""
        g = self.geometry
        out = np.empty((6, 2))
        for k, side in enumerate((LEFT, RIGHT)):
            for i, p in zip(side[:2], (g.front, g.middle)):
                out[i] = self._bogie_point(config, k, p)
            out[side[2]] = self._rear_point(config, (0.0, (1 - 2 * k) * g.back_dy, g.back_dz))[0]
        return out

    def _bogie_point(self, config: Configuration, side: int, p) -> np.ndarray:
        pivot = np.array(self.geometry.pivot)
        return _rotate(config.beta, pivot + _rotate(config.phi[side], np.subtract(p, pivot)))

    def _rear_point(self, config: Configuration, p) -> tuple[np.ndarray, np.ndarray, float]:
        """A point of the rear bogie given as (dx, y, z) from its hinge: its (x, z) in
        world axes, its (x, z) velocity per unit of theta, and its y (m)."""
        rx, rz = self.geometry.rear_pivot
        c, s = math.cos(config.theta), math.sin(config.theta)
        y, z = c * p[1] - s * p[2], s * p[1] + c * p[2]
        dz = c * p[1] - s * p[2]  # d z / d theta
        world = _rotate(config.beta, (rx + p[0], rz + z))
        return world, _rotate(config.beta, (0.0, dz)), y

    def _mass_points(self, config: Configuration):
        """Per mass: its group, weight (N), world (x, z), y (m), and the derivative of its
        (x, z) with its group's joint angle (zero for the chassis)."""
        g = self.geometry
        pivot = np.array(g.pivot)
        for m in self.masses:
            x, y, z = m.position
            w = m.mass * GRAVITY
            if m.group == "chassis":
                yield m.group, w, _rotate(config.beta, (x, z)), y, np.zeros(2)
            elif m.group == "rear":
                rx, rz = g.rear_pivot
                at, rate, y_rolled = self._rear_point(config, (x - rx, y, z - rz))
                yield m.group, w, at, y_rolled, rate
            else:
                side = GROUPS.index(m.group) - 1
                at = self._bogie_point(config, side, (x, z))
                arm = at - _rotate(config.beta, pivot)
                yield m.group, w, at, y, np.array([-arm[1], arm[0]])

    def equations(
        self, config: Configuration, gamma: np.ndarray, forward: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """(A, b), A (7, 12), b (7,): A u = b is equilibrium for u = (N, T) at contact
        angles ``gamma`` (6,), rad, with the wheels pushing the rover forward by
        ``forward`` N beyond the weight's balance (module docstring). Rows: forward
        force, vertical force, pitch moment, roll moment, left bogie, right bogie, rear
        bogie."""
        g = self.geometry
        gamma = np.asarray(gamma, dtype=float)
        n = np.stack([-np.sin(gamma), np.cos(gamma)], axis=1)  # (6, 2)
        t = np.stack([np.cos(gamma), np.sin(gamma)], axis=1)
        centers = self.wheel_centers(config)
        contact = centers - g.wheel_radius * n
        cb, sb = math.cos(config.beta), math.sin(config.beta)
        y = np.array([g.side_dy] * 2 + [0.0] + [-g.side_dy] * 2 + [0.0])
        rear_rate = np.zeros((6, 2))
        for i, s in zip(BACK, (1.0, -1.0)):
            _, rear_rate[i], y[i] = self._rear_point(config, (0.0, s * g.back_dy, g.back_dz))
        a = np.zeros((7, 12))
        b = np.zeros(7)
        for i in range(6):
            for col, d in ((i, n[i]), (6 + i, t[i])):  # N_i's and T_i's unit force
                a[0, col] = d[0]
                a[1, col] = d[1]
                a[2, col] = _cross(contact[i], d)
                a[3, col] = y[i] * (cb * d[1] - sb * d[0])
                if i in BACK:
                    a[6, col] = rear_rate[i] @ d
                else:
                    side = 0 if i in LEFT else 1
                    pivot = _rotate(config.beta, g.pivot)
                    a[4 + side, col] = _cross(centers[i] - pivot, d)
            if i not in BACK:  # the motor turns with the bogie: the wheel's moment r T_i
                a[4 + (0 if i in LEFT else 1), 6 + i] += g.mount_phi * g.wheel_radius
        com = np.zeros(2)
        for group, w, at, y_m, rate in self._mass_points(config):
            com += w * at
            b[1] += w
            b[2] += w * at[0]  # the moment of the weight (0, -w) at ``at`` moved over
            b[3] += w * y_m * cb
            if group == "rear":
                b[6] += w * rate[1]
            elif group != "chassis":
                b[4 + GROUPS.index(group) - 1] += w * rate[1]
        com /= self.weight
        b[0] = forward
        b[2] -= com[1] * forward  # the resistance (-forward, 0) at the center of mass
        return a, b

    def normals_for(
        self,
        config: Configuration,
        gamma: np.ndarray,
        traction: np.ndarray,
        forward: float = 0.0,
    ) -> tuple[np.ndarray, float]:
        """(6,) normal forces (N) that balance the rover with the given tractions (N): the
        least-squares solution of the seven equations in the six normals (exact when the
        tractions are in equilibrium), and its largest residual (N or N m)."""
        a, b = self.equations(config, gamma, forward)
        b = b - a[:, 6:] @ traction
        normal, *_ = np.linalg.lstsq(a[:, :6], b, rcond=None)
        return normal, float(np.abs(a[:, :6] @ normal - b).max())

    def traction_optimal(
        self,
        config: Configuration,
        gamma: np.ndarray,
        forward: float = 0.0,
        torque_limit: float = math.inf,
        start: Forces | None = None,
    ) -> Forces | None:
        """The equilibrium that needs the least friction: minimize mu = max |T_i| / N_i
        subject to A u = b and |r T_i| <= ``torque_limit``, every wheel loaded
        (N_i >= :data:`MIN_LOAD` of the weight). A min-max of ratios, which is no linear
        program, but a short sequence of them: the normalized Dinkelbach iteration for
        generalized fractional programs (Crouzeix, Ferland and Schaible 1985, their
        method 2; superlinear), each step the linear program min s subject to
        (|T_i| - mu_k N_i) / N_i^k <= s, solved by HiGHS (:class:`_MinRatio`).
        ``start``: the previous solution (a control step's is a good start for the
        next). None when no equilibrium exists within the torque limit."""
        a, b = self.equations(config, gamma, forward)
        tmax = torque_limit / self.geometry.wheel_radius
        if self._lp is None or self._lp.tmax != tmax:
            self._lp = _MinRatio(MIN_LOAD * self.weight, tmax)
        self._lp.equilibrium(a, b)
        mu, scale = (0.0, np.ones(6)) if start is None else (start.ratio, start.normal)
        for _ in range(MAX_ITERATIONS):
            x = self._lp.solve(mu, scale)
            if x is None:
                return None
            normal, traction = x[:6], x[6:12]
            new = float(np.max(np.abs(traction) / normal))
            converged = abs(new - mu) <= TOLERANCE
            mu, scale = new, normal
            if converged:
                break
        return Forces(normal, traction, self.geometry.wheel_radius * traction, mu)

    def power_optimal(
        self, config: Configuration, gamma: np.ndarray, forward: float, mu_limit: float
    ) -> Forces | None:
        """The equilibrium with the least sum of squared torques (copper loss, for DC
        motors under equal gears), if it needs no more friction than ``mu_limit`` and
        loads every wheel; None otherwise. Without the friction bound the problem is an
        equality-constrained least squares, solved exactly on the null space of A; the
        bound is then checked rather than imposed (a caller falls back to
        :meth:`traction_optimal`, which needs the least friction there is)."""
        a, b = self.equations(config, gamma, forward)
        particular, *_ = np.linalg.lstsq(a, b, rcond=None)
        _, sv, vt = np.linalg.svd(a)
        null = vt[int((sv > 1e-9 * sv[0]).sum()) :].T  # (12, k)
        w, *_ = np.linalg.lstsq(null[6:], -particular[6:], rcond=None)
        u = particular + null @ w
        normal, traction = u[:6], u[6:]
        if normal.min() < MIN_LOAD * self.weight:
            return None
        ratio = float(np.max(np.abs(traction) / normal))
        if ratio > mu_limit:
            return None
        return Forces(normal, traction, self.geometry.wheel_radius * traction, ratio)


class _MinRatio:
    """The linear program of one Dinkelbach step of :meth:`QuasiStatic.traction_optimal`,
    in one HiGHS model kept between calls: x = (N_0..N_5, T_0..T_5, s), minimize s
    subject to the seven equilibrium rows A u = b and the twelve rows
    (+-T_i - mu N_i) / N_i^k - s <= 0, N_i >= ``min_load``, |T_i| <= ``tmax``. Each call
    changes only coefficients, so HiGHS starts from the last optimal basis (scipy's
    ``linprog`` builds and checks the model anew every call, ten times the solve)."""

    def __init__(self, min_load: float, tmax: float):
        self.tmax = tmax
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = 13, 19
        lp.col_cost_ = np.r_[np.zeros(12), 1.0]
        lp.col_lower_ = np.r_[np.full(6, min_load), np.full(6, -tmax), -inf]
        lp.col_upper_ = np.r_[np.full(6, inf), np.full(6, tmax), inf]
        lp.row_lower_ = np.r_[np.zeros(7), np.full(12, -inf)]
        lp.row_upper_ = np.zeros(19)
        # Column-wise: N_i and T_i in the seven equilibrium rows and in wheel i's two
        # ratio rows (7 + i: +T_i, 13 + i: -T_i), s in the twelve ratio rows.
        rows = [np.r_[np.arange(7), 7 + i % 6, 13 + i % 6] for i in range(12)]
        rows.append(np.arange(7, 19))
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.r_[0, np.cumsum([len(r) for r in rows])]
        lp.a_matrix_.index_ = np.concatenate(rows)
        lp.a_matrix_.value_ = np.r_[np.ones(12 * 9), -np.ones(12)]
        self.highs = highspy.Highs()
        self.highs.setOptionValue("output_flag", False)
        self.highs.setOptionValue("threads", 1)  # a 13-column program: no worker pool
        self.highs.passModel(lp)

    def equilibrium(self, a: np.ndarray, b: np.ndarray) -> None:
        """Set the equilibrium rows: A (7, 12), b (7,)."""
        h = self.highs
        for col in range(12):
            for row in range(7):
                h.changeCoeff(row, col, float(a[row, col]))
        h.changeRowsBounds(7, np.arange(7, dtype=np.int32), b, b)

    def solve(self, mu: float, scale: np.ndarray) -> np.ndarray | None:
        """The optimal x (13,) of the step at ``mu`` and normal forces ``scale`` (the
        last step's), None if the program has no solution."""
        h = self.highs
        for i in range(6):
            h.changeCoeff(7 + i, i, -mu / scale[i])
            h.changeCoeff(13 + i, i, -mu / scale[i])
            h.changeCoeff(7 + i, 6 + i, 1.0 / scale[i])
            h.changeCoeff(13 + i, 6 + i, -1.0 / scale[i])
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None
        return np.array(h.getSolution().col_value)
