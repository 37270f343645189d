"""A task of your own with introspection: a peg-in-hole of three skills on the simulated world.

    python examples/peg_in_hole.py [--trials 12] [--failures 6] [--sweeps 30] [--seed S] [--out DIR]

The task is not the snap assembly: its skills are approach, search and insert, its anomaly kind
is "jammed", its detector and its recovery are its own. The script records nominal trials and
labelled failures through the project's executor and controller (the simulated world's part
stands in for the peg; its jam is the world's "wedged" anomaly, labelled "jammed" here), trains
a skill library on them with the kind learned, then runs a nominal and a jammed trial with the
learned introspector as the only detector: its "jammed" anomaly in the insert starts the task's
own recovery (lift, go back to the start, approach again). Prints each run's outcome and events.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from controllers import ForceWatchdog, Gains, HybridController, Limits, Setpoint
from drivers import open_arm, open_sensor
from fsm import (GuardedMove, IntrospectionPlugin, Plugin, RecoveryRegistry, RotateInContact, Skill,
                 Task, run_trial)
from introspection import Introspector, SkillLibrary, TrainingSettings
from introspection.datasets import load_trials, trial_recorder
from sim_drivers.scenario import Scenario

RATE_HZ = 200.0   # the simulated world's sample rate: the control loop's and the library's


class PressIn(Skill):
    """A skill of its own: press down with `force` N (force control along z, descending at most
    at `speed` m/s), complying sideways (the lateral forces held at zero, so the peg slides to
    the hole's centre), until the tool is `depth` m below where the skill started."""

    def __init__(self, name, force=60.0, speed=0.004, depth=0.0013, timeout_s=8.0):
        self.name, self.force, self.speed, self.depth, self.timeout_s = name, force, speed, depth, timeout_s

    def setpoint(self, obs):
        return Setpoint(pose=self.start_pose, wrench=np.array([0, 0, self.force, 0, 0, 0.0]),
                        force_axes=(True, True, True, False, False, False), push_speed=self.speed)

    def done(self, obs):
        return self.start_pose[2] - obs.state.pose[2] >= self.depth


def peg_task() -> Task:
    return Task("peg_in_hole", [
        GuardedMove("approach", (0, 0, -1), speed=0.01, contact_force=3.0, max_travel=0.06, timeout_s=15.0),
        RotateInContact("search", 0.0, angle_index=4, rate=np.deg2rad(10.0), press_force=8.0,
                        tolerance=np.deg2rad(0.5), settle_s=0.5, timeout_s=10.0),
        PressIn("insert"),
    ], max_retries=2)


def controller() -> HybridController:
    # the snap assembly's gains and limits, tuned for the simulated world's compliant arm
    return HybridController(period_s=1.0 / RATE_HZ, gains=Gains(force_p=1e-3, force_i=2e-3),
                            limits=Limits(max_force=80.0), watchdog=ForceWatchdog(max_force=90.0, max_torque=8.0))


class StartPose(Plugin):
    """Keeps where the trial's first approach started: the recovery goes back there."""

    anomaly_kinds = ()   # it raises no anomaly

    def __init__(self):
        self.pose = None

    def on_skill_start(self, skill, obs):
        if skill == "approach" and self.pose is None:
            self.pose = np.array(obs.state.pose, float)

    def on_trial_end(self, result):
        self.pose = None


def recoveries(start: StartPose) -> RecoveryRegistry:
    """The task's recoveries: for a jam in the insert its own; any other anomaly gets the
    registry's default (back off to the skill's start and retry), one of kind "unknown" its
    unknown policy (stop, fail safe)."""
    registry = RecoveryRegistry()

    @registry.register(skill="insert", kind="jammed")
    def lift_and_reapproach(ctx):
        """Lift 5 mm, go back to where the approach started, approach again (at most twice)."""
        if ctx.attempt > 2:
            return ctx.give_up("jammed twice: the peg needs a look")
        up = np.array(ctx.obs.state.pose, float)
        up[2] += 0.005
        yield from ctx.move_to(up, speed=0.005)
        yield from ctx.move_to(start.pose, speed=0.02)
        yield from ctx.hold(0.5)      # the arm's mount stops ringing, as before a first approach
        return "approach"

    return registry


def run(seed: int, jammed: bool, plugins=(), folder: Path | None = None):
    """One trial on a fresh simulated world; a jammed one is labelled with the world's onset."""
    task = peg_task()
    sensor = open_sensor("sim", scenario=Scenario(anomaly="wedged" if jammed else None), seed=seed, rate_hz=RATE_HZ)
    arm = open_arm("sim", world=sensor.world)

    def label(t0):   # the world's true onset on the trial's clock, under the task's own kind name
        onset = sensor.world.ground_truth()["onset_s"]
        return {"anomaly": ("jammed", onset - t0) if jammed and onset is not None else None}

    start = StartPose()
    try:
        return run_trial(sensor, arm, task, plugins=[start, *plugins], recoveries=recoveries(start),
                         controller=controller(), rate_hz=RATE_HZ, max_duration_s=40.0, ground_truth=label,
                         meta={"driver": "sim", "arm": "sim"},   # the library's recording conditions
                         recorder=trial_recorder(folder) if folder is not None else None)
    finally:
        sensor.close()
        arm.close()


def train(out: Path, trials: int, failures: int, sweeps: int, seed: int) -> SkillLibrary:
    for i in range(trials):
        run(100_000 * seed + i, jammed=False, folder=out / "nominal" / f"{i:04d}")
    for i in range(failures):   # recorded with no detector, so that each jam runs its course
        run(100_000 * seed + 20_000 + i, jammed=True, folder=out / "jammed" / f"{i:04d}")
    library = SkillLibrary.train(load_trials(out / "nominal"), "shdp-var2-wrench-pose",
                                 TrainingSettings(sweeps=sweeps, seed=seed), progress=False)
    library.add_anomaly_kind("jammed", load_trials(out / "jammed"))
    library.save(out / "library")
    return library


def show(title: str, result) -> None:
    print(f"{title}: {result.outcome} ({result.reason or 'no reason'}), skills "
          f"{' '.join(name for name, _, _ in result.skills)}")
    for event in result.events:
        if event["event"] in ("anomaly", "gave_up"):
            print(f"  {event['t']:6.2f} s {event['event']} in {event['skill']}: kind {event.get('kind')}, "
                  f"recovery {event.get('recovery', '-')}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=12, help="nominal training trials")
    parser.add_argument("--failures", type=int, default=6, help="labelled jammed trials")
    parser.add_argument("--sweeps", type=int, default=30, help="Gibbs sweeps per chain")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, help="folder for the recordings and the library (default: temporary)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch)
        library = train(out, args.trials, args.failures, args.sweeps, args.seed)
        print(f"library: skills {', '.join(library.skills)}; kinds {', '.join(library.kinds.models)}")
        for title, jammed, seed in (("nominal", False, 100_000 * args.seed + 10_000),
                                    ("jammed", True, 100_000 * args.seed + 30_000)):
            plugin = IntrospectionPlugin(Introspector(library, rate_hz=RATE_HZ))
            show(title, run(seed, jammed, plugins=[plugin]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
