"""The run's MP4 and the in-run pipeline: frame count and size, CSV, tracking the video
reproduces the in-run tracking, the overlay shows only what was known at each frame, and
the compatibility merge."""

import csv

import cv2
import mujoco
import numpy as np
import pytest

from rover_sim.analysis import optical_truth
from rover_sim.optics import video
from rover_sim.optics.calibration import Calibration
from rover_sim.optics.overlay import EstimatorView, Overlay
from rover_sim.optics.tracking import Status, Tracker
from rover_sim.optics.video import LoggedPoses, film, frame_samples, scene_model, track_video
from rover_sim.scene import arena, camera, scenario_file
from rover_sim.sim import metrics, runner
from rover_sim.studies import outputs

CLIP = {
    "terrain": {"type": "step", "x": 0.4, "height": 0.08},
    "duration": 2.0,
    "rover": {"speed": 0.1},
    "camera": {"width": 640, "height": 360},
}


def test_frame_samples_every_second_log_sample():
    t = np.arange(100) / 50.0
    np.testing.assert_array_equal(frame_samples(t, 25.0), np.arange(0, 100, 2))


def _with_profile_snapshots(log: dict) -> dict:
    """A profile known on part of the track, as the estimator logs it (left row 0), with
    snapshots that reveal it over time: snapshot j knows x < 0.1 j - 0.5."""
    x = np.linspace(-0.5, 1.0, 50)
    belief_t = np.arange(0.0, 2.0, 0.5)
    snap = np.array([[np.where(x < 0.1 * j - 0.5, 0.065, np.nan)] * 2 for j in range(4)])
    return log | {
        "profile_x": np.vstack([x, x]),
        "profile_z": snap[-1],
        "profile_measured": np.isfinite(snap[-1]),
        "profile_snapshot_z": snap,
        "belief_t": belief_t,
        "wheel_center_est": log["wheel_center_true"] + [0.01, 0.0],
    }


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    sc = scenario_file.from_dict(CLIP)
    log = _with_profile_snapshots(runner.run(sc).log)
    out = tmp_path_factory.mktemp("run")
    return out, log, film(sc, log, out, video=True)


def test_mp4_reads_back(result):
    """The video is the sensor's window around the scene, and calibration.json is the
    calibration of that window."""
    out, _, track = result
    capture = cv2.VideoCapture(str(out / "video.mp4"))
    assert capture.isOpened()
    x0, y0, w, h = video.frame_window(scenario_file.from_dict(CLIP))
    assert (
        int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
        int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
    ) == (w, h)
    assert w * h < 0.5 * 640 * 360 and x0 % 2 == y0 % 2 == w % 2 == h % 2 == 0
    assert Calibration.load(out / "calibration.json").image_size == (w, h)
    count = 0
    while capture.read()[0]:
        count += 1
    assert count == len(track.t) == 50


