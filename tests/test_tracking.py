"""Marker tracking against the simulator's wheel centres, on short low-resolution clips."""

import cv2
import numpy as np
import pytest

from rover_sim import camera, runner, scenario
from rover_sim.calibration import calibrate
from rover_sim.tracking import Tracker, missing_count, tracking_error
from rover_sim.video import frame_samples, render_video, scene_model

SMALL = {
    "terrain": {"type": "step", "x": 0.4, "height": 0.08},
    "duration": 2.0,
    "rover": {"speed": 0.1},
    "camera": {"width": 320, "height": 180},
}


@pytest.fixture(scope="module")
def run():
    sc = scenario.from_dict(SMALL)
    return sc, runner.run(sc).log, calibrate(sc)


def test_tracking_accuracy_low_resolution(run):
    sc, log, calib = run
    times, paths = render_video(sc, log, None, calib)
    samples = frame_samples(log["t"], sc.camera.fps)
    np.testing.assert_allclose(times, log["t"][samples])
    rmse, worst = tracking_error(paths, log["wheel_center_true"][samples, :3])
    # 1.47 px/cm at 180 px height: 2 mm is 0.3 px.
    assert missing_count(paths) == 0
    assert rmse < 0.002 and worst < 0.004


def test_hidden_marker_is_nan_and_counted(run):
    sc, log, calib = run
    tracker = Tracker(calib)
    with camera.Renderer(scene_model(sc)) as renderer:
        frame = renderer.render(log["qpos"][0])
    clear = tracker.detect(frame)
    u, v = clear[1]
    cv2.circle(
        frame, (int(round(u)), int(round(v))), int(2 * tracker.marker_radius_px), (40, 40, 40), -1
    )
    pixels, xz = tracker.track(frame)
    assert np.isnan(pixels[1]).all() and np.isnan(xz[1]).all()
    assert missing_count(xz[None]) == 1
    np.testing.assert_allclose(pixels[[0, 2]], clear[[0, 2]], atol=1e-9)
    true = log["wheel_center_true"][0, [0, 2]]
    assert np.abs(xz[[0, 2]] - true).max() < 0.004


@pytest.mark.parametrize("cover", ["half", "edge"])
def test_partly_hidden_or_cut_marker_is_missing_not_biased(run, cover):
    """A disc with a flattened side (a stone's edge in front of it) or cut by the image
    border would give an off-centre centroid: it must count as missing."""
    sc, log, calib = run
    tracker = Tracker(calib)
    with camera.Renderer(scene_model(sc)) as renderer:
        frame = renderer.render(log["qpos"][0])
    clear = tracker.detect(frame)
    u, v = np.round(clear[1]).astype(int)
    r = int(round(tracker.marker_radius_px))
    if cover == "half":  # the lower 40 % of the disc behind an obstacle's edge
        frame[v + int(0.2 * r) :, u - 2 * r : u + 2 * r] = (90, 80, 70)
        pixels = tracker.detect(frame)
    else:  # the image ends through the disc
        pixels = tracker.detect(np.ascontiguousarray(frame[:, : u + r // 2]))
    assert np.isnan(pixels[1]).all()
    assert np.isfinite(pixels[0]).all()


def test_tracking_error_ignores_missing():
    tracked = np.array([[[0.0, 0.0], [np.nan, np.nan], [1.0, 0.0]]])
    true = np.array([[[0.003, 0.004], [5.0, 5.0], [1.0, 0.0]]])
    rmse, worst = tracking_error(tracked, true)
    assert rmse == pytest.approx(np.sqrt(0.005**2 / 2)) and worst == pytest.approx(0.005)
    assert tracking_error(tracked[:, 1:2], true[:, 1:2]) == (None, None)
