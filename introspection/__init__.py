"""Robot introspection with sticky HDP VAR(r) HMMs: models, features, skill library, evaluation.

The names below load on first use, so that `introspect` (whose command modules import what they
need) starts without the models' libraries: a Ctrl-C while they load is then its to report."""
import importlib

_HOMES = {"StickyHDPHMM": "introspection.hmm", "Introspector": "introspection.skills",
          "SkillLibrary": "introspection.skills", "TrainingSettings": "introspection.skills",
          "Verdict": "introspection.skills"}

__all__ = ["Introspector", "SkillLibrary", "StickyHDPHMM", "TrainingSettings", "Verdict"]


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module 'introspection' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value
    return value
