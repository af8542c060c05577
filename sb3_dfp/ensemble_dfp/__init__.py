from sb3_dfp.ensemble_dfp.ensemble_dfp import EnsembleDFP
from sb3_dfp.ensemble_dfp.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, most_uncertain_action

__all__ = ["CnnPolicy", "EnsembleDFP", "MlpPolicy", "MultiInputPolicy", "most_uncertain_action"]
