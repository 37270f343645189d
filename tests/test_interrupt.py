"""Ctrl-C: the trial recorded as aborted with its MCAP file kept, the telemetry worker out of the
terminal's reach, nothing left in shared memory, and one line from `introspect` at any point."""
import json
import os
import subprocess
import sys
from multiprocessing import shared_memory

import pytest

from fsm import Plugin
from introspection import cli
from introspection.commands.sim_trials import run_sim_trial
from introspection.commands.telemetry_options import with_telemetry
from introspection.datasets import read_trial
from introspection.telemetry import Telemetry, publisher, ring

from telemetry_stubs import read_mcap


class CtrlC(Plugin):
    def __init__(self, at: int):
        self.at, self.ticks = at, 0

    def on_tick(self, obs):
        self.ticks += 1
        if self.ticks == self.at:
            raise KeyboardInterrupt


def test_an_interrupted_trial_keeps_its_mcap_file_marked_aborted(tmp_path):
    with Telemetry() as tel:
        plugins, _ = with_telemetry(tel, [CtrlC(at=60)], record=tmp_path / "t", mcap=True)
        with pytest.raises(KeyboardInterrupt):
            run_sim_trial(None, 1, 200.0, out=tmp_path / "t", plugins=plugins)
        assert os.getpgid(tel._proc.pid) != os.getpgid(0)   # a terminal's Ctrl-C does not reach it
    trial = read_trial(tmp_path / "t")
    msgs, _ = read_mcap(tmp_path / "t" / "trial.mcap")
    assert trial.outcome == "aborted" and len(msgs["/wrench"]) == len(trial)
    end = msgs["/events"][-1][1]
    assert end["event"] == "trial_end" and end["outcome"] == "aborted" and "KeyboardInterrupt" in end["reason"]


def test_a_telemetry_interrupted_while_starting_leaves_no_shared_memory(monkeypatch):
    created = []
    create = ring.create
    monkeypatch.setattr(ring, "create", lambda *a: created.append(create(*a)) or created[-1])

    def interrupted(self):
        raise KeyboardInterrupt
    monkeypatch.setattr(publisher.Telemetry, "_compile", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Telemetry()
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=created[0].name)


def test_ctrl_c_while_a_command_loads_is_one_line(capsys, monkeypatch):
    def interrupted(name):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli.importlib, "import_module", interrupted)
    assert cli.main(["run", "--driver", "sim"]) == 130
    assert capsys.readouterr().err == "introspect run: interrupted\n"


def test_the_command_line_starts_without_the_models_libraries():
    # what loads before main() runs is out of reach of its Ctrl-C handling: keep it small
    code = "import sys, introspection.cli; print(sorted(m for m in ('scipy', 'numpy', 'numba') if m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "[]"


def test_ctrl_c_during_introspect_run_writes_its_summary_and_one_line(tmp_path, capsys, monkeypatch):
    """The trial ends aborted; --json says so (a summary of an earlier run at that path is no
    longer left behind as if it were this one's), and the command still ends as interrupted."""
    from introspection.commands import run as run_command
    real = run_command.run_trial
    monkeypatch.setattr(run_command, "run_trial",
                        lambda *a, plugins=(), **kw: real(*a, plugins=[*plugins, CtrlC(at=60)], **kw))
    out = tmp_path / "run.json"
    out.write_text('{"outcome": "success"}')    # the previous run's
    assert cli.main(["run", "--driver", "sim", "--record", str(tmp_path / "t"), "--json", str(out)]) == 130
    captured = capsys.readouterr()
    assert captured.err.strip() == "introspect run: interrupted"
    assert captured.out.startswith("aborted: approach (KeyboardInterrupt)")
    summary = json.loads(out.read_text())
    assert summary["outcome"] == "aborted" and 0 < summary["ticks"] < 100 and summary["reason"] == "KeyboardInterrupt"
    assert read_trial(tmp_path / "t").outcome == "aborted"


