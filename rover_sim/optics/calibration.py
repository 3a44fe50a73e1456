"""Calibration of the side camera from rendered checkerboard views, as with a real camera.

A checkerboard target (a mocap body of black boxes on a white plate) is rendered in the
run's own scene with the rover parked out of sight. Tilted views all over the image give
the intrinsics (``cv2.calibrateCamera``); the board then stands in the left marker plane at
measured world positions, slid along the track to three places, and ``cv2.solvePnP`` on
all those corners gives the camera pose in the world. Pixels map to (x, z) in the marker
plane by intersecting the undistorted pixel ray with that plane. The markers are centered
on the axles, so a marker's (x, z) is its wheel center's.

Nothing here reads the camera's intrinsics or pose from MuJoCo: the scene's camera is
used only to hold the board in view, as a person would look at the screen while doing it.
Comparing with MuJoCo's camera (``f = (h/2)/tan(fovy/2)``, ``data.cam_xpos``) is the test.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import mujoco
import numpy as np
from dm_control import mjcf

from rover_sim.optics import imaging
from rover_sim.scene import arena, files, names
from rover_sim.scene.config import Scenario

CORNERS = (9, 6)  # inner corners (columns, rows): odd by even, so 10 x 7 squares
SQUARE = 0.06  # m
MARGIN = 0.03  # m of white around the squares
BOARD_GAP = 2e-4  # m the white plate lies behind the squares' front faces
# Intrinsic views: (right, up) offset of the board center as a fraction of the half field
# of view, distance as a fraction of the camera's distance to the marker plane, and turns
# about the vertical axis, the horizontal axis and the board's normal, degrees. Tilts of
# 20-35 degrees constrain the focal length; the offsets cover the corners of the image,
# where distortion would show. The turn about the normal keeps the squares' edges off the
# pixel rows and columns: without anti-aliasing an axis-aligned corner is found only to
# the pixel (0.3 px RMS), a slanted one to 0.1 px.
VIEWS = (
    (0.0, 0.0, 0.6, 30, 0, 10),
    (0.0, 0.0, 0.6, 0, 30, -10),
    (-0.45, -0.3, 0.6, -25, 20, 12),
    (0.45, -0.3, 0.6, 25, -20, -12),
    (-0.4, 0.3, 0.7, 25, 20, -10),
    (0.4, 0.3, 0.7, -25, -20, 10),
    (-0.5, 0.35, 0.8, -35, 0, 12),
    (0.5, 0.35, 0.8, 35, 0, -12),
    (0.0, -0.35, 0.6, 0, -35, 10),
    (0.0, 0.35, 0.9, 0, 35, -10),
)
# The board in the marker plane: (x from the view center (m), turn about its normal (deg)).
PLANE_PLACEMENTS = ((-0.6, 10), (0.0, -10), (0.6, 10))
GROUND_CLEARANCE = 0.005  # m between the ground and the board standing in the marker plane


# What a calibration file may hold, checked before anything is allocated from it: the file
# at most MAX_FILE_BYTES (one is about 1 kB), an image at most MAX_IMAGE_SIDE px a side and
# MAX_IMAGE_PIXELS in all (4K UHD: the tracker's per-pixel maps then take about 100 MB).
MAX_FILE_BYTES = 1 << 20
MAX_IMAGE_SIDE = 8192
MAX_IMAGE_PIXELS = 3840 * 2160
# The marker plane lies at least this far from the camera center, m.
MIN_PLANE_DISTANCE = 1e-3


@dataclass(frozen=True)
class Calibration:
    """Pinhole camera with OpenCV distortion, world -> camera pose, and the tracking plane.

    ``K`` (3, 3) px, ``dist`` (5,) OpenCV coefficients, ``rvec``/``tvec`` (3,) map world
    points X to camera points R X + t (m), ``plane_y`` the world y of the marker plane (m),
    ``image_size`` (width, height) px, ``rms_px`` the reprojection error of the
    intrinsic fit, ``setup`` a key of the scene it was made for (for caching).
    """

    K: np.ndarray
    dist: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    plane_y: float
    image_size: tuple[int, int]
    rms_px: float
    setup: str = ""

    @property
    def focal_px(self) -> float:
        return float(0.5 * (self.K[0, 0] + self.K[1, 1]))

    def rotation(self) -> np.ndarray:
        return cv2.Rodrigues(self.rvec)[0]

    def camera_position(self) -> np.ndarray:
        """Camera center in the world, m."""
        return -self.rotation().T @ self.tvec

    def to_plane(self, pixels: np.ndarray) -> np.ndarray:
        """(..., 2) pixel (u, v) -> (..., 2) world (x, z) on the marker plane, m; NaN stays NaN."""
        pixels = np.asarray(pixels, dtype=float)
        flat = pixels.reshape(-1, 1, 2)
        normalised = cv2.undistortPoints(
            flat, self.K, self.dist, criteria=imaging.UNDISTORT_CRITERIA
        )
        return self.normalised_to_plane(normalised.reshape(pixels.shape))

    def normalised_to_plane(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) undistorted normalised image points (x/z, y/z in the camera frame) ->
        (..., 2) world (x, z) on the marker plane, m; NaN stays NaN."""
        xy = np.asarray(xy, dtype=float)
        flat = xy.reshape(-1, 2)
        rays = self.rotation().T @ np.column_stack([flat, np.ones(len(flat))]).T
        center = self.camera_position()
        scale = (self.plane_y - center[1]) / rays[1]
        points = center[:, None] + scale * rays
        return points[[0, 2]].T.reshape(xy.shape)

    def to_image(self, xz: np.ndarray) -> np.ndarray:
        """(..., 2) world (x, z) on the marker plane -> (..., 2) pixels (u, v)."""
        xz = np.asarray(xz, dtype=float)
        flat = xz.reshape(-1, 2)
        world = np.column_stack([flat[:, 0], np.full(len(flat), self.plane_y), flat[:, 1]])
        pixels = cv2.projectPoints(world, self.rvec, self.tvec, self.K, self.dist)[0]
        return pixels.reshape(xz.shape)

    def cropped(self, window: tuple[int, int, int, int]) -> Calibration:
        """The calibration of a window (x0, y0, width, height) px of this camera's image, as
        a camera's region of interest reads it out: the principal point moves by the
        window's origin and the image size is the window's; the lens and pose stay."""
        x0, y0, w, h = window
        iw, ih = self.image_size
        if not (0 <= x0 and 0 <= y0 and w > 0 and h > 0 and x0 + w <= iw and y0 + h <= ih):
            raise ValueError(f"window {window} is not inside the {iw}x{ih} px image")
        K = self.K.copy()
        K[:2, 2] -= (x0, y0)
        setup = _window_setup(self.setup, window)
        return dataclasses.replace(self, K=K, image_size=(w, h), setup=setup)

    def pixels_per_metre(self) -> float:
        """Image scale on the marker plane, px/m."""
        return self.focal_px / abs(self.plane_y - self.camera_position()[1])

    def save(self, path: str | Path) -> None:
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        text = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in fields.items()}
        Path(path).write_text(json.dumps(text, indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a file written by :meth:`save`. Raises ``ValueError`` naming the first
        field that is missing or malformed (shapes, finite values, a pinhole ``K`` with
        positive focal lengths, an image size within the caps above, a marker plane away
        from the camera), ``OSError`` if unreadable."""
        data = files.read_regular(path, MAX_FILE_BYTES)  # NotRegular is an OSError
        if len(data) > MAX_FILE_BYTES:
            raise ValueError(f"larger than {MAX_FILE_BYTES >> 10} kB; a calibration is about 1 kB")
        try:
            raw = json.loads(data.decode())
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
            raise ValueError(f"not JSON: {str(err)[:100]}") from None
        if not isinstance(raw, dict):
            raise ValueError("expected a JSON object")

        def array(key: str, sizes: tuple[int, ...]) -> np.ndarray:
            try:
                value = np.array(raw[key], dtype=float)
            except KeyError:
                raise ValueError(f"{key}: missing") from None
            except (TypeError, ValueError, OverflowError):  # an int beyond float range
                raise ValueError(f"{key}: expected numbers") from None
            if value.size not in sizes or (key == "K" and value.shape != (3, 3)):
                raise ValueError(f"{key}: expected {' or '.join(map(str, sizes))} numbers")
            if not np.isfinite(value).all():
                raise ValueError(f"{key}: expected finite numbers")
            return value.reshape(-1) if key != "K" else value

        K = array("K", (9,))
        if not (K[0, 0] > 0 and K[1, 1] > 0 and K[0, 1] == 0 and np.array_equal(K[2], [0, 0, 1])):
            raise ValueError("K: expected a pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
        fields = {"K": K, "dist": array("dist", (4, 5, 8, 12, 14))}
        fields |= {k: array(k, (3,)) for k in ("rvec", "tvec")}
        plane_y, rms = array("plane_y", (1,))[0], array("rms_px", (1,))[0]
        size = raw.get("image_size")
        if not (
            isinstance(size, list)
            and len(size) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)
        ):
            raise ValueError("image_size: expected [width, height] in pixels")
        if max(size) > MAX_IMAGE_SIDE or size[0] * size[1] > MAX_IMAGE_PIXELS:
            raise ValueError(
                f"image_size: {size[0]}x{size[1]} px; at most {MAX_IMAGE_SIDE} px a side "
                f"and {MAX_IMAGE_PIXELS} px in all"
            )
        setup = raw.get("setup", "")
        if not isinstance(setup, str):
            raise ValueError("setup: expected a string")
        calibration = cls(
            **fields,
            plane_y=float(plane_y),
            image_size=tuple(size),
            rms_px=float(rms),
            setup=setup,
        )
        if not abs(plane_y - calibration.camera_position()[1]) >= MIN_PLANE_DISTANCE:
            raise ValueError(
                f"plane_y: the marker plane passes within {MIN_PLANE_DISTANCE * 1000:g} mm "
                "of the camera center"
            )
        return calibration


def _add_board(scene: mjcf.RootElement) -> None:
    """A mocap checkerboard whose frame is OpenCV's board frame: origin at the first inner
    corner, x along the columns, y along the rows, the squares' faces at z = 0 and the
    plate behind them (+z)."""
    cols, rows = CORNERS
    board = scene.worldbody.add("body", name="calibration_board", mocap=True)
    visual = {"contype": 0, "conaffinity": 0, "group": 1}
    half = [(cols + 1) * SQUARE / 2 + MARGIN, (rows + 1) * SQUARE / 2 + MARGIN, BOARD_GAP]
    center = [(cols - 1) * SQUARE / 2, (rows - 1) * SQUARE / 2, 2 * BOARD_GAP]
    board.add("geom", type="box", size=half, pos=center, rgba=[0.95, 0.95, 0.95, 1], **visual)
    for i in range(-1, cols):
        for j in range(-1, rows):
            if (i + j) % 2 == 0:
                pos = [(i + 0.5) * SQUARE, (j + 0.5) * SQUARE, BOARD_GAP / 2]
                size = [SQUARE / 2, SQUARE / 2, BOARD_GAP / 2]
                board.add(
                    "geom", type="box", size=size, pos=pos, rgba=[0.03, 0.03, 0.03, 1], **visual
                )


def board_points() -> np.ndarray:
    """(rows * cols, 3) inner corners in the board frame, row-major, m."""
    cols, rows = CORNERS
    r, c = np.mgrid[0:rows, 0:cols]
    return np.column_stack([c.ravel(), r.ravel(), np.zeros(r.size)]) * SQUARE


def find_corners(image: np.ndarray) -> np.ndarray | None:
    """Sub-pixel inner corners (rows * cols, 2) of the board in an RGB image, or None.

    Ordered row-major with columns running to the image right and rows down, whatever
    order the detector returned, so that :func:`board_points` matches them.
    """
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, CORNERS, flags=flags)
    if not found:
        return None
    cols, rows = CORNERS
    grid = corners.reshape(rows, cols, 2)
    # The refinement window spans about a third of a square, whatever the image scale.
    spacing = float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=-1)))
    win = int(np.clip(spacing / 3, 2, 11))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    refined = cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), criteria)
    grid = refined.reshape(rows, cols, 2)
    if grid[0, 0, 0] > grid[0, -1, 0]:
        grid = grid[:, ::-1]
    if grid[0, 0, 1] > grid[-1, 0, 1]:
        grid = grid[::-1]
    return grid.reshape(-1, 2).astype(np.float64)


def _facing_camera(roll: float) -> np.ndarray:
    """Board axes (columns) in the world for a board facing the side camera: columns to
    the image right (world -x), rows down (-z), plate behind (-y), then turned by ``roll``
    degrees about its normal."""
    upright = np.array([[-1.0, 0, 0], [0, 0, -1], [0, -1, 0]]).T
    return upright @ _rot("z", roll)


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _board_center() -> np.ndarray:
    cols, rows = CORNERS
    return np.array([(cols - 1) * SQUARE / 2, (rows - 1) * SQUARE / 2, 0.0])


def _plate_corners() -> np.ndarray:
    """(4, 3) corners of the white plate in the board frame, m."""
    cols, rows = CORNERS
    xs = (-SQUARE - MARGIN, cols * SQUARE + MARGIN)
    ys = (-SQUARE - MARGIN, rows * SQUARE + MARGIN)
    return np.array([[x, y, 0.0] for x in xs for y in ys])


def _setup_key(scene: mjcf.RootElement, scenario: Scenario) -> str:
    cam = scene.find("camera", names.SIDE_CAMERA)
    spec = {
        "camera": dataclasses.asdict(scenario.camera),
        "pos": [float(v) for v in cam.pos],
        "fovy": float(cam.fovy),
        "board": [CORNERS, SQUARE, VIEWS, PLANE_PLACEMENTS],
    }
    return hashlib.sha1(json.dumps(spec).encode()).hexdigest()[:16]


def _window_setup(setup: str, window: tuple[int, int, int, int]) -> str:
    """The setup key of a window of the image that ``setup`` names."""
    return f"{setup} window {' '.join(str(int(v)) for v in window)}"


def calibrate(scenario: Scenario) -> Calibration:
    """Render the target in the scenario's scene, through the scenario's camera model
    (lens, sensor and light as the run's frames; a still board needs no blur and a
    calibration takes uncompressed stills), and calibrate the side camera."""
    scene = arena.build(scenario)
    _add_board(scene)
    model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.get_assets())
    with imaging.CameraModel(model, scenario.camera, scenario.seed, duration=0.0) as cam:
        data = cam.renderer.data
        qpos = model.qpos0.copy()
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, names.ROOT_ATTACHED)
        # The rover parked under the ground, out of sight; its marker plane measured first.
        mujoco.mj_kinematics(cam.renderer.model, data)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, names.scoped(names.MARKERS[1]))
        plane_y = float(data.site_xpos[site][1])
        qpos[model.jnt_qposadr[root] + 2] -= 10.0
        shots = 0

        def shoot(rotation: np.ndarray, origin: np.ndarray) -> np.ndarray | None:
            nonlocal shots
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.ravel())
            data.mocap_pos[0], data.mocap_quat[0] = origin, quat
            shots += 1
            return find_corners(cam.still(qpos, key=shots))

        # Where to hold the board: in front of the scene's camera (not a measurement).
        camera_id = cam.renderer.camera
        cam_pos = model.cam_pos[camera_id]
        width, height = cam.size
        tan_y = math.tan(math.radians(model.cam_fovy[camera_id]) / 2)
        tan_x = tan_y * width / height
        depth = cam_pos[1] - plane_y
        obj_views, img_views = [], []
        for right, up, frac, yaw, pitch, roll in VIEWS:
            d = frac * depth
            center = cam_pos + np.array([-right * d * tan_x, -d, up * d * tan_y])
            rotation = _rot("z", yaw) @ _rot("x", pitch) @ _facing_camera(roll)
            corners = shoot(rotation, center - rotation @ _board_center())
            if corners is not None:
                obj_views.append(board_points().astype(np.float32))
                img_views.append(corners.astype(np.float32))

        # The board standing in the marker plane at measured places, just above the ground.
        ground = arena.build_track(scenario).grounds[0]  # the left side, which it sees
        top = ground[:, 1].max()
        world_pts, plane_pts = [], []
        for dx, roll in PLANE_PLACEMENTS:
            rotation = _facing_camera(roll)
            lowest = (rotation @ _plate_corners().T)[2].min()
            center_x = cam_pos[0] + dx
            origin = np.array([center_x, plane_y, top + GROUND_CLEARANCE - lowest])
            origin[0] -= (rotation @ _board_center())[0]
            corners = shoot(rotation, origin)
            if corners is None:
                continue
            world_pts.append(origin + board_points() @ rotation.T)
            plane_pts.append(corners)
            obj_views.append(board_points().astype(np.float32))
            img_views.append(corners.astype(np.float32))

    if len(obj_views) < 6 or not plane_pts:
        raise RuntimeError(
            f"calibration found the board in {len(obj_views)} views and {len(plane_pts)} "
            "plane placements; the camera resolution may be too low"
        )
    size = (width, height)
    rms, K, dist, _, _ = cv2.calibrateCamera(
        obj_views, img_views, size, None, None, flags=cv2.CALIB_FIX_K3
    )
    ok, rvec, tvec = cv2.solvePnP(
        np.concatenate(world_pts), np.concatenate(plane_pts), K, dist, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise RuntimeError("calibration: solvePnP failed on the marker-plane board")
    return Calibration(
        K=K,
        dist=dist.ravel(),
        rvec=rvec.ravel(),
        tvec=tvec.ravel(),
        plane_y=plane_y,
        image_size=size,
        rms_px=float(rms),
        setup=_setup_key(scene, scenario),
    )


def calibrate_cached(
    scenario: Scenario, directory: str | Path, window: tuple[int, int, int, int]
) -> Calibration:
    """``directory/calibration.json`` if made for this scene's camera and ``window`` of its
    image (see :meth:`Calibration.cropped`), else a new one, saved. The board is always
    calibrated on the whole sensor: views all over it pin the lens down."""
    path = Path(directory) / "calibration.json"
    full_setup = _setup_key(arena.build(scenario), scenario)
    if path.is_file():
        cached = Calibration.load(path)
        if cached.setup == _window_setup(full_setup, window):
            return cached
    calibration = calibrate(scenario).cropped(window)
    path.parent.mkdir(parents=True, exist_ok=True)
    calibration.save(path)
    return calibration
