"""The paper's figures from run logs (matplotlib, no display needed).

- :func:`belief_sequence`: figure 3, beliefs of the middle wheel x with the sensor model,
  the rover configuration and the profiled terrain, at chosen times.
- :func:`profile_vs_true`: figure 5, profiled versus true wheel-center paths (front,
  middle, back wheel).
- :func:`front_wheel_xz`: figure 6, front wheel x and z against time, profiled and true.
- :func:`wheel_speeds`: figure 7, commanded, ideal no-slip and actual wheel speeds.
- :func:`slip_velocity`: slip velocity against time for each controller.
Each draws one side, ``side`` "left" (wheel indices 0, 1, 2, the side the camera sees)
or "right" (3, 4, 5): one-sided terrain differs between them. A right-side figure's file
name ends in ``_right``; :func:`figure_path` gives it. Figures 3, 5 and 6 also draw a
replay's log (``rover-sim replay``), which has no truth: they then leave out the true
lines.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rover_sim.scene.config import Scenario  # noqa: E402
from smac.kinematics import back_relative, front_relative  # noqa: E402
from smac.localization import likelihood, log_likelihood  # noqa: E402
from smac.measurement import POSITIONS, SIDES  # noqa: E402

COLOURS = {
    "fixed": "tab:gray",
    "smac": "tab:blue",
    "oracle": "tab:green",
    "torque_dist": "tab:orange",
    "torque_dist_smac": "tab:purple",
    "rtc": "tab:brown",
}


def side_index(side: str) -> int:
    """0 for the left side, 1 for the right: the row of per-side arrays (profile_x,
    belief_x, mw_x_est); wheel arrays hold that side's wheels from 3 times it."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return SIDES.index(side)


def figure_path(folder: Path, name: str, side: str) -> Path:
    """``folder/name.png`` for the left side, ``folder/name_right.png`` for the right."""
    return folder / (f"{name}.png" if side == "left" else f"{name}_{side}.png")


def _wheels(side: str) -> slice:
    """The wheel-array slice of a side's front, middle and back wheels."""
    first = 3 * side_index(side)
    return slice(first, first + 3)


