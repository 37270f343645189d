"""A hybrid pose-force controller for a position-controlled arm (admittance style).

Every period the controller turns one sensor sample, the measured arm state and a `Setpoint` into a
Cartesian command. In the set-point's task frame each of the six axes (x y z translation, then
rotation about x y z) is either pose-controlled (proportional on the pose error) or force-controlled
(PI on the wrench error with conditional-integration anti-windup); the resulting twist is clipped to
the speed limits and integrated over one period into the next target pose.

Sign convention: the contact wrench is the wrench the environment exerts on the tool (what the
sensor reads once the tool's weight and its offset are removed). Pressing the tool down onto a
surface therefore reads +Fz; to press with 10 N along -z, command wrench[2] = +10 N. The force law
moves the tool along +axis when the measured component exceeds its target:
    v_i = kp * (w_i - w_target_i) + ki * integral(w_i - w_target_i) dt.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.compensation import GRAVITY, Compensator, ToolLoad
from controllers.frames import rpy_to_matrix
from controllers.kernels import contact_wrench_base, hybrid_step
from controllers.limits import ForceWatchdog, Limits

_NO_FORCE = (False,) * 6
_IDENTITY = np.eye(3)
# never written (the kernel only reads its wrench target); left writeable because numba compiles
# read-only arrays as another type, whose first use would stall a tick mid-trial loading it
_ZERO_WRENCH = np.zeros(6)


@dataclass(slots=True)
class Setpoint:
    """What a skill asks of the controller for one period.

    pose: target tool pose (6,) in the base frame, used on the pose-controlled axes;
    wrench: target contact wrench (6,) in the task frame, used on the force-controlled axes
    (None: zero);
    force_axes: six booleans, True where the axis is force-controlled (task frame);
    frame: task-frame orientation in the base (3x3), None for the base axes;
    max_speed: a tighter linear speed bound for this skill [m/s], None for the controller's;
    push_speed: a bound on the speed along the task frame's z alone [m/s] (a push's descent), None
    for none: unlike max_speed it leaves the other axes their own speed, so a push that complies
    sideways gives way at the speed its lateral force error asks.
    """

    pose: np.ndarray
    wrench: np.ndarray | None = None
    force_axes: tuple = _NO_FORCE
    frame: np.ndarray | None = None
    max_speed: float | None = None
    push_speed: float | None = None


@dataclass(frozen=True)
class Gains:
    """pose [1/s], rotation [1/s]; force_p [(m/s)/N], force_i [(m/s)/(N s)];
    torque_p [(rad/s)/(N m)], torque_i [(rad/s)/(N m s)]."""

    pose: float = 20.0
    rotation: float = 10.0
    force_p: float = 0.003
    force_i: float = 0.01
    torque_p: float = 0.05
    torque_i: float = 0.2

    def __post_init__(self):
        for name, value in self.__dict__.items():
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"Gains.{name} must be finite and >= 0, got {value!r}")


@dataclass(slots=True)
class Command:
    """The controller's output for one period (base frame) and what it saw."""

    pose: np.ndarray           # target pose for the next period
    twist: np.ndarray          # the same motion as a twist (linear, angular velocity)
    wrench: np.ndarray         # measured contact wrench, task frame
    wrench_target: np.ndarray  # the ramped wrench set-point in force, task frame
    saturated: bool            # the speed limits cut the twist this period


