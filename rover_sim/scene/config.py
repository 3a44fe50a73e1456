"""The scenario as frozen dataclasses (SPEC section 6): one per TOML section, each field
with its default and its limits (``metadata`` ``min``/``max``/``choices``, ``multiple``,
``min_length``/``max_length``, ``doc``), so a new parameter is one new field.

The types only: ``rover_sim.scene.validation`` checks raw tables against these fields,
``rover_sim.scene.scenario_file`` reads, overrides and writes scenario files, and
``rover_sim.scene.model_checks`` holds the checks that need the built rover model.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any

from rover_sim.scene import rover_model
from rover_sim.scene.materials import MATERIALS, Material
from rover_sim.scene.soil import SoilParams
from rover_sim.scene.terrain import Sides, Terrain
from smac.estimator import EstimatorParams


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message is one line for the user."""


# [ground.soil] (SPEC section 8): the ground's soil model, key by key over the preset's;
# NaN: the preset's value. The keys, units and limits are those of SoilParams.
SoilConfig = dataclasses.make_dataclass(
    "SoilConfig",
    [
        (f.name, float, field(default=math.nan, metadata=f.metadata))
        for f in dataclasses.fields(SoilParams)
    ],
    frozen=True,
)


def _soil_model(material: str, base: SoilParams | None, table: Any) -> SoilParams | None:
    """The preset's soil model with the ``[ground.soil]`` values over it. A material
    without one becomes soil when the table gives every value that has no default."""
    given = {k: v for k, v in dataclasses.asdict(table).items() if not math.isnan(v)}
    if base is not None:
        return dataclasses.replace(base, **given)
    if not given:
        return None
    required = [f.name for f in dataclasses.fields(SoilParams) if f.default is dataclasses.MISSING]
    missing = [k for k in required if k not in given]
    if missing:
        raise ValueError(
            f"soil: {material!r} has no soil model of its own: give {', '.join(missing)} "
            "too (or start from material = 'sand')"
        )
    return SoilParams(**given)


@dataclass(frozen=True)
class GroundConfig:
    """Ground surface. Overrides replace the ground preset's values; the obstacle uses its
    own preset (``obstacle_material``, default: the ground's, overrides included).
    ``soil`` is the ``[ground.soil]`` table: it makes the ground soil (SPEC section 8)."""

    material: str = field(default="carpet", metadata={"choices": tuple(MATERIALS)})
    obstacle_material: str = field(default="", metadata={"choices": ("",) + tuple(MATERIALS)})
    friction: float = field(default=math.nan, metadata={"min": 0.01, "max": 3.0})
    rolling: float = field(default=math.nan, metadata={"min": 0.0, "max": 0.05})
    timeconst: float = field(default=math.nan, metadata={"min": 0.002, "max": 0.5})
    dampratio: float = field(default=math.nan, metadata={"min": 0.1, "max": 10.0})
    dmin: float = field(default=math.nan, metadata={"min": 0.0001, "max": 0.9999})
    dmax: float = field(default=math.nan, metadata={"min": 0.0001, "max": 0.9999})
    width: float = field(default=math.nan, metadata={"min": 0.0, "max": 0.2})
    soil: SoilConfig = field(default_factory=SoilConfig)

    def __post_init__(self) -> None:
        self.surface()  # a [ground.soil] table that makes no soil model fails here

    def surface(self) -> Material:
        """The ground preset with this section's overrides applied."""
        preset = MATERIALS[self.material]
        overrides = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(Material)
            if f.name in _field_names(GroundConfig)
            and f.name != "soil"
            and not math.isnan(getattr(self, f.name))
        }
        soil = _soil_model(self.material, preset.soil, self.soil)
        return dataclasses.replace(preset, **overrides, soil=soil)

    def obstacle_surface(self) -> Material:
        if self.obstacle_material in ("", self.material):
            return self.surface()
        return MATERIALS[self.obstacle_material]

    def resolved(self) -> GroundConfig:
        """Every override filled in from the preset, for the resolved scenario file."""
        surface = self.surface()
        values = {n: getattr(surface, n) for n in _field_names(GroundConfig) if hasattr(surface, n)}
        values["soil"] = SoilConfig(**surface.soil.as_table()) if surface.soil else SoilConfig()
        return dataclasses.replace(
            self, obstacle_material=self.obstacle_material or self.material, **values
        )


