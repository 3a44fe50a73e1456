"""Issue 8's ground-truth figures, each checked against an independent computation, in one
run per scenario:

- slip distance from the encoder (joint) rate, as before, against the absolute wheel rate
  (SPEC section 5), against an independent measure that does not use the wheel-center
  path: the tangential velocity of each wheel's material point at its MuJoCo contacts;
- energy and slip integrated at the physics rate against sampling at the control rate;
- the P-only drive (rover.drive.speed_corner = 0) against the PI drive.

    python bench/bench_ground_truth.py [SCENARIO ...] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import mujoco
import numpy as np

from rover_sim.scene import config, scenario_file
from rover_sim.sim import metrics
from rover_sim.sim.controllers import make_controller
from rover_sim.sim.runner import ClosedLoop, command


class ContactSlipProbe:
    """Integral of |v . t| dt over each wheel's contacts: v the velocity of the wheel's
    material point at the contact, t the contact tangent in the wheel plane."""

    def __init__(self, sim):
        m = sim.model
        self.wheel_of_geom = {
            g: w
            for w, body in enumerate(sim.wheel_body)
            for g in range(m.body_geomadr[body], m.body_geomadr[body] + m.body_geomnum[body])
            if m.geom_contype[g]
        }
        self.slip = np.zeros(6)
        self._vel = np.zeros(6)

    def __call__(self, sim) -> None:
        m, d = sim.model, sim.data
        seen = set()
        for i in range(d.ncon):
            c = d.contact[i]
            g = c.geom1 if c.geom1 in self.wheel_of_geom else c.geom2
            w = self.wheel_of_geom.get(g)
            if w is None or w in seen:
                continue
            seen.add(w)  # one contact per wheel (a sphere touches at one point)
            body = m.geom_bodyid[g]
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, self._vel, 0)
            point = self._vel[3:] + np.cross(self._vel[:3], c.pos - d.xpos[body])
            n = c.frame[:3]
            tangent = np.array([n[2], 0.0, -n[0]]) / np.hypot(n[0], n[2])
            self.slip[w] += abs(point @ tangent) * m.opt.timestep


def measure(scenario: config.Scenario) -> dict:
    loop = ClosedLoop(scenario)
    sim = loop.sim
    probe = ContactSlipProbe(sim)
    sim.step_hooks.append(probe)
    controller = make_controller(scenario, sim, loop.paths)
    while not loop.done:
        loop.advance(command(controller, *loop.observe()))
    result = loop.result()
    r, dt = loop.sim.readouts(loop.log.sensordata), scenario.control_dt
    # The old figures: instants sampled at the control rate, slip from the encoder rate.
    v_joint, _ = metrics.slip_velocity(r.wheel_center, r.wheel_velocity, r.wheel_rate, loop.paths)
    v_abs, _ = metrics.slip_velocity(
        r.wheel_center, r.wheel_velocity, r.wheel_rate_world, loop.paths
    )
    sampled_energy = float(np.maximum(r.torque * r.wheel_rate, 0).sum() * dt)
    s = result.summary
    return {
        "success": s["success"],
        "slip_joint_sampled": float(np.abs(v_joint).sum() * dt),
        "slip_abs_sampled": float(np.abs(v_abs).sum() * dt),
        "slip_abs_physics": s["slip_distance_m"],
        "slip_contact": float(probe.slip.sum()),
        "energy_sampled": sampled_energy,
        "energy_physics": s["energy_J"],
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("scenarios", nargs="*", default=["hill_wood", "smooth_step_wood", "step_carpet"])
    p.add_argument("--set", action="append", default=[])
    args = p.parse_args()
    print(
        "| scenario | drive | controller | slip, encoder rate @50 Hz (m) | slip, absolute @50 Hz "
        "| slip, absolute @physics | slip, contact points @physics | energy @50 Hz (J) "
        "| energy @physics (J) | success |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        for drive, corner in (("P only", "0"), ("PI", None)):
            for controller in ("fixed", "smac"):
                overrides = [*args.set, f"controller.type={controller}"]
                if corner is not None:
                    overrides.append(f"rover.drive.speed_corner={corner}")
                m = measure(scenario_file.load(name, overrides))
                print(
                    f"| {name} | {drive} | {controller} | {m['slip_joint_sampled']:.3f} "
                    f"| {m['slip_abs_sampled']:.3f} | {m['slip_abs_physics']:.3f} "
                    f"| {m['slip_contact']:.3f} | {m['energy_sampled']:.2f} "
                    f"| {m['energy_physics']:.2f} | {m['success']} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
