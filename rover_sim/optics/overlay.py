"""What a run's video shows on top of the camera's frames: only what was known at each
frame's time.

- the tracked wheel centers (white rings) and their trails so far (pastel lines);
- the SMAC estimator's view at that time, when it ran: the latest profile snapshot
  (``profile_snapshot_z`` on the grid ``profile_x``, taken at times ``belief_t``) at or
  before the frame, as a yellow line, and the estimated left wheel centers
  (``wheel_center_est``) of the frame's log sample, as yellow crosshairs.

- a label (scenario, controller, seed, time), an arrow giving the driving direction, and
  a legend naming each mark, in the sky above the track.

The camera looks at the rover's left side from +y (SPEC section 2: its markers are on the
left wheels), so the rover drives right to left on screen, against the plots' x axis.
The frame is not mirrored to make it run left to right: a mirrored frame is no camera's,
and the written video must stay the footage that ``rover-sim track`` and the calibration
measure. An arrow labelled +x says which way the rover goes instead.

Overlays never touch the markers: the pixels of each detected disc's measuring window are
put back after drawing, and overlay colours lie outside the markers' hue windows (pastel
trails, white rings, yellow), so tracking the written video finds what the run found.
"""

from __future__ import annotations

import cv2
import numpy as np

from rover_sim.optics.calibration import Calibration
from rover_sim.optics.tracking import MARKER_RGB, Tracker

# Overlay colours (RGB): the markers' colours mixed with white (saturation ~0.45, below the
# tracker's threshold) for the trails; white rings; yellow (hue 30) for the estimator.
TRAIL_RGB = tuple(tuple(int(140 + c * 115 / 255) for c in rgb) for rgb in MARKER_RGB)
RING_RGB = (255, 255, 255)
ESTIMATE_RGB = (255, 220, 0)
SUBPIXEL_BITS = 4  # cv2 drawing at 1/16 px
CROSSHAIR_ARM = 8  # px beyond the gap, which is the ring's radius
FONT = cv2.FONT_HERSHEY_SIMPLEX
PANEL_RGB = (30, 30, 30)  # behind the label and legend text, blended at PANEL_ALPHA
PANEL_ALPHA = 0.6
WHEEL_NAMES = ("front", "middle", "back")
MARKER_NAMES = ("magenta", "green", "cyan")  # the hues of tracking.MARKER_RGB
ARROW_TEXT = "driving direction (+x)"
HEADER_GAP = 10  # px between the label and the legend


def text_scale(sensor_height: int) -> tuple[float, int]:
    """Font scale and line height, px, on a camera whose whole sensor is ``sensor_height``
    px tall: by the sensor, so that a window of it shows text of the same size."""
    scale = max(0.35, sensor_height / 1400)
    return scale, int(round(34 * scale)) + 4


def label_text(title: str, t: float) -> str:
    """The label's line: what ran, and the frame's time ``t`` (s)."""
    return f"{title}   t = {t:6.2f} s".strip()


def legend_rows(trails: bool, estimate: bool) -> list[tuple[str, str, tuple[int, int, int]]]:
    """(kind of sample mark, text, colour) for each legend row."""
    rows = [("ring", "tracked wheel center", RING_RGB)]
    if trails:
        rows += [
            ("line", f"{name} wheel ({marker} marker): tracked path", colour)
            for name, marker, colour in zip(WHEEL_NAMES, MARKER_NAMES, TRAIL_RGB, strict=True)
        ]
    if estimate:
        rows += [
            ("thick", "SMAC profile (wheel-center path) so far", ESTIMATE_RGB),
            ("cross", "SMAC wheel-center estimate", ESTIMATE_RGB),
        ]
    return rows


def _label_size(text: str, scale: float, line: int) -> tuple[int, int]:
    """(width, height) px of the label's panel: the text, the arrow and its words."""
    width = max(
        cv2.getTextSize(text, FONT, scale, 1)[0][0] + 20 + line,
        cv2.getTextSize(ARROW_TEXT, FONT, scale, 1)[0][0] + 30 + 3 * line,
    )
    return width, 2 * line + 8


def _legend_size(rows: list, scale: float, line: int) -> tuple[int, int]:
    """(width, height) px of the legend's panel."""
    width = max(cv2.getTextSize(text, FONT, scale, 1)[0][0] for _, text, _ in rows)
    return width + 3 * line + 10, line * len(rows) + 8


