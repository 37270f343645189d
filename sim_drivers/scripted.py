"""A scripted approach / align / insert / mate motion that records one trial, with the reference
recovery behaviour for the recoverable anomalies.

    trial = run_scripted_trial(Scenario(), seed=0, rate_hz=200)
    trial["t"] (T,), trial["wrench"] (T, 6) sensor frame after a tare at the start,
    trial["pose"] (T, 6) base frame, trial["skills"] [{"name", "start", "end"}] (sample indices,
    end exclusive), trial["outcome"], trial["anomaly"], trial["meta"] (seed, ground truth).

The script is a plain open-loop-plus-admittance motion, not the project's controller, timed like
the HIRO 2012 trials: approach down at 7 mm/s until Fz > 3 N (about 7 s); align: rotate pitch to
0 at 3 deg/s about the TCP while holding Fz at 10 N, then settle 0.5 s (about 8 s); insert: down
at 4 mm/s until the snaps release (Fz falls below 60 % of its running peak after a peak above
15 N), never pushing beyond 80 N; mate: hold 25 N for 10 s.

Reference recovery (`recover=True`), what a recovery behaviour has to do in this world:
- misaligned (detected when the approach contact is more than 1 mm above the rim, or the lateral
  contact force exceeds half the normal force): back off 5 mm up; the front snaps sat on the
  45 deg lead-in, so the slot is `capture + h` away (h = contact height of the TCP above the
  nominal rim height FEMALE_ORIGIN z) in the direction of the lateral contact force (base
  frame); shift the approach target by that offset and approach again (up to 3 tries).
- wedged (detected when Fz exceeds 55 N in insert without a release): back off until the TCP is
  3 mm above the rim (every hook out of its slot), approach again with the same target, insert
  again; the jam does not recur.
- collision (detected as a jump of the horizontal (base frame) force of more than 6 N from the skill's running
  level, larger than the jump of Fz: an impact is mostly horizontal, contacts mostly vertical):
  hold the pose, wait until the wrench has settled (0.5 s), then resume the interrupted skill.
"""
from __future__ import annotations

import numpy as np

from sim_drivers.geometry import FEMALE_ORIGIN, START_POSE, sensor_to_base
from sim_drivers.scenario import Scenario
from sim_drivers.world import World

CONTACT_N = 3.0
ALIGN_N = 10.0
MATE_N = 25.0
FORCE_LIMIT_N = 80.0
WEDGE_N = 55.0
ADMITTANCE = 1.0e-3   # m/s per N of force error
APPROACH_SPEED = 0.007   # m/s
ALIGN_RATE = np.deg2rad(3.0)   # rad/s
MATE_S = 10.0


class _Recorder:
    def __init__(self, world: World):
        self.w = world
        self.t, self.wrench, self.pose, self.skills = [], [], [], []
        self.target = world.pose.copy()
        self.last = np.zeros(6)
        self.recoveries = []

    def tick(self):
        t, wr, _ = self.w.step()
        self.t.append(t)
        self.wrench.append(wr)
        self.pose.append(self.w.pose)
        self.last = wr
        return wr

    def move(self, target):
        self.target = np.asarray(target, float).copy()
        self.w.command_pose(self.target)
        return self.tick()

    def begin(self, name):
        if self.skills:
            self.skills[-1]["end"] = len(self.t)
        self.skills.append({"name": name, "start": len(self.t), "end": None})


def _hold(rec: _Recorder, seconds: float):
    for _ in range(int(round(seconds * rec.w.rate_hz))):
        rec.move(rec.target)


def _collision_guard(rec: _Recorder, level: np.ndarray, recover: bool) -> bool:
    """True if a collision was detected and ridden out (the caller then resumes)."""
    if not recover:
        return False
    jump = sensor_to_base(rec.last - level, rec.w.pose)  # in base axes
    lateral = np.hypot(jump[0], jump[1])
    if lateral <= 6.0 or lateral <= abs(jump[2]):
        return False
    hold = rec.target.copy()
    rec.recoveries.append("collision")
    _hold(rec, 0.5)
    rec.target = hold
    return True


def _approach(rec: _Recorder, xy, recover: bool, travel=0.06) -> bool:
    dt = 1.0 / rec.w.rate_hz
    target = rec.target.copy()
    target[:2] = xy
    z_end = target[2] - travel
    level = rec.last.copy()
    while target[2] > z_end:
        target[2] -= APPROACH_SPEED * dt
        wr = rec.move(target)
        if _collision_guard(rec, level, recover):
            continue
        if wr[2] > CONTACT_N:
            return True
        level = 0.9 * level + 0.1 * wr
    return False