@dataclass(frozen=True)
class DriveConfig:
    """``[rover.drive]``: each wheel's drive, a brushed DC motor and a planetary gearhead
    under a current-limited PI speed loop (``rover_sim.sim.motors``). The defaults are a
    maxon RE 25 (12 V winding, 118743) with a GP 32 C 111:1 gearhead, and speed-loop gains
    as stiff at the wheel as the first model's; models/crabli/README.md, ``[rover.drive]``,
    gives every value's source and the limits they make at the wheel."""

    torque_constant: float = field(
        default=0.0234,
        metadata={"min": 1e-4, "max": 1.0, "doc": "motor torque constant k_t, N m/A"},
    )
    resistance: float = field(
        default=2.18, metadata={"min": 0.01, "max": 1000.0, "doc": "terminal resistance, ohm"}
    )
    voltage: float = field(
        default=12.0,
        metadata={"min": 1.0, "max": 100.0, "doc": "supply: the controller's full output, V"},
    )
    current_limit: float = field(
        default=0.83,
        metadata={"min": 0.001, "max": 100.0, "doc": "the controller's current limit, A"},
    )
    gear_ratio: float = field(
        default=111.0, metadata={"min": 1.0, "max": 10000.0, "doc": "motor turns per wheel turn"}
    )
    efficiency: float = field(
        default=0.7,
        metadata={"min": 0.1, "max": 1.0, "doc": "gearhead efficiency, driving the wheel"},
    )
    backdrive: str = field(
        default="ratio",
        metadata={
            "choices": ("ratio", "loss"),
            "doc": "when the wheel drives the motor: ratio (wheel torque efficiency N k_t i, "
            "as driving) | loss (the gear's loss opposes the power flow: N k_t i / "
            "efficiency; a held wheel creeps, see models/crabli/README.md)",
        },
    )
    rotor_inertia: float = field(
        default=1.03e-6,
        metadata={
            "min": 1e-9,
            "max": 1e-2,
            "doc": "motor rotor inertia, kg m^2 (at the wheel: gear_ratio^2 times it)",
        },
    )
    speed_kp: float = field(
        default=0.02,
        metadata={
            "min": 1e-5,
            "max": 10.0,
            "doc": "speed loop: current per motor-shaft rate error, A s/rad",
        },
    )
    speed_corner: float = field(
        default=20.0,
        metadata={
            "min": 0.0,
            "max": 100.0,  # the integral is explicit: corner x sim.timestep stays below 1
            "doc": "speed loop: integral over proportional gain, 1/s (0: P only)",
        },
    )

    @property
    def torque_per_amp(self) -> float:
        """Wheel torque per motor ampere, efficiency included: eta N k_t, N m/A."""
        return self.efficiency * self.gear_ratio * self.torque_constant

    @property
    def backdriven_torque_per_amp(self) -> float:
        """Wheel torque per motor ampere while the wheel drives the motor, N m/A."""
        n_kt = self.gear_ratio * self.torque_constant
        return n_kt / self.efficiency if self.backdrive == "loss" else self.torque_per_amp

    @property
    def stall_torque(self) -> float:
        """The largest wheel torque the current limit allows, N m."""
        return self.torque_per_amp * self.current_limit

    @property
    def no_load_speed(self) -> float:
        """The wheel's top speed at full voltage without load: V / (k_t N), rad/s."""
        return self.voltage / (self.torque_constant * self.gear_ratio)

    @property
    def wheel_kp(self) -> float:
        """The speed loop's proportional gain at the wheel: eta N^2 k_t kp, N m s/rad."""
        return self.torque_per_amp * self.gear_ratio * self.speed_kp

    @property
    def wheel_ki(self) -> float:
        """The speed loop's integral gain at the wheel, N m/rad."""
        return self.wheel_kp * self.speed_corner

    @property
    def reflected_inertia(self) -> float:
        """The rotor's inertia seen at the wheel: N^2 J, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def mechanical_time_constant(self) -> float:
        """The motor's R J / k_t^2, s: how fast back-EMF alone stops the bare rotor."""
        return self.resistance * self.rotor_inertia / self.torque_constant**2


