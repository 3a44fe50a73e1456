"""Where the side camera of the optical ground truth stands in the scene (paper section 3.2).

``side_camera`` is fixed in the world at ``camera.distance`` (default 1.35 m, as in the
paper) from the left wheel plane, on the +y side, looking along -y with a horizontal
optical axis: image right is world -x (the rover drives right to left), image up is world
z. It is centered on the region the rover covers, from its start to where it can reach at
the commanded speed, and its fovy gives ``camera.px_per_cm`` (default 5.75 px/cm, the
paper's figure) on the wheel plane at an image height of 720 px; other heights scale the
resolution, not the field of view.

The markers that ``rover_sim.optics.tracking`` follows are discs in the rover's MJCF (class
``marker``): one saturated hue per left wheel on a black ring, centered on the axle.
Colour discs rather than ArUco fiducials because a disc's projection on a camera parallel
to it is a disc whose centroid is the wheel center whatever the wheel's rotation, found
with sub-pixel accuracy from image moments at any resolution; an ArUco tag needs about
40 px to decode (our test clips at 180 px height give the marker 9 px) and its corners
spin with the wheel. Identity comes from the hue, never from position order.

This module only places the camera in the MJCF scene (the scene layer); how frames are
formed through it, ideal or as a webcam would, is ``rover_sim.optics.imaging``.
"""

from __future__ import annotations

import math

import numpy as np
from dm_control import mjcf

from rover_sim.scene import names
from rover_sim.scene.config import Scenario

# Framing only: the wheels' extent either side of the middle wheel (0.24 m + radius),
# and the height above the ground the view is centered on (about the chassis).
ROVER_HALF_LENGTH = 0.3  # m
VIEW_ABOVE_GROUND = 0.1  # m
# The video's window (rover_sim.optics.video.frame_window): the chassis top's height above
# the ground (0.175 m at rest), and the margin around the band the rover sweeps.
ROVER_HEIGHT = 0.18  # m
BAND_MARGIN = 0.05  # m
REFERENCE_HEIGHT = 720  # px, the image height at which px_per_cm holds
# The room the camera looks into, where MuJoCo's empty background would be black: a pale
# wall behind the track and a dim floor from under the ground to the camera. Geoms, not a
# skybox: llvmpipe draws a skybox at twice the cost of the whole scene. Visual only (no
# contacts, in the world body: no mass), and unsaturated (HSV saturation < 0.3), far from
# the markers' hues, so tracking and calibration find the same discs and corners.
WALL_RGBA = (0.60, 0.56, 0.50, 1.0)
FLOOR_RGBA = (0.36, 0.34, 0.32, 1.0)
WALL_BEHIND = 2.0  # m behind the left wheel plane (beyond the track's far edge)
# m below the lowest ground point: under the ground's prisms (arena.GROUND_DEPTH deep; a
# test keeps it deeper) and below the lowest view of the calibration board.
FLOOR_DEPTH = 0.6


def left_wheel_plane_y(arena: mjcf.RootElement) -> float:
    """World y of the left wheel centers, summed along the attached rover's bodies.

    The body chain chassis -> bogie_left -> wheel_middle_left carries no rotation.
    """
    chain = (names.CHASSIS, names.BOGIES[0], names.WHEEL_JOINTS[1])
    return float(sum(arena.find("body", names.scoped(b)).pos[1] for b in chain))


def fovy_deg(scenario: Scenario) -> float:
    """Vertical field of view giving ``px_per_cm`` on the wheel plane at 720 px, degrees."""
    cam = scenario.camera
    focal_720 = cam.px_per_cm * 100.0 * cam.distance  # px
    return math.degrees(2.0 * math.atan(REFERENCE_HEIGHT / 2 / focal_720))


def focal_px(scenario: Scenario) -> float:
    """Focal length of the side camera at its image height, px (the pinhole of
    :func:`fovy_deg`)."""
    cam = scenario.camera
    return cam.px_per_cm * 100.0 * cam.distance * cam.height / REFERENCE_HEIGHT


def framed_region(scenario: Scenario) -> tuple[float, float]:
    """x range the rover's wheels can cover during the run, m."""
    x0 = scenario.rover.start_x
    reach = x0 + scenario.rover.speed * scenario.duration
    return x0 - ROVER_HALF_LENGTH, reach + ROVER_HALF_LENGTH


