"""The simulated snap-assembly world: one trial of arm, parts, contact and sensor in virtual time.

    world = World(Scenario(anomaly=None), seed=3, rate_hz=200)
    world.command_pose(pose)          # or command_twist(twist) / stop(); the last command persists
    t, wrench, status = world.step()  # advance one control period, return the sensor sample
    world.pose, world.twist           # TCP pose and twist in the base frame (no advance)

Frames, signs and geometry: `sim_drivers.geometry`. Physics: `sim_drivers.physics`. Scenarios and
anomaly kinds: `sim_drivers.scenario`.

Commands: a pose outside the workspace box (`WorldParams.workspace_lo/hi`) or a twist beyond the
velocity limits is clipped and counted (`clipped_commands`); the servo then also limits speed and
acceleration. A NaN, infinite or wrongly shaped command raises ValueError. Time advances only in
`step`: each call runs sensor_hz / rate_hz internal ticks (physics every sensor_hz / physics_hz).

Force levels (default part): about 8 N per snap (P), peak insertion about 33 N for the four snaps
(25 to 50 N read, with the push speed and the arm's dynamics), release about 1.7 mm below the rim,
seat 0.4 mm further; the seated stack takes 1e5 N/m, the arm mount 2e4 N/m along z and 1e5 N/m
sideways, and the arm's structure rings at 1 to 2.5 Hz (a swing of 1 to 2 N sd in the mate).
Good skill levels: 3 N contact threshold, 5 to 12 N while aligning (the slip anomaly's weak grip
gives way from 14 N), 20 to 30 N to mate. The snaps only enter their slots with the part within
3 deg of upright; tilted, they rest on the slot edges. Beyond 200 N axially the part slides in
the gripper (and drops out after 15 mm). Outcome: `assembled` is true once all four snaps have
released (and stay released).
"""
from __future__ import annotations

import math

import numpy as np

from sim_drivers import physics as ph
from sim_drivers.geometry import SENSOR_OFFSET, TOOL_COM, rpy_matrix
from sim_drivers.scenario import Scenario
from sim_drivers.sensor_model import JR3Model