class HybridController:
    """Hybrid pose-force control with limits, force watchdog, bias tare and gravity compensation.

    sensor_rotation: orientation of the sensor frame in the tool frame (3x3); output: "pose" sends
    `arm.command_pose`, "twist" sends `arm.command_twist`.
    """

    def __init__(self, period_s: float = 0.001, gains: Gains | None = None,
                 limits: Limits | None = None, watchdog: ForceWatchdog | None = None,
                 tool: ToolLoad | None = None, sensor_rotation: np.ndarray | None = None,
                 output: str = "pose"):
        if not np.isfinite(period_s) or period_s <= 0:
            raise ValueError(f"HybridController.period_s must be > 0 s, got {period_s!r}")
        if output not in ("pose", "twist"):
            raise ValueError(f"HybridController.output must be 'pose' or 'twist', got {output!r}")
        self.period_s = float(period_s)
        self.gains = gains or Gains()
        self.limits = limits or Limits()
        self.watchdog = watchdog or ForceWatchdog()
        self.compensator = Compensator(tool or ToolLoad())
        self.sensor_rotation = np.eye(3) if sensor_rotation is None else np.asarray(sensor_rotation, float)
        self.output = output
        tool = self.compensator.tool
        self._weight = np.array([0.0, 0.0, -tool.mass * GRAVITY])
        self._com = np.asarray(tool.com, float)
        g = self.gains
        self._gains = np.array([g.pose, g.rotation, g.force_p, g.force_i, g.torque_p, g.torque_i])
        self._limits = self.limits.as_array()
        self._integral = np.zeros(6)
        self._ramp = np.zeros(6)
        self._fresh = True
        self._reference: np.ndarray | None = None
        self._warm_up()

    def _warm_up(self) -> None:
        """Run the per-tick kernels once on throwaway arrays of the types a tick passes, so that
        compiling them (seconds on a first run) or loading them from numba's cache stalls the
        constructor, not a trial's first tick: a streaming sensor's queue would overflow meanwhile
        and the skills' clock jump ahead by the stall."""
        pose, raw = np.zeros(6), np.zeros(6)
        raw.flags.writeable = False   # as a WrenchSample's wrench: numba types it apart
        w_base = contact_wrench_base(raw, pose, self.sensor_rotation, self.compensator.offset,
                                     self._weight, self._com)
        self._sensor_in_base(pose)
        hybrid_step(pose, pose, self.limits.max_lead, pose, w_base, _IDENTITY, np.zeros(6, np.bool_),
                    _ZERO_WRENCH, np.zeros(6), True, np.zeros(6), self._gains, self._limits,
                    self.limits.max_speed, 0.0, self.period_s)

    # --- measurement -----------------------------------------------------------------------------
    def _sensor_in_base(self, pose: np.ndarray) -> np.ndarray:
        return rpy_to_matrix(np.asarray(pose[3:], float)) @ self.sensor_rotation

    def contact_wrench(self, sample, state) -> np.ndarray:
        """Contact wrench (6,) in the base frame: offset and tool weight removed."""
        return contact_wrench_base(np.asarray(sample.wrench, float), np.asarray(state.pose, float),
                                   self.sensor_rotation, self.compensator.offset, self._weight,
                                   self._com)

    def begin(self, sample, state, tare: bool = False) -> None:
        """Start a new skill: clear the integrators and ramps; with `tare`, take the current
        reading as free of contact (only for skills that start in free space)."""
        if tare:
            self.compensator.tare(sample.wrench, self._sensor_in_base(state.pose))
        self._integral[:] = 0.0
        self._fresh = True
        self.watchdog.reset()

    def reset(self) -> None:
        """Forget everything of the last trial (the reference pose included); `begin` keeps the
        reference, so a skill switch does not jump the command back to the measured pose."""
        self._integral[:] = 0.0
        self._fresh = True
        self._reference = None
        self.watchdog.reset()

    # --- control ---------------------------------------------------------------------------------
    def step(self, sample, state, setpoint: Setpoint, wrench: np.ndarray | None = None) -> Command:
        """One period; `wrench` may pass this sample's `contact_wrench` if already computed.

        A position-controlled arm lags its command, so the motion is integrated from the
        controller's own previous command (the reference) rather than from the measured pose, else
        the lag would eat part of every increment. The reference may lead the measured position by
        at most `Limits.max_lead`; beyond that (the arm is blocked or was stopped) it is pulled
        back, so a blocked arm cannot build up a huge command.
        """
        w_base = self.contact_wrench(sample, state) if wrench is None else wrench
        self.watchdog.check(w_base, sample.t)
        measured = np.asarray(state.pose, float)
        has_ref = self._reference is not None
        frame = _IDENTITY if setpoint.frame is None else np.asarray(setpoint.frame, float)
        next_pose, twist, w_task, saturated = hybrid_step(
            self._reference if has_ref else measured, measured, self.limits.max_lead,
            np.asarray(setpoint.pose, float), w_base, frame,
            np.asarray(setpoint.force_axes, np.bool_),
            _ZERO_WRENCH if setpoint.wrench is None else np.asarray(setpoint.wrench, float),
            self._ramp, self._fresh, self._integral, self._gains, self._limits,
            setpoint.max_speed or self.limits.max_speed, setpoint.push_speed or 0.0, self.period_s)
        self._fresh = False
        self._reference = next_pose
        return Command(next_pose, twist, w_task, self._ramp.copy(), saturated)

    def send(self, arm, command: Command) -> None:
        if self.output == "pose":
            arm.command_pose(command.pose)
        else:
            arm.command_twist(command.twist)
