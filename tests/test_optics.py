"""The webcam model, each stage against what it must do: the lens against OpenCV's own
projection, blur as the exposure's mean, noise against the sensor's photon statistics,
drifts against their process, flicker against a brute-force integral, the codec's rate."""

import math

import cv2
import numpy as np
import pytest

from rover_sim.optics import imaging
from rover_sim.optics.codec import WebcamStream
from rover_sim.optics.imaging import EFFECTS, CameraModel, Lens, enabled
from rover_sim.optics.video import LoggedPoses, scene_model
from rover_sim.scene import scenario_file
from rover_sim.sim import runner

SMALL = {"duration": 0.2, "camera": {"width": 640, "height": 360}}


def _camera(**effects) -> CameraModel:
    sc = scenario_file.from_dict(SMALL | {"camera": SMALL["camera"] | effects})
    return CameraModel(scene_model(sc), sc.camera, seed=3, duration=10.0)


def test_realistic_turns_every_effect_on_and_each_switch_only_itself():
    base = scenario_file.from_dict({}).camera
    assert enabled(base) == frozenset()
    assert enabled(scenario_file.from_dict({"camera": {"realistic": True}}).camera) == set(EFFECTS)
    for effect in EFFECTS:
        assert enabled(scenario_file.from_dict({"camera": {effect: True}}).camera) == {effect}


def test_srgb_round_trip_is_exact():
    levels = np.arange(256, dtype=np.uint8).reshape(1, 256)
    np.testing.assert_array_equal(imaging.encode(cv2.LUT(levels, imaging.DECODE)), levels)


def test_lens_without_coefficients_is_the_identity():
    rng = np.random.default_rng(0)
    lens = Lens(300.0, (64, 48), (0.0, 0.0, 0.0, 0.0))
    mx, my = lens.margin
    ideal = rng.integers(0, 256, (48 + 2 * my, 64 + 2 * mx, 3), dtype=np.uint8)
    np.testing.assert_array_equal(lens.apply(ideal), ideal[my:-my, mx:-mx])
    np.testing.assert_array_equal(lens.apply_mosaic(ideal), imaging.mosaic(ideal[my:-my, mx:-mx]))


def test_lens_moves_points_where_opencv_projects_them():
    """Small blobs in the ideal image, all over the frame and at its corners: through the
    lens, each one's centroid is where OpenCV projects the ideal point with the same K and
    coefficients (to 0.05 px: the 1/32 px maps and the blob's own curvature), while the
    lens moves them by tens of pixels."""
    w, h = 640, 360
    lens = Lens(388.0, (w, h), (-0.12, 0.03, 0.001, -0.0005))
    mx, my = lens.margin
    rng = np.random.default_rng(2)
    points = np.vstack([rng.uniform([0, 0], [w - 1, h - 1], (20, 2)), [[3, 3], [w - 4, h - 4]]])
    rays = np.column_stack([(points - lens.K[:2, 2]) / lens.K[0, 0], np.ones(len(points))])
    expected = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), lens.K, lens.dist)[0][:, 0]
    v, u = np.mgrid[: h + 2 * my, : w + 2 * mx]
    moved = []
    for (pu, pv), (eu, ev) in zip(points, expected, strict=True):
        blob = np.exp(-((u - mx - pu) ** 2 + (v - my - pv) ** 2) / (2 * 1.5**2))
        seen = lens.apply(blob.astype(np.float32))
        window = np.hypot(*np.mgrid[:h, :w][::-1] - np.array([eu, ev])[:, None, None]) < 8
        weights = seen * window
        centroid = [(weights * np.arange(w)).sum(), (weights * np.arange(h)[:, None]).sum()]
        if 8 <= eu < w - 8 and 8 <= ev < h - 8:  # whole blobs only
            np.testing.assert_allclose(np.array(centroid) / weights.sum(), [eu, ev], atol=0.05)
        moved.append(math.hypot(eu - pu, ev - pv))
    assert max(moved) > 20