def save(fig, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG at ``path`` through a temporary file in its folder renamed
    onto it, and close it: a reader never sees half a figure, and a symlink planted at
    ``path`` is replaced, never followed to a file elsewhere."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path


def _x_range(log: Mapping) -> tuple[float, float]:
    x = log["wheel_center_true"][..., 0]
    return float(x.min()) - 0.1, float(x.max()) + 0.1


def _has_truth(log: Mapping) -> bool:
    return "wheel_center_true" in log


def _true_path(log: Mapping, side: str) -> np.ndarray:
    """The side's exact wheel-center path (N, 2), m."""
    return log["path_true"] if side == "left" else log["path_true_right"]


def _plot_true_path(ax, log: Mapping, side: str, **kw) -> None:
    if not _has_truth(log):
        return
    lo, hi = _x_range(log)
    p = _true_path(log, side)
    keep = (p[:, 0] >= lo) & (p[:, 0] <= hi)
    ax.plot(p[keep, 0], p[keep, 1], color="tab:red", label="true wheel-center path", **kw)


def _geometry(scenario: Scenario):
    from rover_sim.sim.simulation import Simulation

    return Simulation(scenario).geometry


def default_belief_times(log: Mapping, count: int = 4) -> list[float]:
    """Evenly spread times inside the run, for :func:`belief_sequence`."""
    t = log["t"]
    return list(np.linspace(t[0], t[-1], count + 2)[1:-1].round(1))


def belief_sequence(
    log: Mapping, scenario: Scenario, times: Sequence[float], path: Path, side: str = "left"
) -> Path:
    """Figure 3 at the belief snapshots nearest to ``times``, one side."""
    s = side_index(side)
    wheels = _wheels(side)
    geom = _geometry(scenario)
    params = scenario.estimator
    snap_t = log["belief_t"]
    picks = sorted({int(np.argmin(np.abs(snap_t - t))) for t in times})
    # Constrained layout keeps the top row's x labels clear of the bottom row's titles.
    fig, axes = plt.subplots(
        2,
        len(picks),
        figsize=(3.6 * len(picks), 6.2),
        squeeze=False,
        sharey="row",
        layout="constrained",
    )
    px = log["profile_x"][s]
    for col, i in enumerate(picks):
        t = snap_t[i]
        k = int(np.argmin(np.abs(log["t"] - t)))
        grid, belief = log["belief_x"][i, s], log["belief_p"][i, s]
        pz = log["profile_snapshot_z"][i, s]
        known = np.isfinite(pz)

        def profile(x, px=px[known], pz=pz[known]):
            return np.interp(x, px, pz)

        # The sensor model exactly as the filter evaluated it at this step: its outlier
        # floor, cell-wise gaps, the terms the readings allowed, and the front term cut
        # short of the freshly profiled end.
        dx = grid[1] - grid[0]
        beta, phi, theta = (float(v) for v in (log["meas_pitch"][k], *log["meas_bogie"][k, [s, 2]]))
        front = back = None
        if np.isfinite(beta) and np.isfinite(phi):
            front = tuple(float(v) for v in front_relative(geom, beta, phi))
            if np.isfinite(theta):
                back = tuple(float(v) for v in back_relative(geom, beta, phi, theta, s))
        ll = log_likelihood(
            grid,
            profile,
            front,
            back,
            params.sensor_model(),
            front_until=float(px[known][-1]) - params.front_margin,
            cell=dx,
        )
        sensor = likelihood(ll)
        ax = axes[0, col]
        ax.plot(grid, belief / dx, color="k", label="belief")
        if sensor.sum() > 0:
            ax.plot(
                grid,
                sensor / sensor.sum() / dx,
                color="tab:blue",
                alpha=0.8,
                label="sensor model (uniform prior)",
            )
        if _has_truth(log):
            ax.axvline(
                log["wheel_center_true"][k, wheels][1, 0], color="tab:red", ls=":", label="true x"
            )
        ax.set_title(f"t = {t:.1f} s")
        ax.set_xlabel("middle wheel x (m)")
        ax = axes[1, col]
        if _has_truth(log):
            ax.plot(
                _true_path(log, side)[:, 0],
                _true_path(log, side)[:, 1],
                color="0.6",
                lw=2.5,
                alpha=0.6,
                label="true wheel-center path",
            )
        ax.plot(px[known], pz[known], color="tab:red", lw=1, label="profiled terrain")
        est = log["wheel_center_est"][k, wheels]
        ax.plot(est[[1, 0]][:, 0], est[[1, 0]][:, 1], "g-o", ms=4, label="rover (estimated)")
        ax.plot(est[[1, 2]][:, 0], est[[1, 2]][:, 1], "g-o", ms=4)
        true = log["wheel_center_true"][k, wheels] if _has_truth(log) else est
        if _has_truth(log):
            ax.plot(true[:, 0], true[:, 1], "kx", label="true wheel centers")
        ax.set_xlim(min(est[2, 0], true[2, 0]) - 0.08, max(est[0, 0], true[0, 0]) + 0.08)
        ax.set_xlabel("x (m)")
    axes[0, 0].set_ylabel("probability density (1/m)")
    axes[1, 0].set_ylabel("z (m)")
    # Each row's key below the figure, where it covers no curve and no step.
    for row, anchor, name in ((0, 0.0, "top row"), (1, 0.5, "bottom row")):
        handles, labels = axes[row, 0].get_legend_handles_labels()
        fig.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(anchor, 0.0),
            ncol=2,
            fontsize=7,
            title=name,
            title_fontsize=7,
            frameon=False,
        )
    fig.suptitle(f"{scenario.name}: Markov localization of the middle wheel ({side} side)")
    return save(fig, path)