def _align(rec: _Recorder, recover: bool):
    dt = 1.0 / rec.w.rate_hz
    target = rec.target.copy()
    level = rec.last.copy()
    n = int(round(0.5 * rec.w.rate_hz))
    while target[4] > 0.0 or n > 0:
        if target[4] > 0.0:
            target[4] = max(0.0, target[4] - ALIGN_RATE * dt)
        else:
            n -= 1
        target[2] -= ADMITTANCE * (ALIGN_N - rec.last[2]) * dt
        rec.move(target)
        if _collision_guard(rec, level, recover):
            target = rec.target.copy()
            continue
        level = 0.9 * level + 0.1 * rec.last


def _insert(rec: _Recorder, recover: bool) -> str:
    """'released', 'wedged' or 'timeout'."""
    dt = 1.0 / rec.w.rate_hz
    target = rec.target.copy()
    peak = 0.0
    for _ in range(int(4.0 * rec.w.rate_hz)):
        if rec.last[2] < FORCE_LIMIT_N:
            target[2] -= 0.004 * dt
        wr = rec.move(target)
        peak = max(peak, wr[2])
        if peak > 15.0 and wr[2] < 0.6 * peak:
            return "released"
        if recover and wr[2] > WEDGE_N:
            return "wedged"
    return "timeout"


def _mate(rec: _Recorder, seconds=MATE_S):
    dt = 1.0 / rec.w.rate_hz
    target = rec.target.copy()
    for _ in range(int(round(seconds * rec.w.rate_hz))):
        target[2] -= ADMITTANCE * (MATE_N - rec.last[2]) * dt
        rec.move(target)


def _back_off(rec: _Recorder, z):
    target = rec.target.copy()
    target[2] = z
    for _ in range(int(round(1.0 * rec.w.rate_hz))):
        rec.move(target)


def run_scripted_trial(scenario: Scenario | None = None, seed: int = 0, rate_hz: float = 200.0,
                       recover: bool = False) -> dict:
    """Run the scripted task in a fresh world; see the module docstring for the returned dict."""
    scenario = Scenario() if scenario is None else scenario
    world = World(scenario, seed=seed, rate_hz=rate_hz)
    rec = _Recorder(world)
    rec.begin("approach")
    _hold(rec, 0.2)
    world.tare()
    rec.t, rec.wrench, rec.pose = [], [], []  # the trial starts at the tare
    rim_z = FEMALE_ORIGIN[2]
    xy = START_POSE[:2].copy()
    recoveries = rec.recoveries
    contact = _approach(rec, xy, recover)
    for _ in range(3):
        if not (recover and contact):
            break
        fb = sensor_to_base(rec.last, world.pose)
        height = world.pose[2] - rim_z
        lateral = np.hypot(fb[0], fb[1])
        if height <= 1e-3 and lateral <= 0.5 * fb[2]:
            break
        recoveries.append("misaligned")
        xy = xy + (world.params.capture + max(height, 0.0)) * fb[:2] / max(lateral, 1e-9)
        _back_off(rec, world.pose[2] + 0.005)
        contact = _approach(rec, xy, recover)
    rec.begin("align")
    _align(rec, recover)
    rec.begin("insert")
    result = _insert(rec, recover)
    if result == "wedged":
        recoveries.append("wedged")
        _back_off(rec, rim_z + 0.003)
        _approach(rec, rec.target[:2], recover)
        result = _insert(rec, recover)
    rec.begin("mate")
    _mate(rec)
    rec.skills[-1]["end"] = len(rec.t)
    truth = world.ground_truth()
    anomaly = None
    if scenario.anomaly is not None:
        anomaly = {"kind": scenario.anomaly, "onset_s": truth["onset_s"]}
    return {"rate_hz": float(rate_hz), "t": np.array(rec.t), "wrench": np.array(rec.wrench),
            "pose": np.array(rec.pose), "skills": rec.skills,
            "outcome": "success" if world.assembled else "failure", "anomaly": anomaly,
            "meta": {"seed": int(seed), "source": "sim_drivers.scripted", "insert": result,
                     "recoveries": recoveries, "ground_truth": truth}}
