"""The side camera's video of a run and its optical tracking, and tracking of recorded
videos.

A run is filmed after it, from the logged joint positions, through the scenario's camera
model (``rover_sim.optics.imaging``); with ``camera.compression`` the frames go through the
webcam's H.264 stream (``rover_sim.optics.codec``) and are tracked as decoded, as the paper's
footage was. Frames are at times k / fps within the log; each is the exposure centered on
the log sample nearest to its time (with the default 50 Hz log and 25 fps, exactly every
second sample), and the tracked centers carry that sample's time so that they compare
with the truth at the same instant. Sub-frames of a blurred exposure take the poses
between samples, interpolated on the joints' manifold. MP4s are H.264 in yuv420p.

The video is a window of the sensor, the region of interest around the scene
(:func:`frame_window`), and the calibration beside it is that window's
(:meth:`Calibration.cropped`): the board is calibrated on the whole sensor.

:func:`film` is the pipeline a run uses: calibrate (cached), record, write
``tracked.csv`` (and ``video.mp4``), return the :class:`OpticalTrack`. Figures against
the simulator's truth are computed from that by ``rover_sim.analysis.optical_truth``.
"""

from __future__ import annotations

import csv
import math
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import av
import cv2
import mujoco
import numpy as np

from rover_sim.optics.calibration import Calibration, calibrate, calibrate_cached
from rover_sim.optics.codec import Mp4Writer, WebcamStream
from rover_sim.optics.imaging import CameraModel, Window
from rover_sim.optics.overlay import Overlay, header_size
from rover_sim.optics.tracking import TRACKED_WHEELS, Status, Tracker, missing_count
from rover_sim.scene import arena, camera
from rover_sim.scene.config import Scenario
from rover_sim.sim.progress import bar as progress_bar


def frame_samples(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices into the log times ``t`` of the samples nearest to frame times k / fps."""
    k = np.arange(np.ceil(t[0] * fps - 1e-6), np.floor(t[-1] * fps + 1e-6) + 1)
    return np.abs(t[None, :] - (k / fps)[:, None]).argmin(axis=1)


def title(scenario: Scenario) -> str:
    """The video label's words: what ran."""
    return f"{scenario.name} | {scenario.controller.type} | seed {scenario.seed}"


def frame_window(scenario: Scenario) -> Window:
    """The window (x0, y0, width, height) px of the sensor that the video keeps, as a
    camera's region of interest: the band of the wheel plane the rover can sweep
    (``rover_sim.scene.camera.swept_band``) through the scene's pinhole, with room above
    it for the overlay's label and legend, and at least as wide as they are. Origin and
    size even (yuv420p, and the Bayer mosaic's phase), within the sensor. Barrel
    distortion only pulls the band inward."""
    cam = scenario.camera
    ground = arena.build_track(scenario).grounds[0]  # the left side, which it sees
    (x_lo, x_hi), (z_lo, z_hi) = camera.swept_band(scenario, ground)
    eye = camera.position(scenario, 0.0, ground)
    scale = camera.focal_px(scenario) / cam.distance  # px/m on the wheel plane
    cu, cv = (cam.width - 1) / 2, (cam.height - 1) / 2
    header_w, header_h = header_size(title(scenario), scenario.duration, cam.height)
    # Image right is world -x, image down world -z.
    left, right = cu + scale * (eye[0] - x_hi), cu + scale * (eye[0] - x_lo)
    widen = max(0.0, header_w - (right - left)) / 2
    x0, x1 = _even_span(left - widen, right + widen, cam.width)
    top = cv + scale * (eye[2] - z_hi) - header_h
    y0, y1 = _even_span(top, cv + scale * (eye[2] - z_lo), cam.height)
    return x0, y0, x1 - x0, y1 - y0


def _even_span(lo: float, hi: float, size: int) -> tuple[int, int]:
    """Even pixel bounds [a, b) within [0, size) (size even) holding pixels lo to hi."""
    a = max(0, 2 * math.floor(lo / 2))
    b = min(size, 2 * math.ceil((hi + 1) / 2))
    return a, b


def scene_model(scenario: Scenario) -> mujoco.MjModel:
    """The compiled scene of a run: the same model as its logged ``qpos``."""
    scene = arena.build(scenario)
    return mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())


class LoggedPoses:
    """Joint positions at any time within a log (times ``t`` (T,), ``qpos`` (T, nq)):
    the logged sample at its own time, between samples moved at constant joint velocity
    (quaternions included), before the first and after the last held."""

    def __init__(self, model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray):
        self.model, self.t, self.qpos = model, np.asarray(t), np.asarray(qpos)
        self._qvel = np.empty(model.nv)

    def __call__(self, time: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(self.t, time, side="right") - 1, 0, len(self.t) - 1))
        if k == len(self.t) - 1 or time <= self.t[k]:
            return self.qpos[k]
        dt = self.t[k + 1] - self.t[k]
        mujoco.mj_differentiatePos(self.model, self._qvel, dt, self.qpos[k], self.qpos[k + 1])
        q = self.qpos[k].copy()
        mujoco.mj_integratePos(self.model, q, self._qvel, time - self.t[k])
        return q