def header_size(title: str, duration: float, sensor_height: int) -> tuple[int, int]:
    """(width, height) px that the label (up to ``duration`` s) and the fullest legend
    take side by side at the top of a frame: a window must be as wide and leave that
    much room above the scene."""
    scale, line = text_scale(sensor_height)
    label = _label_size(label_text(title, duration), scale, line)
    legend = _legend_size(legend_rows(True, True), scale, line)
    return label[0] + legend[0] + HEADER_GAP, max(label[1], legend[1])


def _blend_panel(frame: np.ndarray, window: tuple[slice, slice]) -> None:
    """Darken a region of the frame behind text."""
    region = frame[window]
    region[:] = cv2.addWeighted(
        region, 1 - PANEL_ALPHA, np.full_like(region, PANEL_RGB), PANEL_ALPHA, 0
    )


def _polyline(image: np.ndarray, points: np.ndarray, colour, thickness: int) -> None:
    """Draw (N, 2) pixel points, broken where NaN."""
    finite = np.isfinite(points).all(axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(int), [0]])))
    scale = 1 << SUBPIXEL_BITS
    runs = [
        np.round(points[a:b] * scale).astype(np.int32)
        for a, b in zip(edges[::2], edges[1::2], strict=True)
        if b - a > 1
    ]
    cv2.polylines(image, runs, False, colour, thickness, cv2.LINE_AA, SUBPIXEL_BITS)


class EstimatorView:
    """The estimator's knowledge at each log sample, from a run's log (T samples at ``t``)."""

    def __init__(self, log: dict):
        self.t = np.asarray(log["t"])
        keys = ("profile_x", "profile_snapshot_z", "belief_t")
        self._snapshots = all(k in log for k in keys)
        if self._snapshots:
            self.profile_x = np.asarray(log["profile_x"])  # (2, N)
            self.snapshot_z = np.asarray(log["profile_snapshot_z"])  # (S, 2, N)
            self.belief_t = np.asarray(log["belief_t"])  # (S,)
        est = log.get("wheel_center_est")
        self._centers = None if est is None else np.asarray(est)  # (T, 6, 2)
        self.has_estimate = self._snapshots or self._centers is not None

    def profile(self, sample: int) -> np.ndarray | None:
        """Left profile (N, 2) as (x, z) m of the latest snapshot at or before the sample's
        time; None before the first or without snapshots."""
        if not self._snapshots:
            return None
        j = int(np.searchsorted(self.belief_t, self.t[sample], side="right")) - 1
        if j < 0:
            return None
        return np.column_stack([self.profile_x[0], self.snapshot_z[j, 0]])

    def left_centers(self, sample: int) -> np.ndarray | None:
        """Estimated left wheel centers (3, 2) as (x, z) m at the sample; None without."""
        return None if self._centers is None else self._centers[sample, :3]


