"""Optical ground truth at the default 1280x720 camera over the carpet step run: the ideal
camera, each webcam effect alone at its default, and all of them (issue 15).

Prints, as markdown tables:

- calibration of the ideal and of the webcam camera: focal length and camera position
  against MuJoCo's, k1 and k2 recovered against those set, reprojection error;
- robustness: tracking RMS and max error against the simulator's wheel centers, and the
  rate of wheel-frames without a center, per camera (target: RMS <= 1 mm for the webcam);
- throughput, all measured in this one run, on the video's window of the sensor
  (``rover_sim.optics.video.frame_window``): rendering alone (and, for scale, rendering
  the whole sensor), render + track and render + track + encode for the ideal camera,
  render + effects + track + encode for
  the webcam with and without motion blur (target >= 20 frames/s), with the ratio to
  rendering alone and the CPU time per frame (all threads, less sensitive to other load),
  and the blur's sub-frames per frame (one render each frame, and one of the scene
  without the rover while the lamp moves: the others are moved from it,
  ``rover_sim.optics.imaging.MotionShift``).

Run: ``.venv/bin/python bench/bench_tracking.py [--duration S]``.
"""

from __future__ import annotations

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split
import argparse
import math
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from rover_sim.analysis import optical_truth
from rover_sim.optics import imaging
from rover_sim.optics.calibration import calibrate
from rover_sim.optics.imaging import EFFECTS, CameraModel
from rover_sim.optics.video import (
    LoggedPoses,
    calibration_of,
    frame_samples,
    frame_window,
    image_speeds,
    record,
    scene_model,
)
from rover_sim.scene import config, names, scenario_file
from rover_sim.sim import runner

SCENARIO = {
    "name": "step_carpet",
    "terrain": {"type": "step", "x": 0.5, "height": 0.08},
    "duration": 35.0,
}


def with_effects(sc: config.Scenario, effects: set[str]) -> config.Scenario:
    return scenario_file.replace(
        sc, [f"camera.{e}={'true' if e in effects else 'false'}" for e in EFFECTS]
    )


def timed(fn) -> tuple[object, float, float]:
    """fn()'s result, wall time and CPU time (all threads), s."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def table(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def calibration_rows(sc: config.Scenario, label: str) -> list[str]:
    calib, seconds, _ = timed(lambda: calibrate(sc))
    model = scene_model(sc)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = model.camera(names.SIDE_CAMERA)
    f_true = (sc.camera.height / 2) / math.tan(math.radians(float(cam.fovy[0])) / 2)
    on = "distortion" in imaging.enabled(sc.camera)
    k1, k2 = (sc.camera.k1, sc.camera.k2) if on else (0.0, 0.0)
    return [
        label,
        f"{100 * (calib.focal_px / f_true - 1):+.3f} %",
        f"{1000 * np.linalg.norm(calib.camera_position() - data.cam_xpos[cam.id]):.2f} mm",
        f"{calib.dist[0]:+.4f} ({k1:+.4f})",
        f"{calib.dist[1]:+.4f} ({k2:+.4f})",
        f"{calib.rms_px:.3f} px",
        f"{seconds:.1f} s",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=SCENARIO["duration"])
    args = parser.parse_args()
    ideal = scenario_file.from_dict(SCENARIO | {"duration": args.duration})
    webcam = with_effects(ideal, set(EFFECTS))
    log = runner.run(ideal).log
    samples = frame_samples(log["t"], ideal.camera.fps)
    n = len(samples)
    print(f"{ideal.camera.width}x{ideal.camera.height}, {n} frames at {ideal.camera.fps:g} fps\n")

    table(
        [
            "camera",
            "focal error",
            "position error",
            "k1 found (set)",
            "k2 found (set)",
            "reprojection",
            "time",
        ],
        [calibration_rows(ideal, "ideal"), calibration_rows(webcam, "webcam (all effects)")],
    )

    rows = []
    configs = [(f"{e} alone", with_effects(ideal, {e})) for e in EFFECTS]
    # At 3 cm/s the default half-pixel step renders one sub-frame: blur rendered finer too.
    fine = scenario_file.replace(with_effects(ideal, {"motion_blur"}), ["camera.blur_step=0.25"])
    configs = [("ideal", ideal), *configs, ("motion_blur alone, every 0.25 px", fine)]
    configs.append(("all (webcam default)", webcam))
    for label, sc in configs:
        calib = calibration_of(sc)
        track = record(sc, log, calib)
        fig = optical_truth.figures(track, log)
        flags = ", ".join(f"{k} {v}" for k, v in fig["tracking_flags"].items() if v) or "-"
        rows.append(
            [
                label,
                f"{1000 * fig['tracking_rmse_m']:.3f}",
                f"{1000 * fig['tracking_max_m']:.3f}",
                f"{100 * fig['tracking_missing_rate']:.2f} %",
                flags,
            ]
        )
    table(["camera", "RMS (mm)", "max (mm)", "missing", "flags"], rows)

    # Throughput, all in this process: rendering the video's window alone is the reference.
    model = scene_model(ideal)
    poses = LoggedPoses(model, log["t"], log["qpos"])
    window = frame_window(ideal)

    def render_alone(view) -> tuple[float, float]:
        with CameraModel(model, ideal.camera, ideal.seed, ideal.duration, view) as cam:
            for k in samples[:20]:  # warm up the GL context as the pipelines' runs are
                cam.expose(poses, log["t"][k])
            _, wall, cpu = timed(lambda: [cam.expose(poses, log["t"][k]) for k in samples])
        return wall, cpu

    whole_s, whole_cpu = render_alone(None)
    render_s, render_cpu = render_alone(window)
    print(f"video window {window[2]}x{window[3]} px at ({window[0]}, {window[1]})\n")
    speeds = image_speeds(log, samples, calibration_of(ideal).pixels_per_metre())
    fine_blur = scenario_file.replace(webcam, ["camera.blur_step=0.25"])
    no_blur = with_effects(ideal, set(EFFECTS) - {"motion_blur"})
    rows = [
        [
            "render alone, whole sensor (ideal)",
            f"{n / whole_s:.1f}",
            f"{render_s / whole_s:.2f}",
            f"{1000 * whole_cpu / n:.1f}",
            "1",
        ],
        ["render alone (ideal)", f"{n / render_s:.1f}", "1.00", f"{1000 * render_cpu / n:.1f}"]
        + ["1"],
    ]
    cases = [
        ("render + track (ideal)", ideal, False),
        ("render + track + encode (ideal)", ideal, True),
        ("render + effects + track + encode (webcam)", webcam, True),
        ("the same, blur sub-frames every 0.25 px", fine_blur, True),
        ("the same, no motion blur", no_blur, True),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for label, sc, encode in cases:
            calib = calibration_of(sc)
            out = Path(tmp) / "video.mp4" if encode else None
            _, wall, cpu = timed(lambda sc=sc, calib=calib, out=out: record(sc, log, calib, out))
            with CameraModel(model, sc.camera, sc.seed, sc.duration, window) as cam:
                subframes = np.mean([len(cam.subframe_times(0.0, s)) for s in speeds])
            rows.append(
                [
                    label,
                    f"{n / wall:.1f}",
                    f"{render_s / wall:.2f}",
                    f"{1000 * cpu / n:.1f}",
                    f"{subframes:.2f}",
                ]
            )
    table(["pipeline", "frames/s", "ratio to render", "CPU ms/frame", "sub-frames/frame"], rows)
    cam = ideal.camera
    print(f"exposure {1000 * cam.shutter / cam.fps:.0f} ms; default blur step {cam.blur_step} px")


if __name__ == "__main__":
    main()