def test_outputs_and_figures(result):
    out, log, track = result
    assert track.centers.shape == (50, 3, 2) and track.status.shape == (50, 3)
    figures = optical_truth.figures(track, log)
    assert figures["tracking_missing"] == 0 and figures["tracking_missing_rate"] == 0.0
    assert figures["tracking_rmse_m"] < 0.001 and figures["tracking_max_m"] < 0.002
    with open(out / "tracked.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 150 and rows[1]["wheel"] == "middle_left" and rows[1]["status"] == "ok"
    assert float(rows[1]["x"]) == pytest.approx(track.centers[0, 1, 0], abs=1e-6)
    assert (out / "calibration.json").is_file()


def test_track_video_reproduces_run(result):
    out, _, track = result
    times, paths, missing = track_video(
        out / "video.mp4", Calibration.load(out / "calibration.json")
    )
    np.testing.assert_allclose(times, track.t, atol=1e-3)
    assert missing == 0
    # H.264 at CRF 18 moves a centroid by well under 0.1 px (0.35 mm at 2.9 px/cm).
    assert np.abs(paths - track.centers).max() < 0.0005


def test_overlay_shows_the_latest_snapshot_at_or_before_each_frame(result):
    _, log, _ = result
    view = EstimatorView(log)
    t = log["t"]
    for k in (0, 24, 25, 26, 74, len(t) - 1):
        profile = view.profile(k)
        j = int(np.floor(t[k] / 0.5 + 1e-9))  # snapshots every 0.5 s from t = 0
        known = np.isfinite(profile[:, 1])
        np.testing.assert_array_equal(known, log["profile_x"][0] < 0.1 * j - 0.5)
        np.testing.assert_array_equal(view.left_centers(k), log["wheel_center_est"][k, :3])
    assert EstimatorView(log | {"belief_t": log["belief_t"] + 0.3}).profile(0) is None
    bare = {k: log[k] for k in ("t", "wheel_center_true")}
    assert EstimatorView(bare).profile(10) is None and EstimatorView(bare).left_centers(10) is None


def test_overlay_draws_the_snapshot_not_the_final_profile(result):
    """Frame 0 of the video shows the yellow profile only where snapshot 0 knew it (nothing),
    the last frame shows the final one."""
    out, log, track = result
    calib = Calibration.load(out / "calibration.json")
    capture = cv2.VideoCapture(str(out / "video.mp4"))
    frames = []
    while (ok_frame := capture.read())[0]:
        frames.append(cv2.cvtColor(ok_frame[1], cv2.COLOR_BGR2HSV))
    # Where the final profile runs and nothing else is drawn: well behind the rover, past
    # the reach of the back wheel's crosshair (whose H.264 chroma bleeds a pixel or two).
    behind = np.array([[x, 0.065] for x in np.linspace(-0.5, -0.4, 5)])
    u, v = np.round(calib.to_image(behind)).astype(int).T

    def yellow(hsv):
        return ((abs(hsv[v, u, 0].astype(int) - 28) < 6) & (hsv[v, u, 1] > 150)).mean()

    assert yellow(frames[0]) == 0.0
    assert yellow(frames[-1]) > 0.5


@pytest.mark.parametrize("effects", [{"compression": True}, {"realistic": True}])
def test_compressed_run_is_tracked_as_decoded(tmp_path, effects):
    """With the webcam's stream on, the run tracks its decoded frames; the written video
    (those frames re-encoded with the overlay) tracks to the same centers, and the
    webcam-default camera keeps the error under a millimetre at 2.9 px/cm."""
    sc = scenario_file.from_dict(CLIP | {"camera": CLIP["camera"] | effects})
    log = runner.run(sc).log
    track = film(sc, log, tmp_path, video=True)
    figures = optical_truth.figures(track, log)
    assert figures["tracking_missing"] == 0
    assert figures["tracking_rmse_m"] < 0.001
    _, paths, _ = track_video(
        tmp_path / "video.mp4", Calibration.load(tmp_path / "calibration.json")
    )
    assert np.abs(paths - track.centers).max() < 0.0005
    # `rover-sim track` on that footage, through the calibrated lens model: the truth.
    rmse, _ = optical_truth.tracking_error(paths, log["wheel_center_true"][track.samples, :3])
    assert rmse < 0.001


def test_add_optical_judges_the_track_it_reads_back_from_tracked_csv(tmp_path):
    sc = scenario_file.from_dict(CLIP)
    run = runner.run(sc)
    result = outputs.add_optical(run, tmp_path, video=False)
    assert "wheel_center_tracked" not in run.log and run.summary["tracking_rmse_m"] is None
    assert not (tmp_path / "video.mp4").exists() and (tmp_path / "tracked.csv").is_file()
    assert result.log["wheel_center_tracked"].shape == (50, 3, 2)
    assert (result.log["tracking_status"] == Status.OK).all()
    assert result.summary["tracking_rmse_m"] < 0.001
    # The file keeps microns: the figures match those of the in-memory track.
    track = video.film(sc, run.log, tmp_path / "again", video=False)
    assert result.summary["tracking_rmse_m"] == pytest.approx(
        optical_truth.figures(track, run.log)["tracking_rmse_m"], abs=1e-6
    )
    # The estimator observes the fixed rover: its profile is judged against the track.
    assert result.summary["profile_rmse_tracked_m"] == metrics.tracked_profile_rmse(result.log)


def test_read_track_rejects_a_file_off_the_runs_times(tmp_path):
    csv = tmp_path / "tracked.csv"
    video.write_tracked_csv(csv, np.array([0.013]), np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match="not the run's log times"):
        optical_truth.read_track(csv, np.array([0.0, 0.02]))


def test_logged_poses_interpolate_on_the_joint_manifold():
    sc = scenario_file.from_dict(CLIP)
    model = scene_model(sc)
    log = runner.run(sc).log
    poses = LoggedPoses(model, log["t"], log["qpos"])
    np.testing.assert_array_equal(poses(log["t"][10]), log["qpos"][10])
    np.testing.assert_array_equal(poses(-1.0), log["qpos"][0])
    mid = poses(0.5 * (log["t"][10] + log["t"][11]))
    # Hinges: the mean; the free joint's quaternion: unit length, between its neighbours.
    hinge = model.jnt_qposadr[model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE]
    np.testing.assert_allclose(mid[hinge], log["qpos"][10:12, hinge].mean(axis=0), atol=1e-12)
    free = int(model.jnt_qposadr[model.jnt_type == mujoco.mjtJoint.mjJNT_FREE][0])
    quat = slice(free + 3, free + 7)
    assert np.linalg.norm(mid[quat]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(mid[quat], log["qpos"][10:12, quat].mean(axis=0), atol=1e-6)


def test_csv_without_flags_names_missing_centers(tmp_path):
    """`rover-sim track` writes the CSV from centers alone: a NaN center is not_found."""
    paths = np.array([[[0.1, 0.065], [np.nan, np.nan], [-0.2, 0.07]]])
    video.write_tracked_csv(tmp_path / "t.csv", np.array([0.04]), paths)
    with open(tmp_path / "t.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["ok", "not_found", "ok"]
    assert rows[1]["x"] == "nan" and float(rows[2]["z"]) == pytest.approx(0.07)


def test_the_rooms_floor_lies_under_the_grounds_prisms():
    assert camera.FLOOR_DEPTH > arena.GROUND_DEPTH


def test_frame_shows_a_room_a_label_and_a_legend(result):
    """The camera sees a wall and a floor, not MuJoCo's black; the legend names the estimate
    when the log has one, and the label what ran."""
    out, log, _ = result
    capture = cv2.VideoCapture(str(out / "video.mp4"))
    frame = capture.read()[1]
    assert (frame.max(axis=-1) < 20).mean() < 0.02  # the markers' black rings, the tires
    calib = Calibration.load(out / "calibration.json")
    tracker = Tracker(calib)
    texts = [text for _, text, _ in Overlay(calib, tracker, log).legend_rows()]
    assert "SMAC wheel-center estimate" in texts and len(texts) == 6
    bare = {k: log[k] for k in ("t", "wheel_center_true")}
    assert len(Overlay(calib, tracker, bare, trails=False).legend_rows()) == 1


def test_calibration_is_cached_for_its_window(tmp_path, monkeypatch):
    """calibration.json is reused for the same camera and window, remade for another."""
    from rover_sim.optics import calibration

    sc = scenario_file.from_dict(CLIP)
    window = video.frame_window(sc)
    made = calibration.calibrate_cached(sc, tmp_path, window)
    assert made.image_size == window[2:]

    def refuse(_):
        raise AssertionError("calibrated again")

    monkeypatch.setattr(calibration, "calibrate", refuse)
    assert calibration.calibrate_cached(sc, tmp_path, window).setup == made.setup
    with pytest.raises(AssertionError, match="calibrated again"):
        calibration.calibrate_cached(sc, tmp_path, (window[0] + 2, *window[1:]))