@dataclass(frozen=True)
class RoverConfig:
    speed: float = field(default=0.03, metadata={"min": 0.001, "max": 0.5, "doc": "m/s"})
    start_x: float = field(
        default=0.0, metadata={"min": -0.5, "max": 50.0, "doc": "middle wheel x, m"}
    )
    start_jitter: float = field(
        default=0.01,
        metadata={
            "min": 0.0,
            "max": 0.1,
            "doc": "the start x is drawn uniformly within "
            "+-start_jitter from the run seed (a rover placed by hand), m",
        },
    )
    drive: DriveConfig = field(default_factory=DriveConfig)
    suspension: str = field(
        default="parallel",
        metadata={
            "choices": ("parallel", "hinge"),
            "doc": "side and rear bogies: parallelogram linkages (the rover's design) or "
            "plain hinges above the axles (the first model)",
        },
    )
    # The mass distribution, which batteries and payload placed by hand make uncertain
    # ([randomize]); NaN: the rover model's own value (scene.rover_model.chassis_inertial).
    chassis_mass: float = field(
        default=math.nan,
        metadata={
            "min": 0.5,
            "max": 50.0,
            "doc": "the chassis body's mass, kg (its inertia scales with it)",
        },
    )
    chassis_com_x: float = field(
        default=math.nan,
        metadata={
            "min": -0.2,
            "max": 0.2,
            "doc": "the chassis center of mass x in the chassis frame (ahead of the middle "
            "axle), m; within the chassis box",
        },
    )

    def resolved(self) -> RoverConfig:
        """The model's own chassis values filled in, for the resolved scenario file."""
        mass, com_x = rover_model.chassis_inertial()
        return dataclasses.replace(
            self,
            chassis_mass=mass if math.isnan(self.chassis_mass) else self.chassis_mass,
            chassis_com_x=com_x if math.isnan(self.chassis_com_x) else self.chassis_com_x,
        )


SHIPPED_CONTROLLERS = ("fixed", "smac", "oracle", "torque_dist", "torque_dist_smac", "rtc")
# The shipped controllers that take the SMAC estimate: their runs always run the estimator.
ESTIMATING = ("smac", "torque_dist_smac")
# A user controller: MODULE:FACTORY, MODULE a dotted module name (rover_sim.sim.controllers).
_USER_CONTROLLER = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")


def is_controller_type(text: str) -> bool:
    """A shipped controller's name, or the form MODULE:FACTORY (not imported here)."""
    return text in SHIPPED_CONTROLLERS or _USER_CONTROLLER.fullmatch(text) is not None


@dataclass(frozen=True)
class ControllerConfig:
    type: str = field(
        default="fixed",
        metadata={
            "doc": "fixed | smac | oracle | torque_dist | torque_dist_smac | rtc, or "
            "MODULE:FACTORY (docs/CONTROLLERS.md)"
        },
    )
    rate: float = field(default=50.0, metadata={"min": 1.0, "max": 1000.0, "doc": "Hz"})
    estimator: bool = field(
        default=True,
        metadata={"doc": "run the SMAC estimator as an observer beside fixed and oracle"},
    )
    max_factor: float = field(
        default=3.0,
        metadata={
            "min": 1.0,
            "max": 100.0,
            "doc": "smac/oracle commands are clipped to [0, max_factor * speed / r]",
        },
    )
    face_angle: float = field(
        default=1.0472,
        metadata={
            "min": 0.0,
            "max": 1.5708,
            "doc": "oracle: on a face steeper than this "
            "(rad) the front wheel is pushed, the middle wheel sets the speed",
        },
    )
    ground_speed: bool = field(
        default=False,
        metadata={
            "doc": "smac: on faces steeper than face_angle once profiled, or where the "
            "measured ground speed says the rover is held, the middle-wheel speed "
            "reference (the oracle's rule)"
        },
    )
    heading_hold: bool = field(
        default=True,
        metadata={
            "doc": "every controller's commands (and an env's actions) get a left/right "
            "correction that holds the heading, from the integrated IMU yaw rate "
            "(smac.heading)"
        },
    )
    heading_gain: float = field(
        default=2.0,
        metadata={
            "min": 0.0,
            "max": 20.0,
            "doc": "heading hold: the yaw return rate for ideal skid steering, 1/s",
        },
    )
    heading_deadband: float = field(
        default=0.005,
        metadata={
            "min": 0.0,
            "max": 0.5,
            "doc": "heading hold: the yaw up to which nothing is corrected, rad (10 times "
            "what the default gyro noise integrates to over a 40 s run)",
        },
    )

    def __post_init__(self) -> None:
        if not is_controller_type(self.type):
            shipped = ", ".join(repr(c) for c in SHIPPED_CONTROLLERS)
            raise ValueError(
                f"type: expected one of {shipped} or MODULE:FACTORY, got {self.type!r}"
            )


