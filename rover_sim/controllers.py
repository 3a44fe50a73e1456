"""Controller registry: builds the controller a scenario names for a simulation."""

from __future__ import annotations

from collections.abc import Callable

from rover_sim.scenario import Scenario
from rover_sim.simulation import Simulation
from smac.control import Controller, FixedSpeedController


def _fixed(scenario: Scenario, sim: Simulation) -> Controller:
    return FixedSpeedController(scenario.rover.speed, sim.geometry.wheel_radius)


CONTROLLERS: dict[str, Callable[[Scenario, Simulation], Controller]] = {
    "fixed": _fixed,
}


def make_controller(scenario: Scenario, sim: Simulation) -> Controller:
    return CONTROLLERS[scenario.controller.type](scenario, sim)
