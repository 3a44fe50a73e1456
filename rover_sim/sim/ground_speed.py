"""The optical ground-speed sensor: an optical-flow sensor of the mouse-sensor class under
the chassis, looking down the chassis -z axis (``[sensors] ground_speed = true``).

One reading covers one control interval and is computed from the true chassis pose at
every physics step of it, over the true ground polyline (``Simulation.ground``):

- flow: at height h (along the optical axis to the ground), moving at v along the chassis
  x axis and pitching at w (nose-up positive), the sensor sees the ground flow at
  v/h + w rad/s. Its counts are converted to metres at the nominal height, so a height
  other than nominal scales the translation by nominal/h: the dominant systematic error
  of these sensors. h comes from the chassis pose over the ground under the sensor, so it
  changes on steps and hills.
- frames: motion is measured frame to frame at ``fps``; a reading holds the frames
  completed since the previous one.
- counts: the displacement the sensor has tracked is quantised to whole counts (``cpi``
  at the nominal height); between readings only the fraction of a count waits.
- speed: a flow faster than ``max_flow`` loses tracking (quality 0).
- noise: multiplicative, one normal draw per reading.
- quality (SQUAL): the texture of the ground under the sensor (``Material.texture`` times
  ``ground_speed_texture``) times the focus exp(-(ln(h / nominal) / depth)^2 / 2), with
  relative noise, in [0, 1]. Below ``threshold`` the sensor reports zero motion and the
  motion of that interval is lost, as real ones do: that failure looks like a stopped
  rover, not like noise.
- dropout: with probability ``dropout`` a reading fails (velocity and quality NaN); its
  motion is lost too.

Defaults (``rover_sim.scene.config.SensorConfig``), for a PixArt PMW3901-class flow sensor:

- maximum flow 7.4 rad/s (PMW3901 specification, as quoted on discuss.px4.io "PMW3901
  speed"; its successor PAA3905: 7.2 rad/s and 80 mm minimum distance,
  github.com/kriswiner/PAA3905); frame rate 126 fps (PAA3905, same source).
- counts: drivers convert PMW3901 counts at 385 (PX4 ``PMW3901.cpp``) to 440-555 counts
  per radian of flow (other drivers: 2.27e-3 and 1.8e-3 rad per count); 100 cpi at a
  nominal height of 0.115 m is 453 counts per radian.
- nominal height: by default (``ground_speed_height = 0``) calibrated in place, the
  sensor's height at rest where the run starts, as one calibrates a flow sensor's scale
  on the ground it will drive (on hard ground under the default mount, chassis x = 0,
  z = 0: the bottom of the box above the middle axles, it is the 0.115 m ground
  clearance; in sand the rover sits lower by its sinkage). A set value is a factory
  calibration, wrong wherever the sensor stands at another height. The PMW3901 works
  from 80 mm (robots.org.nz, "OpticalFlowSensor").
- quality threshold 0.1: the PixArt guidance the PX4 drivers quote discards motion below
  SQUAL 0x19 (25 of 255) in bright mode.
- SQUAL behaviour (ADNS-3080/ADNS-3090 datasheets, Avago/PixArt): SQUAL counts the valid
  surface features in the frame (register maximum 169), is "nearly equal to zero if there
  is no surface below the sensor" and is "maximized when the navigation surface is at the
  optimum distance from the imaging lens (the nominal Z-height)", falling on both sides.
  A mouse-lens sensor instead: ADNS-3080, 400 or 1600 cpi at Z = 2.4 mm, over 6400 fps,
  40 in/s (1.016 m/s / 2.4 mm = 423 rad/s).
- noise 3 % and the focus depth: chosen (a few percent, a quality that halves at about
  35 % height error); not from a datasheet.
"""

from __future__ import annotations

import math

import numpy as np

from rover_sim.scene.config import SensorConfig
from rover_sim.sim.noise import noise_stream
from rover_sim.sim.simulation import Simulation
from smac.measurement import GroundSpeed, GroundSpeedSensor

INCH = 0.0254