def test_margin_widens_the_render_at_the_same_focal_length():
    """The lens's ideal image, rendered with a margin, is the plain render plus a border."""
    sc = scenario_file.from_dict(SMALL)
    qpos = runner.run(sc).log["qpos"][-1]
    model = scene_model(sc)
    with imaging.Renderer(model) as plain, imaging.Renderer(model, (30, 20)) as wide:
        a, b = plain.render(qpos), wide.render(qpos)[20:-20, 30:-30]
    assert wide.focal_px == plain.focal_px
    assert (np.abs(a.astype(int) - b).max(axis=-1) <= 1).mean() > 0.999


def test_window_renders_the_crop_of_the_whole_sensor():
    """A window of the sensor, with a lens margin, rendered through MuJoCo's off-center
    frustum, is the crop of the whole render (not shifted by a pixel: that would leave
    several percent of the pixels different)."""
    sc = scenario_file.from_dict(SMALL)
    qpos = runner.run(sc).log["qpos"][-1]
    model = scene_model(sc)
    window = (100, 140, 300, 120)
    with imaging.Renderer(model) as whole, imaging.Renderer(model, (6, 4), window) as part:
        full, cut = whole.render(qpos), part.render(qpos)[4:-4, 6:-6]
    np.testing.assert_allclose(part.principal, whole.principal - [100, 140] + [6, 4])
    crop = full[140:260, 100:400].astype(int)
    assert (np.abs(crop - cut).max(axis=-1) <= 1).mean() > 0.999
    shifted = np.roll(full, 1, axis=0)[140:260, 100:400].astype(int)
    assert (np.abs(shifted - cut).max(axis=-1) <= 1).mean() < 0.99


def test_blur_averages_linear_intensity_over_the_exposure():
    cam = _camera(motion_blur=True)
    # 2 px of image motion in a 20 ms exposure: 4 sub-frames half a pixel apart.
    times = cam.subframe_times(1.0, image_speed=100.0)
    assert cam.exposure_s == pytest.approx(0.02)
    np.testing.assert_allclose(times, 1.0 + 0.02 * (np.arange(4) + 0.5) / 4 - 0.01)
    assert len(cam.subframe_times(1.0, image_speed=0.0)) == 1
    black = np.zeros((360, 640, 3), np.uint8)
    white = np.full_like(black, 255)
    mean = cam.develop([black, white], 1.0, key=0)
    # Half the light is linear 0.5: sRGB 188, not the display mean 128.
    assert (mean == round(255 * (1.055 * 0.5 ** (1 / 2.4) - 0.055))).all()


def test_noise_has_the_sensor_photon_statistics():
    cam = _camera(noise=True)
    grey = np.full((360, 640, 3), 128, np.uint8)
    frame = cam.develop([grey], 0.0, key=7)
    c = cam.config
    full_scale = c.full_well / c.gain
    level = float(imaging.DECODE[0, 128])
    predicted = math.sqrt(level * full_scale + c.read_noise**2) / full_scale
    red = cv2.LUT(np.ascontiguousarray(frame[0::2, 0::2, 0]), imaging.DECODE)  # red's own sites
    assert red.mean() == pytest.approx(level, rel=0.005)
    assert red.std() == pytest.approx(predicted, rel=0.05)
    np.testing.assert_array_equal(cam.develop([grey], 0.0, key=7), frame)
    assert (cam.develop([grey], 0.0, key=8) != frame).mean() > 0.5


def test_drift_is_the_configured_process():
    rng = np.random.default_rng(1)
    dt, tau, sigma = 0.04, 5.0, 0.1
    x = imaging._ornstein_uhlenbeck(rng, 200_000, dt, tau, sigma)
    assert x.std() == pytest.approx(sigma, rel=0.05)
    lag = round(tau / dt)
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1), abs=0.05)
    cam = _camera(drift=True)
    light, white = cam.gains(3.0)
    assert white[1] == 1.0 and light != 1.0 and white[0] != 1.0
    assert _camera().gains(3.0) == (1.0, pytest.approx(np.ones(3)))


