"""The single-wheel test rig of SPEC section 8, as terramechanics laboratories use it.

One rover wheel (radius and width read from the compiled rover model) hangs from a
carriage on a vertical slide, loaded by its own weight plus a dead weight (default: a
sixth of the rover's weight) and free to sink. The carriage moves along x at a set speed
v while the wheel turns at v/(r(1 − s)) for each slip s of a sweep; both are stiff
velocity servos, so the drawbar pull is the force the carriage servo holds back and the
soil's torque is the one the wheel servo delivers (MuJoCo's actuator forces). Each slip is
held until drawbar pull, torque and sinkage stop changing. The ground is built by the
scene machinery of a run: the track's surface (``rover_sim.scene.arena.add_surface``), on
which the wheel's collision cylinder gets no contact with the soil, and the wheel–soil model
the rover's simulation builds (``rover_sim.sim.soil_forces.build``), applied every physics
step. Its loop is its own: its drives are MuJoCo's velocity servos and what it measures is
their force, where the rover's simulation runs the rover's wheel drives.

Outputs (``--out DIR``): ``rig.csv`` (one row per slip), ``rig.json`` (the resolved soil
table, wheel radius and width, load, speed), ``rig.png`` (drawbar pull over load and
sinkage against slip, the rig's steady states over the model's own curve).
"""

from __future__ import annotations

import csv
import functools
import io
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from rover_sim.scene import arena, materials, names, scenario_file, soil
from rover_sim.scene.config import RoverConfig, Scenario, ScenarioError
from rover_sim.scene.geometry import element_id, tyre_width
from rover_sim.sim import soil_forces
from rover_sim.sim.simulation import SimulationError
from rover_sim.studies import outputs

DEFAULT_SLIPS = tuple(round(0.1 * i, 1) for i in range(10))
DEFAULT_SPEED = RoverConfig().speed  # m/s, the rover's default speed (SPEC section 3)
WHEEL_BODY = "rig_wheel"
SETTLE_TIME = 1.0  # s at rest under the load before the carriage starts
STEADY_WINDOWS = (3, 60)  # least and most averaging windows per slip
WINDOW_TRAVEL = 0.01  # m of carriage travel per averaging window (at least 0.25 s)
# A slip is steady when successive window means differ by less than this: DP/W and
# torque over load times radius (both dimensionless), sinkage over radius.
STEADY_TOL = 2e-4
CARRIAGE_KV = 1e5  # N*s/m: holds the set speed within 0.1 % under the drawbar pull
WHEEL_KV = 1e3  # N*m*s/rad: holds the set rate within 0.1 % under the soil torque
CARRIAGE_MASS = 1.0  # kg; moves only along x, its weight rests on the slide
CSV_COLUMNS = (
    "slip_set",
    "slip",
    "dp_over_w",
    "sinkage_m",
    "torque_Nm",
    "load_N",
    "speed_mps",
    "model_dp_over_w",
    "model_torque_Nm",
    "steady",
    "hold_s",
)


@dataclass(frozen=True)
class Wheel:
    """A rover wheel as the compiled model has it: radius, width (m), mass (kg)."""

    radius: float
    width: float
    mass: float


@functools.cache
def rover_wheel() -> tuple[Wheel, float, float]:
    """The rover's front-left wheel, the rover's weight (N) and gravity (m/s²), from its
    compiled MJCF: the radius of the collision cylinder (the geom named as the wheel), the
    tyre width (:func:`~rover_sim.scene.geometry.tyre_width`), the wheel body's mass."""
    model = mujoco.MjModel.from_xml_path(str(arena.MODEL_PATH))
    body = element_id(model, mujoco.mjtObj.mjOBJ_BODY, names.WHEEL_JOINTS[0])
    collider = element_id(model, mujoco.mjtObj.mjOBJ_GEOM, names.WHEEL_JOINTS[0])
    chassis = element_id(model, mujoco.mjtObj.mjOBJ_BODY, names.CHASSIS)
    gravity = float(-model.opt.gravity[2])
    wheel = Wheel(
        radius=float(model.geom_size[collider][0]),
        width=tyre_width(model, body),
        mass=float(model.body_mass[body]),
    )
    return wheel, float(model.body_subtreemass[chassis]) * gravity, gravity


def rig_scenario(ground: str, overrides: list[str] = ()) -> Scenario:
    """The rig's scenario: flat ground of ``ground`` with ``--set`` overrides."""
    raw = {"name": "rig", "terrain": {"type": "flat"}, "ground": {"material": ground}}
    raw = scenario_file.apply_overrides(raw, overrides)
    scenario = scenario_file.from_dict(raw, "rig")
    if scenario.ground.surface().soil is None:
        soils = [n for n, m in materials.MATERIALS.items() if m.soil is not None]
        raise ScenarioError(
            f"rig: ground {ground!r} has no soil model; use one of {', '.join(soils)} "
            "or give a [ground.soil] table with --set ground.soil.KEY=VALUE"
        )
    return scenario


