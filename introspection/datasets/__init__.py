"""Trials: the project's own format (reader and writers), the HIRO and ROS bag loaders, and loading a
whole tree."""
from .dropped_rows import fill_dropped_rows
from .hiro import read_hiro_trial
from .loader import find_trial_folders, load_trials, read_any_trial
from .rosbag import BagTopics, read_bag
from .trial import RECOVERY_SEGMENT, Segment, Trial, TrialError, segments_from_labels
from .trial_folder import write_trial
from .trial_format import TrialWriter, read_trial, trial_recorder

__all__ = ["RECOVERY_SEGMENT", "BagTopics", "Segment", "Trial", "TrialError", "TrialWriter",
           "fill_dropped_rows", "find_trial_folders", "load_trials", "read_any_trial", "read_bag", "read_hiro_trial",
           "read_trial", "segments_from_labels", "trial_recorder", "write_trial"]