def test_sigterm_during_introspect_run_ends_the_trial_as_ctrl_c_does(tmp_path):
    """A service manager's stop (SIGTERM) mid-trial: the arm stopped, the trial recorded as
    aborted and its summary written, one line and exit 143."""
    import signal
    import time

    record, out = tmp_path / "t", tmp_path / "run.json"
    proc = subprocess.Popen([sys.executable, "-m", "introspection.cli", "run", "--driver", "sim", "--realtime",
                             "--record", str(record), "--json", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, signals = time.monotonic() + 60, record / "signals.csv"
        # the loop is running once rows past the header are flushed (every 10 ms of signal)
        while not (signals.is_file() and signals.read_text().count("\n") > 1) and time.monotonic() < deadline \
                and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate(timeout=5)
        proc.send_signal(signal.SIGTERM)
        stdout, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "introspect run: terminated (SIGTERM)", err
    assert stdout.startswith("aborted: approach (Terminated: SIGTERM)")
    summary = json.loads(out.read_text())
    assert summary["outcome"] == "aborted" and summary["reason"] == "Terminated: SIGTERM" and summary["ticks"] > 0
    assert read_trial(record).outcome == "aborted"


PYTHON_LOOP_TERMINATED = """
import os, signal, sys
from fsm import Plugin, TrialInterrupted
from introspection.cli import sigterm_as_interrupt
from introspection.commands.sim_trials import run_sim_trial

class Terminate(Plugin):
    ticks = 0
    def on_tick(self, obs):
        self.ticks += 1
        if self.ticks == 50:   # a service manager stops the process mid-trial
            os.kill(os.getpid(), signal.SIGTERM)

with sigterm_as_interrupt():
    try:
        run_sim_trial(None, 1, 200.0, out=sys.argv[1], plugins=[Terminate()])
    except TrialInterrupted as exc:
        print(exc.result.outcome, exc.result.ticks, exc.result.reason)
"""


def test_sigterm_in_a_python_loop_under_the_commands_handler_ends_the_trial_as_ctrl_c_does(tmp_path):
    proc = subprocess.run([sys.executable, "-c", PYTHON_LOOP_TERMINATED, str(tmp_path / "t")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    outcome, ticks, reason = proc.stdout.split(maxsplit=2)
    assert outcome == "aborted" and int(ticks) > 0 and reason.strip() == "Terminated: SIGTERM"
    assert read_trial(tmp_path / "t").outcome == "aborted"


WORKERS_WAIT = """
import os, sys, time
from tqdm import tqdm
from introspection.parallel import run_jobs

def bar_then_wait(ready, i):
    for _ in tqdm(range(1), disable=True):   # what a sampler's sweeps do in a worker
        pass
    open(os.path.join(ready, str(i)), "w").close()
    time.sleep(60)

run_jobs([(bar_then_wait, (sys.argv[1], i)) for i in range(2)], n_jobs=2)
"""


def test_ctrl_c_of_jobs_in_worker_processes_leaks_no_semaphore(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group while the pool's workers run jobs
    (a sampler's tqdm in each): the run ends without the resource tracker's leak warning."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-c", WORKERS_WAIT, str(tmp_path)], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while len(os.listdir(tmp_path)) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert len(os.listdir(tmp_path)) == 2, proc.communicate(timeout=5)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert "KeyboardInterrupt" in err
    assert "leaked" not in err, err


def test_a_reader_that_goes_away_ends_the_command_quietly_with_its_files_written(tmp_path):
    """`introspect run ... | head`: the trial's lines meet a closed pipe after the trial is
    recorded; no "Broken pipe" error, status 141 (128 + SIGPIPE), the recording intact."""
    proc = subprocess.Popen([sys.executable, "-m", "introspection.cli", "run", "--driver", "sim",
                             "--record", str(tmp_path / "t")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()   # the reader is gone before the command says anything
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""
    assert read_trial(tmp_path / "t").outcome == "success"
