"""How the side camera forms its frames: MuJoCo's ideal pinhole render, then, where the
``[camera]`` switches ask (``camera.realistic`` turns them all on), a webcam's flaws.

MuJoCo's 8-bit output is taken as what an ideal camera would record: display values,
sRGB-encoded (IEC 61966-2-1). Light adds, and noise is counted, in linear intensity, so
every stage after the lens works on the sRGB-decoded image and the result is encoded
again. The stages, in the order the issue lists them (sources of the defaults in
brackets; where a value is a choice, not a measurement, it says so):

- **lens** (``distortion``): the Brown-Conrady model exactly as OpenCV writes it, k1 and k2
  radial, p1 and p2 tangential (k3 = 0). The ideal image is rendered with a margin at the
  same focal length, and each recorded pixel takes the ideal point that the lens maps
  onto it (the model inverted once per pixel, to 1e-9 px). [k1 = -0.12, k2 = 0.03: barrel
  distortion that pulls the image edge 6.8 % and the corners 8.3 % of their radius inward
  at the default field of view, like the 7.8 % and 11.4 % of OpenCV's own tutorial webcam
  (opencv/samples/cpp/tutorial_code/calib3d/camera_calibration/out_camera_data.yml,
  k1 = -0.418, k2 = 0.507, k3 = -0.578 at f = 657 px, 640x480); p1 = 0.001,
  p2 = -0.0005, the order of the tangential terms in published USB-webcam calibrations.]
- **exposure** (``motion_blur``): sub-frames at instants spread evenly over an
  exposure of ``shutter`` frame periods centered on the frame time, each sampled through
  the lens and averaged in linear intensity; as many as keep the fastest wheel center
  within ``blur_step`` px between sub-frames (a shorter smear is one render: it moves
  edges by under a quarter pixel and a centroid not at all). The frame time is rendered
  once and the other sub-frames are made from it by moving the rover's pixels along its
  image motion over the plate, a render without the rover (:class:`MotionShift`: the
  body by its wheels' mean displacement, each left wheel's disc by its own), as an
  exposure sees a rigid motion over 20 ms; a render per sub-frame would cost a render
  each for a smear of a few pixels. The plate is rendered once, or once a frame while the
  lamp moves; the static scene stays put. A wheel's turn needs no drawing: what it shows
  are untextured bodies of revolution about its axle. [shutter 0.5: 20 ms at
  25 fps, the film camera's 180-degree shutter; indoors a webcam's auto exposure runs
  between that and the whole frame period. At the paper's 3 cm/s the wheel centers move
  0.6 mm, 0.35 px, in it: one render at the default half-pixel step, two at 0.25 px.]
- **sensor** (``noise``): an RGGB Bayer mosaic; photo-electrons = linear intensity times
  ``full_well``, plus shot noise (Poisson, as its normal approximation: variance = signal)
  and read noise; OpenCV's bilinear demosaicing. [4300 e- and 1.7 e-: the OmniVision
  OV5647, a 1/4-inch webcam and Raspberry Pi camera sensor, whose datasheet gives a well
  capacity of 4.3 ke- and a dynamic range of 68 dB, 4300 / 10^(68/20) = 1.7 e- of read
  noise; quoted in the OptArc AF51 camera's user guide.]
- **camera control** (``drift``): auto exposure and auto white balance hunting, as
  exposure gain exp(x) and red and blue gains exp(x_r), exp(x_b), each x an
  Ornstein-Uhlenbeck process with standard deviation ``exposure_drift`` or
  ``white_balance_drift`` and correlation time ``drift_time``. [0.1, 0.03, 5 s: a choice,
  not a measurement: visible hunting of about 10 % in brightness and 3 % in colour over
  seconds; UVC webcams run both controls by default.]
- **light** (``light``): the scene's lamp hangs above the track on the camera's side and
  sways along it (``lamp_sway``, ``lamp_period``), rendered by MuJoCo at each sub-frame,
  so the light on the scene is uneven and moves; its mains ripple 1 + flicker sin(2 pi
  flicker_hz t) is integrated exactly over each exposure. [flicker 0.1 at 100 Hz: the
  ripple of electronic-ballast fluorescent lamps on the 50 Hz mains of the paper's Zurich
  lab. An exposure of a whole number of ripple periods (20 ms) averages it out, as webcams'
  50 Hz anti-flicker setting intends; other exposures and 30 fps beat with it. The sway,
  0.5 m over 20 s, is a choice.]
- **codec** (``compression``): ``rover_sim.optics.codec``; tracking then runs on decoded frames.

The exposure gain and the flicker change how much light is collected, so they act before
the noise; white balance is the camera's digital gain after it. Randomness comes from the
run's seed: drifts from a generator made once, noise seeded per frame by its index, so a
frame is the same whichever thread develops it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence

import cv2
import mujoco
import numpy as np

from rover_sim.scene import geometry, names
from rover_sim.scene.config import CameraConfig

# A window of the sensor, (x0, y0, width, height) px: the region of interest a camera reads
# out (``rover_sim.optics.video.frame_window``), or the whole sensor.
Window = tuple[int, int, int, int]
EFFECTS = ("distortion", "motion_blur", "noise", "drift", "light", "compression")
MAX_SUBFRAMES = 16
# Where the lamp hangs: towards the camera from the marker plane, and above the camera;
# its light falls off as 1 / (1 + LAMP_FALLOFF d^2) with d in m. The camera's headlight
# (MuJoCo's, the room's diffuse light here) is dimmed so that the lamp's share shows.
LAMP_OUT = 0.6  # fraction of the camera distance
LAMP_UP = 0.6  # m
LAMP_FALLOFF = 0.5  # 1/m^2
LAMP_CONE_DEG = 80.0
LAMP_DIFFUSE = 0.6
HEADLIGHT_WITH_LAMP = 0.3
DRIFT_STREAM = 2  # the drifts' generator: [seed, DRIFT_STREAM]
PARK_DEPTH = 10.0  # m the rover sinks for the blur's plate, under the floor and out of view
# OpenCV's default inversion of the lens model stops after 5 iterations, 0.003 px short
# at the corners of the default barrel distortion; these converge.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def enabled(cam: CameraConfig) -> frozenset[str]:
    """The effects that are on: each by its own switch, all with ``realistic``."""
    return frozenset(e for e in EFFECTS if cam.realistic or getattr(cam, e))


def side_camera(model: mujoco.MjModel) -> tuple[int, float]:
    """Id of ``side_camera`` in a compiled scene and its focal length (px) at the scene's
    offscreen frame height, f = (h / 2) / tan(fovy / 2)."""
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, names.SIDE_CAMERA)
    if camera < 0:
        raise KeyError(f"model lacks camera {names.SIDE_CAMERA}")
    height = int(model.vis.global_.offheight)
    return camera, (height / 2) / math.tan(math.radians(model.cam_fovy[camera]) / 2)


def sensor_size(model: mujoco.MjModel) -> tuple[int, int]:
    """(width, height) px of the whole sensor: the scene's offscreen frame size."""
    return int(model.vis.global_.offwidth), int(model.vis.global_.offheight)