class Overlay:
    """Draws the tracked centers, their trails so far and the estimator's view on frames."""

    def __init__(
        self,
        calibration: Calibration,
        tracker: Tracker,
        log: dict,
        trails: bool = True,
        estimate: bool = True,
        title: str = "",
        sensor_height: int | None = None,
    ):
        self.calibration = calibration
        self.title = title
        # Text sized for the whole sensor (default: the calibrated image's height).
        self.text = text_scale(sensor_height or calibration.image_size[1])
        self.t = np.asarray(log["t"])
        self.trails = trails
        self.estimator = EstimatorView(log) if estimate else None
        # Patches restore the tracker's whole measuring window (in the frame, where the
        # lens may widen it by a few pixels); rings go outside it.
        self.keep = tracker.half + 3
        self.ring = int(np.ceil(self.keep * np.sqrt(2))) + 2
        self.history: list[np.ndarray] = []
        self._legend: tuple[tuple[slice, slice], np.ndarray, np.ndarray] | None = None

    def draw(self, frame: np.ndarray, pixels: np.ndarray, sample: int) -> None:
        """Draw on an RGB frame (in place) given its tracked pixels (3, 2) and log sample."""
        self.history.append(pixels)
        found = pixels[np.isfinite(pixels).all(axis=1)]
        patches = [(window, frame[window].copy()) for window in self.windows(pixels)]
        if self.estimator is not None:
            self._draw_estimate(frame, sample)
        if self.trails:
            path = np.array(self.history)
            for i, colour in enumerate(TRAIL_RGB):
                _polyline(frame, path[:, i], colour, 1)
        self._draw_legend(frame)
        self._draw_label(frame, sample)
        for window, patch in patches:
            frame[window] = patch
        scale = 1 << SUBPIXEL_BITS
        for u, v in found:
            center = (int(round(u * scale)), int(round(v * scale)))
            cv2.circle(
                frame, center, int(self.ring * scale), RING_RGB, 1, cv2.LINE_AA, SUBPIXEL_BITS
            )

    def windows(self, pixels: np.ndarray) -> list[tuple[slice, slice]]:
        """(rows, columns) of the frame that drawing must leave as they were: the tracker's
        measuring window around each tracked marker (pixels (3, 2), NaN where none)."""
        out = []
        for u, v in pixels[np.isfinite(pixels).all(axis=1)]:
            u0, v0 = max(0, int(u) - self.keep), max(0, int(v) - self.keep)
            out.append((slice(v0, int(v) + self.keep + 1), slice(u0, int(u) + self.keep + 1)))
        return out

    def _draw_label(self, frame: np.ndarray, sample: int) -> None:
        """Top left: what ran and when; below it the arrow of the driving direction."""
        scale, line = self.text
        text = label_text(self.title, self.t[sample])
        w, h = _label_size(text, scale, line)
        _blend_panel(frame, (slice(0, h), slice(0, w)))
        cv2.putText(frame, text, (10, line), FONT, scale, RING_RGB, 1, cv2.LINE_AA)
        # Image right is world -x: the rover drives towards image left.
        y = 2 * line - line // 3
        cv2.arrowedLine(frame, (10 + 3 * line, y), (10, y), RING_RGB, 2, cv2.LINE_AA, 0, 0.25)
        cv2.putText(
            frame, ARROW_TEXT, (20 + 3 * line, y + line // 4), FONT, scale, RING_RGB, 1, cv2.LINE_AA
        )

    def legend_rows(self) -> list[tuple[str, str, tuple[int, int, int]]]:
        """(kind of sample mark, text, colour) for each legend row of this video."""
        estimate = self.estimator is not None and self.estimator.has_estimate
        return legend_rows(self.trails, estimate)

    def _draw_legend(self, frame: np.ndarray) -> None:
        """Top right, drawn once into a patch and blended into every frame."""
        if self._legend is None:
            self._legend = self._legend_patch(frame)
        window, patch, mask = self._legend
        region = frame[window]
        blended = cv2.addWeighted(region, 1 - PANEL_ALPHA, patch, PANEL_ALPHA, 0)
        region[:] = np.where(mask, patch, blended)

    def _legend_patch(self, frame: np.ndarray):
        scale, line = self.text
        rows = self.legend_rows()
        width, height = _legend_size(rows, scale, line)
        patch = np.full((height, width, 3), PANEL_RGB, np.uint8)
        for i, (kind, text, colour) in enumerate(rows):
            y = line * (i + 1) - line // 4
            a, b = (8, y - line // 4), (8 + 2 * line, y - line // 4)
            centre = (8 + line, y - line // 4)
            if kind == "ring":
                cv2.circle(patch, centre, line // 3, colour, 1, cv2.LINE_AA)
            elif kind == "cross":
                for d in (-1, 1):
                    cv2.line(
                        patch,
                        (centre[0] + d * 4, centre[1]),
                        (centre[0] + d * 10, centre[1]),
                        colour,
                        2,
                    )
                    cv2.line(
                        patch,
                        (centre[0], centre[1] + d * 4),
                        (centre[0], centre[1] + d * 10),
                        colour,
                        2,
                    )
            else:
                cv2.line(patch, a, b, colour, 2 if kind == "thick" else 1, cv2.LINE_AA)
            cv2.putText(patch, text, (16 + 2 * line, y), FONT, scale, RING_RGB, 1, cv2.LINE_AA)
        # Text and marks replace the frame; the rest of the panel is blended.
        mask = (patch != PANEL_RGB).any(axis=-1, keepdims=True)
        w = frame.shape[1]
        window = (slice(0, height), slice(w - width, w))
        return window, patch, mask

    def _draw_estimate(self, frame: np.ndarray, sample: int) -> None:
        profile = self.estimator.profile(sample)
        if profile is not None:
            _polyline(frame, self.calibration.to_image(profile), ESTIMATE_RGB, 2)
        centers = self.estimator.left_centers(sample)
        if centers is None:
            return
        # A crosshair whose gap is the ring: it stays visible around a tracked marker.
        for u, v in self.calibration.to_image(centers[np.isfinite(centers).all(axis=1)]):
            for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a = (u + du * self.ring, v + dv * self.ring)
                b = (a[0] + du * CROSSHAIR_ARM, a[1] + dv * CROSSHAIR_ARM)
                _polyline(frame, np.array([a, b]), ESTIMATE_RGB, 2)
