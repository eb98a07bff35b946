"""Learning on the machine: learning laws (what turns a trial's error into the next feedforward)
and campaigns of trials on a real or simulated machine."""

from mimoilc.learning.campaign import Campaign  # trial-by-trial campaigns (SQLite store)
from mimoilc.learning.history import CampaignHistory, CampaignStatus
from mimoilc.learning.law import LAW_TYPES, LearningLaw, register_law
from mimoilc.learning.lawfile import load_law, save_law
from mimoilc.learning.lti import LtiLaw
from mimoilc.learning.norm_optimal import NormOptimalLaw  # norm-optimal ILC (lifted cost, O(N))
from mimoilc.learning.schedule import ScheduledLaw  # trial-varying learning gain around a law
from mimoilc.learning.signals import read_signal, write_signal  # .csv/.npy/.npz/.mat signals

__all__ = ["LAW_TYPES", "LearningLaw", "register_law", "LtiLaw", "load_law", "save_law",
           "Campaign", "CampaignHistory", "CampaignStatus", "read_signal", "write_signal",
           "NormOptimalLaw", "ScheduledLaw"]