def full_window(model: mujoco.MjModel) -> Window:
    """The window that is the whole sensor."""
    return (0, 0, *sensor_size(model))


def principal_point(sensor: tuple[int, int], window: Window) -> np.ndarray:
    """(cx, cy) px of MuJoCo's camera in a ``window`` of a sensor of (width, height) px: the
    sensor's center in OpenCV's convention (pixel centers at integers), less the window's
    origin."""
    return np.array([(sensor[0] - 1) / 2 - window[0], (sensor[1] - 1) / 2 - window[1]])


def intrinsics(focal_px: float, principal: np.ndarray) -> np.ndarray:
    """OpenCV camera matrix (3, 3): square pixels, principal point ``principal`` (cx, cy)."""
    return np.array([[focal_px, 0, principal[0]], [0, focal_px, principal[1]], [0, 0, 1.0]])


def _srgb_decode(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _srgb_encode(lin: np.ndarray) -> np.ndarray:
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)


# 8-bit display value -> linear intensity; linear intensity in 1/65535 steps -> display.
DECODE = _srgb_decode(np.arange(256) / 255.0).astype(np.float32).reshape(1, 256)
ENCODE_STEPS = 65535
ENCODE = np.round(255 * _srgb_encode(np.arange(ENCODE_STEPS + 1) / ENCODE_STEPS)).astype(np.uint8)