def image_speeds(log: dict, samples: np.ndarray, px_per_m: float) -> np.ndarray:
    """Speed (F,) px/s on the image of the fastest left wheel center at each frame sample."""
    t = np.asarray(log["t"])
    centers = np.asarray(log["wheel_center_true"])[:, : len(TRACKED_WHEELS)]
    if len(t) < 2:
        return np.zeros(len(samples))
    velocity = np.gradient(centers, t, axis=0)
    return np.linalg.norm(velocity, axis=-1).max(axis=1)[samples] * px_per_m


@dataclass(frozen=True)
class OpticalTrack:
    """What the camera tracked over a run, F frames.

    ``t`` (F,) s and ``samples`` (F,) the frames' log times and sample indices;
    ``centers`` (F, 3, 2) the left wheel centers as (x, z) m on the marker plane and
    ``pixels`` (F, 3, 2) their image positions, both NaN unless ``status`` (F, 3)
    (:class:`rover_sim.optics.tracking.Status`) is OK.
    """

    t: np.ndarray
    samples: np.ndarray
    centers: np.ndarray
    pixels: np.ndarray
    status: np.ndarray

    def log_arrays(self) -> dict[str, np.ndarray]:
        """The log.npz keys of the optical ground truth."""
        return {
            "t_tracked": self.t,
            "wheel_center_tracked": self.centers,
            "tracking_status": self.status,
        }


def record(
    scenario: Scenario,
    log: dict,
    calibration: Calibration,
    out_path: str | Path | None = None,
    *,
    trails: bool = True,
    estimate: bool = True,
    progress: bool = False,
) -> OpticalTrack:
    """Film the run through the scenario's camera model, its :func:`frame_window` of the
    sensor, track the markers, and write the MP4 with overlays
    (``rover_sim.optics.overlay``) to ``out_path`` (None: track only). ``calibration``:
    that window's (:func:`calibration_of`); ValueError if its image is another size."""
    cam = scenario.camera
    window = frame_window(scenario)
    if tuple(calibration.image_size) != window[2:]:
        raise ValueError(
            "the calibration is for {}x{} px; the video's window is {}x{} px".format(
                *calibration.image_size, *window[2:]
            )
        )
    t = np.asarray(log["t"])
    samples = frame_samples(t, cam.fps)
    n = len(samples)
    tracker = Tracker(calibration)
    overlay = Overlay(calibration, tracker, log, trails, estimate, title(scenario), cam.height)
    pixels = np.full((n, len(TRACKED_WHEELS), 2), np.nan)
    centers = np.full_like(pixels, np.nan)
    status = np.full((n, len(TRACKED_WHEELS)), Status.NOT_FOUND, dtype=np.int8)
    model = scene_model(scenario)
    poses = LoggedPoses(model, t, log["qpos"])
    speeds = image_speeds(log, samples, calibration.pixels_per_metre())
    first = int(round(t[samples[0]] * cam.fps))
    with CameraModel(model, cam, scenario.seed, scenario.duration, window) as recorder:
        width, height = recorder.size
        writer = Mp4Writer(out_path, width, height, cam.fps, first) if out_path else None
        stream = (
            WebcamStream(width, height, cam.fps, cam.bitrate)
            if "compression" in recorder.effects
            else None
        )
        encoded: deque[int] = deque()  # frames in the webcam's stream, not yet decoded

        def finish(f: int, frame: np.ndarray, yuv: np.ndarray | None) -> None:
            luma = None if yuv is None else yuv[:height]
            pixels[f], centers[f], status[f] = tracker.track(frame, luma)
            if not writer:
                return
            overlay.draw(frame, pixels[f], samples[f])
            if yuv is None:
                writer.write(frame)
                return
            # The decoded luma in the markers' windows, not the luma of the RGB rebuilt
            # from it (clipped at saturated edges): tracking the video finds the run's.
            out = cv2.cvtColor(frame, cv2.COLOR_RGB2YUV_I420)
            for window in overlay.windows(pixels[f]):
                out[window] = yuv[window]
            writer.write(out)

        def process(f: int, subframes: list[np.ndarray]) -> None:
            frame = recorder.develop(subframes, t[samples[f]], key=first + f)
            if stream is None:
                finish(f, frame, None)
                return
            encoded.append(f)
            for decoded in stream.push(frame):
                finish(encoded.popleft(), *decoded)

        # Two stages, one frame apart: this thread renders frame f + 1 (MuJoCo's GL
        # context is this thread's) while a worker develops, tracks, draws and queues
        # frame f (OpenCV, PyAV and the renderer release the GIL). One worker, waited for
        # before the next submit, keeps the frames in order.
        try:
            bar = progress_bar(
                progress, iterable=range(n), unit="frame", desc="video" if writer else "tracking"
            )
            with ThreadPoolExecutor(max_workers=1) as stage:
                pending = None
                for f in bar:
                    subframes = recorder.expose(poses, t[samples[f]], speeds[f])
                    if pending is not None:
                        pending.result()
                    pending = stage.submit(process, f, subframes)
                if pending is not None:
                    pending.result()
            if stream is not None:
                for decoded in stream.flush():
                    finish(encoded.popleft(), *decoded)
        finally:
            if writer:
                writer.close()
    return OpticalTrack(t[samples], samples, centers, pixels, status)


