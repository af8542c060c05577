import os

from sb3_dfp.common.buffers import EventReplayBuffer, MultiHorizonReplayBuffer
from sb3_dfp.common.evaluation import evaluate_goals
from sb3_dfp.common.wrappers import (
    CumulativeReward,
    EnvCallCounter,
    Measure,
    MeasurementWrapper,
    VecCumulativeReward,
    set_goal,
)
from sb3_dfp.dfp import DFP
from sb3_dfp.ensemble_dfp import EnsembleDFP, most_uncertain_action
from sb3_dfp.envs import MountainCarMeasurements  # also registers the MiniGrid and ViZDoom ids

# Read version from file
version_file = os.path.join(os.path.dirname(__file__), "version.txt")
with open(version_file) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = [
    "DFP",
    "CumulativeReward",
    "EnsembleDFP",
    "EnvCallCounter",
    "EventReplayBuffer",
    "Measure",
    "MeasurementWrapper",
    "MountainCarMeasurements",
    "MultiHorizonReplayBuffer",
    "VecCumulativeReward",
    "evaluate_goals",
    "most_uncertain_action",
    "set_goal",
]
