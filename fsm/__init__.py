"""The task as a state machine of skills, the executor loop and recovery hooks.

    from fsm import run_trial, snap_assembly_task, IntrospectionPlugin
    result = run_trial(sensor, arm, snap_assembly_task(), plugins=[IntrospectionPlugin(intro)],
                       recorder_path="trials/0001")
"""
from fsm.chart import build_chart, chart_class, to_dot, to_mermaid, write_diagram
from fsm.executor import Executor, TrialLog, TrialResult, UserCodeError, run_trial
from fsm.observation import Observation
from fsm.plugins import Event, IntrospectionPlugin, Plugin
from fsm.recovery import RecoveryContext, RecoveryError, RecoveryRegistry, back_off_and_retry
from fsm.scheduler import FixedRate, Lockstep
from fsm.skills import GuardedMove, HoldForce, PushUntilSnap, RotateInContact, Skill
from fsm.task import Task

__all__ = [
    "Event", "Executor", "FixedRate", "GuardedMove", "HoldForce", "IntrospectionPlugin", "Lockstep",
    "Observation", "Plugin", "PushUntilSnap", "RecoveryContext", "RecoveryError", "RecoveryRegistry",
    "RotateInContact", "Skill", "Task", "TrialLog", "TrialResult", "UserCodeError",
    "back_off_and_retry", "build_chart", "chart_class", "run_trial", "to_dot", "to_mermaid",
    "write_diagram",
]