def encode(linear: np.ndarray) -> np.ndarray:
    """Linear intensity (float32, any shape; clipped to [0, 1] in place) -> 8-bit sRGB
    display values."""
    np.clip(linear, 0.0, 1.0, out=linear)
    linear *= ENCODE_STEPS
    linear += 0.5
    return np.take(ENCODE, linear.astype(np.uint16))


class Renderer:
    """Ideal pinhole RGB frames (H, W, 3) uint8 of ``side_camera`` for joint positions ``qpos``.

    ``window`` (default: the whole sensor, the scene's offscreen size) is the part of the
    sensor rendered, and ``margin`` (mx, my) px widens it on every side, at the same focal
    length and with the principal point where the whole sensor has it (``principal``, in
    the rendered image): MuJoCo's camera intrinsics (``cam_sensorsize`` and
    ``cam_intrinsic``, in pixel units) give the off-center frustum, so only the window's
    pixels are drawn. The renderer keeps its own copy of the model: its intrinsics, frame
    size and lights change. Only kinematics run per frame; shadows, reflections and the
    skybox are off. Use it from the thread that made it.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        margin: tuple[int, int] = (0, 0),
        window: Window | None = None,
    ):
        self.model = m = copy.copy(model)
        self.camera, self.focal_px = side_camera(m)
        x0, y0, w, h = window or full_window(m)
        self.width, self.height = w + 2 * margin[0], h + 2 * margin[1]
        self.principal = principal_point(sensor_size(m), (x0, y0, w, h)) + margin
        # MuJoCo's principal offset is from the image center, positive towards image left
        # and up (tests/test_optics.py checks a window against the crop of a whole render).
        offset = (np.array([self.width, self.height]) - 1) / 2 - self.principal
        m.cam_sensorsize[self.camera] = (self.width, self.height)
        m.cam_intrinsic[self.camera] = (self.focal_px, self.focal_px, *offset)
        m.vis.global_.offwidth, m.vis.global_.offheight = self.width, self.height
        self.data = mujoco.MjData(m)
        self._renderer = mujoco.Renderer(m, self.height, self.width)
        flags = self._renderer.scene.flags
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX"):
            flags[getattr(mujoco.mjtRndFlag, flag)] = False

    def render(self, qpos: np.ndarray) -> np.ndarray:
        d = self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        self._renderer.update_scene(d, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class MotionShift:
    """A sub-frame of a moving rover from the render of another instant and the plate, a
    render of the scene without the rover. The rover's pixels are those that differ from
    the plate (shadows and reflections are off: the rover changes no other pixel), and
    the plate shows where they were; over it the body's pixels move by the mean image
    displacement of the left wheel centers, and each left wheel's disc (the side the camera
    sees) by its own, bilinearly to a fraction of a pixel. Displacements come from the
    poses' kinematics through the renderer's pinhole camera (image right is world -x,
    image up world z)."""

    def __init__(self, renderer: Renderer):
        m = self.model = renderer.model
        self.data = mujoco.MjData(m)
        self.focal = renderer.focal_px
        self.center = renderer.principal
        self.size = (renderer.width, renderer.height)
        cam = renderer.camera
        self.eye = m.cam_pos[cam].copy()
        prefix = names.PREFIX
        body_names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(m.nbody)
        ]
        self.rover_geoms = np.flatnonzero([body_names[b].startswith(prefix) for b in m.geom_bodyid])
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.ROOT_ATTACHED)
        self._root_z = int(m.jnt_qposadr[root]) + 2
        # The left wheels' marker sites, on the wheels' faces the camera sees: their image
        # motion is the markers'.
        self.markers = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, names.scoped(s))
            for s in names.MARKERS[:3]
        ]
        # The wheel's own disc, its tyre's radius (nothing of the rover lies in front of
        # it): inside it, the wheel's pixels.
        self.wheel_radius = geometry.read_geometry(m, names.PREFIX).wheel_radius

    def parked(self, qpos: np.ndarray) -> np.ndarray:
        """The pose with the rover 10 m under the ground, out of sight: the plate's."""
        q = qpos.copy()
        q[self._root_z] -= PARK_DEPTH
        return q

    def _project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image points (N, 2) px and depths (N,) m of world points (N, 3)."""
        rel = points - self.eye
        depth = -rel[:, 1]
        uv = self.center + self.focal * np.column_stack([-rel[:, 0], -rel[:, 2]]) / depth[:, None]
        return uv, depth

    def _pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The left wheels' image centers (3, 2) px and radii (3,) px, and the corners of
        the rover's image box (2, 2) px."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        wheels, depth = self._project(self.data.site_xpos[self.markers])
        geoms, gdepth = self._project(self.data.geom_xpos[self.rover_geoms])
        reach = (self.focal * self.model.geom_rbound[self.rover_geoms] / gdepth)[:, None]
        box = np.array([(geoms - reach).min(axis=0), (geoms + reach).max(axis=0)])
        radii = self.focal * self.wheel_radius / depth
        return wheels, radii, box

    def move(
        self, frame: np.ndarray, plate: np.ndarray, qpos: np.ndarray, to: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """``frame`` (rendered at pose ``qpos``; ``plate`` the same view without the rover)
        as it would be at each pose of ``to``."""
        wheels, radii, box = self._pose(qpos)
        moves = [self._pose(q)[0] - wheels for q in to]  # (3, 2) px each
        w, h = self.size
        reach = int(math.ceil(np.abs(moves).max(initial=0.0))) + 2
        x0, y0 = (max(0, int(math.floor(v)) - reach) for v in box[0])
        x1, y1 = (min(n, int(math.ceil(v)) + reach + 1) for v, n in zip(box[1], (w, h)))
        if x1 <= x0 or y1 <= y0:
            return [frame] * len(to)
        region = (slice(y0, y1), slice(x0, x1))
        background = plate[region].astype(np.float32)
        rover = (frame[region] != plate[region]).any(axis=-1).astype(np.float32)
        rendered = frame[region].astype(np.float32)
        # The body by the wheels' mean displacement, then each wheel's disc by its own, over
        # it (the left wheels are the nearest to the camera), in a square that holds the
        # disc wherever it moves. A wheel's turn is not drawn: all it shows (tyre, ring,
        # marker) are untextured bodies of revolution about its axle, which a turn leaves
        # as they were, while turning the image patch would turn the tyre's side seen in
        # perspective too.
        squares, discs = [], []
        for (cu, cv), r in zip(wheels - [x0, y0], radii, strict=True):
            half = r + reach + 1
            rows = slice(*np.clip([int(cv - half), int(cv + half) + 2], 0, y1 - y0))
            cols = slice(*np.clip([int(cu - half), int(cu + half) + 2], 0, x1 - x0))
            v, u = np.ogrid[rows, cols]
            disc = (np.hypot(u - cu, v - cv) <= r + 0.5).astype(np.float32)
            disc *= rover[rows, cols]
            rover[rows, cols] -= disc
            squares.append((rows, cols))
            discs.append(disc)
        layers = [((slice(None), slice(None)), rover), *zip(squares, discs, strict=True)]
        layers = [(win, mask, rendered[win] * mask[..., None]) for win, mask in layers]
        out = []
        for moved in moves:
            composed = background.copy()
            for (win, mask, colour), (du, dv) in zip(layers, [moved.mean(axis=0), *moved]):
                below = composed[win]
                size = below.shape[1::-1]
                shift = np.array([[1.0, 0.0, du], [0.0, 1.0, dv]])
                alpha = cv2.warpAffine(mask, shift, size, flags=cv2.INTER_LINEAR)
                below *= cv2.merge([1.0 - alpha] * 3)
                below += cv2.warpAffine(colour, shift, size, flags=cv2.INTER_LINEAR)
            moved_frame = frame.copy()
            composed += 0.5
            moved_frame[region] = np.clip(composed, 0, 255).astype(np.uint8)
            out.append(moved_frame)
        return out


# The RGGB Bayer mosaic: (row, column) offset of each 2x2 site and the colour it records.
BAYER_SITES = ((0, 0, 0), (0, 1, 1), (1, 0, 1), (1, 1, 2))


def mosaic(rgb: np.ndarray) -> np.ndarray:
    """RGGB mosaic (H, W) of an RGB image (H, W, 3): each pixel keeps its site's colour."""
    out = np.empty(rgb.shape[:2], rgb.dtype)
    for r, c, channel in BAYER_SITES:
        out[r::2, c::2] = rgb[r::2, c::2, channel]
    return out


