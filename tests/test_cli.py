"""The command line as a user calls it."""

import json

import cli_runner
import numpy as np
import pytest

cli = cli_runner.run


def test_run_writes_spec_outputs(tmp_path):
    out = tmp_path / "run"
    p = cli("run", "step_carpet", "--seed", "3", "--set", "duration=2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["controller"] == "fixed"
    with np.load(out / "log.npz") as log:
        assert log["wheel_center_true"].shape == (100, 6, 2)
    resolved = (out / "scenario.toml").read_text()
    assert "duration = 2.0" in resolved and "seed = 3" in resolved
    # The resolved scenario reruns to the same summary.
    again = tmp_path / "again"
    assert cli("run", str(out / "scenario.toml"), "--out", str(again)).returncode == 0
    summary2 = json.loads((again / "summary.json").read_text())
    assert summary2["slip_distance_m"] == summary["slip_distance_m"]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["run", "no_such_scenario"], "no such scenario"),
        (["run", "step_carpet", "--set", "terrain.type=lava"], "unknown terrain 'lava'"),
        (["run", "step_carpet", "--set", "rover.speed=-1"], "rover.speed: expected a value in"),
        (["run", "step_carpet", "--controller", "pid"], "controller.type: expected one of"),
        (["run", "step_carpet", "--set", "bogus"], "expected key=value"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, fragment):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("previous")
    p = cli(*args, "--out", str(out))
    assert p.returncode == 2
    assert fragment in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert (out / "summary.json").read_text() == "previous"


