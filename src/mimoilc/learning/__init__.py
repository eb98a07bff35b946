"""Learning on the machine: learning laws (what turns a trial's error into the next feedforward)
and campaigns of trials on a real or simulated machine."""

from mimoilc.learning.law import LAW_TYPES, LearningLaw, register_law

__all__ = ["LAW_TYPES", "LearningLaw", "register_law"]