@dataclass(frozen=True)
class SimConfig:
    timestep: float = field(default=0.002, metadata={"min": 1e-4, "max": 0.01, "doc": "physics, s"})
    settle_time: float = field(
        default=0.5, metadata={"min": 0.0, "max": 10.0, "doc": "wheels held still before t = 0, s"}
    )
    # Short runs for searches (studies' [search]): a run that has shown its outcome ends.
    stop_when_crossed: bool = field(
        default=False,
        metadata={
            "doc": "end the run once both back wheels have cleared their side's obstacle "
            "(success's crossing, SPEC section 5)"
        },
    )
    stop_when_stalled: float = field(
        default=0.0,
        metadata={
            "min": 0.0,
            "max": 100.0,
            "doc": "end the run once the chassis moved less than 5 mm while the command "
            "asked for this travel, m (0: never)",
        },
    )


@dataclass(frozen=True)
class SensorConfig:
    """Measurement noise, drawn from the run's seeded generator."""

    pitch_noise: float = field(
        default=0.001, metadata={"min": 0.0, "max": 0.5, "doc": "IMU pitch sigma, rad"}
    )
    bogie_noise: float = field(
        default=0.001, metadata={"min": 0.0, "max": 0.5, "doc": "bogie angle sigma, rad"}
    )
    roll_noise: float = field(
        default=0.001,
        metadata={
            "min": 0.0,
            "max": 0.5,
            "doc": "IMU roll sigma, rad (the same attitude solution as the pitch)",
        },
    )
    yaw_rate_noise: float = field(
        default=5e-4,
        metadata={
            "min": 0.0,
            "max": 1.0,
            "doc": "IMU yaw-rate sigma per reading, rad/s (a MEMS gyro's 0.005 deg/s/sqrt(Hz) "
            "over the 25 Hz of a 50 Hz control rate)",
        },
    )
    encoder_ticks: int = field(
        default=4096, metadata={"min": 0, "max": 1 << 24, "doc": "ticks per wheel turn; 0: ideal"}
    )
    rate_noise: float = field(
        default=0.0, metadata={"min": 0.0, "max": 10.0, "doc": "encoder rate sigma, rad/s"}
    )
    dropout: float = field(
        default=0.0, metadata={"min": 0.0, "max": 1.0, "doc": "probability that a reading is NaN"}
    )
    # The optical ground-speed sensor (rover_sim.sim.ground_speed, where the defaults are cited).
    ground_speed: bool = field(
        default=False, metadata={"doc": "an optical ground-speed sensor under the chassis"}
    )
    ground_speed_x: float = field(
        default=0.0,
        metadata={"min": -0.3, "max": 0.3, "doc": "its mount x in the chassis frame, m"},
    )
    ground_speed_z: float = field(
        default=0.0,
        metadata={
            "min": -0.1,
            "max": 0.1,
            "doc": "its mount z in the chassis frame, m (0: the bottom of the chassis box)",
        },
    )
    ground_speed_height: float = field(
        default=0.0,
        metadata={
            "min": 0.0,
            "max": 1.0,
            "doc": "nominal height over the ground, m; 0: calibrated in place (its height "
            "at rest at the start)",
        },
    )
    ground_speed_cpi: float = field(
        default=100.0,
        metadata={"min": 1.0, "max": 20000.0, "doc": "counts per inch at the nominal height"},
    )
    ground_speed_fps: float = field(
        default=126.0, metadata={"min": 1.0, "max": 20000.0, "doc": "frame rate, 1/s"}
    )
    ground_speed_max_flow: float = field(
        default=7.4,
        metadata={
            "min": 0.01,
            "max": 1000.0,
            "doc": "fastest trackable flow, rad/s (speed over height); faster loses tracking",
        },
    )
    ground_speed_noise: float = field(
        default=0.03,
        metadata={"min": 0.0, "max": 1.0, "doc": "multiplicative noise std per reading"},
    )
    ground_speed_depth: float = field(
        default=0.3,
        metadata={
            "min": 0.01,
            "max": 10.0,
            "doc": "focus: quality falls by exp(-1/2) at |ln(height / nominal)| = depth",
        },
    )
    ground_speed_quality_noise: float = field(
        default=0.1,
        metadata={"min": 0.0, "max": 1.0, "doc": "relative std of the quality per reading"},
    )
    ground_speed_threshold: float = field(
        default=0.1,
        metadata={
            "min": 0.0,
            "max": 1.0,
            "doc": "below this quality (fraction of full scale) it reports zero motion",
        },
    )
    ground_speed_texture: float = field(
        default=1.0,
        metadata={
            "min": 0.0,
            "max": 10.0,
            "doc": "factor on the ground materials' texture (1: the presets')",
        },
    )
    ground_speed_dropout: float = field(
        default=0.0,
        metadata={"min": 0.0, "max": 1.0, "doc": "probability per reading of no reading"},
    )