def checked_inputs(
    speed: float, load: float | None, slips: tuple[float, ...]
) -> tuple[float, float, tuple[float, ...]]:
    """(speed, load, slips) with the default load filled in; ScenarioError if one is bad."""
    wheel, weight, gravity = rover_wheel()
    load = weight / 6 if load is None else float(load)
    if not speed > 0:
        raise ScenarioError(f"rig: --speed must be positive, got {speed!r}")
    if not load > wheel.mass * gravity:
        raise ScenarioError(
            f"rig: --load {load:g} N is less than the wheel's own weight "
            f"({wheel.mass * gravity:.2f} N)"
        )
    if not slips or min(slips) < 0 or max(slips) > 0.95:
        raise ScenarioError(f"rig: --slips must lie in [0, 0.95], got {list(slips)}")
    return float(speed), load, tuple(slips)


def rig_track(scenario: Scenario, length: float) -> arena.Track:
    """``length`` m of the scenario's flat ground (from 0.5 m behind the wheel's start),
    the same under both sides."""
    ground = scenario.terrain.polyline(-0.5, length, seed=scenario.seed)
    return arena.Track((-0.5, length), (ground, ground))


def build(
    scenario: Scenario, track: arena.Track, wheel: Wheel, gravity: float, load: float
) -> mjcf.RootElement:
    """The rig's scene: the ``track``'s ground, the carriage, its vertical slide and the
    wheel (``load`` N with its hanger), touching the soil."""
    root = mjcf.RootElement(model="rig")
    root.compiler.angle = "radian"
    root.option.timestep = scenario.sim.timestep
    root.option.gravity = [0, 0, -gravity]  # the rover model's
    root.option.integrator = "implicitfast"  # the servos' gains are taken implicitly
    root.visual.headlight.ambient = [0.4, 0.4, 0.4]
    arena.add_surface(root, scenario, track, wheels=(WHEEL_BODY,))
    hanger_mass = load / gravity - wheel.mass
    carriage = root.worldbody.add("body", name="carriage", pos=[0, 0, wheel.radius])
    carriage.add("joint", name="carriage", type="slide", axis=[1, 0, 0])
    carriage.add(
        "geom",
        type="box",
        size=[0.02, 0.01, 0.01],
        pos=[0, 0, 0.1],
        mass=CARRIAGE_MASS,
        contype=0,
        conaffinity=0,
        rgba=[0.3, 0.35, 0.45, 1],
    )
    hanger = carriage.add("body", name="hanger")
    hanger.add("joint", name="sink", type="slide", axis=[0, 0, 1])
    hanger.add(
        "geom",
        type="capsule",
        fromto=[0, 0, 0, 0, 0, 0.1],
        size=[0.005],
        mass=hanger_mass,
        contype=0,
        conaffinity=0,
        rgba=[0.75, 0.45, 0.15, 1],
    )
    body = hanger.add("body", name=WHEEL_BODY)
    body.add("joint", name="spin", type="hinge", axis=[0, 1, 0])
    # Collision cylinder as on the rover (contype 1): the scene must keep it off the soil.
    body.add(
        "geom",
        type="cylinder",
        size=[wheel.radius, wheel.width / 2],
        zaxis=[0, 1, 0],
        mass=wheel.mass,
        contype=1,
        conaffinity=0,
        group=3,
    )
    body.add(
        "geom",
        type="cylinder",
        size=[wheel.radius, wheel.width / 2],
        zaxis=[0, 1, 0],
        mass=0,
        contype=0,
        conaffinity=0,
        rgba=[0.12, 0.12, 0.12, 1],
    )
    root.actuator.add("velocity", name="carriage", joint="carriage", kv=CARRIAGE_KV)
    root.actuator.add("velocity", name="spin", joint="spin", kv=WHEEL_KV)
    return root


@dataclass
class RigResult:
    scenario: Scenario
    wheel: Wheel
    load: float
    speed: float
    rows: list[dict]

    @property
    def soil(self) -> soil.SoilParams:
        return self.scenario.ground.surface().soil


