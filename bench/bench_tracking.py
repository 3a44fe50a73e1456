"""Optical ground truth at the default 1280x720 camera over the carpet step run.

Reports the calibration against MuJoCo's camera, the tracking error against the
simulator's wheel centres (targets: RMS <= 1 mm, max <= 3 mm) and the throughput of
render + track + encode against rendering alone in the same process (targets: ratio
>= 0.6 and >= 20 frames/s). Run: ``.venv/bin/python bench/bench_tracking.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from rover_sim import camera, names, runner, scenario
from rover_sim.calibration import calibrate
from rover_sim.tracking import TRACKED_WHEELS, missing_count, tracking_error
from rover_sim.video import frame_samples, render_video, scene_model

SCENARIO = {
    "name": "step_carpet",
    "terrain": {"type": "step", "x": 0.5, "height": 0.08},
    "duration": 35.0,
}


def main() -> None:
    sc = scenario.from_dict(SCENARIO)
    log = runner.run(sc).log
    model = scene_model(sc)
    cam = model.camera(names.SIDE_CAMERA)
    h = sc.camera.height

    start = time.perf_counter()
    calib = calibrate(sc)
    calib_s = time.perf_counter() - start
    f_true = (h / 2) / math.tan(math.radians(float(cam.fovy[0])) / 2)
    focal_err = 100 * (calib.focal_px / f_true - 1)
    pos_err = 1000 * np.linalg.norm(calib.camera_position() - cam.pos)

    samples = frame_samples(log["t"], sc.camera.fps)
    with camera.Renderer(model) as renderer:
        start = time.perf_counter()
        for k in samples:
            renderer.render(log["qpos"][k])
        render_fps = len(samples) / (time.perf_counter() - start)

    start = time.perf_counter()
    render_video(sc, log, None, calib)
    track_fps = len(samples) / (time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "video.mp4"
        start = time.perf_counter()
        _, paths = render_video(sc, log, out, calib, progress=False)
        full_fps = len(samples) / (time.perf_counter() - start)
        size_mb = out.stat().st_size / 1e6

    true = log["wheel_center_true"][samples, : len(TRACKED_WHEELS)]
    rmse, worst = tracking_error(paths, true)
    rows = [
        ("image", f"{sc.camera.width}x{h}, {len(samples)} frames at {sc.camera.fps:g} fps", ""),
        ("resolution on marker plane", f"{calib.pixels_per_metre() / 100:.2f} px/cm", ""),
        ("calibration time", f"{calib_s:.2f} s", f"reprojection {calib.rms_px:.3f} px"),
        ("focal length error", f"{focal_err:+.3f} %", "target |e| <= 1 %"),
        ("camera position error", f"{pos_err:.2f} mm", "target <= 5 mm"),
        ("tracking RMS error", f"{1000 * rmse:.3f} mm", "target <= 1 mm"),
        ("tracking max error", f"{1000 * worst:.3f} mm", "target <= 3 mm"),
        ("missing wheel-frames", f"{missing_count(paths)}", ""),
        ("render alone", f"{render_fps:.1f} frames/s", ""),
        ("render + track", f"{track_fps:.1f} frames/s", f"ratio {track_fps / render_fps:.2f}"),
        (
            "render + track + encode",
            f"{full_fps:.1f} frames/s",
            f"ratio {full_fps / render_fps:.2f} (>= 0.6, >= 20/s)",
        ),
        ("MP4 size", f"{size_mb:.1f} MB", ""),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:<28} {note}")


if __name__ == "__main__":
    main()
