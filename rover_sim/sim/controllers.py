"""Controller registry: the one place that builds the controller a scenario names.

A controller is any object with ``command(meas) -> (6,)`` wheel JOINT rates (rad/s,
positive rolling forward, in SPEC's wheel order ``smac.measurement.WHEELS``) and,
optionally, ``reset()``. One that sets ``mode = "torque"`` commands wheel torques (N m,
positive driving forward) instead, which the drives apply within their current and
voltage limits (``rover_sim.sim.motors``); ``mode = "rate"`` is the default. One that
sets ``needs_estimate = True`` is called ``command(meas, estimate)`` with the SMAC
estimate the run's estimator made from the same measurements.

``controller.type`` names a shipped controller (``fixed``, ``smac`` and the torque
controllers ``torque_dist``, ``torque_dist_smac`` and ``rtc`` of ``smac.traction`` see
only measurements; ``oracle`` reads the simulator's truth) or a user's ``MODULE:FACTORY``:
``FACTORY(scenario, geometry)`` returns the controller, ``geometry`` being the
:class:`~smac.geometry.RoverGeometry` read from the model. MODULE is imported from the
working directory and ``PYTHONPATH`` (docs/CONTROLLERS.md). Every controller, shipped or
not, comes wrapped in :class:`Checked`, so a command that is not six finite numbers
stops the run with one line naming the controller and the simulated time.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import signal
import sys
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from rover_sim.scene import names
from rover_sim.scene.config import Scenario, ScenarioError
from rover_sim.scene.geometry import read_masses, rover_geometry
from rover_sim.scene.terrain import SidePaths, WheelCenterPath
from rover_sim.sim.motors import MODES
from rover_sim.sim.oracle import OracleController
from rover_sim.sim.simulation import Simulation, SimulationError
from smac.control import Controller, FixedSpeedController, SmacController
from smac.estimator import Estimate, SmacEstimator
from smac.geometry import RoverGeometry
from smac.measurement import Measurement
from smac.statics import QuasiStatic
from smac.traction import (
    EkfAngles,
    KinematicAngles,
    ProfileAngles,
    SpeedLoop,
    TorqueDistribution,
    effective_mass,
)


class ControllerError(SimulationError):
    """A controller failed mid-run (bad command, or its code raised); the message names
    the controller and the simulated time."""


def make_estimator(scenario: Scenario, sim: Simulation, path: WheelCenterPath) -> SmacEstimator:
    """The estimator, started in the frame of the rover's start: its x where it was put
    down and the wheel-center height of ``path`` there (flat ground under the rover at a
    known height, SPEC section 4 step 1)."""
    z0 = float(path.height(sim.start_x)[0])
    return SmacEstimator(sim.geometry, scenario.estimator, sim.start_x, z0)


def _fixed(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    return FixedSpeedController(scenario.rover.speed, sim.geometry.wheel_radius)


def _smac(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    c = scenario.controller
    return SmacController(
        sim.geometry,
        scenario.rover.speed,
        scenario.control_dt,
        c.max_factor,
        c.ground_speed,
        c.face_angle,
    )


# The contact-angle sources take a link's wheels to roll (not to be held at a face) when
# both turn faster than this fraction of the commanded speed.
ROLLING = 0.5


def _torque_distribution(
    scenario: Scenario, sim: Simulation, angles, criterion: str = "traction"
) -> TorqueDistribution:
    """The quasi-static model's torque controllers (``smac.traction``) for this rover:
    its masses from the model, its drives' torque limit, and a speed loop whose
    proportional gain gives the mass the wheels accelerate (the rover's and the rotors')
    a 0.2 s time constant, its integral gain four times that per second."""
    model = QuasiStatic(sim.geometry, read_masses(sim.model, names.PREFIX))
    drive = scenario.rover.drive
    r = sim.geometry.wheel_radius
    kp = effective_mass(model.mass, drive.reflected_inertia, r) / 0.2  # N per m/s
    loop = SpeedLoop(scenario.rover.speed, r, kp, 4.0 * kp, 6.0 * drive.stall_torque / r)
    return TorqueDistribution(model, angles, loop, drive.stall_torque, criterion)


def _torque_dist(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    rolling = ROLLING * scenario.rover.speed
    return _torque_distribution(scenario, sim, KinematicAngles(sim.geometry, rolling))


def _torque_dist_smac(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    return _torque_distribution(scenario, sim, ProfileAngles(sim.geometry, scenario.rover.speed))


def _rtc(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    angles = EkfAngles(sim.geometry, scenario.control_dt, ROLLING * scenario.rover.speed)
    return _torque_distribution(scenario, sim, angles, "rtc")


def _oracle(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    c = scenario.controller
    return OracleController(
        sim, paths, scenario.rover.speed, scenario.control_dt, c.max_factor, c.face_angle
    )


CONTROLLERS: dict[str, Callable[[Scenario, Simulation, SidePaths], Controller]] = {
    "fixed": _fixed,
    "smac": _smac,
    "oracle": _oracle,
    "torque_dist": _torque_dist,
    "torque_dist_smac": _torque_dist_smac,
    "rtc": _rtc,
}


def _describe(err: BaseException) -> str:
    """One line for an exception from user code: type, message and where it was raised."""
    text = " ".join(str(err.msg if isinstance(err, SyntaxError) else err).split())
    where = ""
    if isinstance(err, SyntaxError) and err.filename:
        where = f" ({err.filename}:{err.lineno})"
    elif err.__traceback__ is not None:
        frame = traceback.extract_tb(err.__traceback__)[-1]
        where = f" ({frame.filename}:{frame.lineno})"
    return f"{type(err).__name__}: {text}{where}" if text else f"{type(err).__name__}{where}"


def _user_failure(err: BaseException) -> bool:
    """Whether an exception out of user code is that code's failure: any Exception;
    ``sys.exit()`` (exactly SystemExit: a worker's SIGTERM raises a subclass); a
    KeyboardInterrupt it raised itself, which it did when SIGINT does not raise one
    (under rover-sim SIGINT raises its own Interrupted)."""
    if isinstance(err, Exception) or type(err) is SystemExit:
        return True
    return (
        isinstance(err, KeyboardInterrupt)
        and signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    )


@contextlib.contextmanager
def _signals_kept() -> Iterator[None]:
    """Around user code: the handlers of SIGINT, SIGTERM and SIGALRM (the run's time
    limit) and the signal mask are put back after it, so a factory or command() that
    ignores or blocks them cannot leave the process (a sweep's parent, a run) unstoppable."""
    kept = (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)
    handlers = {s: signal.getsignal(s) for s in kept}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, ())
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for s, handler in handlers.items():
            if handler is not None and signal.getsignal(s) is not handler:
                signal.signal(s, handler)


def _shown(out: Any) -> str:
    """repr(out) on one line, at most 60 characters; a user's object whose repr raises is
    named by its type."""
    try:
        return " ".join(repr(out).split())[:60]
    except Exception:
        return f"a {type(out).__name__} object"


UNITS = {"rate": "wheel rates (rad/s)", "torque": "wheel torques (N m)"}  # by MODES


def as_command(out: Any, what: str = "command() returned", mode: str = "rate") -> np.ndarray:
    """A controller's output (or an action) as a fresh (6,) float array; ValueError
    starting with ``what`` and saying what is wrong unless it is six finite numbers (the
    wheel rates or torques of ``mode``)."""
    unit = UNITS[mode]
    try:
        # Real numbers only: float() of a complex array drops its imaginary part, and of
        # strings parses them, each silently.
        real = np.asarray(out).dtype.kind in "iuf"
        cmd = np.array(out, dtype=float) if real else None  # a copy: it may reuse its array
    # A user's object: its __array__, __len__ or __float__ may raise anything, and an int
    # beyond float range among floats overflows.
    except Exception:
        cmd = None
    if out is None or cmd is None or cmd.shape != (6,):
        got = f"shape {cmd.shape}" if out is not None and cmd is not None else _shown(out)
        raise ValueError(f"{what} {got}, expected 6 real {unit}")
    if not np.isfinite(cmd).all():
        raise ValueError(f"{what} non-finite {unit.split(' (')[0]} {np.round(cmd, 3).tolist()}")
    return cmd


class Checked:
    """A controller whose every command is checked (:func:`as_command`). Exceptions raised
    by a user controller's code become :class:`ControllerError`; a shipped controller's
    propagate unchanged (they are this project's bugs: tracebacks welcome). ``mode`` is
    the controller's (``"rate"`` unless it says otherwise)."""

    def __init__(self, controller: Any, name: str):
        self.controller, self.name = controller, name
        self.needs_estimate = bool(getattr(controller, "needs_estimate", False))
        self.mode = getattr(controller, "mode", "rate")
        self._user = name not in CONTROLLERS

    def reset(self) -> None:
        """The controller's ``reset()``, if it has one."""
        reset = getattr(self.controller, "reset", None)
        if callable(reset):
            reset()

    def command(self, meas: Measurement, estimate: Estimate | None = None) -> np.ndarray:
        """(6,) wheel joint rates, rad/s (or torques, N m, in torque mode), SPEC wheel
        order."""
        problem = self._checked(meas, estimate)
        if isinstance(problem, str):
            raise ControllerError(f"controller {self.name!r} at t = {meas.t:.3f} s: {problem}")
        return problem

    def _call(self, meas: Measurement, estimate: Estimate | None) -> Any:
        if self.needs_estimate:
            return self.controller.command(meas, estimate)
        return self.controller.command(meas)

    def _checked(self, meas: Measurement, estimate: Estimate | None) -> np.ndarray | str:
        """The checked command, or one line saying what is wrong with it."""
        if not self._user:
            out = self._call(meas, estimate)
        else:
            try:
                with _signals_kept():
                    out = self._call(meas, estimate)
            except BaseException as err:
                if not _user_failure(err):
                    raise
                return f"command() raised {_describe(err)}"
        try:
            return as_command(out, mode=self.mode)
        except ValueError as err:
            return str(err)


def _import_factory(name: str) -> Callable:
    module_name, _, attr = name.partition(":")
    cwd = os.getcwd()
    if "" not in sys.path and cwd not in sys.path:
        sys.path.insert(0, cwd)  # as `python -m` does; the console script does not
    try:
        with _signals_kept():
            module = importlib.import_module(module_name)
    except BaseException as err:
        if not _user_failure(err):
            raise
        missing = getattr(err, "name", None)  # ModuleNotFoundError: which module
        if (
            isinstance(err, ModuleNotFoundError)
            and missing is not None
            and ((module_name + ".").startswith(missing + "."))
        ):
            raise ScenarioError(
                f"controller {name!r}: no module {missing!r} in the working directory "
                f"({cwd}) or on PYTHONPATH"
            ) from None
        raise ScenarioError(
            f"controller {name!r}: importing {module_name}: {_describe(err)}"
        ) from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        what = "has no" if factory is None else "has a non-callable"
        raise ScenarioError(
            f"controller {name!r}: module {module_name} ({module.__file__}) {what} {attr!r}"
        )
    return factory


def _build_user(scenario: Scenario, geometry: RoverGeometry) -> Checked:
    name = scenario.controller.type
    factory = _import_factory(name)
    try:
        with _signals_kept():
            controller = factory(scenario, geometry)
    except BaseException as err:
        if not _user_failure(err):
            raise
        raise ScenarioError(f"controller {name!r}: the factory raised {_describe(err)}") from None
    if not callable(getattr(controller, "command", None)):
        raise ScenarioError(
            f"controller {name!r}: the factory returned {type(controller).__name__}, "
            "which has no command() method"
        )
    checked = Checked(controller, name)
    if checked.mode not in MODES:
        raise ScenarioError(
            f"controller {name!r}: mode {checked.mode!r}, expected one of {', '.join(MODES)}"
        )
    if checked.needs_estimate and not scenario.controller.estimator:
        raise ScenarioError(
            f"controller {name!r} needs the estimate (needs_estimate = True), but "
            "controller.estimator = false"
        )
    return checked


def make_controller(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Checked:
    """The controller ``scenario.controller.type`` names, for this simulation and its
    true wheel-center paths, one a side (which only the oracle reads). ScenarioError if a user
    controller cannot be built."""
    name = scenario.controller.type
    if name in CONTROLLERS:
        return Checked(CONTROLLERS[name](scenario, sim, paths), name)
    return _build_user(scenario, sim.geometry)


def at_rest() -> Measurement:
    """The measurement record of the rover standing still on flat ground at t = 0."""
    return Measurement(
        t=0.0, pitch=0.0, bogie=np.zeros(3), wheel_angle=np.zeros(6), wheel_rate=np.zeros(6)
    )


def check_controller(scenario: Scenario) -> None:
    """Before a run: build the scenario's user controller and ask it for one command on
    the rover at rest (:func:`at_rest`, with an estimate from a fresh estimator if it
    needs one); ScenarioError naming the controller if it cannot be built or its command
    is not six finite wheel rates (or torques). Shipped controllers are known good."""
    if scenario.controller.type in CONTROLLERS:
        return
    geometry = rover_geometry()
    controller = _build_user(scenario, geometry)
    meas = at_rest()
    estimate = None
    if controller.needs_estimate:
        x0, z0 = scenario.rover.start_x, geometry.wheel_radius  # the ground starts at z = 0
        estimate = SmacEstimator(geometry, scenario.estimator, x0, z0).update(meas)
    problem = controller._checked(meas, estimate)
    if isinstance(problem, str):
        raise ScenarioError(f"controller {controller.name!r}, on the rover at rest: {problem}")
