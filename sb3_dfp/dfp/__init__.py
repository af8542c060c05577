from sb3_dfp.dfp.dfp import DFP
from sb3_dfp.dfp.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["DFP", "CnnPolicy", "MlpPolicy", "MultiInputPolicy"]