def position(scenario: Scenario, wheel_plane_y: float, ground: np.ndarray) -> np.ndarray:
    """World position of the side camera, m; ``ground``: the left ground polyline (the side
    it sees), covering :func:`framed_region`."""
    lo, hi = framed_region(scenario)
    z = 0.5 * sum(_ground_range(scenario, ground)) + VIEW_ABOVE_GROUND
    return np.array([0.5 * (lo + hi), wheel_plane_y + scenario.camera.distance, z])


def _ground_range(scenario: Scenario, ground: np.ndarray) -> tuple[float, float]:
    """Lowest and highest ``ground`` (polyline (N, 2)) height over :func:`framed_region`, m."""
    lo, hi = framed_region(scenario)
    inside = ground[(ground[:, 0] >= lo) & (ground[:, 0] <= hi), 1]
    heights = np.concatenate([inside, np.interp([lo, hi], *ground.T)])
    return float(heights.min()), float(heights.max())


def swept_band(
    scenario: Scenario, ground: np.ndarray
) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x, z) ranges, m, of the wheel plane's band the rover can sweep during the run, with
    a margin: :func:`framed_region` along x, from the lowest ``ground`` (as for
    :func:`position`) to the chassis top over the highest."""
    lo, hi = framed_region(scenario)
    bottom, top = _ground_range(scenario, ground)
    return (
        (lo - BAND_MARGIN, hi + BAND_MARGIN),
        (bottom - BAND_MARGIN, top + ROVER_HEIGHT + BAND_MARGIN),
    )


def add_to_arena(arena: mjcf.RootElement, scenario: Scenario, ground: np.ndarray) -> None:
    """Add ``side_camera``, the room it looks into and the software-renderer settings; call
    after attaching the rover. ``ground``: as for :func:`position`."""
    cam = scenario.camera
    wheel_y = left_wheel_plane_y(arena)
    eye = position(scenario, wheel_y, ground)
    arena.worldbody.add(
        "camera",
        name=names.SIDE_CAMERA,
        pos=eye,
        xyaxes=[-1, 0, 0, 0, 0, 1],
        fovy=fovy_deg(scenario),
    )
    _add_room(arena, scenario, eye, wheel_y, ground)
    visual_global = getattr(arena.visual, "global")
    visual_global.offwidth = cam.width
    visual_global.offheight = cam.height
    # llvmpipe renders every shadow map and multisample at full cost: both off.
    arena.visual.quality.shadowsize = 0
    arena.visual.quality.offsamples = 0


def _add_room(
    arena: mjcf.RootElement, scenario: Scenario, eye: np.ndarray, wheel_y: float, ground: np.ndarray
) -> None:
    """The wall and floor, just wide enough for the view from ``eye``: a larger room would
    raise the model's extent, and with it MuJoCo's near clipping plane. The floor lies
    under the ``ground`` polyline's prisms (the side the camera sees)."""
    floor_z = min(0.0, float(ground[:, 1].min())) - FLOOR_DEPTH
    wall_y = wheel_y - WALL_BEHIND
    # The view's half width and half height at the wall, with a margin for the lens.
    tan_half = math.tan(math.radians(fovy_deg(scenario)) / 2) * 1.3
    half_h = (eye[1] - wall_y) * tan_half
    half_w = half_h * scenario.camera.width / scenario.camera.height
    visual = {"contype": 0, "conaffinity": 0, "group": 2, "type": "box"}
    arena.worldbody.add(
        "geom",
        name="backdrop_wall",
        size=[half_w, 0.01, half_h + 0.5 * (eye[2] - floor_z)],
        pos=[eye[0], wall_y, 0.5 * (floor_z + eye[2] + half_h)],
        rgba=WALL_RGBA,
        **visual,
    )
    arena.worldbody.add(
        "geom",
        name="backdrop_floor",
        size=[half_w, 0.5 * (eye[1] - wall_y) + 0.1, 0.01],
        pos=[eye[0], 0.5 * (eye[1] + wall_y), floor_z - 0.01],
        rgba=FLOOR_RGBA,
        **visual,
    )