@pytest.mark.parametrize("fps, shutter", [(25.0, 0.5), (25.0, 0.3), (30.0, 0.5)])
def test_flicker_is_the_ripple_integrated_over_each_exposure(fps, shutter):
    cam = _camera(light=True, fps=fps, shutter=shutter)
    c = cam.config
    for k in range(5):
        t = k / fps
        tau = np.linspace(t - cam.exposure_s / 2, t + cam.exposure_s / 2, 200_001)
        brute = np.mean(1 + c.flicker * np.sin(2 * np.pi * c.flicker_hz * tau))
        assert cam.flicker_gain(t) == pytest.approx(brute, abs=1e-6)
    if (fps, shutter) == (25.0, 0.5):  # 20 ms: two whole ripple periods average out
        assert cam.flicker_gain(0.37) == pytest.approx(1.0, abs=1e-12)


def test_lamp_moves_and_lights_the_scene():
    sc = scenario_file.from_dict(SMALL)
    qpos = runner.run(sc).log["qpos"][-1]
    cam = _camera(light=True)
    quarter = cam.config.lamp_period / 4
    frames = [cam.develop(cam.expose(lambda _: qpos, t), t, 0) for t in (-quarter, quarter)]
    np.testing.assert_allclose(cam.renderer.model.light_pos[0], cam.lamp_position(quarter))
    sway = cam.lamp_position(quarter) - cam.lamp_position(-quarter)
    np.testing.assert_allclose(sway, [2 * cam.config.lamp_sway, 0, 0])
    # The lamp over the other end of the track: the light on the scene moves with it.
    left, right = (f[:, :320].mean() - f[:, 320:].mean() for f in frames)
    assert abs(left - right) > 1.0


def test_webcam_stream_decodes_every_frame_in_order_at_its_bitrate():
    rng = np.random.default_rng(0)
    h, w, fps, n = 360, 640, 25.0, 100
    stream = WebcamStream(w, h, fps, bitrate_mbps=1.0)
    base = cv2.resize(rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8), (w, h))
    decoded = []
    for i in range(n):
        frame = np.roll(base, 3 * i, axis=1)  # a moving texture
        out = stream.push(frame)
        decoded += [(frame, d) for d in out]
        assert len(out) == 1  # no look-ahead: each frame comes back at once
    assert stream.flush() == []
    for frame, (rgb, yuv) in decoded[::10]:
        luma = cv2.cvtColor(frame, cv2.COLOR_RGB2YUV_I420)[:h]
        assert np.abs(yuv[:h].astype(int) - luma).mean() < 6
        assert rgb.shape == frame.shape
    assert stream.bytes * 8 / (n / fps) == pytest.approx(1e6, rel=0.3)


def test_blur_sub_frames_move_the_rover_as_a_render_would():
    """A sub-frame moved from the frame time's render (MotionShift) matches the render at
    its own instant: 20 ms at 0.2 m/s, a 1.2 px step, leaves a third of the difference;
    the static scene stays where it is, but within two pixels of the rover."""
    sc = scenario_file.from_dict(
        {"duration": 2.1, "rover": {"speed": 0.2}, "camera": {"width": 640, "height": 360}}
    )
    log = runner.run(sc).log
    model = scene_model(sc)
    poses = LoggedPoses(model, log["t"], log["qpos"])
    with imaging.Renderer(model) as renderer:
        shift = imaging.MotionShift(renderer)
        now, later = renderer.render(poses(2.0)), renderer.render(poses(2.02))
        plate = renderer.render(shift.parked(poses(2.0)))
        (moved,) = shift.move(now, plate, poses(2.0), [poses(2.02)])
        markers, _, box = shift._pose(poses(2.0))
    assert abs(shift._pose(poses(2.02))[0][:, 0] - markers[:, 0]).min() > 1.0  # px: it moves
    (x0, y0), (x1, y1) = box.astype(int)
    rover = (slice(y0, y1), slice(x0, x1))
    before = np.abs(now[rover].astype(int) - later[rover]).mean()
    after = np.abs(moved[rover].astype(int) - later[rover]).mean()
    assert after < 0.4 * before
    shown = ((now != plate) | (later != plate)).any(axis=-1).astype(np.uint8)
    static = cv2.dilate(shown, np.ones((5, 5), np.uint8)) == 0
    assert static[rover].mean() > 0.3  # ground and wall inside the rover's box
    np.testing.assert_array_equal(moved[static], now[static])