def _vector6(value, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (6,):
        raise ValueError(f"{what}: expected 6 numbers, got shape {v.shape}")
    return v


# where the measured pose (TCP position, servo orientation) and twist sit in the state vector
_POSE = np.r_[ph.S_X:ph.S_X + 3, ph.S_REF + 3:ph.S_REF + 6]
_TWIST = np.r_[ph.S_V:ph.S_V + 3, ph.S_REFV + 3:ph.S_REFV + 6]


class World:
    def __init__(self, scenario: Scenario | None = None, seed: int = 0, rate_hz: float = 200.0,
                 start_pose=None):
        self.scenario = Scenario() if scenario is None else scenario
        if not isinstance(self.scenario, Scenario):
            raise ValueError(f"World.scenario must be a Scenario, got {type(scenario).__name__}")
        seeds = np.random.SeedSequence(int(seed)).spawn(3)
        self.params = self.scenario.world_params(np.random.default_rng(seeds[0]))
        self._noise_rng = np.random.default_rng(seeds[1])
        bias_sd = self.scenario.tolerances.sensor_bias_sd if self.scenario.vary else (0.0, 0.0)
        self.sensor = JR3Model(np.random.default_rng(seeds[2]), bias_sd=bias_sd)
        p = self.params
        ticks = p.sensor_hz / float(rate_hz) if rate_hz > 0 else 0.0
        if not math.isfinite(ticks) or ticks < 1 or abs(ticks - round(ticks)) > 1e-9 \
                or round(ticks) % round(p.sensor_hz / p.physics_hz):
            raise ValueError(f"World.rate_hz {rate_hz!r}: must divide the physics rate "
                             f"{p.physics_hz} Hz (and the sensor rate {p.sensor_hz} Hz)")
        self.rate_hz = float(rate_hz)
        self._ticks = int(round(ticks))
        self._p = p.as_array()
        self._lo, self._hi = np.array(p.workspace_lo), np.array(p.workspace_hi)
        self._vmax = np.array([p.max_lin_vel] * 3 + [p.max_ang_vel] * 3)
        self._vmin = -self._vmax
        start = _vector6(self.scenario.start_pose if start_pose is None else start_pose,
                         "World.start_pose")
        if not np.all(np.isfinite(start)):
            raise ValueError(f"World.start_pose: non-finite value in {start.tolist()}")
        start = np.clip(start, self._lo, self._hi)
        st = np.zeros(ph.S_N)
        st[ph.S_REF:ph.S_REF + 6] = start
        st[ph.S_X:ph.S_X + 3] = start[:3]
        st[ph.S_CMD:ph.S_CMD + 6] = start
        st[ph.S_PRESENT] = p.part_present
        st[ph.S_ONSET] = st[ph.S_CONTACT] = -1.0
        st[ph.S_KIND] = ph.KIND_CODES[self.scenario.anomaly]
        st[ph.S_RAW:ph.S_RAW + 6] = st[ph.S_FILT:ph.S_FILT + 6] = self._weight_reading(start)
        self._st = st
        self._hooks = np.zeros((4, ph.H_N))
        self.clipped_commands = 0
        # noise drawn each period into one buffer: the same stream as drawing it in blocks, but
        # without a millisecond's stall once a second to draw the next block
        self._noise = np.empty((self._ticks, 13))
        self._out = np.zeros(6)
        self.sensor.sens[ph.R_LAST:ph.R_LAST + 6] = np.rint(
            (st[ph.S_FILT:ph.S_FILT + 6] + self.sensor.sens[ph.R_BIAS:ph.R_BIAS + 6])
            / self.sensor.full_scales * ph.COUNTS)

    def _weight_reading(self, pose) -> np.ndarray:
        rot = rpy_matrix(pose[3:])
        mass = self.params.tool_mass + self.params.part_mass * self.params.part_present
        f = np.array([0.0, 0.0, -mass * 9.81])
        m = np.cross(rot @ (TOOL_COM - SENSOR_OFFSET), f)
        return np.concatenate([rot.T @ f, rot.T @ m])

    # commands -------------------------------------------------------------------------------
    def _command(self, value, mode: float, lo, hi, what: str) -> None:
        v = _vector6(value, what)
        flag = ph.set_command(self._st, v, mode, lo, hi)
        if flag < 0:
            raise ValueError(f"{what}: non-finite value in {v.tolist()}")
        self.clipped_commands += flag

    def command_pose(self, pose) -> None:
        self._command(pose, 0.0, self._lo, self._hi, "pose command")

    def command_twist(self, twist) -> None:
        self._command(twist, 1.0, self._vmin, self._vmax, "twist command")

    def stop(self) -> None:
        """Brake at the acceleration limits and hold (a zero twist command)."""
        self.command_twist(np.zeros(6))

    # time -----------------------------------------------------------------------------------
    def step(self) -> tuple[float, np.ndarray, int]:
        """Advance one control period; return (t, sensor wrench (6,), status flags)."""
        self._noise_rng.standard_normal(out=self._noise)
        status = ph.period(self._st, self._hooks, self._p, self._noise, 0, self._ticks,
                           self.sensor.sens, 1.0 / self.rate_hz, self._lo, self._hi, self._out)
        return float(self._st[ph.S_T]), self._out.copy(), int(status)

    # observation ----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self._st[ph.S_T])

    @property
    def pose(self) -> np.ndarray:
        return self._st[_POSE]

    @property
    def twist(self) -> np.ndarray:
        return self._st[_TWIST]

    @property
    def true_wrench(self) -> np.ndarray:
        """The noiseless unfiltered wrench of the last physics step, sensor frame."""
        return self._st[ph.S_RAW:ph.S_RAW + 6].copy()

    @property
    def onset_s(self) -> float | None:
        """Ground truth: when the scenario's anomaly manifested, None if (not yet) never."""
        v = self._st[ph.S_ONSET]
        return None if v < 0 else float(v)

    @property
    def first_contact_s(self) -> float | None:
        v = self._st[ph.S_CONTACT]
        return None if v < 0 else float(v)

    @property
    def part_present(self) -> bool:
        return bool(self._st[ph.S_PRESENT] > 0.5)

    @property
    def released(self) -> np.ndarray:
        """Per snap (front +y, front -y, back +y, back -y): has it released?"""
        return self._hooks[:, ph.H_REL] == 1.0

    @property
    def assembled(self) -> bool:
        return self.part_present and bool(np.all(self.released))

    @property
    def slip_m(self) -> float:
        return float(self._st[ph.S_SLIP])

    @property
    def jammed(self) -> bool:
        return bool(self._st[ph.S_JAM] == 1.0)

    def tare(self) -> None:
        self.sensor.tare()

    def ground_truth(self) -> dict:
        return {"anomaly": self.scenario.anomaly, "onset_s": self.onset_s,
                "first_contact_s": self.first_contact_s, "assembled": self.assembled,
                "part_present": self.part_present, "slip_m": self.slip_m,
                "clipped_commands": self.clipped_commands,
                "saturated_samples": self.sensor.saturated}