def test_rover_put_down_on_the_obstacle_is_bad_input(tmp_path):
    p = cli("run", "step_carpet", "--set", "terrain.x=0.2", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "is not flat" in p.stderr and "terrain.x" in p.stderr
    assert not (tmp_path / "o").exists()


def _one_line_exit_2(p):
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    return p.stderr


@pytest.mark.slow
def test_unreadable_inputs_are_one_line_exit_2(tmp_path):
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00 not toml")
    assert "not a text (UTF-8) file" in _one_line_exit_2(cli("run", str(binary)))
    assert "is a directory" in _one_line_exit_2(cli("run", str(tmp_path)))
    untyped = tmp_path / "untyped.toml"
    untyped.write_text("[terrain]\nx = 0.5\n")
    assert "terrain.type: missing" in _one_line_exit_2(cli("run", str(untyped)))
    a_file = tmp_path / "taken"
    a_file.write_text("")
    assert "--out" in _one_line_exit_2(cli("run", "step_carpet", "--out", str(a_file)))
    video, calibration = tmp_path / "v.mp4", tmp_path / "c.json"
    video.write_text("not a video")
    calibration.write_text("[1]")
    assert "not a calibration file" in _one_line_exit_2(
        cli("track", str(video), "--calibration", str(calibration))
    )
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.toml").write_text('name = "x"\n')
    (run / "log.npz").write_text("truncated")
    assert "log.npz: unreadable" in _one_line_exit_2(cli("plot", "run", str(run)))


def test_set_terrain_type_replaces_the_terrain():
    from rover_sim.scene import scenario_file

    s = scenario_file.load(
        "step_carpet", ["terrain.type=hill", "terrain.length=0.3", "terrain.x=0.6"]
    )
    assert (s.terrain.type, s.terrain.length, s.terrain.x) == ("hill", 0.3, 0.6)


@pytest.fixture(scope="module")
def video_run(tmp_path_factory):
    """A short run with its video and calibration (a second of footage, 25 frames)."""
    out = tmp_path_factory.mktemp("video") / "run"
    p = cli("run", "step_carpet", "--set", "duration=1", "--video", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out


def _mp4_boxes(data: bytes) -> dict[bytes, tuple[int, int]]:
    """Top-level MP4 boxes: type -> (offset, size)."""
    boxes, i = {}, 0
    while i + 8 <= len(data):
        size, kind = int.from_bytes(data[i : i + 4], "big"), data[i + 4 : i + 8]
        boxes[kind] = (i, size)
        i += size
    return boxes


@pytest.mark.slow
def test_track_rejects_unreadable_truncated_and_inconsistent_videos(video_run, tmp_path):
    import wave

    data = (video_run / "video.mp4").read_bytes()
    mdat, _ = _mp4_boxes(data)[b"mdat"]
    corrupt = bytearray(data)
    corrupt[len(data) // 2 :: 5] = bytes(len(corrupt[len(data) // 2 :: 5]))  # zero the 2nd half
    videos = {
        "truncated.mp4": (data[: len(data) * 2 // 3], "frame"),
        "tiny.mp4": (data[:48], "no video stream"),
        "header_only.mp4": (data[:mdat], "no frame decodes"),
        "corrupt.mp4": (bytes(corrupt), "frame"),
    }
    for name, (content, _) in videos.items():
        (tmp_path / name).write_bytes(content)
    with wave.open(str(tmp_path / "sound.wav"), "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(8000)
        w.writeframes(bytes(16000))
    videos["sound.wav"] = (None, "no video stream")
    calibration = str(video_run / "calibration.json")
    for name, (_, fragment) in videos.items():
        out = tmp_path / f"{name}.csv"
        err = _one_line_exit_2(cli("track", str(tmp_path / name), "--calibration", calibration))
        assert fragment in err, (name, err)
        assert not out.exists()
    # The intact video tracks, and its frame count is the run's.
    p = cli(
        "track",
        str(video_run / "video.mp4"),
        "--calibration",
        calibration,
        "--out",
        str(tmp_path / "ok.csv"),
    )
    assert p.returncode == 0 and "tracked 25 frames" in p.stdout, p.stderr


@pytest.mark.slow
def test_track_checks_out_and_calibration_before_tracking(video_run, tmp_path):
    video = str(video_run / "video.mp4")
    calibration = json.loads((video_run / "calibration.json").read_text())
    bad = {"K": [1, 2, 3], "dist": [float("nan")] * 5, "image_size": [1280], "rvec": "x"}
    for key, value in bad.items():
        path = tmp_path / f"bad_{key}.json"
        path.write_text(json.dumps(calibration | {key: value}))
        err = _one_line_exit_2(cli("track", video, "--calibration", str(path)))
        assert f"not a calibration file ({key}:" in err
    good = str(video_run / "calibration.json")
    assert "is a directory" in _one_line_exit_2(
        cli("track", video, "--calibration", good, "--out", str(tmp_path))
    )
    assert "not a writable directory" in _one_line_exit_2(
        cli("track", video, "--calibration", good, "--out", str(tmp_path / "no" / "x.csv"))
    )


@pytest.mark.slow
def test_plot_rejects_incomplete_logs_and_a_file_as_out(video_run, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.toml").write_bytes((video_run / "scenario.toml").read_bytes())
    with np.load(video_run / "log.npz") as f:
        log = dict(f)
    np.savez(run / "log.npz", **{k: v for k, v in log.items() if k != "torque"})
    assert "no array 'torque'" in _one_line_exit_2(cli("plot", "run", str(run)))
    np.savez(run / "log.npz", **{k: v for k, v in log.items() if k != "path_true"})
    assert "'path_true'" in _one_line_exit_2(cli("plot", "run", str(run), "--out", str(tmp_path)))
    np.savez(run / "log.npz", **(log | {"wheel_speed": log["wheel_speed"][:-1]}))
    assert "wheel_speed: shape" in _one_line_exit_2(cli("plot", "run", str(run)))
    np.savez(run / "log.npz", **log)
    a_file = tmp_path / "taken.png"
    a_file.write_text("")
    assert "not a directory" in _one_line_exit_2(cli("plot", "run", str(run), "--out", str(a_file)))
    p = cli("plot", "run", str(run), "--out", str(tmp_path / "figures"))
    assert p.returncode == 0 and (tmp_path / "figures" / "fig7_wheel_speeds.png").is_file()
    assert not (tmp_path / "figures" / "fig7_wheel_speeds_right.png").exists()
    p = cli("plot", "run", str(run), "--side", "both", "--out", str(tmp_path / "both"))
    drawn = {f.name for f in (tmp_path / "both").iterdir()}
    assert p.returncode == 0 and {"slip_velocity.png", "slip_velocity_right.png"} <= drawn


def test_run_track_tracks_without_keeping_a_video(tmp_path):
    out = tmp_path / "run"
    p = cli("run", "step_carpet", "--set", "duration=1", "--track", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert {f.name for f in out.iterdir()} == {
        "summary.json",
        "log.npz",
        "log_schema.json",
        "scenario.toml",
        "tracked.csv",
        "calibration.json",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < summary["tracking_rmse_m"] < 1e-3


def test_track_of_a_run_video_gives_the_runs_track(video_run, tmp_path):
    csv = tmp_path / "again.csv"
    video, calibration = video_run / "video.mp4", video_run / "calibration.json"
    p = cli("track", str(video), "--calibration", str(calibration), "--out", str(csv))
    assert p.returncode == 0, p.stderr
    assert "0 wheel-frames missing" in p.stdout

    def rows(path):
        lines = path.read_text().splitlines()
        return lines[0], [line.split(",") for line in lines[1:]]

    (head, again), (head_run, run) = rows(csv), rows(video_run / "tracked.csv")
    assert head == head_run and len(again) == len(run) > 0
    for a, b in zip(again, run):
        assert (a[1], a[4]) == (b[1], b[4])  # wheel, status
        t_xz = [float(a[0]), float(a[2]), float(a[3])], [float(b[0]), float(b[2]), float(b[3])]
        np.testing.assert_allclose(*t_xz, atol=1e-4)  # the file's lossy coding: microns
