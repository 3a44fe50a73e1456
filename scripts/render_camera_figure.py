"""docs/figures/camera_realistic.png: one frame of the carpet step as the webcam model
records it (``camera.realistic = true``: lens, blur, Bayer sensor noise, drift, lamp,
H.264 at the webcam bitrate), in the video's window of the sensor, decoded as the tracker
sees it, no overlay; below it, the wheels at twice the size, pixels kept.

Run: ``.venv/bin/python scripts/render_camera_figure.py [--time S] [--out PATH]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rover_sim.optics.codec import WebcamStream
from rover_sim.optics.imaging import CameraModel
from rover_sim.optics.tracking import Status, Tracker
from rover_sim.optics.video import (
    LoggedPoses,
    calibration_of,
    frame_samples,
    frame_window,
    image_speeds,
    scene_model,
)
from rover_sim.scene import scenario_file
from rover_sim.sim import runner

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "camera_realistic.png"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--time", type=float, default=16.0, help="frame time, s")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    sc = scenario_file.replace(scenario_file.load("step_carpet"), ["camera.realistic=true"])
    sc = scenario_file.replace(sc, [f"duration={args.time + 1.0}"])
    log = runner.run(sc).log
    calib = calibration_of(sc)
    model = scene_model(sc)
    poses = LoggedPoses(model, log["t"], log["qpos"])
    samples = frame_samples(log["t"], sc.camera.fps)
    speeds = image_speeds(log, samples, calib.pixels_per_metre())
    with CameraModel(model, sc.camera, sc.seed, sc.duration, frame_window(sc)) as cam:
        stream = WebcamStream(*cam.size, sc.camera.fps, sc.camera.bitrate)
        for f, k in enumerate(samples):  # the stream from its start: its key frames, its rate
            frame = cam.develop(cam.expose(poses, log["t"][k], speeds[f]), log["t"][k], f)
            (rgb, yuv), *_ = stream.push(frame)
            if log["t"][k] >= args.time:
                break
    pixels, _, status = Tracker(calib).track(rgb, yuv[: cam.size[1]])
    print(f"t = {log['t'][k]:.2f} s, markers: {[Status(s).name for s in status]}")
    u, v = np.nanmean(pixels, axis=0).astype(int)
    w, h = cam.size
    half_w, half_h = w // 4, h // 4
    u = int(np.clip(u, half_w, w - half_w))
    v = int(np.clip(v, half_h, h - half_h))
    crop = rgb[v - half_h : v + half_h, u - half_w : u + half_w]
    zoom = cv2.resize(crop, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure = cv2.cvtColor(np.vstack([rgb, zoom]), cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(args.out), figure, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
