"""`introspect import`: ROS bags to trials in the project's format, one trial folder per bag.

    introspect import BAG... --out DIR --wrench-topic T [--pose-topic T]
                      (--skill-topic T | --segments FILE) [--rate HZ]

Every bag is read (and checked) before anything is written; each trial is written under a
temporary name and renamed, so a bad bag leaves DIR as it was.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from introspection.datasets import BagTopics, read_bag, write_trial

USER_ERRORS = (ImportError,)   # rosbags missing: the message names the extra


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                        help="ROS 1 .bag file or ROS 2 bag folder (SQLite or MCAP storage)")
    parser.add_argument("--out", type=Path, required=True, help="folder for the trial folders")
    parser.add_argument("--wrench-topic", required=True, metavar="T",
                        help="geometry_msgs/WrenchStamped topic: one row per message")
    parser.add_argument("--pose-topic", metavar="T",
                        help="geometry_msgs/PoseStamped topic, interpolated to the wrench stamps "
                             "(without it the pose is not recorded)")
    parser.add_argument("--skill-topic", metavar="T",
                        help="std_msgs/String topic: each message names the skill starting then")
    parser.add_argument("--segments", type=Path, metavar="FILE",
                        help="JSON [{name, start, end}] in seconds from the first wrench stamp, for "
                             "a bag without a skill topic (one bag only)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="the trial's nominal rate (default: from the median wrench stamp interval)")


def run(args) -> int:
    if args.segments is not None and len(args.bags) != 1:
        raise ValueError(f"--segments labels one bag, got {len(args.bags)} bags")
    topics = BagTopics(wrench=args.wrench_topic, pose=args.pose_topic, skill=args.skill_topic,
                       segments=args.segments, rate_hz=args.rate)
    trials = [read_bag(bag, topics) for bag in args.bags]
    names = [t.name for t in trials]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"bags with the same name would give the same trial folder: {', '.join(dup)}")
    taken = [args.out / n for n in names if (args.out / n).exists()]
    if taken:
        raise FileExistsError(f"{taken[0]} already exists: choose another --out")
    for trial in trials:
        folder = write_trial(trial, args.out / trial.name)
        skills = " ".join(s.name for s in trial.skills) or "no skills"
        print(f"{folder}: {len(trial)} rows at {trial.rate_hz:g} Hz, {skills}")
    return 0
