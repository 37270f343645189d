"""Robot introspection with sticky HDP VAR(r) HMMs: models, features, skill library, evaluation."""
from introspection.hmm import StickyHDPHMM
from introspection.skills import Introspector, SkillLibrary, TrainingSettings, Verdict

__all__ = ["Introspector", "SkillLibrary", "StickyHDPHMM", "TrainingSettings", "Verdict"]
