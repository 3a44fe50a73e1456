"""The wheel drives (rover_sim.sim.motors) on the rover itself, its chassis held in the air,
against the motor's and gearhead's catalogue figures: maxon RE 25 12 V (118743) with a
GP 32 C 111:1 (3 stages, 70 %) under a 0.83 A current limit and a 12 V supply."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from rover_sim import cli
from rover_sim.scene import arena, names
from rover_sim.scene.config import DriveConfig, RoverConfig
from rover_sim.sim.motors import WheelDrive

# The catalogue's figures, written out here rather than read from DriveConfig.
TORQUE_CONSTANT = 0.0234  # N m/A
NO_LOAD_SPEED = 4860.0 * 2.0 * np.pi / 60.0  # rad/s at the motor, at 12 V
GEAR, EFFICIENCY = 111.0, 0.70
CURRENT_LIMIT = 0.83  # A
STEP = 0.002  # s, the physics step


class Rig:
    """The rover's model without its free joint: the chassis is welded to the world, the
    wheels turn in the air, each driven by its drive as in a run."""

    def __init__(self, drive: DriveConfig | None = None):
        config = RoverConfig(drive=drive or DriveConfig())
        root = arena.load_rover(config)
        self.model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        joints = [m.joint(n).id for n in names.WHEEL_JOINTS]
        self.dof = m.jnt_dofadr[joints]
        self.drive = WheelDrive(
            config.drive, self.dof, np.array([m.actuator(n).id for n in names.MOTORS])
        )

    def run(
        self, cmd: np.ndarray, seconds: float, stalled: bool = False, push: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step ``seconds`` under commands ``cmd`` (rad/s), each wheel pushed forward by
        ``push`` N m, or held still (``stalled``, as by a wall): (steps, 6) wheel rates
        (rad/s) and the drives' torques (N m), each at its step's start."""
        m, d = self.model, self.data
        d.qfrc_applied[self.dof] = push
        rates, torques = [], []
        for _ in range(int(round(seconds / m.opt.timestep))):
            if stalled:
                d.qvel[self.dof] = 0.0
            rates.append(d.qvel[self.dof].copy())
            mujoco.mj_step1(m, d)
            self.drive.servo(cmd, d.qvel, d.ctrl, m.opt.timestep)
            mujoco.mj_step2(m, d)
            torques.append(d.actuator_force.copy())
            assert d.warning.number.sum() == 0
        return np.array(rates), np.array(torques)


def test_a_stalled_wheel_gets_the_current_limits_torque_through_the_gear():
    _, torque = Rig().run(np.full(6, 0.46), 2.0, stalled=True)
    limit = EFFICIENCY * GEAR * TORQUE_CONSTANT * CURRENT_LIMIT  # 1.51 N m
    np.testing.assert_allclose(torque[-1], limit, rtol=1e-9)
    # The integral stopped when the current did: released, the wheel is not kicked harder.
    assert np.abs(torque).max() <= limit * (1 + 1e-9)


def test_a_stalled_wheel_commanded_backwards_gets_the_same_limit_backwards():
    _, torque = Rig().run(np.full(6, -0.46), 2.0, stalled=True)
    np.testing.assert_allclose(torque[-1], -EFFICIENCY * GEAR * TORQUE_CONSTANT * CURRENT_LIMIT)


@pytest.mark.parametrize("backdrive", ["ratio", "loss"])
def test_a_back_driven_wheel_at_the_current_limit_gets_the_gears_torque(backdrive):
    """A wheel commanded to stand and pushed forward by 3.5 N m, more than either gear
    holds: while it runs away (below the supply's limits), its drive brakes at the current
    limit with eta N k_t I_max = 1.51 N m (ratio) or N k_t I_max / eta = 3.08 N m (loss)."""
    n_kt_i = GEAR * TORQUE_CONSTANT * CURRENT_LIMIT
    expected = EFFICIENCY * n_kt_i if backdrive == "ratio" else n_kt_i / EFFICIENCY
    rates, torques = Rig(DriveConfig(backdrive=backdrive)).run(np.zeros(6), 0.3, push=3.5)
    running = (rates > 0.5) & (rates < 3.0)
    assert running.sum() > 60  # the wheels did run away through that band
    np.testing.assert_allclose(torques[running], -expected, rtol=1e-9)


