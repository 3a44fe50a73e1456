"""The scene: terrain and ground material composed with the rover through PyMJCF.

The ground is the union of convex prisms, one per segment of the terrain's polyline, with
vertical sides and spanning the terrain's strip of the track (the full width, or one
side's half for ``[terrain.left]`` and ``[terrain.right]``): exactly the piecewise-linear
ground z(x), so the true wheel-center path of ``rover_sim.scene.terrain`` is exact for it.
Flat segments are boxes; sloped ones are 8-vertex convex meshes. A heightmap is a MuJoCo
hfield over its rectangle (in a side's strip, its rows on that side), with flat boxes at
z = 0 before and beside it, and after it a second hfield that carries its last column's
heights on to the track's end. Each side's ground polyline (:class:`Track`) is the upper
envelope of the ground under that side's wheel footprints, the shape its true
wheel-center path is taken from.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

from rover_sim.scene import camera, names, readouts
from rover_sim.scene.config import Scenario, ScenarioError
from rover_sim.scene.materials import Material
from rover_sim.scene.rover_model import MODEL_PATH
from rover_sim.scene.terrain import HeightmapTerrain, Sides, Terrain

TRACK_HALF_WIDTH = 0.5  # m, wider than the rover's wheels (0.18 + 0.025)
GROUND_DEPTH = 0.1  # m below the lowest ground point
TRACK_BEHIND = 1.0  # m of track behind the rover's start
TRACK_AHEAD = 1.0  # m of track beyond the farthest point the rover can reach


def track_extent(scenario: Scenario) -> tuple[float, float]:
    """x range of the built ground, m."""
    x0 = scenario.rover.start_x
    reach = x0 + 1.5 * scenario.rover.speed * scenario.duration + TRACK_AHEAD
    return x0 - TRACK_BEHIND, max(reach, scenario.terrain.span(scenario.seed)[1] + TRACK_AHEAD)


@functools.cache
def wheel_bands() -> tuple[tuple[float, float], tuple[float, float]]:
    """y range (m) that the (left, right) wheels' colliders cover across their width, with
    the rover at rest on the track's center line (chassis frame = world, y left)."""
    rover = load_rover()
    model = mujoco.MjModel.from_xml_string(rover.to_xml_string(), rover.get_assets())
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    bands = []
    for wheels in (names.WHEEL_JOINTS[:3], names.WHEEL_JOINTS[3:]):
        geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, w) for w in wheels]
        y = data.geom_xpos[geoms, 1]
        half = model.geom_size[geoms, 1]  # a cylinder's half-height, along its axle
        bands.append((float((y - half).min()), float((y + half).max())))
    return bands[0], bands[1]


@dataclass(frozen=True)
class Track:
    """The ground of one run, built once from its scenario (:func:`build_track`) and handed
    to what needs it: the scene's prisms and the camera's placement (:func:`build`), the
    simulation's wheel-center paths and soil, calibration. ``extent``: the x range of the
    built ground, m; ``grounds``: the (left, right) ground polylines (N, 2) over it, under
    each side's wheels: each side's terrain, for a heightmap the upper envelope of its rows
    under the wheels (``Terrain.section``)."""

    extent: tuple[float, float]
    grounds: tuple[np.ndarray, np.ndarray]


def build_track(scenario: Scenario) -> Track:
    """The scenario's :class:`Track`."""
    lo, hi = extent = track_extent(scenario)
    grounds = tuple(
        terrain.polyline(lo, hi, scenario.seed, band)
        for terrain, band in zip(scenario.side_terrains, wheel_bands())
    )
    return Track(extent, grounds)


