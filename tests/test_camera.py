"""The side camera's place in the scene and its calibration, checked against MuJoCo's own
camera and, through the webcam model, against the lens it was rendered with."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from rover_sim.optics import overlay
from rover_sim.optics.calibration import Calibration, calibrate
from rover_sim.optics.tracking import MARKER_RGB
from rover_sim.optics.video import frame_window, scene_model, title
from rover_sim.scene import arena, camera, names, scenario_file
from smac.measurement import WHEELS

STEP = {"terrain": {"type": "step", "x": 0.5, "height": 0.08}, "duration": 35.0}


@pytest.fixture(scope="module")
def step():
    return scenario_file.from_dict(STEP)


@pytest.fixture(scope="module")
def model(step):
    return scene_model(step)


def test_camera_placement(step, model):
    cam = model.camera(names.SIDE_CAMERA)
    wheel = model.body(names.scoped("wheel_middle_left")).id
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    assert cam.pos[1] == pytest.approx(data.xpos[wheel][1] + step.camera.distance)
    # Optical axis (camera -z) along world -y, image up along world z.
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, cam.quat)
    np.testing.assert_allclose(rot.reshape(3, 3) @ [0, 0, -1], [0, -1, 0], atol=1e-9)
    np.testing.assert_allclose(rot.reshape(3, 3) @ [0, 1, 0], [0, 0, 1], atol=1e-9)
    focal = 360 / math.tan(math.radians(cam.fovy[0]) / 2)
    assert focal / step.camera.distance / 100 == pytest.approx(5.75)
    lo, hi = camera.framed_region(step)
    assert cam.pos[0] == pytest.approx((lo + hi) / 2)
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (1280, 720)
    assert model.vis.quality.shadowsize == 0 and model.vis.quality.offsamples == 0


def test_markers_visual_only_and_known_to_tracker(model):
    for wheel, rgb in zip(WHEELS[:3], MARKER_RGB, strict=True):
        body = model.body(names.scoped(f"wheel_{wheel}")).id
        discs = [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and model.geom_matid[g] >= 0
        ]
        assert len(discs) == 2  # ring and coloured disc
        for g in discs:
            assert model.geom_contype[g] == model.geom_conaffinity[g] == 0
        colours = {tuple(np.round(model.geom_rgba[g][:3] * 255).astype(int)) for g in discs}
        assert tuple(rgb) in colours


@pytest.fixture(scope="module")
def calibration(step):
    return calibrate(step)


def test_calibration_matches_mujoco_camera(model, calibration):
    cam = model.camera(names.SIDE_CAMERA)
    f_true = (720 / 2) / math.tan(math.radians(cam.fovy[0]) / 2)
    assert calibration.focal_px == pytest.approx(f_true, rel=0.01)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.linalg.norm(calibration.camera_position() - data.cam_xpos[cam.id]) < 0.005
    marker = model.site(names.scoped(names.MARKERS[1])).id
    assert calibration.plane_y == pytest.approx(data.site_xpos[marker][1], abs=1e-9)
    assert np.abs(calibration.dist).max() < 0.01  # an ideal lens: nothing to find


def test_calibration_recovers_the_webcam_lens(step):
    """Board views rendered through the webcam model (lens, Bayer sensor, noise, drift,
    lamp): the distortion found is the one set, the camera where MuJoCo has it."""
    webcam = scenario_file.replace(step, ["camera.realistic=true"])
    found = calibrate(webcam)
    k1, k2, p1, p2 = found.dist[:4]
    cam = webcam.camera
    assert k1 == pytest.approx(cam.k1, abs=0.005) and k2 == pytest.approx(cam.k2, abs=0.01)
    assert p1 == pytest.approx(cam.p1, abs=0.001) and p2 == pytest.approx(cam.p2, abs=0.001)
    assert found.rms_px < 0.3
    model = scene_model(webcam)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera_id = model.camera(names.SIDE_CAMERA).id
    assert np.linalg.norm(found.camera_position() - data.cam_xpos[camera_id]) < 0.005


def test_calibration_maps_plane_and_round_trips(calibration, tmp_path):
    xz = np.array([[0.2, 0.065], [1.0, 0.2], [-0.3, 0.1]])
    np.testing.assert_allclose(calibration.to_plane(calibration.to_image(xz)), xz, atol=1e-6)
    assert np.isnan(calibration.to_plane(np.array([[np.nan, np.nan]]))).all()
    path = tmp_path / "calibration.json"
    calibration.save(path)
    loaded = Calibration.load(path)
    np.testing.assert_allclose(loaded.K, calibration.K)
    np.testing.assert_allclose(
        loaded.to_plane([[640.0, 400.0]]), calibration.to_plane([[640.0, 400.0]])
    )
    assert loaded.image_size == (1280, 720) and loaded.setup == calibration.setup


def test_a_window_of_the_image_keeps_the_camera(calibration, tmp_path):
    """The window's calibration maps the marker plane to the same pixels less the window's
    origin, and back to the same points; a window outside the image is refused."""
    window = (136, 126, 1008, 344)
    part = calibration.cropped(window)
    xz = np.array([[0.2, 0.065], [1.0, 0.2], [-0.3, 0.1]])
    np.testing.assert_allclose(part.to_image(xz), calibration.to_image(xz) - [136, 126])
    np.testing.assert_allclose(part.to_plane(part.to_image(xz)), xz, atol=1e-6)
    assert part.image_size == (1008, 344) and part.setup != calibration.setup
    np.testing.assert_array_equal(part.dist, calibration.dist)
    with pytest.raises(ValueError, match="not inside"):
        calibration.cropped((300, 0, 1000, 720))


def test_the_video_window_holds_the_rover_and_the_overlay(step, calibration):
    """The window holds the band the rover sweeps, where the calibration measured the
    camera to see it (on the wheel plane, the camera's distance behind the marker plane),
    and the label and legend above it, with an even origin and size."""
    x0, y0, w, h = frame_window(step)
    assert all(v % 2 == 0 for v in (x0, y0, w, h)) and w * h < 0.45 * 1280 * 720
    wheel_plane = calibration.camera_position()[1] - step.camera.distance
    calib = dataclasses.replace(calibration, plane_y=wheel_plane)
    (x_lo, x_hi), (z_lo, z_hi) = camera.swept_band(step, arena.build_track(step).grounds[0])
    corners = calib.to_image(np.array([[x_hi, z_hi], [x_lo, z_lo]]))
    header_w, header_h = overlay.header_size(title(step), step.duration, 720)
    assert corners[0, 0] >= x0 and corners[1, 0] <= x0 + w - 1
    assert corners[0, 1] - header_h >= y0 and corners[1, 1] <= y0 + h - 1
    assert w >= header_w
