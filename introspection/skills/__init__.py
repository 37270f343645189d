"""The skill library (one sticky HDP HMM per skill) and the online introspector."""
from introspection.skills.config import CONFIGS, ModelConfig, TrainingSettings, get_config
from introspection.skills.introspector import Introspector, Verdict
from introspection.skills.library import SkillLibrary, SkillModel
from introspection.skills.scorer import SkillScorer

__all__ = ["CONFIGS", "Introspector", "ModelConfig", "SkillLibrary", "SkillModel", "SkillScorer",
           "TrainingSettings", "Verdict", "get_config"]
