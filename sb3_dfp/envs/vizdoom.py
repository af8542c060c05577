"""ViZDoom, the DFP paper's domain: health gathering with DFP measurements (extra ``[vizdoom]``)."""

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from PIL import Image

from sb3_dfp.common.contract import OBSERVATION_KEY
from sb3_dfp.common.wrappers import MeasurementWrapper

HEALTH_GATHERING_IDS = ("VizdoomHealthGathering-v1", "VizdoomHealthGatheringSupreme-v1")
# defend_the_center's own game variables, and the kill count added for DFP
DEFEND_THE_CENTER_VARIABLES = "{ AMMO2 HEALTH KILLCOUNT }"


def _game_variables(observation: dict[str, np.ndarray], reward: float, info: dict[str, Any]) -> np.ndarray:
    return observation["gamevariables"]


class GameEpisodeEnd(gym.Wrapper):
    """
    ViZDoom's episode ends made right for DFP. ViZDoom 1.3 reports a timeout as a termination *and*
    a truncation, so SB3 would record no time-limit truncation and the replay buffer would treat
    the timeout as the episode's end for good; and its last observation is all zeros (the episode's
    state is gone), so the buffer would repeat health 0 after every episode the agent survives.
    Here a death is a termination, a timeout a truncation only, and the last observation's game
    variables are read from the game itself: the health at the timeout, or the dead player's (<= 0).

    :param env: a ViZDoom gymnasium env
    """

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            game = self.env.unwrapped.game  # type: ignore[attr-defined]
            dead = game.is_player_dead()
            terminated, truncated = dead, not dead
            variables = [game.get_game_variable(variable) for variable in game.get_available_game_variables()]
            observation = {**observation, "gamevariables": np.array(variables, dtype=np.float32)}
        return observation, reward, terminated, truncated, info


class VizdoomMeasurements(MeasurementWrapper):
    """
    A ViZDoom gymnasium env for DFP: the screen as a grayscale ``screen_size`` square under
    ``observation`` (for ``CnnPolicy``), the game variables (health, for health gathering) as the
    measurements, and the goal.

    :param env: a ViZDoom env with ``screen`` and ``gamevariables`` observations
    :param goal: fixed goal weights, one per game variable (default: all ones)
    :param goal_space: draw a goal per episode instead (see :class:`~sb3_dfp.common.wrappers.MeasurementWrapper`)
    :param screen_size: side of the grayscale screen (the DFP paper: 84)
    """

    def __init__(
        self,
        env: gym.Env,
        goal: tuple[float, ...] | None = None,
        goal_space: str | None = None,
        screen_size: int = 84,
    ):
        game_variables = env.observation_space["gamevariables"]  # type: ignore[index]
        # The env's own entries are replaced by the small screen alone
        super().__init__(
            GameEpisodeEnd(env),
            _game_variables,
            n_measurements=game_variables.shape[0],
            goal=goal,
            goal_space=goal_space,
            keep_observation=False,
        )
        self.screen_size = screen_size
        screen_space = spaces.Box(0, 255, shape=(screen_size, screen_size, 1), dtype=np.uint8)
        assert isinstance(self.observation_space, spaces.Dict)
        self.observation_space = spaces.Dict({**self.observation_space.spaces, OBSERVATION_KEY: screen_space})

    def _dict_observation(self, observation: Any, measurements: np.ndarray) -> dict[str, Any]:
        screen = Image.fromarray(observation["screen"]).convert("L")
        small = screen.resize((self.screen_size, self.screen_size), Image.Resampling.BILINEAR)
        return {**super()._dict_observation(observation, measurements), OBSERVATION_KEY: np.asarray(small)[:, :, None]}


def make_health_gathering(
    env_id: str = "VizdoomHealthGathering-v1",
    goal: tuple[float, ...] | None = None,
    goal_space: str | None = None,
    screen_size: int = 84,
    **kwargs: Any,
) -> gym.Env:
    """
    ViZDoom health gathering for DFP, registered as ``VizdoomDFP-HealthGathering-v1`` and
    ``VizdoomDFP-HealthGatheringSupreme-v1``.

    :param env_id: ``VizdoomHealthGathering-v1`` or ``VizdoomHealthGatheringSupreme-v1``
    :param kwargs: passed to the ViZDoom env (``frame_skip``, ``max_buttons_pressed``...)

    See :class:`VizdoomMeasurements` for the other parameters.
    """
    if env_id not in HEALTH_GATHERING_IDS:
        raise ValueError(f"Unknown health gathering env {env_id!r}: choose among {HEALTH_GATHERING_IDS}.")
    _register_vizdoom()
    return VizdoomMeasurements(gym.make(env_id, **kwargs), goal=goal, goal_space=goal_space, screen_size=screen_size)


def make_defend_the_center(
    goal: tuple[float, ...] | None = None,
    goal_space: str | None = "pos",
    screen_size: int = 84,
    **kwargs: Any,
) -> gym.Env:
    """
    ViZDoom's defend_the_center for DFP, with three measurements, [ammo, health, kills] (the kill
    count is added to the scenario's game variables), and by default a goal drawn per episode in
    [0, 1]^3, so that one model serves any goal: registered as ``VizdoomDFP-DefendTheCenter-v1``.

    :param kwargs: passed to the ViZDoom env (``frame_skip``...)

    See :class:`VizdoomMeasurements` for the other parameters.
    """
    _register_vizdoom()
    env = gym.make("VizdoomDefendCenter-v1", available_game_variables=DEFEND_THE_CENTER_VARIABLES, **kwargs)
    return VizdoomMeasurements(env, goal=goal, goal_space=goal_space, screen_size=screen_size)


def _register_vizdoom() -> None:
    try:
        import vizdoom.gymnasium_wrapper  # noqa: F401 (registers the ViZDoom envs)
    except ImportError as error:
        raise ImportError('ViZDoom is an optional extra: pip install -e ".[vizdoom]" in the sb3-dfp clone') from error