class Lens:
    """Brown-Conrady distortion (OpenCV's k1, k2, p1, p2) of an ideal image of ``size``,
    about ``principal`` (cx, cy) px (default: the image center; a window of the sensor has
    the sensor's).

    ``margin`` (mx, my) is how far beyond the recorded frame the lens reaches into the
    ideal image; :meth:`apply` and :meth:`apply_mosaic` take an ideal image that large on
    every side. Both resample the rendered display values, as image warps usually do.
    """

    def __init__(
        self,
        focal_px: float,
        size: tuple[int, int],
        coeffs: Sequence[float],
        principal: np.ndarray | None = None,
    ):
        w, h = size
        if principal is None:
            principal = principal_point(size, (0, 0, w, h))
        self.K = intrinsics(focal_px, principal)
        self.dist = np.array([*coeffs, 0.0], dtype=float)
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        recorded = np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2)
        ideal = cv2.undistortPoints(
            recorded, self.K, self.dist, P=self.K, criteria=UNDISTORT_CRITERIA
        )
        ideal = ideal.reshape(h, w, 2)
        # Two pixels beyond the farthest reach, for the bilinear interpolation.
        reach = np.maximum(-ideal.min(axis=(0, 1)), ideal.max(axis=(0, 1)) - [w - 1, h - 1])
        self.margin = tuple(int(math.ceil(max(r, 0.0))) + 2 for r in reach)
        source = (ideal + self.margin).astype(np.float32)
        # Fixed-point maps (1/32 px) remap about twice as fast as float ones.
        self._maps = cv2.convertMaps(source, None, cv2.CV_16SC2)
        # The mosaic in one remap: the ideal image's colour planes stacked vertically,
        # each sensor pixel reading the plane of its Bayer site's colour.
        self._ideal_shape = (h + 2 * self.margin[1], w + 2 * self.margin[0])
        plane = np.zeros((h, w), np.float32)
        for r, c, channel in BAYER_SITES:
            plane[r::2, c::2] = channel * self._ideal_shape[0]
        stacked = source + np.stack([np.zeros_like(plane), plane], axis=-1)
        self._mosaic_maps = cv2.convertMaps(stacked, None, cv2.CV_16SC2)
        self._planes = np.empty((3, *self._ideal_shape), np.uint8)

    def apply(self, ideal: np.ndarray) -> np.ndarray:
        """The recorded image (H, W, 3) from the margin-widened ideal one."""
        return cv2.remap(ideal, *self._maps, cv2.INTER_LINEAR)

    def apply_mosaic(self, ideal: np.ndarray) -> np.ndarray:
        """The recorded RGGB mosaic (H, W) uint8 from the margin-widened ideal RGB image."""
        for channel in range(3):
            cv2.extractChannel(ideal, channel, self._planes[channel])
        stacked = self._planes.reshape(-1, self._ideal_shape[1])
        return cv2.remap(stacked, *self._mosaic_maps, cv2.INTER_LINEAR)