def run(
    scenario: Scenario,
    speed: float = DEFAULT_SPEED,
    load: float | None = None,
    slips: tuple[float, ...] = DEFAULT_SLIPS,
) -> RigResult:
    """Sweep the slips on the scenario's soil; one steady state per slip."""
    speed, load, slips = checked_inputs(speed, load, slips)
    wheel, _, gravity = rover_wheel()
    dt = scenario.sim.timestep
    window = max(WINDOW_TRAVEL / speed, 0.25)  # s
    hold_max = STEADY_WINDOWS[1] * window
    length = speed * (SETTLE_TIME + len(slips) * hold_max) + 1.0
    track = rig_track(scenario, length)
    root = build(scenario, track, wheel, gravity, load)
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    data = mujoco.MjData(model)
    body = element_id(model, mujoco.mjtObj.mjOBJ_BODY, WHEEL_BODY)
    carriage = element_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "carriage")
    spin = element_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "spin")
    x_dof = model.jnt_dofadr[element_id(model, mujoco.mjtObj.mjOBJ_JOINT, "carriage")]
    w_dof = model.jnt_dofadr[element_id(model, mujoco.mjtObj.mjOBJ_JOINT, "spin")]
    forces = soil_forces.build(scenario, track.grounds[:1], model, np.array([body]), wheel.radius)
    params = forces.wheels.params
    r = wheel.radius
    warnings = data.warning.number.copy()

    def advance(seconds: float) -> np.ndarray:
        """Step ``seconds``; per step: DP, torque, sinkage, slip."""
        n = max(int(round(seconds / dt)), 1)
        out = np.empty((n, 4))
        for k in range(n):
            mujoco.mj_step1(model, data)
            forces.apply(data)
            mujoco.mj_step2(model, data)
            v, omega = data.qvel[x_dof], data.qvel[w_dof]
            out[k] = (
                -data.actuator_force[carriage],
                data.actuator_force[spin],
                forces.sinkage[0],
                soil.slip_ratio(omega * r, v),
            )
        if (data.warning.number > warnings).any():
            raise SimulationError(
                f"rig unstable at t = {data.time:.3f} s: MuJoCo warning "
                f"(sim.timestep = {dt:g} s, ground.soil.damping = {params.damping:g})"
            )
        return out

    advance(SETTLE_TIME)
    rows = []
    for s in slips:
        data.ctrl[carriage] = speed
        data.ctrl[spin] = speed / (r * (1.0 - s))
        means, steady, held = [], False, 0.0
        while not steady and len(means) < STEADY_WINDOWS[1]:
            chunk = advance(window)
            held += window
            means.append(chunk.mean(axis=0))
            if len(means) >= STEADY_WINDOWS[0]:
                a, b = means[-2], means[-1]
                change = np.abs(b - a) / np.array([load, load * r, r, 1.0])
                steady = bool(change[:3].max() < STEADY_TOL)
        pull, torque, sinkage, slip = means[-1]
        model_w, model_dp, model_t = soil.steady_wheel(params, r, wheel.width, sinkage, slip)
        rows.append(
            {
                "slip_set": s,
                "slip": slip,
                "dp_over_w": pull / load,
                "sinkage_m": sinkage,
                "torque_Nm": torque,
                "load_N": load,
                "speed_mps": speed,
                "model_dp_over_w": float(model_dp / model_w),
                "model_torque_Nm": float(model_t),
                "steady": steady,
                "hold_s": held,
            }
        )
    return RigResult(scenario, wheel, load, speed, rows)


def write(result: RigResult, out: Path) -> list[Path]:
    """rig.csv, rig.json and rig.png into ``out``."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in result.rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    paths = [out / "rig.csv", out / "rig.json", out / "rig.png"]
    outputs.write_atomic(paths[0], buf.getvalue().encode())
    outputs.write_atomic(
        paths[1],
        outputs.json_bytes(
            {
                "ground": result.scenario.ground.material,
                "soil": result.soil.as_table(),
                "wheel_radius": result.wheel.radius,
                "wheel_width": result.wheel.width,
                "load_N": result.load,
                "speed_mps": result.speed,
                "timestep_s": result.scenario.sim.timestep,
            }
        ),
    )
    outputs.write_atomic(paths[2], _figure(result))
    return paths


def _figure(result: RigResult) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p, w = result.soil, result.wheel
    slips = np.linspace(0.0, max(0.9, max(r["slip"] for r in result.rows)), 46)
    sink = np.array([soil.equilibrium_sinkage(p, w.radius, w.width, result.load, s) for s in slips])
    load, pull, _ = soil.steady_wheel(p, w.radius, w.width, sink, slips)
    rows = result.rows
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6.5), sharex=True)
    ax1.plot(slips, pull / load, color="tab:gray", label="model (SPEC 8 integrals)")
    ax1.plot(
        [r["slip"] for r in rows],
        [r["dp_over_w"] for r in rows],
        "o",
        color="tab:blue",
        label="rig, steady state",
    )
    ax1.axhline(0.0, color="black", lw=0.5)
    ax1.set_ylabel("drawbar pull / load")
    ax1.legend(loc="lower right")
    ax2.plot(slips, 1000 * sink, color="tab:gray", label="model")
    ax2.plot(
        [r["slip"] for r in rows],
        [1000 * r["sinkage_m"] for r in rows],
        "o",
        color="tab:blue",
        label="rig",
    )
    ax2.set_ylabel("sinkage (mm)")
    ax2.set_xlabel("slip")
    ax1.set_title(
        f"{result.scenario.ground.material}: wheel r = {1000 * w.radius:.0f} mm, "
        f"b = {1000 * w.width:.0f} mm, load {result.load:.2f} N, {100 * result.speed:g} cm/s",
        fontsize=10,
    )
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()
