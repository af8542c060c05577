"""
The thesis' MiniGrid maps (sections 3.1.1 and 4.2): three actions, a green and a blue goal that
count and put the agent back in the start area (the episode goes on), lava that ends the episode.
"""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Goal, Lava
from minigrid.minigrid_env import MiniGridEnv
from minigrid.wrappers import OneHotPartialObsWrapper

from sb3_dfp.common.wrappers import MeasurementWrapper

GOAL_COLORS = ("green", "blue")


class TwoGoalMap(MiniGridEnv):
    """
    A map with goal tiles that count instead of ending the episode.

    Actions: 0 turn left, 1 turn right, 2 forward. Stepping onto a goal tile adds one to that
    colour's counter (``info["goals_reached"]``, [green, blue]) and puts the agent back at a random
    free cell of the start area, facing a random direction (or at the fixed start, when the start
    area is one cell). Lava ends the episode.

    Subclasses draw the map in ``_draw`` and set the start area.

    :param width: grid width, walls included
    :param height: grid height, walls included
    :param start_area: (left, top, width, height) of the start area, in grid cells
    :param start_dir: the agent's direction at a fixed start (0 right, 1 down, 2 left, 3 up);
        None for a random one
    :param max_steps: episode length
    """

    def __init__(
        self,
        width: int,
        height: int,
        start_area: tuple[int, int, int, int],
        start_dir: int | None,
        max_steps: int,
        **kwargs: Any,
    ):
        self.start_area = start_area
        self.start_dir = start_dir
        self.goals_reached = np.zeros(len(GOAL_COLORS))
        super().__init__(
            mission_space=MissionSpace(mission_func=lambda: "reach the goals the goal vector asks for"),
            width=width,
            height=height,
            max_steps=max_steps,
            see_through_walls=True,
            **kwargs,
        )
        self.action_space = spaces.Discrete(3)

    def _draw(self, grid: Grid) -> None:
        raise NotImplementedError

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        self._draw(self.grid)
        self._respawn()

    def _respawn(self) -> None:
        left, top, area_width, area_height = self.start_area
        self.agent_pos = (-1, -1)  # off the grid, so that place_agent may choose any free cell
        self.place_agent(top=(left, top), size=(area_width, area_height), rand_dir=self.start_dir is None)
        if self.start_dir is not None:
            self.agent_dir = self.start_dir

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self.goals_reached = np.zeros(len(GOAL_COLORS))
        observation, info = super().reset(seed=seed, options=options)
        return observation, {**info, "goals_reached": self.goals_reached.copy()}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, _reward, terminated, truncated, info = super().step(action)
        cell = self.grid.get(*self.agent_pos)
        if isinstance(cell, Goal):
            self.goals_reached[GOAL_COLORS.index(cell.color)] += 1
            self._respawn()
            observation, terminated = self.gen_obs(), False
        # The counters are the task (make_map's reward is their goal-weighted change); MiniGrid's reward is dropped
        return observation, 0.0, terminated, truncated, {**info, "goals_reached": self.goals_reached.copy()}


class SmallMap(TwoGoalMap):
    """
    The small map: 3x3 cells, a fixed start at the top left facing right, the green goal at the
    bottom right (reachable in 5 steps, so 20 goals per 100-step episode at best)::

        #####
        #>  #
        #   #
        #  G#
        #####
    """

    def __init__(self, max_steps: int = 100, **kwargs: Any):
        super().__init__(5, 5, start_area=(1, 1, 1, 1), start_dir=0, max_steps=max_steps, **kwargs)

    def _draw(self, grid: Grid) -> None:
        grid.set(3, 3, Goal("green"))


class MediumMap(TwoGoalMap):
    """
    The medium map: 7x7 cells, a random start in the central 3x3 area (S), the green goal at the
    top right and the blue one at the bottom left; a random walk finds both::

        #########
        #      G#
        #       #
        #  SSS  #
        #  SSS  #
        #  SSS  #
        #       #
        #B      #
        #########
    """

    def __init__(self, max_steps: int = 200, **kwargs: Any):
        super().__init__(9, 9, start_area=(3, 3, 3, 3), start_dir=None, max_steps=max_steps, **kwargs)

    def _draw(self, grid: Grid) -> None:
        grid.set(7, 1, Goal("green"))
        grid.set(1, 7, Goal("blue"))


class LargeMap(TwoGoalMap):
    """
    The large map: a harder medium map. The green goal is a few steps from the random start (S);
    the blue goal lies at the end of a long corridor walled by lava (V), which ends the episode,
    so a random walk rarely reaches it (a hard-exploration problem)::

        ###################
        #   G#VVVVVVVVVVVV#
        #SSS #VVVVVVVVVVVV#
        #SSS             B#
        #SSS #VVVVVVVVVVVV#
        #    #VVVVVVVVVVVV#
        ###################
    """

    def __init__(self, max_steps: int = 300, **kwargs: Any):
        super().__init__(19, 7, start_area=(1, 2, 3, 3), start_dir=None, max_steps=max_steps, **kwargs)

    def _draw(self, grid: Grid) -> None:
        grid.set(4, 1, Goal("green"))
        grid.vert_wall(5, 1, 2)
        grid.vert_wall(5, 4, 2)
        for y in (1, 2, 4, 5):
            for x in range(6, 18):
                grid.set(x, y, Lava())
        grid.set(17, 3, Goal("blue"))


def _goals_reached(observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
    return info["goals_reached"]


MAPS: dict[str, type[TwoGoalMap]] = {"small": SmallMap, "medium": MediumMap, "large": LargeMap}


def make_map(
    map_name: str,
    goal: tuple[float, float] | None = None,
    goal_space: str | None = None,
    **kwargs: Any,
) -> gym.Env:
    """
    A map with DFP's dict observation: ``observation`` (the agent's 7x7 view, one-hot encoded by
    minigrid's ``OneHotPartialObsWrapper`` and flattened), ``measurements`` [green, blue goals
    reached] and ``goal``; the reward is the goal-weighted number of goals reached at the step.
    Registered as ``MiniGridDFP-Small-v0``, ``-Medium-v0`` and ``-Large-v0``.

    :param map_name: "small", "medium" or "large"
    :param goal: fixed goal weights for [green, blue] (default [1, 1])
    :param goal_space: draw a goal per episode instead (see :class:`~sb3_dfp.common.wrappers.MeasurementWrapper`)
    :param kwargs: the map's own parameters (``max_steps``, ``render_mode``...)
    """
    if map_name not in MAPS:
        raise ValueError(f"Unknown map {map_name!r}: choose among {sorted(MAPS)}.")
    env: gym.Env = OneHotPartialObsWrapper(MAPS[map_name](**kwargs))
    assert isinstance(env.observation_space, spaces.Dict)
    view_size = int(np.prod(env.observation_space["image"].shape or ()))
    env = gym.wrappers.TransformObservation(
        env,
        lambda observation: observation["image"].reshape(-1).astype(np.float32),
        spaces.Box(0.0, 1.0, shape=(view_size,), dtype=np.float32),
    )
    return MeasurementWrapper(
        env, _goals_reached, n_measurements=len(GOAL_COLORS), goal=goal, goal_space=goal_space, reward_from_goal=True
    )
