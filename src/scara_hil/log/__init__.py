"""Trial logs: one MCAP file per trial (writer), read back and recovered (reader)."""
from . import schemas
from .frame_tap import ECHOING_INTERFACES, FrameTap
from .reader import TrialLog, read_trial, run_paths, trial_files
from .writer import LogError, RunLog, run_metadata, trial_path

__all__ = ["ECHOING_INTERFACES", "schemas", "FrameTap", "LogError", "RunLog", "TrialLog", "read_trial", "run_metadata",
           "run_paths", "trial_files", "trial_path"]