def load_rover(rover_config=None) -> mjcf.RootElement:
    """The rover alone, ready to attach: its free joint moves to the attachment frame.
    ``rover_config`` (a scenario's ``[rover]``) selects the suspension, sets from its
    ``[rover.drive]`` the wheel servos' gain (the drive's proportional gain at the wheel)
    and the wheels' armature (the rotor's inertia through the gear; the rest of the drive
    lives in ``rover_sim.sim.motors``), and the chassis mass and center-of-mass x where
    given."""
    rover = mjcf.from_path(str(MODEL_PATH))
    if rover_config is not None:
        drive = rover_config.drive
        rover.find("default", "motor").velocity.kv = drive.wheel_kp
        rover.find("default", "wheel_hinge").joint.armature = drive.reflected_inertia
        if rover_config.suspension == "hinge":
            _plain_hinges(rover)
        _set_chassis_inertial(rover, rover_config.chassis_mass, rover_config.chassis_com_x)
    rover.model = names.PREFIX.rstrip("/")
    rover.find("body", names.CHASSIS).freejoint.remove()
    for key in list(rover.keyframe.key):
        key.remove()
    return rover


def _set_chassis_inertial(rover: mjcf.RootElement, mass: float, com_x: float) -> None:
    """The chassis inertial's ``mass`` (kg) and center-of-mass ``com_x`` (m, chassis
    frame); NaN keeps the model's. A different mass is the same box heavier or lighter: its
    inertia about the center of mass scales with it; a moved center keeps that inertia."""
    inertial = rover.find("body", names.CHASSIS).inertial
    if not math.isnan(mass):
        inertial.diaginertia = np.asarray(inertial.diaginertia) * (mass / inertial.mass)
        inertial.mass = mass
    if not math.isnan(com_x):
        inertial.pos = [com_x, *inertial.pos[1:]]


def _plain_hinges(rover: mjcf.RootElement) -> None:
    """Turn the parallelogram bogies into the first model's plain hinges: each carrier is
    welded to its bar (the wheels and their motors ride on the bogie), each upper link is
    removed and its mass added to its bar, and each bar's joint moves to the bogie's
    ``hinge_*`` site, above the axles. Wheel positions, masses and names are unchanged."""
    for coupling in list(rover.equality.joint):
        joint, bar = coupling.joint1, coupling.joint2.parent
        if joint.parent.parent is bar:  # a carrier
            joint.remove()
        else:  # the upper link, pivoting on the chassis
            bar.geom[0].mass += sum(g.mass for g in joint.parent.geom)
            joint.parent.remove()
        coupling.remove()
    for bogie in names.BOGIES:
        bar = rover.find("body", bogie)
        bar.joint[0].pos = rover.find("site", bogie.replace("bogie", "hinge")).pos


def segment_kinds(ground: np.ndarray) -> list[str | None]:
    """Per segment of a ground polyline: "ground" (flat at the start level), "obstacle",
    or None for a vertical wall (the sides of its neighbours form it)."""
    level = ground[0, 1]
    return [
        None if xb - xa < 1e-9 else "ground" if za == zb == level else "obstacle"
        for (xa, za), (xb, zb) in zip(ground[:-1], ground[1:])
    ]


def soil_segments(scenario: Scenario, ground: np.ndarray) -> np.ndarray:
    """(N − 1,) bool: which segments of the ground polyline are soil, those whose material
    (the ground's or the obstacle's) has a soil model. Walls never are; a wall rising onto
    soil is a ScenarioError, since the soil model has no side faces for a wheel to climb."""
    soil = {
        "ground": scenario.ground.surface().soil is not None,
        "obstacle": scenario.ground.obstacle_surface().soil is not None,
        None: False,
    }
    kinds = segment_kinds(ground)
    mask = np.array([soil[k] for k in kinds], dtype=bool)
    for i, kind in enumerate(kinds):
        if kind is None and ground[i + 1, 1] != ground[i, 1]:
            upper = i + 1 if ground[i + 1, 1] > ground[i, 1] else i - 1
            if 0 <= upper < len(mask) and mask[upper]:
                raise ScenarioError(
                    f"{scenario.name}: ground: a vertical wall at x = {ground[i, 0]:.3f} m "
                    "rises onto soil, which the soil model cannot climb; give the obstacle a "
                    "rigid ground.obstacle_material (brick, stone, wood)"
                )
    return mask


def _strips(
    scenario: Scenario, track: Track
) -> list[tuple[str, Terrain, tuple[float, float], np.ndarray]]:
    """(name prefix, terrain, y range, ground polyline) of each strip of the track."""
    w = TRACK_HALF_WIDTH
    left, right = track.grounds
    if isinstance(scenario.terrain, Sides):
        return [
            ("left_", scenario.terrain.left, (0.0, w), left),
            ("right_", scenario.terrain.right, (-w, 0.0), right),
        ]
    return [("", scenario.terrain, (-w, w), left)]


