"""The skill library (one sticky HDP HMM per skill), its learned anomaly kinds and the online introspector."""
from introspection.skills.anomaly_kinds import UNKNOWN, AnomalyKinds, KindDecision
from introspection.skills.config import CONFIGS, ModelConfig, TrainingSettings, get_config
from introspection.skills.introspector import Introspector, Verdict
from introspection.skills.library import SkillLibrary, SkillModel
from introspection.skills.scorer import SkillScorer

__all__ = ["UNKNOWN", "AnomalyKinds", "CONFIGS", "KindDecision", "Introspector", "ModelConfig", "SkillLibrary", "SkillModel", "SkillScorer",
           "TrainingSettings", "Verdict", "get_config"]
