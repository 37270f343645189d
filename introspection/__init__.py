"""Robot introspection with sticky HDP VAR(r) HMMs: models, features, skill library, evaluation."""
from introspection.hmm import StickyHDPHMM

__all__ = ["StickyHDPHMM"]
