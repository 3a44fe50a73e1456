"""Marker tracking against the simulator's wheel centers, on short low-resolution clips,
and the tracker's flags and its measurement under blur, noise and lens distortion."""

import cv2
import numpy as np
import pytest

from rover_sim.analysis import optical_truth
from rover_sim.optics.imaging import CameraModel
from rover_sim.optics.tracking import MARKER_RGB, Status, Tracker, missing_count
from rover_sim.optics.video import calibration_of, frame_window, record, scene_model
from rover_sim.scene import scenario_file
from rover_sim.sim import runner

SMALL = {
    "terrain": {"type": "step", "x": 0.4, "height": 0.08},
    "duration": 2.0,
    "rover": {"speed": 0.1},
    "camera": {"width": 320, "height": 180},
}


@pytest.fixture(scope="module")
def run():
    sc = scenario_file.from_dict(SMALL)
    return sc, runner.run(sc).log, calibration_of(sc)


@pytest.fixture(scope="module")
def still(run):
    """The first frame of the run, rendered by the ideal camera in the video's window."""
    sc, log, _ = run
    with CameraModel(scene_model(sc), sc.camera, sc.seed, sc.duration, frame_window(sc)) as cam:
        return cam.still(log["qpos"][0])


def test_tracking_accuracy_low_resolution(run):
    sc, log, calib = run
    track = record(sc, log, calib)
    np.testing.assert_allclose(track.t, log["t"][track.samples])
    figures = optical_truth.figures(track, log)
    # 1.47 px/cm at 180 px height: 2 mm is 0.3 px.
    assert figures["tracking_missing"] == 0 and (track.status == Status.OK).all()
    assert figures["tracking_rmse_m"] < 0.002 and figures["tracking_max_m"] < 0.004


def test_tracking_through_the_calibrated_lens():
    """Distorted frames tracked with the calibration made through the same lens: as
    accurate as the ideal camera, although the lens moves the edge of the frame by
    tens of pixels."""
    sc = scenario_file.from_dict(SMALL | {"camera": SMALL["camera"] | {"distortion": True}})
    log = runner.run(sc).log
    calib = calibration_of(sc)
    assert calib.dist[0] == pytest.approx(sc.camera.k1, abs=0.01)
    track = record(sc, log, calib)
    rmse, worst = optical_truth.tracking_error(
        track.centers, log["wheel_center_true"][track.samples, :3]
    )
    assert (track.status == Status.OK).all()
    assert rmse < 0.002 and worst < 0.004


def test_hidden_marker_is_nan_and_flagged(run, still):
    sc, log, calib = run
    tracker = Tracker(calib)
    frame = still.copy()
    clear, _, _ = tracker.track(frame)
    u, v = clear[1]
    cv2.circle(
        frame, (int(round(u)), int(round(v))), int(2 * tracker.marker_radius_px), (40, 40, 40), -1
    )
    pixels, xz, status = tracker.track(frame)
    assert np.isnan(pixels[1]).all() and np.isnan(xz[1]).all()
    assert status[1] == Status.NOT_FOUND and missing_count(xz[None]) == 1
    np.testing.assert_allclose(pixels[[0, 2]], clear[[0, 2]], atol=1e-9)
    true = log["wheel_center_true"][0, [0, 2]]
    assert np.abs(xz[[0, 2]] - true).max() < 0.004


@pytest.mark.parametrize(
    "cover, flag",
    [("half", Status.OCCLUDED), ("edge", Status.AT_BORDER), ("dim", Status.LOW_CONTRAST)],
)
def test_unreliable_marker_is_flagged_not_guessed(run, still, cover, flag):
    """A disc with a flattened side (a stone's edge in front of it) or cut by the image
    border would give an off-center centroid, and one as dark as its ring cannot be told
    from it: each is flagged and has no center."""
    sc, log, calib = run
    tracker = Tracker(calib)
    frame = still.copy()
    clear, _, _ = tracker.track(frame)
    u, v = np.round(clear[1]).astype(int)
    r = int(round(tracker.marker_radius_px))
    if cover == "half":  # the lower 40 % of the disc behind an obstacle's edge
        frame[v + int(0.2 * r) :, u - 2 * r : u + 2 * r] = (90, 80, 70)
    elif cover == "edge":  # the scene moved so that the image ends through the disc
        shift = frame.shape[1] - (u + r // 2)
        frame = np.roll(frame, shift, axis=1)
    else:  # the disc's hue kept, its brightness that of a dim ring: 2 levels above it
        disc = (
            np.hypot(
                *np.mgrid[: frame.shape[0], : frame.shape[1]] - np.array([v, u])[:, None, None]
            )
            <= r
        )
        frame[disc] = (12, 0, 12)
    pixels, xz, status = Tracker(calib).track(frame)
    assert status[1] == flag
    assert np.isnan(pixels[1]).all() and np.isnan(xz[1]).all()
    if cover != "edge":  # the roll took the front wheel out of view
        assert status[0] == Status.OK


def _disc_image(center, radius, size=80, supersample=8):
    """A magenta disc on its black ring on grey, anti-aliased by supersampling, uint8 RGB."""
    n = size * supersample
    v, u = (np.mgrid[:n, :n] + 0.5) / supersample - 0.5
    d = np.hypot(u - center[0], v - center[1])
    image = np.full((n, n, 3), 110.0)
    image[d <= radius * 5 / 3] = 5
    image[d <= radius] = MARKER_RGB[0]
    return image.reshape(size, supersample, size, supersample, 3).mean(axis=(1, 3))


class _PixelCalibration:
    """A stand-in calibration for synthetic images: pixels are the marker plane."""

    K = np.array([[100.0, 0, 39.5], [0, 100.0, 39.5], [0, 0, 1]])
    dist = np.zeros(5)
    image_size = (80, 80)

    def pixels_per_metre(self):
        return 12.0 / 0.03  # a 12 px disc radius

    def normalised_to_plane(self, xy):
        return xy


@pytest.mark.parametrize("effect", ["blur", "noise"])
def test_measurement_holds_under_blur_and_noise(effect):
    """The coverage centroid of a disc smeared over 4 px is the middle of its path, and
    pixel noise of 6 levels moves it by well under a tenth of a pixel."""
    tracker = Tracker(_PixelCalibration())
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(20):
        center = np.array([40.0, 40.0]) + rng.uniform(-2, 2, 2)
        if effect == "blur":
            shifts = np.linspace(-2, 2, 9)
            image = np.mean([_disc_image(center + [s, 0.6 * s], 12) for s in shifts], axis=0)
        else:
            image = _disc_image(center, 12) + rng.normal(0, 6, (80, 80, 1))
        frame = np.clip(np.round(image), 0, 255).astype(np.uint8)
        centers, status = tracker.detect(frame)
        assert status[0] == Status.OK
        errors.append(centers[0] - center)
    assert np.abs(np.mean(errors, axis=0)).max() < 0.02
    assert np.abs(errors).max() < 0.08


def test_tracking_error_ignores_missing():
    tracked = np.array([[[0.0, 0.0], [np.nan, np.nan], [1.0, 0.0]]])
    true = np.array([[[0.003, 0.004], [5.0, 5.0], [1.0, 0.0]]])
    rmse, worst = optical_truth.tracking_error(tracked, true)
    assert rmse == pytest.approx(np.sqrt(0.005**2 / 2)) and worst == pytest.approx(0.005)
    assert optical_truth.tracking_error(tracked[:, 1:2], true[:, 1:2]) == (None, None)