def test_a_loss_gear_holds_a_push_the_ratio_gear_gives_way_to():
    """Pushed by 2.5 N m: more than the 1.51 N m the ratio gear brakes with, less than the
    loss gear's 3.08 N m. At a standstill the loss gear's torque jumps with the rate's sign
    (no stiction model), so the held wheel creeps; models/crabli/README.md gives the creep."""
    ratio, _ = Rig(DriveConfig(backdrive="ratio")).run(np.zeros(6), 2.0, push=2.5)
    loss, _ = Rig(DriveConfig(backdrive="loss")).run(np.zeros(6), 2.0, push=2.5)
    assert (ratio[-1] > 1.0).all()  # ran away
    assert np.abs(loss[-500:]).mean() < 0.1  # held, creeping (0.04 rad/s)


def test_a_free_wheel_at_full_voltage_turns_at_the_no_load_speed_through_the_gear():
    rates, _ = Rig().run(np.full(6, 20.0), 3.0)  # far beyond what the supply can give
    np.testing.assert_allclose(rates[-1], NO_LOAD_SPEED / GEAR, rtol=0.02)
    assert np.ptp(rates[-100:], axis=0).max() < 1e-3  # steady


def test_a_lower_supply_lowers_the_top_speed_in_proportion():
    rates, _ = Rig(DriveConfig(voltage=6.0)).run(np.full(6, 20.0), 3.0)
    np.testing.assert_allclose(rates[-1], 0.5 * NO_LOAD_SPEED / GEAR, rtol=0.02)


@pytest.mark.parametrize("scale", [0.25, 1.0, 4.0])
def test_the_speed_loop_steps_stably_in_the_air(scale):
    """A step of the command from rest to the rover's 0.46 rad/s and on to 1.38 rad/s (the
    SMAC commands' ceiling), at the study's softest, default and stiffest loops: the
    wheel reaches each command without growing oscillation and settles on it."""
    drive = DriveConfig()
    rig = Rig(dataclasses.replace(drive, speed_kp=scale * drive.speed_kp))
    for cmd in (0.46, 1.38):
        rates = rig.run(np.full(6, cmd), 1.0)[0][:, 0]
        error = rates - cmd
        assert abs(error[-1]) < 1e-3 * cmd  # settled
        assert np.abs(error[-250:]).max() < 0.01 * cmd  # within 1 % for the last 0.5 s
        assert error.max() < 0.2 * cmd  # overshoot below 20 %
        # a damped response, not a limit cycle: the error's envelope shrinks window by window
        envelope = np.abs(error[50:]).reshape(-1, 50).max(axis=1)  # 0.1 s windows from 0.1 s
        assert (np.diff(envelope) <= 1e-9).all()


def test_the_default_loop_is_as_stiff_at_the_wheel_as_the_first_model():
    drive = DriveConfig()
    # current per motor rad/s times the gear twice (rate and torque) and the torque per A
    kv = drive.speed_kp * GEAR * GEAR * EFFICIENCY * TORQUE_CONSTANT
    assert kv == pytest.approx(4.0, rel=0.01)  # N m s/rad, the first model's kp
    assert kv * drive.speed_corner == pytest.approx(80.0, rel=0.01)  # N m/rad, its ki


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        (["efficiency=1.5"], "rover.drive.efficiency: expected a value in [0.1, 1]"),
        (["current_limit=0"], "rover.drive.current_limit: expected a value in"),
        (["gear_ratio=true"], "rover.drive.gear_ratio: expected a number"),
        (["kp=4"], "rover.drive.kp: unknown key; allowed: torque_constant"),
        # a rotor so light, and a loop so soft, that the back-EMF's braking runs away
        (["rotor_inertia=1e-9", "speed_kp=0.001"], "rover.drive.rotor_inertia: the physics"),
    ],
)
def test_bad_drive_values_are_one_line_and_exit_2(capsys, tmp_path, overrides, fragment):
    sets = [a for o in overrides for a in ("--set", f"rover.drive.{o}")]
    assert cli.main(["run", "step_carpet", *sets, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_the_first_models_keys_are_unknown_now(capsys, tmp_path):
    assert cli.main(["run", "step_carpet", "--set", "rover.motor_kp=4"]) == 2
    assert "rover.motor_kp: unknown key; allowed: speed, start_x" in capsys.readouterr().err
