"""Progress of a round of jobs in a log: the share of the work done by cost, and the time left."""
import io
import re

import pytest

from introspection import progress as progress_module
from introspection.parallel import run_jobs
from introspection.progress import JobProgress


def test_a_log_line_weighs_the_jobs_by_their_cost(monkeypatch):
    clock = iter([0.0, 600.0, 1200.0])          # the start, then each job's end
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: next(clock))
    out = io.StringIO()
    shown = JobProgress([3.0, 1.0, 1.0, 1.0], "chains", "log", every_s=300, stream=out)
    shown.finished(0)           # half the work in 10 minutes: about 10 more
    shown.finished(1)           # two thirds in 20 minutes
    lines = out.getvalue().splitlines()
    assert lines[0] == "chains: 1 of 4 jobs done (50% of the work), 0:10 elapsed, about 0:10 left"
    assert lines[1].startswith("chains: 2 of 4 jobs done (67% of the work), 0:20 elapsed, about 0:10 left")


def test_the_bar_fills_by_cost_and_counts_the_jobs():
    # the bar counted jobs: its time left, at the costliest job's end, assumed the rest as long
    out = io.StringIO()
    shown = JobProgress([9.0, 1.0], "chains", True, stream=out)
    shown.finished(0)
    shown.bar.refresh()
    last = out.getvalue().split("\r")[-1]
    assert re.match(r"chains \(1/2 jobs\):  90%\|", last), last
    shown.close()


def test_no_line_before_the_interval_nor_after_the_last_job(monkeypatch):
    out = io.StringIO()
    shown = JobProgress([1.0, 1.0], "chains", "log", every_s=3600, stream=out)
    shown.finished(0)
    shown.finished(1)
    assert out.getvalue() == ""
    with pytest.raises(ValueError, match="progress"):
        JobProgress([1.0], "x", "bar")


def _half(x):
    return x / 2


def test_run_jobs_logs_progress_on_stderr(monkeypatch, capsys):
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    assert run_jobs([(_half, (x,)) for x in (2, 4, 6)], 1, progress="log", desc="halves", costs=[1, 2, 3]) == [1, 2, 3]
    lines = capsys.readouterr().err.splitlines()
    assert [re.match(r"halves: (\d) of 3 jobs done \((\d+)% of the work\)", s).groups() for s in lines] == \
        [("1", "50"), ("2", "83")]     # costliest first: 3 of 6, then 5 of 6; none after the last
