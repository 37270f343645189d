"""Progress of a round of jobs: a bar on a terminal; for a run in the background (stderr not a
terminal: a log file, a batch system), a plain line every few minutes with the time left.

With job costs (e.g. the frames a chain models) the share done and the time left, on the bar as in
the log, are weighed by them, since jobs run costliest first and a count of jobs would make the
first hours look slow.
"""
from __future__ import annotations

import sys
import time
from typing import Sequence

from tqdm import tqdm

LOG_EVERY_S = 300.0
# the bar fills by cost, and its time left with it; the jobs are counted beside it
BAR = "{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]"


def _clock(seconds: float) -> str:
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}:{minutes % 60:02d}"


class JobProgress:
    """`mode`: True (a bar), "log" (a line every `every_s` seconds), False (nothing)."""

    def __init__(self, costs: Sequence[float], desc: str, mode: bool | str, every_s: float | None = None,
                 stream=None):
        if mode not in (True, False, "log"):
            raise ValueError(f"progress must be True, False or 'log', not {mode!r}")
        self.costs, self.desc, self.mode = list(costs), desc, mode
        self.every_s = LOG_EVERY_S if every_s is None else every_s
        self.total = float(sum(self.costs)) or 1.0
        self.jobs_done, self.cost_done = 0, 0.0
        self.stream = stream or sys.stderr
        self.start = self.last = time.monotonic()
        self.bar = (tqdm(total=self.total, desc=self._counted(), leave=False, file=self.stream, bar_format=BAR)
                    if mode is True else None)

    def finished(self, j: int) -> None:
        """Job `j` (an index into the costs) is done."""
        self.jobs_done += 1
        self.cost_done += self.costs[j]
        if self.bar is not None:
            self.bar.set_description_str(self._counted(), refresh=False)
            self.bar.update(self.costs[j])
        elif self.mode == "log":
            now = time.monotonic()
            if now - self.last >= self.every_s and self.jobs_done < len(self.costs):
                self.last = now
                print(self.line(now - self.start), file=self.stream, flush=True)

    def _counted(self) -> str:
        return f"{self.desc} ({self.jobs_done}/{len(self.costs)} jobs)"

    def line(self, elapsed: float) -> str:
        share = self.cost_done / self.total
        left = f"about {_clock(elapsed * (1 - share) / share)} left" if share > 0 else "time left unknown"
        return (f"{self.desc}: {self.jobs_done} of {len(self.costs)} jobs done ({100 * share:.0f}% of the "
                f"work), {_clock(elapsed)} elapsed, {left}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
