"""Optical wheel tracking: the left wheels' markers in camera frames -> wheel centres (x, z).

Each left wheel carries a disc of one saturated hue on a black ring
(``models/crabli/crabli.xml``, class ``marker``); the hues are known here as a real tracker
is told its markers' colours. Per frame and wheel, the hue finds the marker (saturated,
bright pixels within its hue window, the largest connected region); the disc is then
measured in a window around it by brightness against its black ring, and its centroid
(image moments, sub-pixel) is the wheel centre's image. Brightness, not hue, for the
measurement because video keeps brightness at full resolution but colour at half
(yuv420p): a hue mask from a decoded video is off by up to half a pixel. The hue identifies
the wheel, so a wheel can be missing but never confused with another; a disc whose area is
not an unoccluded disc's (partly hidden: its centroid is off its centre) counts as missing.
The calibration maps the centroid to (x, z) on the marker plane.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rover_sim.calibration import Calibration
from smac.measurement import WHEELS

TRACKED_WHEELS = WHEELS[:3]  # front_left, middle_left, back_left: the camera's side
# OpenCV hue (0-180) of each marker: magenta, green, cyan; far from every hue in the scene
# (ground materials and bogies are red to yellow, the carpet and chassis a dull blue).
MARKER_HUES = (150, 60, 90)
MARKER_RGB = ((255, 0, 255), (0, 255, 0), (0, 255, 255))
HUE_TOLERANCE = 12
MIN_SATURATION = 150  # of 255: the dull blues of carpet and chassis stay below 110
MIN_VALUE = 60
MARKER_RADIUS = 0.03  # m, the coloured disc
# A component is the marker if its area is within these fractions of an unoccluded disc's:
# a partly hidden disc's centroid is off its centre, so it counts as missing instead.
AREA_RANGE = (0.6, 1.6)
# ... and its bounding box as wide and tall as the disc within these fractions (sub-pixel
# edges and the brightness threshold widen a small disc by about a pixel).
BOX_RANGE = (0.85, 1.3)


class Tracker:
    """Finds the three left markers in RGB frames (H, W, 3) uint8 of a calibrated camera.

    The hue search runs on a subsampled frame (about four samples per marker radius) for
    speed at 720p; the measurement is at full resolution.
    """

    def __init__(self, calibration: Calibration):
        self.calibration = calibration
        self.marker_radius_px = MARKER_RADIUS * calibration.pixels_per_metre()
        area = math.pi * self.marker_radius_px**2
        self.area_range = (AREA_RANGE[0] * area, AREA_RANGE[1] * area)
        self.stride = max(1, int(self.marker_radius_px / 4))
        # Half-size of the measuring window: the disc and some of its ring (1.67 radii).
        self.half = int(math.ceil(1.3 * self.marker_radius_px)) + 1

    def detect(self, frame: np.ndarray, luma: np.ndarray | None = None) -> np.ndarray:
        """(3, 2) marker centres (u, v) in pixels, wheel order; NaN where not found.

        ``luma`` (H, W) is the BT.601 brightness, by default computed from ``frame``; a
        decoded video should pass its own Y plane: RGB rebuilt from half-resolution colour
        clips at saturated edges, which shifts a magenta disc's brightness by 0.4 px.
        """
        half = self.half
        h, w = frame.shape[:2]
        cw, ch = max(1, w // self.stride), max(1, h // self.stride)
        small = cv2.resize(frame, (cw, ch), interpolation=cv2.INTER_NEAREST)
        coarse = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
        scale = np.array([w / cw, h / ch])
        centres = np.full((len(TRACKED_WHEELS), 2), np.nan)
        for i, hue in enumerate(MARKER_HUES):
            mask = cv2.inRange(
                coarse,
                (hue - HUE_TOLERANCE, MIN_SATURATION, MIN_VALUE),
                (hue + HUE_TOLERANCE, 255, 255),
            )
            found = _marker_blob(mask)
            if found is None:
                continue
            u, v = np.round(found * scale).astype(int)
            u0, v0 = max(0, u - half), max(0, v - half)
            window = (slice(v0, v + half + 1), slice(u0, u + half + 1))
            gray = cv2.cvtColor(frame[window], cv2.COLOR_RGB2GRAY) if luma is None else luma[window]
            # The disc: brighter than half its own brightness (the window's centre), and
            # connected to that centre; the black ring isolates it from anything else.
            centre = (v - v0, u - u0)
            mask = (gray > int(gray[centre]) // 2).astype(np.uint8)
            _, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            disc = labels[centre]
            if disc and self._whole_disc(stats[disc], mask.shape, (u0, v0), (w, h)):
                centres[i] = centroids[disc] + (u0, v0)
        return centres

    def _whole_disc(self, stat: np.ndarray, window: tuple, origin: tuple, image: tuple) -> bool:
        """Whether a component is an unoccluded marker disc: the area of one, a bounding
        box as wide and as tall as one (a disc cut by a stone's edge or the image border
        is not), not touching the image border."""
        x, y, bw, bh, area = (int(v) for v in stat[:5])
        diameter = 2.0 * self.marker_radius_px
        box_ok = all(BOX_RANGE[0] * diameter <= b <= BOX_RANGE[1] * diameter for b in (bw, bh))
        u, v = x + origin[0], y + origin[1]
        inside = u > 0 and v > 0 and u + bw < image[0] and v + bh < image[1]
        return inside and box_ok and self.area_range[0] <= area <= self.area_range[1]

    def track(
        self, frame: np.ndarray, luma: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixel centres (3, 2) and wheel centres (3, 2) as world (x, z) m; NaN where missing."""
        pixels = self.detect(frame, luma)
        return pixels, self.calibration.to_plane(pixels)


def _marker_blob(mask: np.ndarray) -> np.ndarray | None:
    """Centroid (u, v) of the marker's region in a coarse mask, or None.

    Usually the mask holds the one disc and its moments give the centroid at once; only
    when its spread exceeds a single disc's (stray pixels elsewhere) are connected
    components needed to pick the largest region.
    """
    m = cv2.moments(mask, binaryImage=True)
    area = m["m00"]
    if area == 0:
        return None
    # A disc of area A has mu20 + mu02 = A^2 / (2 pi); allow for the coarse sampling.
    if m["mu20"] + m["mu02"] <= 1.5 * area * area / (2 * math.pi):
        return np.array([m["m10"] / area, m["m01"] / area])
    return _largest_blob(mask)


def _largest_blob(mask: np.ndarray) -> np.ndarray | None:
    """Centroid (u, v) of the largest connected region of a mask, or None."""
    count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count < 2:
        return None
    return centroids[1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))]


def tracking_error(tracked: np.ndarray, true: np.ndarray) -> tuple[float | None, float | None]:
    """RMS and max distance (m) between tracked and true (x, z), (F, 3, 2) each, over the
    wheel-frames where the tracked centre is finite; None if there is none."""
    dist = np.linalg.norm(tracked - true, axis=-1)
    dist = dist[np.isfinite(dist)]
    if dist.size == 0:
        return None, None
    return float(np.sqrt(np.mean(dist**2))), float(dist.max())


def missing_count(tracked: np.ndarray) -> int:
    """Wheel-frames without a tracked centre."""
    return int(np.isnan(tracked).any(axis=-1).sum())