def profile_vs_true(
    logs: Mapping[str, Mapping], title: str, path: Path, side: str = "left"
) -> Path:
    """Figure 5: each controller's estimated wheel-center tracks against the true path."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, sharey=True)
    first = next(iter(logs.values()))
    wheels = _wheels(side)
    for ax, (i, pos) in zip(axes, enumerate(POSITIONS)):
        _plot_true_path(ax, first, side, lw=2.5, alpha=0.5)
        for name, log in logs.items():
            if "wheel_center_est" in log:
                est = log["wheel_center_est"][:, wheels][:, i]
                ax.plot(
                    est[:, 0], est[:, 1], color=COLOURS.get(name), lw=1, label=f"profiled ({name})"
                )
        ax.set_ylabel(f"{pos} wheel z (m)")
        ax.legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("x (m)")
    versus = " versus true" if _has_truth(first) else ""
    fig.suptitle(f"{title}: profiled{versus} wheel-center path ({side} side)")
    return save(fig, path)


def front_wheel_xz(logs: Mapping[str, Mapping], title: str, path: Path, side: str = "left") -> Path:
    """Figure 6: front wheel x and z against time, profiled and true."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    front = 3 * side_index(side)
    for name, log in logs.items():
        c = COLOURS.get(name)
        for ax, j in zip(axes, (0, 1)):
            if _has_truth(log):
                ax.plot(
                    log["t"],
                    log["wheel_center_true"][:, front, j],
                    color=c,
                    lw=2.5,
                    alpha=0.4,
                    label=f"true ({name})",
                )
            if "wheel_center_est" in log:
                ax.plot(
                    log["t"],
                    log["wheel_center_est"][:, front, j],
                    color=c,
                    lw=1,
                    ls="--",
                    label=f"profiled ({name})",
                )
    axes[0].set_ylabel("front wheel x (m)")
    axes[1].set_ylabel("front wheel z (m)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    truth = " and true" if all(_has_truth(log) for log in logs.values()) else ""
    fig.suptitle(f"{title}: front wheel ({side} side), profiled{truth}")
    return save(fig, path)


def wheel_speeds(logs: Mapping[str, Mapping], title: str, path: Path, side: str = "left") -> Path:
    """Figure 7: commanded, ideal no-slip (v_t / r) and actual wheel speeds, one side."""
    # At least the other figures' 9 inches: one controller's column alone is too narrow to
    # read a 35 s run.
    width = max(9.0, 4.5 * len(logs))
    fig, axes = plt.subplots(
        3, len(logs), figsize=(width, 7.5), sharex=True, sharey=True, squeeze=False
    )
    first = 3 * side_index(side)
    for col, (name, log) in enumerate(logs.items()):
        r = float(log["wheel_radius"])
        ideal = log["wheel_speed"] - log["slip_velocity"] / r
        for row, pos in enumerate(POSITIONS):
            ax = axes[row, col]
            # Commanded underneath, wide and pale: where the wheel neither slips nor lags,
            # the other two lie on it and must stay visible.
            ax.plot(
                log["t"],
                log["wheel_speed_cmd"][:, first + row],
                color="tab:blue",
                lw=3,
                alpha=0.35,
                label="commanded",
            )
            ax.plot(log["t"], ideal[:, first + row], color="tab:red", lw=1, label="ideal no-slip")
            ax.plot(
                log["t"],
                log["wheel_speed"][:, first + row],
                color="k",
                lw=0.8,
                alpha=0.7,
                label="actual",
            )
            ax.set_title(f"{name}: {pos} wheel", fontsize=9)
            if col == 0:
                ax.set_ylabel("wheel speed (rad/s)")
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    r_speed = max(float(np.nanpercentile(log["wheel_speed_cmd"], 99.5)) for log in logs.values())
    axes[0, 0].set_ylim(-0.1 * r_speed, 1.6 * r_speed)
    fig.suptitle(f"{title}: wheel speeds ({side} side)")
    return save(fig, path)


def slip_velocity(logs: Mapping[str, Mapping], title: str, path: Path, side: str = "left") -> Path:
    """Slip velocity v_s = w r - v_t against time, per wheel position, per controller."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, sharey=True)
    first = 3 * side_index(side)
    for row, pos in enumerate(POSITIONS):
        ax = axes[row]
        for name, log in logs.items():
            ax.plot(
                log["t"],
                1000 * log["slip_velocity"][:, first + row],
                color=COLOURS.get(name),
                lw=0.9,
                label=name,
            )
        ax.set_ylabel(f"{pos} slip (mm/s)")
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: slip velocity ({side} side)")
    return save(fig, path)


def comparison_figures(
    logs: Mapping[str, Mapping], title: str, out_dir: Path, sides: Sequence[str] = ("left",)
) -> list[Path]:
    """Every comparison figure for one scenario, per side in ``sides``; ``logs`` maps
    controller -> log."""
    out = []
    estimated = any("wheel_center_est" in log for log in logs.values())
    for side in sides:
        out += [
            wheel_speeds(logs, title, figure_path(out_dir, "fig7_wheel_speeds", side), side),
            slip_velocity(logs, title, figure_path(out_dir, "slip_velocity", side), side),
        ]
        if estimated:
            out += [
                profile_vs_true(logs, title, figure_path(out_dir, "fig5_profile", side), side),
                front_wheel_xz(logs, title, figure_path(out_dir, "fig6_front_wheel", side), side),
            ]
    return out
