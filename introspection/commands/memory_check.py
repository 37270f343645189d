"""Before loading: recordings too big for this machine's memory are refused, and those a command
would likely outgrow are warned of, instead of the operating system killing the command midway
(a folder of long 1 kHz recordings runs to gigabytes of numbers)."""
from __future__ import annotations

import warnings
from pathlib import Path

from introspection.datasets import hiro
from introspection.datasets.loader import find_trial_folders
from introspection.datasets.rosbag import is_bag
from introspection.datasets.trial_format import SIGNALS_CSV

ROW_BYTES = 13 * 8      # a loaded row: time, wrench and pose as doubles
# the peak memory of train, evaluate and crossval (one worker) grew by 2.1, 2.3 and 2.5 times the
# numbers of the recordings added (4 trials of 5 min against 4 of 10 min at 1 kHz), beside the
# interpreter's own 0.2 to 0.3 GB (benchmarks/long_recordings.py)
PEAK_GROWTH = 2.5
BASE_BYTES = 0.3 * (1 << 30)
SAMPLED_LINES = 50


def signal_file(folder: Path) -> Path | None:
    for name in (SIGNALS_CSV, hiro.TORQUES):
        if (folder / name).is_file():
            return folder / name
    return None


def estimated_rows(path: Path) -> int:
    """Rows of a text table from its size and the length of its first lines (no full read)."""
    with open(path, "rb") as f:
        lines = [f.readline() for _ in range(SAMPLED_LINES + 1)][1:]
    lines = [line for line in lines if line]
    if not lines:
        return 0
    return int(path.stat().st_size / (sum(map(len, lines)) / len(lines)))


def available_bytes() -> int | None:
    """The memory the kernel says it can give without swapping (Linux's MemAvailable), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def numbers_bytes(paths) -> int:
    """The numbers the trials under `paths` hold once loaded (ROS bags, which need reading to
    tell, are not counted)."""
    total = 0
    for path in paths:
        if is_bag(path) or not Path(path).exists():
            continue
        for folder in find_trial_folders(path):
            if (signals := signal_file(folder)) is not None:
                total += estimated_rows(signals) * ROW_BYTES
    return total


def check_memory(paths, what: str) -> None:
    """Refuse trials whose numbers alone exceed the memory available; warn of trials whose
    command would likely need more than it (as the commands have grown with their trials)."""
    free = available_bytes()
    if free is None:
        return
    numbers = numbers_bytes(paths)
    gib = 1 << 30
    if numbers > free:
        raise ValueError(f"{what}: the trials hold about {numbers / gib:.1f} GiB of numbers once loaded, more than "
                         f"the {free / gib:.1f} GiB of memory available: give fewer or shorter recordings")
    if BASE_BYTES + PEAK_GROWTH * numbers > free:
        warnings.warn(f"{what}: the trials hold about {numbers / gib:.1f} GiB of numbers once loaded; the commands' "
                      f"peak memory has grown by up to {PEAK_GROWTH:g} times their trials' numbers beside "
                      f"{BASE_BYTES / gib:.1f} GiB of their own, and {free / gib:.1f} GiB is available: it may run out")