def add_surface(
    arena: mjcf.RootElement,
    scenario: Scenario,
    track: Track,
    wheels: tuple[str, ...] = tuple(names.scoped(w) for w in names.WHEEL_JOINTS),
) -> None:
    """The ground's prisms and hfields along the ``track``. Rigid segments are world geoms;
    soil segments go in a static body ``soil`` whose contacts with the ``wheels`` bodies are
    excluded (the wheel–soil model acts there instead), while the chassis still meets them."""
    strips = _strips(scenario, track)
    lowest = [
        t.heights().min() if isinstance(t, HeightmapTerrain) else g[:, 1].min()
        for _, t, _, g in strips
    ]
    base_z = min(min(lowest), 0.0) - GROUND_DEPTH
    surfaces = {
        "ground": scenario.ground.surface(),
        "obstacle": scenario.ground.obstacle_surface(),
    }
    for kind, mat in surfaces.items():
        arena.default.add("default", dclass=kind).geom.set_attributes(**_geom_params(mat))
    soil = [soil_segments(scenario, g) for _, _, _, g in strips]
    soil_body = None
    if any(mask.any() for mask in soil):
        soil_body = arena.worldbody.add("body", name="soil")
        for wheel in wheels:
            arena.contact.add("exclude", body1="soil", body2=wheel)
    for (prefix, terrain, ys, ground), mask in zip(strips, soil):
        if isinstance(terrain, HeightmapTerrain):
            _add_heightmap(arena, f"terrain_{prefix}", terrain, ys, ground, base_z)
            continue
        kinds = segment_kinds(ground)
        for i, segment in enumerate(zip(ground[:-1], ground[1:])):
            if kinds[i] is not None:
                parent = soil_body if mask[i] else arena.worldbody
                _add_prism(arena, parent, f"terrain_{prefix}{i}", kinds[i], segment, ys, base_z)


def _add_prism(arena, parent, name: str, kind: str, segment, ys, base_z: float) -> None:
    """The prism under one ground segment ((xa, za), (xb, zb)), across y in ``ys``, down
    to ``base_z``: a box if it is flat, else a convex mesh."""
    (xa, za), (xb, zb) = segment
    (ya, yb) = ys
    if za == zb:
        parent.add(
            "geom",
            name=name,
            dclass=kind,
            type="box",
            size=[(xb - xa) / 2, (yb - ya) / 2, (za - base_z) / 2],
            pos=[(xa + xb) / 2, (ya + yb) / 2, (za + base_z) / 2],
        )
        return
    verts = [(x, y, z) for x, ztop in ((xa, za), (xb, zb)) for y in ys for z in (base_z, ztop)]
    arena.asset.add("mesh", name=name, vertex=np.ravel(verts))
    parent.add("geom", name=name, dclass=kind, type="mesh", mesh=name)


def _add_heightmap(
    arena, name: str, terrain: HeightmapTerrain, ys, ground: np.ndarray, base_z: float
) -> None:
    """The map's rows within the strip ``ys`` as an hfield (the obstacle's material), its
    last column carried on as a second hfield to the end of the strip's ``ground``
    polyline, and flat ground at z = 0 before it and beside both where the strip is
    wider than the map."""
    h = terrain.heights()
    ny = h.shape[0]
    y = np.linspace(-terrain.width / 2, terrain.width / 2, ny)
    rows = slice(None)
    if ys[0] >= 0.0 or ys[1] <= 0.0:  # one side's strip: the map's rows on that side
        middle = (ny - 1) // 2  # y = 0 (ny is odd in a side table: Scenario checks it)
        rows = slice(middle, None) if ys[0] >= 0.0 else slice(0, middle + 1)
    h, y = h[rows], y[rows]
    x0, x1, end = terrain.x0, terrain.x0 + terrain.length, ground[-1, 0]
    _add_hfield(arena, name, h, (x0, x1), y, base_z)
    # Beyond the map its last column goes on: a map that ends at z = 0 ends on the flat
    # ground (boxes, as around it), any other a second hfield of that column to the end.
    after = (x1, end) if np.any(h[:, -1] != 0) else (x1, x1)
    if after[1] - after[0] > 1e-9:
        _add_hfield(arena, f"{name}_beyond", h[:, [-1, -1]], after, y, base_z)
    flat = [((ground[0, 0], 0.0), (x0, 0.0), ys), ((after[1], 0.0), (end, 0.0), ys)]
    flat += [((x0, 0.0), (after[1], 0.0), side) for side in ((ys[0], y[0]), (y[-1], ys[1]))]
    for i, (a, b, side) in enumerate(flat):
        if b[0] - a[0] > 1e-9 and side[1] - side[0] > 1e-9:
            _add_prism(arena, arena.worldbody, f"{name}flat_{i}", "ground", (a, b), side, base_z)


