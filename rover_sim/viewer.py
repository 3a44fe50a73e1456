"""``rover-sim view``: MuJoCo's interactive viewer (``mujoco.viewer``) running a run's
closed loop in real time, with the SMAC estimator's profile drawn as it builds it.

The loop is the runner's :class:`~rover_sim.sim.runner.ClosedLoop` with the scenario's
controller from the registry, so what is shown is the run ``rover-sim run`` makes (the
viewer's mouse perturbations aside). The profile, the estimated wheel-center path of each
side, is drawn as a yellow line through the wheel axles, just outside each side's wheels:
where it runs through the axles the estimate is right. When the run ends the last frame
stays until the window is closed.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import warnings

import mujoco
import numpy as np

from rover_sim.scene.config import Scenario
from rover_sim.sim.controllers import make_controller
from rover_sim.sim.runner import ClosedLoop, RunResult, command
from rover_sim.sim.simulation import Simulation

PROFILE_RGBA = np.array([1.0, 0.85, 0.0, 1.0], dtype=np.float32)
PROFILE_RADIUS = 0.003  # m, of the capsules that draw the profile
PROFILE_OUTSIDE = 0.045  # m, from a wheel's center plane outwards (past its tyre)
PROFILE_SEGMENTS = 400  # per side, at most: the profile is thinned to this
REDRAW_DT = 0.1  # s of simulated time between redraws of the profile


class NoDisplay(RuntimeError):
    """The viewer cannot open a window here; the message is one line for the user."""


def display_problem() -> str | None:
    """Why no window can be opened here, or None if one can."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "DISPLAY is not set"
    import glfw

    with warnings.catch_warnings():  # glfw reports its errors as warnings: one line here
        warnings.simplefilter("ignore")
        if not glfw.init():
            return f"cannot open the display {os.environ.get('DISPLAY', '')!r}"
    return None


def _profile_planes(sim: Simulation) -> np.ndarray:
    """World y of the profile lines of the left and right sides, m."""
    wheel_y = sim.data.xpos[sim.wheel_body[[0, 3]], 1]
    return wheel_y + np.sign(wheel_y) * PROFILE_OUTSIDE


def draw_profile(scene: mujoco.MjvScene, profile_x: np.ndarray, profile_z: np.ndarray, planes):
    """Replace ``scene``'s geoms by the profile polylines: (2, N) x and z (NaN where
    unknown) of the left and right sides, drawn in the planes y = ``planes``."""
    scene.ngeom = 0
    for x, z, y in zip(profile_x, profile_z, planes):
        known = np.flatnonzero(np.isfinite(z))
        if known.size < 2:
            continue
        keep = known[:: max(1, known.size // PROFILE_SEGMENTS)]
        points = np.column_stack([x[keep], np.full(keep.size, y), z[keep]])
        for a, b in zip(points[:-1], points[1:]):
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(
                geom,
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                np.zeros(3),
                np.zeros(3),
                np.eye(3).ravel(),
                PROFILE_RGBA,
            )
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, PROFILE_RADIUS, a, b)
            scene.ngeom += 1


def view(scenario: Scenario) -> RunResult:
    """Run ``scenario``'s closed loop in the viewer in real time (slower if the machine
    cannot keep up); returns the run's result when the window is closed. Raises
    :class:`NoDisplay` where no window can be opened."""
    problem = display_problem()
    if problem is not None:
        raise NoDisplay(problem)
    import mujoco.viewer

    loop = ClosedLoop(scenario)
    sim = loop.sim
    controller = make_controller(loop.scenario, sim, loop.paths)
    loop.mode = controller.mode
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(
        sim.model, sim.data, show_left_ui=False, show_right_ui=False
    )
    window = [t for t in threading.enumerate() if t not in before]
    try:
        with handle:
            return _drive(handle, loop, controller, scenario)
    finally:
        # The window's thread tears down its GL context and mutexes after it is closed:
        # the interpreter must not exit under it (glibc aborts in a freed mutex).
        for thread in window:
            thread.join(timeout=10.0)


def _drive(handle, loop: ClosedLoop, controller, scenario: Scenario) -> RunResult:
    """The closed loop in the open window, in real time; then hold the last frame."""
    sim = loop.sim
    planes = _profile_planes(sim)
    redraw = max(1, round(REDRAW_DT / scenario.control_dt))
    with handle.lock():
        cam = handle.cam
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = sim.chassis_id
        cam.distance, cam.azimuth, cam.elevation = 1.6, -90.0, -12.0  # the left side
    start = time.perf_counter()
    while handle.is_running() and not loop.done:
        meas, est = loop.observe()
        loop.advance(command(controller, meas, est))
        if loop.estimator is not None and loop.k % redraw == 0:
            profile_x, profile_z = loop.estimator.profile_arrays()
            with handle.lock():
                draw_profile(handle.user_scn, profile_x, profile_z, planes)
        handle.sync()
        ahead = start + sim.time - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
    result = loop.result()
    s = result.summary
    print(
        f"{scenario.name} [{scenario.controller.type}, seed {scenario.seed}] at "
        f"t = {s['sim_time_s']:.2f} s: success={s['success']} "
        f"slip_distance={s['slip_distance_m']:.3f} m energy={s['energy_J']:.2f} J"
        + ("; close the window to exit" if handle.is_running() else ""),
        flush=True,
    )
    while handle.is_running():
        time.sleep(0.05)
    return result