@dataclass(frozen=True)
class CameraConfig:
    """The side camera of the optical ground truth (paper section 3.2)."""

    # Even sizes: the video is yuv420 (chroma at half resolution). Below 240 x 180 px, or
    # taller than wide, the checkerboard calibration does not find its board in enough views.
    width: int = field(
        default=1280, metadata={"min": 240, "max": 4096, "multiple": 2, "doc": "px, >= height"}
    )
    height: int = field(default=720, metadata={"min": 180, "max": 4096, "multiple": 2, "doc": "px"})
    distance: float = field(
        default=1.35, metadata={"min": 0.2, "max": 10.0, "doc": "from the left wheel plane, m"}
    )
    fps: float = field(default=25.0, metadata={"min": 1.0, "max": 240.0, "doc": "frames/s"})
    px_per_cm: float = field(
        default=5.75,
        metadata={
            "min": 0.5,
            "max": 50.0,
            "doc": "on the wheel plane at 720 px image height; sets fovy",
        },
    )
    # A webcam's imperfections (rover_sim.optics.imaging, which cites each default's source): every
    # effect is off unless its switch or `realistic` is on; its parameters apply then.
    realistic: bool = field(default=False, metadata={"doc": "every effect below on"})
    distortion: bool = field(default=False, metadata={"doc": "Brown-Conrady lens distortion"})
    k1: float = field(default=-0.12, metadata={"min": -1.0, "max": 1.0, "doc": "radial, OpenCV"})
    k2: float = field(default=0.03, metadata={"min": -1.0, "max": 1.0, "doc": "radial, OpenCV"})
    p1: float = field(default=0.001, metadata={"min": -0.05, "max": 0.05, "doc": "tangential"})
    p2: float = field(default=-0.0005, metadata={"min": -0.05, "max": 0.05, "doc": "tangential"})
    motion_blur: bool = field(default=False, metadata={"doc": "finite exposure"})
    shutter: float = field(
        default=0.5, metadata={"min": 0.01, "max": 1.0, "doc": "exposure / frame period"}
    )
    blur_step: float = field(
        default=0.5,
        metadata={"min": 0.05, "max": 10.0, "doc": "px of image motion per blur sub-frame"},
    )
    noise: bool = field(default=False, metadata={"doc": "Bayer sensor: shot and read noise"})
    full_well: float = field(
        default=4300.0, metadata={"min": 10.0, "max": 1e6, "doc": "electrons a pixel holds"}
    )
    gain: float = field(
        default=4.0,
        metadata={"min": 1.0, "max": 64.0, "doc": "analog gain: full scale = full_well / gain"},
    )
    read_noise: float = field(
        default=1.7, metadata={"min": 0.0, "max": 1000.0, "doc": "electrons RMS"}
    )
    drift: bool = field(default=False, metadata={"doc": "auto exposure and white balance"})
    exposure_drift: float = field(
        default=0.1, metadata={"min": 0.0, "max": 1.0, "doc": "sigma of log exposure gain"}
    )
    white_balance_drift: float = field(
        default=0.03, metadata={"min": 0.0, "max": 1.0, "doc": "sigma of log red, blue gains"}
    )
    drift_time: float = field(
        default=5.0, metadata={"min": 0.01, "max": 1000.0, "doc": "correlation time, s"}
    )
    light: bool = field(default=False, metadata={"doc": "a moving, flickering lamp"})
    flicker: float = field(
        default=0.1, metadata={"min": 0.0, "max": 1.0, "doc": "lamp ripple, relative amplitude"}
    )
    flicker_hz: float = field(
        default=100.0, metadata={"min": 1.0, "max": 10000.0, "doc": "lamp ripple frequency"}
    )
    lamp_sway: float = field(
        default=0.5, metadata={"min": 0.0, "max": 10.0, "doc": "lamp travel along x, m"}
    )
    lamp_period: float = field(
        default=20.0, metadata={"min": 0.1, "max": 1000.0, "doc": "lamp sway period, s"}
    )
    compression: bool = field(default=False, metadata={"doc": "H.264, tracked after decoding"})
    bitrate: float = field(
        default=2.0, metadata={"min": 0.05, "max": 100.0, "doc": "Mbit/s of the webcam stream"}
    )


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the environment's default reward (``rover_sim.env``): per control step,
    the middle wheels' forward progress (m) minus ``slip`` times the slip distance (m)
    minus ``energy`` times the motors' energy (J)."""

    slip: float = field(
        default=1.0, metadata={"min": 0.0, "max": 1000.0, "doc": "per m of slip distance"}
    )
    energy: float = field(
        default=0.01, metadata={"min": 0.0, "max": 1000.0, "doc": "m of progress per J"}
    )


