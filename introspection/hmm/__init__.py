"""Sticky HDP hidden Markov models with VAR(r) and Gaussian emissions."""
from introspection.hmm.model import PosteriorSamples, StickyHDPHMM

__all__ = ["PosteriorSamples", "StickyHDPHMM"]
