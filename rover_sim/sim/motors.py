"""The wheel drives: a brushed DC motor and a planetary gearhead per wheel, under a
current-limited PI speed loop, as an EPOS-class controller runs it.

Per wheel (rates ``w`` in rad/s at the wheel; the motor turns at ``N w``):

    error e = w_cmd - w,  dI/dt = e                      (the speed loop's integral)
    current i = kp N e + ki N I                          (kp, ki per motor-shaft rate)
    i clipped to +-current_limit, then to what the supply can drive against the
    back-EMF: (-V - k_t N w) / R <= i <= (V - k_t N w) / R
    wheel torque = eta N k_t i while the motor drives the wheel (i w >= 0), and while the
    wheel drives the motor (i w < 0) N k_t i / eta (``backdrive = "loss"``: the gear's
    loss opposes the power flow, so the braking wheel is held harder than the motor
    pushes) or eta N k_t i (``backdrive = "ratio"``)

In torque mode (``WheelDrive.mode = "torque"``) the speed loop is bypassed: the command is
the wheel torque in N m, the current is that torque over the gear's torque ratio (the
driving or the back-driven one, by the sign of torque times rate), and it is clipped by the
same current and voltage limits, so a torque-commanding controller gets what the motor can
give and no more; the setpoint is written the same way, so MuJoCo's implicit damping acts
as in rate mode.

The current loop is taken as ideal: the winding's electrical time constant L/R (0.11 ms for
the default RE 25) is a twentieth of the 2 ms physics step, so the current follows its
command within a step. The back-EMF constant equals k_t (SI units).

Anti-windup by conditional integration: I does not grow while the current is held at a
limit (current or voltage) in the direction the error pushes, and ki N I is kept within
the current limit.

How MuJoCo integrates it: the wheel's velocity actuator has ``kv`` = the loop's
proportional gain at the wheel (eta N^2 k_t kp), which the ``implicitfast`` integrator
treats implicitly, so a light wheel in the air stays stable at the physics step. At every
physics step the drive evaluates the law above at the step's rates and writes the
setpoint ``ctrl = w + torque / kv``, so that the actuator's force at the step's start is
exactly the drive's torque; within the step the servo's damping acts implicitly around it,
also while the current is at a limit. (Clipping with MuJoCo's forcerange instead drops the
implicit term whenever the limit holds, and a loop stiffer than kv dt / J = 2 then flips
between the limits at every step: the stiff end of studies/drive_stiffness.toml.) The
actuator is not force-limited in MuJoCo; the drive is the limit.

The update runs at every physics step, so it is one compiled call for the six wheels that
reads the rates from ``qvel`` and writes the setpoints into ``ctrl`` in place.
"""

from __future__ import annotations

import numpy as np

from rover_sim.scene.config import DriveConfig
from smac.jit import compiled

MODES = ("rate", "torque")  # what a command is: wheel joint rates (rad/s) or torques (N m)


class WheelDrive:
    """The six wheel drives of one rover, all alike (rates in rad/s, torques in N m).

    ``dof`` and ``actuator`` (N,) are the wheels' indices into ``qvel`` and ``ctrl``; the
    actuators' ``kv`` must be ``config.wheel_kp`` (``rover_sim.scene.arena`` sets it).
    """

    def __init__(self, config: DriveConfig, dof: np.ndarray, actuator: np.ndarray):
        self.config = config
        self.dof = np.asarray(dof, dtype=np.intp)
        self.actuator = np.asarray(actuator, dtype=np.intp)
        self.integral = np.zeros(self.dof.size)
        c = config
        # The compiled call's constants, in its argument order (_servo).
        self._params = np.array(
            [
                c.speed_kp * c.gear_ratio,  # A per wheel rate error (rad/s)
                c.speed_kp * c.speed_corner * c.gear_ratio,  # A per wheel angle error (rad)
                c.current_limit,
                c.voltage / c.resistance,  # A: the stall current at full voltage
                c.torque_constant * c.gear_ratio / c.resistance,  # A per wheel rate (back-EMF)
                c.torque_per_amp,
                c.backdriven_torque_per_amp,
                c.wheel_kp,
                0.0,  # the mode: 0 rate, 1 torque (MODES' index)
            ]
        )

    @property
    def mode(self) -> str:
        """What :meth:`servo`'s command is: ``"rate"``, wheel joint rates through the PI
        speed loop, or ``"torque"``, wheel torques in N m (module docstring)."""
        return MODES[int(self._params[-1])]

    @mode.setter
    def mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"drive mode must be one of {', '.join(MODES)}, got {mode!r}")
        self._params[-1] = MODES.index(mode)
        self.integral[:] = 0.0

    def reset(self) -> None:
        self.integral[:] = 0.0

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(dof, actuator, integral, params)``: the compiled law's own arguments, for a
        caller that runs it inside its own compiled loop (``rover_sim.sim.stepping``)."""
        return self.dof, self.actuator, self.integral, self._params

    def servo(self, cmd: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, dt: float) -> None:
        """One physics step of ``dt`` seconds: from the commanded wheel rates (or torques,
        in torque mode) ``cmd`` and the current rates in ``qvel``, write the velocity
        actuators' setpoints into ``ctrl`` and advance the integral."""
        _servo(cmd, qvel, ctrl, self.dof, self.actuator, self.integral, self._params, dt)


@compiled
def _servo(cmd, qvel, ctrl, dof, actuator, integral, params, dt):
    kp, ki, limit, stall, emf = params[0], params[1], params[2], params[3], params[4]
    driving, backdriven, kv, torque_mode = params[5], params[6], params[7], params[8] > 0.0
    for k in range(cmd.size):
        rate = qvel[dof[k]]
        if torque_mode:
            error = 0.0  # no speed loop: nothing to integrate
            wanted = cmd[k] / (backdriven if cmd[k] * rate < 0.0 else driving)
        else:
            error = cmd[k] - rate
            wanted = kp * error + ki * integral[k]
        # The current limit, then the supply's bounds against the back-EMF: a wheel
        # driven beyond its no-load speed gets what the voltage gives, whatever the limit.
        v_low, v_high = -stall - emf * rate, stall - emf * rate
        low = min(max(-limit, v_low), v_high)
        high = min(max(limit, v_low), v_high)
        current = min(max(wanted, low), high)
        winding = (wanted >= high and error > 0.0) or (wanted <= low and error < 0.0)
        if ki > 0.0 and not winding and not torque_mode:
            bound = limit / ki
            integral[k] = min(max(integral[k] + error * dt, -bound), bound)
        # The gear's torque ratio by the direction of the power through it.
        gain = backdriven if current * rate < 0.0 else driving
        ctrl[actuator[k]] = rate + gain * current / kv
