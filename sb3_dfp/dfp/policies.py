from stable_baselines3.common.torch_layers import CombinedExtractor

from sb3_dfp.common.policies import BaseDFPPolicy
from sb3_dfp.common.torch_layers import DFPCnn


class DFPPolicy(BaseDFPPolicy):
    """
    Policy class for DFP: one predictor of the future changes of the measurements for every action,
    acting by the goal-weighted argmax of its predictions. See
    :class:`~sb3_dfp.common.policies.BaseDFPPolicy` for the network and the parameters.
    """


MlpPolicy = DFPPolicy


class CnnPolicy(DFPPolicy):
    """DFP policy with the DFP paper's CNN as perception module, for an image ``observation``."""

    default_features_extractor_class = DFPCnn


class MultiInputPolicy(DFPPolicy):
    """
    DFP policy whose perception module reads any number of inputs besides the measurements
    and the goal (SB3's ``CombinedExtractor``: a CNN per image, vectors flattened).
    """

    default_features_extractor_class = CombinedExtractor