def _ornstein_uhlenbeck(
    rng: np.random.Generator, n: int, dt: float, tau: float, sigma: float
) -> np.ndarray:
    """n samples dt apart of a stationary Ornstein-Uhlenbeck process: standard deviation
    sigma, correlation time tau."""
    a = math.exp(-dt / tau)
    steps = rng.standard_normal(n) * sigma * math.sqrt(1 - a * a)
    x = np.empty(n)
    x[0] = sigma * rng.standard_normal()
    for i in range(1, n):
        x[i] = a * x[i - 1] + steps[i]
    return x


class CameraModel:
    """Frames of ``side_camera`` as the configured camera records them, before any codec.

    Two steps, so that rendering (MuJoCo's GL context, the thread that made this) and
    developing (numpy and OpenCV, any thread) can overlap: :meth:`expose` renders the
    sub-frames of one exposure, :meth:`develop` turns them into the recorded RGB frame
    (H, W, 3) uint8. ``duration`` (s) is how long the drifts must be drawn for; ``seed``
    is the run's; ``window`` the part of the sensor recorded (default: all of it), with
    even x0 and y0 so that its Bayer mosaic starts on a red site as the sensor's does.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cam: CameraConfig,
        seed: int,
        duration: float,
        window: Window | None = None,
    ):
        self.effects = enabled(cam)
        self.config = cam
        window = window or full_window(model)
        self.size = size = window[2:]
        cam_id, focal = side_camera(model)
        principal = principal_point(sensor_size(model), window)
        self.lens = (
            Lens(focal, size, (cam.k1, cam.k2, cam.p1, cam.p2), principal)
            if "distortion" in self.effects
            else None
        )
        self.renderer = Renderer(model, self.lens.margin if self.lens else (0, 0), window)
        self._shift = MotionShift(self.renderer)
        self._plate: np.ndarray | None = None
        self.exposure_s = cam.shutter / cam.fps
        self._linear = bool(self.effects & {"motion_blur", "noise", "drift", "light"})
        self._seed = seed
        if "light" in self.effects:
            self._setup_lamp(model.cam_pos[cam_id])
        n = int(math.ceil(duration * cam.fps)) + 2
        rng = np.random.default_rng([seed, DRIFT_STREAM])
        args = (1.0 / cam.fps, cam.drift_time)
        on = "drift" in self.effects
        self._drift_t = np.arange(n) / cam.fps
        self._drift = np.array(
            [
                _ornstein_uhlenbeck(rng, n, *args, sigma) if on else np.zeros(n)
                for sigma in (cam.exposure_drift, cam.white_balance_drift, cam.white_balance_drift)
            ]
        )

    def _setup_lamp(self, camera_position: np.ndarray) -> None:
        """The scene's light (its only one, from ``rover_sim.scene.arena``) becomes the lamp: a
        spot (MuJoCo's classic renderer draws no point lights) with a cone wide enough to
        light the whole view evenly but for its distance, aimed down at the marker plane."""
        m = self.renderer.model
        m.light_type[0] = mujoco.mjtLightType.mjLIGHT_SPOT
        m.light_cutoff[0], m.light_exponent[0] = LAMP_CONE_DEG, 0.0
        m.light_attenuation[0] = (1.0, 0.0, LAMP_FALLOFF)
        m.light_diffuse[0] = LAMP_DIFFUSE
        out = LAMP_OUT * self.config.distance
        m.light_dir[0] = np.array([0.0, -out, -LAMP_UP]) / math.hypot(out, LAMP_UP)
        m.vis.headlight.diffuse = HEADLIGHT_WITH_LAMP
        x, y, z = camera_position
        self._lamp_home = np.array([x, y - self.config.distance + out, z + LAMP_UP])

    def lamp_position(self, t: float) -> np.ndarray:
        """World position of the swaying lamp at time t, m."""
        cam = self.config
        sway = cam.lamp_sway * math.sin(2 * math.pi * t / cam.lamp_period)
        return self._lamp_home + [sway, 0.0, 0.0]

    def subframe_times(self, t: float, image_speed: float) -> np.ndarray:
        """Instants (s) to render for the frame at time t, given the fastest image motion
        of a wheel center then (px/s): the frame time alone without motion blur."""
        if "motion_blur" not in self.effects:
            return np.array([t])
        step = self.config.blur_step
        n = int(np.clip(math.ceil(image_speed * self.exposure_s / step), 1, MAX_SUBFRAMES))
        return t + self.exposure_s * ((np.arange(n) + 0.5) / n - 0.5)

    def expose(
        self, qpos_at: Callable[[float], np.ndarray], t: float, image_speed: float = 0.0
    ) -> list[np.ndarray]:
        """Ideal sub-frames of the exposure at time t; ``qpos_at(time)`` gives the pose: the
        render at t, and the others moved from it (:class:`MotionShift`)."""
        if "light" in self.effects:
            self.renderer.model.light_pos[0] = self.lamp_position(t)
        q = qpos_at(t)
        frame = self.renderer.render(q)
        times = self.subframe_times(t, image_speed)
        if len(times) == 1:
            return [frame]
        # The plate: once, unless the lamp moves.
        if self._plate is None or "light" in self.effects:
            self._plate = self.renderer.render(self._shift.parked(q))
        return self._shift.move(frame, self._plate, q, [qpos_at(ti) for ti in times])

    def flicker_gain(self, t: float) -> float:
        """The lamp's mean intensity over the exposure centered on t, relative to its mean."""
        if "light" not in self.effects or self.config.flicker == 0:
            return 1.0
        w = 2 * math.pi * self.config.flicker_hz
        a, b = t - self.exposure_s / 2, t + self.exposure_s / 2
        return 1.0 + self.config.flicker * (math.cos(w * a) - math.cos(w * b)) / (w * (b - a))

    def gains(self, t: float) -> tuple[float, np.ndarray]:
        """Light gain (exposure drift times flicker) and white-balance gains (r, g, b) at t."""
        x = [np.interp(t, self._drift_t, d) for d in self._drift]
        return math.exp(x[0]) * self.flicker_gain(t), np.exp([x[1], 0.0, x[2]])

    def develop(self, subframes: list[np.ndarray], t: float, key: int) -> np.ndarray:
        """The recorded frame from an exposure's sub-frames; ``key`` (the frame's index)
        seeds its noise."""
        if not self._linear:
            return self.lens.apply(subframes[0]) if self.lens else subframes[0]
        # With the sensor on, each sub-frame is sampled straight into its Bayer mosaic:
        # a third of the pixels to resample and develop.
        bayer = "noise" in self.effects
        linear = cv2.LUT(self._sample(subframes[0], bayer), DECODE)
        for frame in subframes[1:]:
            cv2.add(linear, cv2.LUT(self._sample(frame, bayer), DECODE), dst=linear)
        if len(subframes) > 1:
            linear *= 1.0 / len(subframes)
        light, white = self.gains(t)
        if not bayer:
            linear *= (light * white).astype(np.float32)
            return encode(linear)
        linear = _sensor(linear, light, self.config, self._noise_seed(key))
        for r, c, channel in BAYER_SITES[::3]:  # red and blue: white balance
            linear[r::2, c::2] *= white[channel]
        # OpenCV names Bayer patterns by the second row: RGGB from (0, 0) is its "BG".
        return cv2.cvtColor(encode(linear), cv2.COLOR_BayerBG2RGB)

    def _noise_seed(self, key: int) -> int:
        """OpenCV's 31-bit seed of one frame's noise, from the run's seed and the frame."""
        return int(np.random.SeedSequence([self._seed, key]).generate_state(1)[0] >> 1)

    def _sample(self, frame: np.ndarray, bayer: bool) -> np.ndarray:
        """A rendered sub-frame on the sensor's pixels: through the lens, into the mosaic."""
        if self.lens:
            return self.lens.apply_mosaic(frame) if bayer else self.lens.apply(frame)
        return mosaic(frame) if bayer else frame

    def still(self, qpos: np.ndarray, t: float = 0.0, key: int = 0) -> np.ndarray:
        """One recorded frame of a scene that does not move (a calibration view)."""
        return self.develop(self.expose(lambda _: qpos, t), t, key)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> CameraModel:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _sensor(signal: np.ndarray, light: float, cam: CameraConfig, seed: int) -> np.ndarray:
    """A linear RGGB mosaic (H, W) float32, collected with gain ``light``, with shot and read
    noise, in units of full scale (modified in place; OpenCV's in-place arithmetic, half
    the cost of numpy's temporaries at 720p)."""
    electrons = signal
    full_scale = cam.full_well / cam.gain
    electrons *= light * full_scale
    sigma, noise = np.empty_like(electrons), np.empty_like(electrons)
    cv2.add(electrons, cam.read_noise**2, dst=sigma)
    cv2.sqrt(sigma, dst=sigma)
    cv2.setRNGSeed(seed)  # OpenCV's generator is per thread: seed it where it is used
    cv2.randn(noise, 0.0, 1.0)
    cv2.multiply(sigma, noise, dst=noise)
    cv2.add(electrons, noise, dst=electrons)
    electrons *= 1.0 / full_scale
    return electrons
