"""Ground-truth metrics of a run (SPEC section 5), computed from its log."""

from __future__ import annotations

import numpy as np

from rover_sim.terrain import WheelCentrePath
from smac.measurement import POSITIONS

# A rover pitched beyond this has flipped over.
FLIP_PITCH = np.pi / 3


def slip(log: dict, path: WheelCentrePath) -> tuple[np.ndarray, np.ndarray]:
    """Slip velocity v_s = w r - v_t and slip ratio (T, 6) against the true path.

    v_t is the wheel-centre velocity along the tangent of the true wheel-centre path at the
    point nearest to the wheel centre.
    """
    r = path.radius
    _, tangent, _ = path.nearest(log["wheel_center_true"])
    v_t = np.einsum("twk,twk->tw", log["wheel_center_vel"], tangent)
    v_roll = log["wheel_speed"] * r
    v_s = v_roll - v_t
    ratio = v_s / np.maximum(np.maximum(np.abs(v_roll), np.abs(v_t)), 1e-6)
    return v_s, ratio


def traverse(log: dict, span: tuple[float, float], r: float) -> float | None:
    """Time from the front wheels touching the obstacle to the back wheels clearing it, s.

    None if the back wheels never clear it.
    """
    t, x = log["t"], log["wheel_center_true"][..., 0]
    front, back = x[:, [0, 3]].max(axis=1), x[:, [2, 5]].min(axis=1)
    started = np.flatnonzero(front >= span[0] - r)
    cleared = np.flatnonzero(back >= span[1] + r)
    if not started.size or not cleared.size:
        return None
    return float(t[cleared[0]] - t[started[0]])


def summarize(log: dict, path: WheelCentrePath, span: tuple[float, float], dt: float) -> dict:
    """The ground-truth part of summary.json; estimator and tracking figures are added by
    their own stages.

    Integrals (slip distance, energy) are rectangle sums over the control-rate samples.
    The torque of a sample is the motor's over the last physics step before its instant
    (acceleration-stage sensor), one physics step (2 ms) before the wheel rate it is
    multiplied with.
    """
    v_s = log["slip_velocity"]
    abs_slip = np.abs(v_s)
    per_wheel = abs_slip.sum(axis=0) * dt
    power = np.maximum(log["power"], 0.0)
    max_pitch = float(np.abs(log["chassis_pose"][:, 2]).max())
    traverse_time = traverse(log, span, path.radius)
    by_position = {pos: float(abs_slip[:, [i, i + 3]].mean()) for i, pos in enumerate(POSITIONS)}
    return {
        "success": bool(traverse_time is not None and max_pitch < FLIP_PITCH),
        "traverse_time_s": traverse_time,
        "slip_mean_abs_mps": float(abs_slip.mean()),
        "slip_mean_abs_by_position_mps": by_position,
        "slip_distance_m": float(per_wheel.sum()),
        "slip_distance_per_wheel_m": per_wheel.tolist(),
        "slip_ratio_mean_abs": float(np.abs(log["slip_ratio"]).mean()),
        "energy_J": float(power.sum() * dt),
        "max_abs_pitch_rad": max_pitch,
        "distance_m": float(log["chassis_pose"][-1, 0] - log["chassis_pose"][0, 0]),
        "profile_rmse_m": None,
        "loc_rmse_m": None,
        "tracking_rmse_m": None,
    }


def rms(a) -> float | None:
    """Root mean square of the finite values; None if there are none."""
    a = np.asarray(a)[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else None


def max_abs(a) -> float | None:
    """Largest absolute finite value; None if there are none."""
    a = np.asarray(a)[np.isfinite(a)]
    return float(np.abs(a).max()) if a.size else None


def profile_errors(log: dict, side: int, front: np.ndarray, height) -> np.ndarray:
    """Profiled minus reference wheel-centre height at the profile's x, over the x range
    the front wheel covered (``front``: its (T, 2) reference track); ``height(x)`` is the
    reference path."""
    px, pz = log["profile_x"][side], log["profile_z"][side]
    finite = np.isfinite(front[:, 0])
    inside = (px >= front[finite, 0].min()) & (px <= front[finite, 0].max()) & np.isfinite(pz)
    return pz[inside] - height(px[inside])


def tracked_profile_rmse(log: dict) -> float | None:
    """The paper's profile error: against the camera-tracked front wheel path (left side)
    instead of the simulator's exact one."""
    tracked = log["wheel_center_tracked"][:, 0]
    tracked = tracked[np.isfinite(tracked).all(axis=1)]
    if len(tracked) < 2:
        return None
    order = np.argsort(tracked[:, 0], kind="stable")
    xs, zs = tracked[order, 0], tracked[order, 1]
    return rms(profile_errors(log, 0, tracked, lambda x: np.interp(x, xs, zs)))


def estimator_errors(log: dict, path: WheelCentrePath) -> dict:
    """Profile and localization errors of the SMAC estimate against the true path.

    profile_rmse_m: RMS of (profiled - true) wheel-centre height at the same x, over the
    x range the front wheels actually profiled (from their start to their end), both
    sides. Per wheel position, the same for the estimated wheel centres over time
    (z_est(t) against the true height at x_est(t)). loc_rmse_m: RMS of the estimated
    minus true middle wheel x over time, both sides (and per side).
    """
    true = log["wheel_center_true"]
    err = np.concatenate([profile_errors(log, k, true[:, 3 * k], path.height) for k in range(2)])
    est = log["wheel_center_est"]
    wheel_err = est[..., 1] - path.height(est[..., 0].ravel()).reshape(est.shape[:-1])
    loc = log["mw_x_est"] - true[:, [1, 4], 0]

    return {
        "profile_rmse_m": rms(err),
        "profile_rmse_by_wheel_m": {
            pos: rms(wheel_err[:, [i, i + 3]]) for i, pos in enumerate(POSITIONS)
        },
        "loc_rmse_m": rms(loc),
        "loc_rmse_by_side_m": [rms(loc[:, 0]), rms(loc[:, 1])],
        "loc_max_abs_m": max_abs(loc),
    }