def calibration_of(scenario: Scenario) -> Calibration:
    """A new calibration of the scenario's camera (on the whole sensor), for the video's
    :func:`frame_window`."""
    return calibrate(scenario).cropped(frame_window(scenario))


def film(
    scenario: Scenario, log: dict, out_dir: str | Path, video: bool = True, progress: bool = False
) -> OpticalTrack:
    """The in-run optical ground truth: calibrate (cached in ``out_dir``), film and track,
    write ``tracked.csv`` and, if ``video``, ``video.mp4``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    calibration = calibrate_cached(scenario, out_dir, frame_window(scenario))
    out_path = out_dir / "video.mp4" if video else None
    track = record(scenario, log, calibration, out_path, progress=progress)
    write_tracked_csv(out_dir / "tracked.csv", track.t, track.centers, track.status)
    return track


def track_video(
    video_path: str | Path, calibration: Calibration
) -> tuple[np.ndarray, np.ndarray, int]:
    """Track a recorded video: frame times (F,) s, wheel centers (F, 3, 2) as (x, z) m
    (NaN where missing), and the number of missing wheel-frames.

    Decoded with PyAV rather than ``cv2.VideoCapture`` for the Y plane (see
    :meth:`Tracker.detect`) and each frame's own timestamp. The tracker measures in the
    image undistorted with the calibration's lens model.

    Raises ``OSError`` naming what is wrong with a file that is not a whole video of the
    calibrated camera: unreadable, no video stream, frames of another size, a frame that
    fails to decode, none at all, or fewer frames than the file declares (truncated).
    """
    tracker = Tracker(calibration)
    times, paths = [], []
    try:
        container = av.open(str(video_path))
    except (av.FFmpegError, UnicodeDecodeError) as err:
        raise OSError(f"cannot open the video: {err}") from None
    with container:
        if not container.streams.video:
            raise OSError("no video stream in the file")
        stream = container.streams.video[0]
        try:
            for frame in container.decode(stream):
                if (frame.width, frame.height) != tuple(calibration.image_size):
                    raise OSError(
                        f"frame {len(times)} is {frame.width}x{frame.height} px; the "
                        "calibration is for {}x{} px".format(*calibration.image_size)
                    )
                if frame.time is None:
                    raise OSError(f"frame {len(times)} has no timestamp")
                luma = frame.to_ndarray(format="gray")
                times.append(float(frame.time))
                paths.append(tracker.track(frame.to_ndarray(format="rgb24"), luma)[1])
        except av.FFmpegError as err:
            raise OSError(f"frame {len(times)} does not decode: {err}") from None
        declared = stream.frames
    if not times:
        raise OSError("no frame decodes")
    if declared and len(times) < declared:
        raise OSError(f"truncated: {len(times)} of the {declared} frames it declares decode")
    paths = np.array(paths).reshape(-1, len(TRACKED_WHEELS), 2)
    return np.array(times), paths, missing_count(paths)


def write_tracked_csv(
    path: str | Path, times: np.ndarray, paths: np.ndarray, status: np.ndarray | None = None
) -> None:
    """``t, wheel, x, z, status`` rows, one per frame and tracked wheel; ``nan`` where not
    tracked. ``status`` (F, 3) names each detection's :class:`Status` (lower case); without
    it, a center is ``ok`` or ``not_found``."""
    if status is None:
        status = np.where(np.isnan(paths).any(axis=-1), Status.NOT_FOUND, Status.OK)
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["t", "wheel", "x", "z", "status"])
        for t, centers, flags in zip(times, paths, status, strict=True):
            for wheel, (x, z), flag in zip(TRACKED_WHEELS, centers, flags, strict=True):
                out.writerow([f"{t:.4f}", wheel, f"{x:.6f}", f"{z:.6f}", Status(flag).name.lower()])