def _add_hfield(arena, name: str, h: np.ndarray, xs, y: np.ndarray, base_z: float) -> None:
    """Heights ``h`` (rows at ``y``, columns evenly from xs[0] to xs[1]) as an hfield geom
    of the obstacle's material, solid down to ``base_z``."""
    low, top = float(h.min()), float(np.ptp(h))
    # MuJoCo scales the elevation to [0, 1] and reads its first row as the largest y.
    arena.asset.add(
        "hfield",
        name=name,
        nrow=h.shape[0],
        ncol=h.shape[1],
        size=[(xs[1] - xs[0]) / 2, (y[-1] - y[0]) / 2, max(top, 1e-6), low - base_z],
        elevation=np.flipud(h - low).ravel() if top > 0 else np.zeros(h.size),
    )
    arena.worldbody.add(
        "geom",
        name=name,
        dclass="obstacle",
        type="hfield",
        hfield=name,
        pos=[(xs[0] + xs[1]) / 2, (y[0] + y[-1]) / 2, low],
    )


def _geom_params(mat: Material) -> dict:
    return {
        "contype": 0,
        "conaffinity": 1,
        "priority": 1,
        "condim": mat.condim,
        "friction": [mat.friction, 0.005, mat.rolling],
        "solref": list(mat.solref),
        "solimp": list(mat.solimp),
        "rgba": list(mat.rgba),
    }


def build(scenario: Scenario, track: Track | None = None) -> mjcf.RootElement:
    """The scene for a scenario, with the rover attached at the origin of its free joint;
    ``track``: the scenario's, if already built (default: built here)."""
    track = build_track(scenario) if track is None else track
    arena = mjcf.RootElement(model="scene")
    arena.compiler.angle = "radian"
    arena.option.timestep = scenario.sim.timestep
    arena.option.integrator = "implicitfast"
    # Soft contacts make friction soft too: wheels would creep under small traction.
    # Elliptic cones with impratio > 1 stiffen friction relative to the (soft) normal.
    arena.option.cone = "elliptic"
    arena.option.impratio = 10
    arena.visual.headlight.ambient = [0.4, 0.4, 0.4]
    arena.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    arena.worldbody.add(
        "light", pos=[0, -1, 3], dir=[0, 0.3, -1], directional=True, castshadow=False
    )
    add_surface(arena, scenario, track)
    rover = load_rover(scenario.rover)
    frame = arena.attach(rover)
    frame.add("freejoint", name=names.ROOT)
    _add_truth_sensors(arena, rover)
    camera.add_to_arena(arena, scenario, track.grounds[0])
    return arena


def _add_truth_sensors(arena: mjcf.RootElement, rover: mjcf.RootElement) -> None:
    """Ground-truth readouts (``readouts.TRUTH``), evaluated by MuJoCo with the rover's own
    sensors, so that one copy of ``sensordata`` per control step logs everything. They
    belong to the scene, not to the rover: no real rover has them."""
    for truth in readouts.TRUTH.values():
        for body, name in zip(truth.bodies, truth.sensors, strict=True):
            arena.sensor.add(
                truth.kind, name=name, objtype=truth.objtype, objname=rover.find("body", body)
            )
