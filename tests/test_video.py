"""The run's MP4 and the in-run pipeline: frame count and size, CSV, and tracking the video
reproduces the in-run tracking."""

import csv

import cv2
import numpy as np
import pytest

from rover_sim import runner, scenario
from rover_sim.calibration import Calibration
from rover_sim.video import frame_samples, render_and_track, track_video

CLIP = {
    "terrain": {"type": "step", "x": 0.4, "height": 0.08},
    "duration": 2.0,
    "rover": {"speed": 0.1},
    "camera": {"width": 640, "height": 360},
}


def test_frame_samples_every_second_log_sample():
    t = np.arange(100) / 50.0
    np.testing.assert_array_equal(frame_samples(t, 25.0), np.arange(0, 100, 2))


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    sc = scenario.from_dict(CLIP)
    log = runner.run(sc).log
    # A profile known on part of the track, as the estimator logs it (left row 0).
    x = np.linspace(-0.5, 1.0, 50)
    log["profile_x"] = np.vstack([x, x])
    log["profile_z"] = np.vstack([np.where(x < 0.3, 0.065, np.nan), np.full_like(x, 0.065)])
    out = tmp_path_factory.mktemp("run")
    return out, render_and_track(sc, log, out, video=True)


def test_mp4_reads_back(result):
    out, res = result
    frames = len(res["log"]["t_tracked"])
    capture = cv2.VideoCapture(str(out / "video.mp4"))
    assert capture.isOpened()
    assert int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)) == 640
    assert int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)) == 360
    count = 0
    while capture.read()[0]:
        count += 1
    assert count == frames == 50


def test_outputs_and_summary(result):
    out, res = result
    paths = res["log"]["wheel_center_tracked"]
    assert paths.shape == (50, 3, 2)
    summary = res["summary"]
    assert summary["tracking_missing"] == 0
    assert summary["tracking_rmse_m"] < 0.001 and summary["tracking_max_m"] < 0.002
    with open(out / "tracked.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 150 and rows[1]["wheel"] == "middle_left"
    assert float(rows[1]["x"]) == pytest.approx(paths[0, 1, 0], abs=1e-6)
    assert (out / "calibration.json").is_file()


def test_track_video_reproduces_run(result):
    out, res = result
    times, paths, missing = track_video(
        out / "video.mp4", Calibration.load(out / "calibration.json")
    )
    np.testing.assert_allclose(times, res["log"]["t_tracked"], atol=1e-3)
    assert missing == 0
    # H.264 at CRF 18 moves a centroid by well under 0.1 px (0.35 mm at 2.9 px/cm).
    assert np.abs(paths - res["log"]["wheel_center_tracked"]).max() < 0.0005