def ray_heights(ground: np.ndarray, points: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (..., 2) (x, z) along the chassis -z axis of its
    ``pitch`` (rad, nose-up positive: direction (sin, -cos)) to the first crossing of the
    ground polyline (N, 2); inf where the ray meets no ground, and 0 where the point is
    below it."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    b = np.asarray(pitch, dtype=float).reshape(-1)
    u = np.stack([np.sin(b), -np.cos(b)], axis=-1)  # (P, 2) ray directions
    a, seg = ground[:-1], np.diff(ground, axis=0)  # (S, 2) segment starts and vectors
    # p + t u = a + s seg: Cramer's rule per (point, segment)
    rel = a[None] - pts[:, None]  # (P, S, 2)
    det = seg[None, :, 0] * u[:, None, 1] - seg[None, :, 1] * u[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (seg[None, :, 0] * rel[..., 1] - seg[None, :, 1] * rel[..., 0]) / det
        s = (u[:, None, 0] * rel[..., 1] - u[:, None, 1] * rel[..., 0]) / det
    hit = (np.abs(det) > 1e-15) & (s >= 0.0) & (s <= 1.0) & (t >= 0.0)
    h = np.where(hit, t, np.inf).min(axis=1)
    below = pts[:, 1] < np.interp(pts[:, 0], *ground.T)
    return np.where(below, 0.0, h).reshape(np.shape(pitch))


class GroundSpeedModel:
    """The sensor of one run: readings at the control rate from the physics steps of each
    interval. Its noise is drawn up front from its streams of the run's seed (same seed,
    same readings)."""

    def __init__(self, config: SensorConfig, sim: Simulation, n: int, seed: np.random.SeedSequence):

        self.config, self.sim = config, sim
        self._mount_xz = (config.ground_speed_x, config.ground_speed_z)
        # (0: calibrated in place, at the first reading)
        self.spec = GroundSpeedSensor(self._mount_xz, config.ground_speed_height)
        # the chassis readout is its body's inertial frame (the box center): the mount's
        # offset from it, in the chassis frame
        com = sim.model.body_ipos[sim.chassis_id]
        self._mount = np.array([config.ground_speed_x - com[0], config.ground_speed_z - com[2]])
        self._counts_per_m = config.ground_speed_cpi / INCH
        self._noise = config.ground_speed_noise * noise_stream(
            seed, "ground_speed"
        ).standard_normal(n)
        quality = noise_stream(seed, "ground_speed_quality")
        self._quality_noise = config.ground_speed_quality_noise * quality.standard_normal(n)
        self._dropped = (
            noise_stream(seed, "ground_speed_dropout").random(n) < config.ground_speed_dropout
        )
        ground = sim.scenario.ground
        self._textures = (
            config.ground_speed_texture * ground.surface().texture,
            config.ground_speed_texture * ground.obstacle_surface().texture,
        )
        self._base = float(sim.ground[0, 1])  # the ground's start height: not an obstacle
        self._tracked = 0.0  # displacement tracked so far, m at the nominal height
        self._counts = 0  # counts reported so far
        self._last: tuple[float, float] | None = None  # (t, flow sum) of the last reading
        self._flow = 0.0  # flow summed over every physics step so far, rad

    def read(self, k: int, t: float, sensordata: np.ndarray) -> GroundSpeed:
        """The reading of control step ``k`` at time ``t`` (s): the interval since the
        previous reading, from the physics steps of the last ``Simulation.act`` and this
        instant's ``sensordata``."""
        cfg = self.config
        chassis = self.sim.readouts(sensordata).chassis
        h_now, x_hit = self._height(chassis[None])
        if self._last is None:  # the first reading: the reference of the next one
            if not self.spec.nominal_height > 0:
                self.spec = GroundSpeedSensor(self._mount_xz, float(h_now[0]))
            self._last = (t, 0.0)
            return GroundSpeed(0.0, self._quality(k, float(h_now[0]), float(x_hit[0])), self.spec)
        quality = self._quality(k, float(h_now[0]), float(x_hit[0]))
        rows = self.sim.readouts(self.sim.interval).chassis
        poses = np.vstack([rows, chassis[None]])
        h, _ = self._height(poses)
        p = self._points(poses)
        mid = 0.5 * (poses[1:, 2] + poses[:-1, 2])
        along = np.einsum("ij,ij->i", np.diff(p, axis=0), np.stack([np.cos(mid), np.sin(mid)], 1))
        with np.errstate(divide="ignore", invalid="ignore"):  # (no ground: no flow)
            flow = along / (0.5 * (h[1:] + h[:-1])) + np.diff(poses[:, 2])  # rad per step
        step = self.sim.model.opt.timestep
        if not (np.abs(flow) <= cfg.ground_speed_max_flow * step).all():
            quality = 0.0  # too fast (or no ground in view): tracking lost
        # frames: the flow up to the last frame completed by now
        times = t - step * np.arange(len(flow), -1, -1)  # the physics step instants
        cumulative = self._flow + np.r_[0.0, np.cumsum(flow)]
        frame = math.floor(t * cfg.ground_speed_fps + 1e-9) / cfg.ground_speed_fps
        t_last, flow_last = self._last
        # (no frame completed since the previous reading: nothing new)
        flow_now = float(np.interp(frame, times, cumulative)) if frame >= times[0] else flow_last
        self._flow = float(cumulative[-1])
        self._last = (t, flow_now)
        if self._dropped[k]:
            return GroundSpeed(math.nan, math.nan, self.spec)
        if quality < cfg.ground_speed_threshold:
            return GroundSpeed(0.0, quality, self.spec)
        h0 = self.spec.nominal_height
        self._tracked += h0 * (flow_now - flow_last) * (1 + self._noise[k])
        counts = math.floor(self._tracked * self._counts_per_m)
        delta, self._counts = counts - self._counts, counts
        return GroundSpeed(delta / self._counts_per_m / (t - t_last), quality, self.spec)

    def _points(self, poses: np.ndarray) -> np.ndarray:
        # world (x, z) of the sensor for chassis readouts (..., 3) (x, z, pitch)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        mx, mz = self._mount
        return np.stack([poses[:, 0] + c * mx - s * mz, poses[:, 1] + s * mx + c * mz], 1)

    def _height(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # heights along the optical axis (m) and the x where the axis meets the ground
        p = self._points(poses)
        h = ray_heights(self.sim.ground, p, poses[:, 2])
        return h, p[:, 0] + np.sin(poses[:, 2]) * np.where(np.isfinite(h), h, 0.0)

    def _quality(self, k: int, h: float, x: float) -> float:
        cfg = self.config
        if not (h > 0.0 and math.isfinite(h)):
            return 0.0
        on_obstacle = bool(np.interp(x, *self.sim.ground.T) > self._base + 1e-3)
        focus = math.exp(
            -0.5 * (math.log(h / self.spec.nominal_height) / cfg.ground_speed_depth) ** 2
        )
        q = self._textures[on_obstacle] * focus * (1.0 + self._quality_noise[k])
        return min(max(q, 0.0), 1.0)