# [randomize] (SPEC section 10): validated and drawn by rover_sim.scene.randomize.
@dataclass(frozen=True)
class Spread:
    """One entry: the uniform half-width of a dotted scenario ``key``, absolute (in the
    key's units) or, if ``relative``, in percent of the resolved value (so nothing around
    0: ``--set rover.drive.speed_corner=0`` keeps a P-only drive P-only)."""

    key: str
    half_width: float
    relative: bool

    def width(self, base: float) -> float:
        """The absolute half-width around ``base``, in the key's units."""
        return abs(base) * self.half_width / 100.0 if self.relative else self.half_width

    def text(self) -> float | str:
        """As a table writes it: a number, or ``"N%"``."""
        if not self.relative:
            return self.half_width
        width = self.half_width
        return f"{int(width)}%" if width.is_integer() else f"{width!r}%"


@dataclass(frozen=True)
class Randomize:
    """A validated ``[randomize]`` table: the switch and the entries, sorted by key."""

    enabled: bool = True
    spreads: tuple[Spread, ...] = ()

    def table(self) -> dict[str, Any]:
        """The table as the resolved scenario file writes it (quoted dotted keys)."""
        return {"enabled": self.enabled} | {s.key: s.text() for s in self.spreads}


@dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    seed: int
    terrain: Terrain | Sides  # [terrain] (both sides), or [terrain.left] and [terrain.right]
    ground: GroundConfig
    rover: RoverConfig
    controller: ControllerConfig
    sim: SimConfig
    sensors: SensorConfig
    estimator: EstimatorParams
    camera: CameraConfig
    description: str = ""
    reward: RewardConfig = field(default_factory=RewardConfig)
    # [randomize]: what each seed draws; None: no table, not randomized.
    randomize: Randomize | None = None

    @property
    def control_dt(self) -> float:
        return 1.0 / self.controller.rate

    @property
    def side_terrains(self) -> tuple[Terrain, Terrain]:
        """The terrain under the (left, right) wheels."""
        t = self.terrain
        return (t.left, t.right) if isinstance(t, Sides) else (t, t)

    @property
    def substeps(self) -> int:
        """Physics steps per control step (checked to be an integer at load)."""
        return round(self.control_dt / self.sim.timestep)

    @property
    def n_control_steps(self) -> int:
        return int(round(self.duration * self.controller.rate))

    @property
    def runs_estimator(self) -> bool:
        """Whether a run has the SMAC estimator: asked for (``controller.estimator``, an
        observer beside any controller), or always under a controller that needs it
        (:data:`ESTIMATING`)."""
        return self.controller.estimator or self.controller.type in ESTIMATING


# The estimator's snapshots (belief and profile): rover_sim.sim.runner's EstimateLog
# keeps one every SNAPSHOT_DT.
SNAPSHOT_DT = 0.5  # s
# Top-level keys and their limits; the sections and their types.
TOP_LIMITS = {
    "name": {"min_length": 1, "max_length": 80},
    "description": {"max_length": 2000, "multiline": True},
    "duration": {"min": 0.01, "max": 3600.0},
    "seed": {"min": 0, "max": 2**31 - 1},
}
SECTIONS: dict[str, type] = {
    "ground": GroundConfig,
    "rover": RoverConfig,
    "controller": ControllerConfig,
    "sim": SimConfig,
    "sensors": SensorConfig,
    "estimator": EstimatorParams,
    "camera": CameraConfig,
    "reward": RewardConfig,
}


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))
