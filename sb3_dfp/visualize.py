"""
Pictures of a DFP or EnsembleDFP model (matplotlib, PNG).

- The thesis' policy pictures (section 3.1.2): for a MiniGrid map, four copies of the map (agent
  facing right, down, left, up) with the greedy action in every free cell; for MountainCar, the
  position x velocity plane coloured by the greedy action.
- Beyond the thesis: predicted against actual future measurement changes along one episode.

    python -m sb3_dfp.visualize MODEL.zip --env MiniGridDFP-Medium-v0 --goal 1 0 --out policy.png
"""

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch, Rectangle
from minigrid.core.world_object import Goal, Lava, Wall
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import unwrap_wrapper
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_dfp.common.contract import GOAL_KEY, MEASUREMENTS_KEY, OBSERVATION_KEY
from sb3_dfp.common.evaluation import evaluate_goals
from sb3_dfp.common.wrappers import MeasurementWrapper
from sb3_dfp.dfp import DFP
from sb3_dfp.ensemble_dfp import EnsembleDFP
from sb3_dfp.ensemble_dfp.policies import EnsembleDFPPolicy
from sb3_dfp.envs import make_dfp_env
from sb3_dfp.envs.mountain_car import MountainCarMeasure
from sb3_dfp.envs.two_goal_maps import GOAL_COLORS, TwoGoalMap

# MiniGrid directions: right, down, left, up (x to the right, y downwards)
DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))
DIRECTION_NAMES = ("right", "down", "left", "up")
TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
ACTION_COLORS = {FORWARD: "tab:red", TURN_LEFT: "tab:gray", TURN_RIGHT: "tab:gray"}
MOUNTAIN_CAR_ACTIONS = ("push left", "no push", "push right")
MOUNTAIN_CAR_COLORS = ("tab:blue", "lightgray", "tab:orange")


def load_model(path: str | Path) -> DFP:
    """Load a DFP or an EnsembleDFP model, whichever the file holds."""
    data, _, _ = load_from_zip_file(path, load_data=True)
    algorithm = EnsembleDFP if issubclass(data["policy_class"], EnsembleDFPPolicy) else DFP  # type: ignore[index]
    return algorithm.load(path, device="cpu")


def _wrapper_layers(env: gym.Env) -> tuple[list[gym.Wrapper], gym.Env]:
    """The env's wrappers, outermost first, and the env they wrap."""
    layers: list[gym.Wrapper] = []
    layer: Any = env
    while isinstance(layer, gym.Wrapper):
        layers.append(layer)
        layer = layer.env
    return layers, layer


def _measurement_wrapper(env: gym.Env) -> MeasurementWrapper:
    measurement_wrapper = unwrap_wrapper(env, MeasurementWrapper)
    if isinstance(measurement_wrapper, MeasurementWrapper):  # unwrap_wrapper's type is any gym.Wrapper
        return measurement_wrapper
    raise ValueError("The env has no MeasurementWrapper: make it with its DFP measurements.")


def _goal(env: gym.Env, goal: Sequence[float] | None) -> np.ndarray:
    return np.asarray(_measurement_wrapper(env).goal if goal is None else goal, dtype=np.float32)


def _minigrid_observation(env: gym.Env, measurements: np.ndarray, goal: np.ndarray) -> dict[str, np.ndarray]:
    """The DFP observation of the map's current state, through the env's observation wrappers."""
    layers, base = _wrapper_layers(env)
    observation: Any = base.gen_obs()  # type: ignore[attr-defined]
    for wrapper in reversed(layers):
        if isinstance(wrapper, gym.ObservationWrapper):
            observation = wrapper.observation(observation)
        elif isinstance(wrapper, MeasurementWrapper):
            observation = {**wrapper._dict_observation(observation, measurements), GOAL_KEY: goal}
    return observation


def plot_minigrid_policy(model: DFP, env: gym.Env, path: str | Path, goal: Sequence[float] | None = None) -> None:
    """
    Four copies of the map (agent facing right, down, left, up) with the greedy action in every
    free cell: a red arrow to move forward, a grey arrow towards the direction it turns to.

    :param model: a DFP or EnsembleDFP model trained on the map
    :param env: the map (e.g. ``gym.make("MiniGridDFP-Medium-v0")``)
    :param path: PNG file to write
    :param goal: the goal to act for (default: the env's)
    """
    base = env.unwrapped
    if not isinstance(base, TwoGoalMap):
        raise ValueError(f"plot_minigrid_policy needs one of the thesis' MiniGrid maps, got {base}.")
    env.reset(seed=0)
    goal_array = _goal(env, goal)
    measurements = np.zeros(len(GOAL_COLORS), dtype=np.float32)
    grid = base.grid
    # The agent can stand on empty cells (goals send it back to the start, lava ends the episode)
    free_cells = [(x, y) for y in range(grid.height) for x in range(grid.width) if grid.get(x, y) is None]
    states = [(position, direction) for direction in range(4) for position in free_cells]
    observations = []
    for position, direction in states:
        base.agent_pos, base.agent_dir = position, direction
        observations.append(_minigrid_observation(env, measurements, goal_array))
    batch = {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}
    actions, _ = model.predict(batch, deterministic=True)

    figure, axes = plt.subplots(1, 4, figsize=(4 * grid.width * 0.45 + 1, grid.height * 0.45 + 1.2))
    for direction, axis in enumerate(axes):
        for y in range(grid.height):
            for x in range(grid.width):
                world_object = grid.get(x, y)
                color = "white"
                if isinstance(world_object, Wall):
                    color = "dimgray"
                elif isinstance(world_object, Lava):
                    color = "orange"
                elif isinstance(world_object, Goal):
                    color = "limegreen" if world_object.color == "green" else "royalblue"
                axis.add_patch(Rectangle((x, y), 1, 1, facecolor=color, edgecolor="lightgray", linewidth=0.5))
        axis.set_title(f"facing {DIRECTION_NAMES[direction]}")
        axis.set_xlim(0, grid.width)
        axis.set_ylim(grid.height, 0)
        axis.set_aspect("equal")
        axis.axis("off")
    for ((x, y), direction), action in zip(states, actions, strict=True):
        heading = {FORWARD: direction, TURN_LEFT: (direction - 1) % 4, TURN_RIGHT: (direction + 1) % 4}[int(action)]
        dx, dy = DIRECTIONS[heading]
        axes[direction].arrow(
            x + 0.5 - 0.3 * dx, y + 0.5 - 0.3 * dy, 0.45 * dx, 0.45 * dy,
            width=0.06, head_width=0.25, color=ACTION_COLORS[int(action)], length_includes_head=True,
        )  # fmt: skip
    handles = [Patch(color=ACTION_COLORS[FORWARD], label="forward"), Patch(color=ACTION_COLORS[TURN_LEFT], label="turn")]
    figure.legend(handles=handles, loc="lower center", ncol=2)
    figure.suptitle(f"Greedy policy for goal {np.round(goal_array, 2).tolist()}")
    figure.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(figure)


def plot_mountain_car_policy(
    model: DFP,
    env: gym.Env,
    path: str | Path,
    goal: Sequence[float] | None = None,
    episode_return: float = -100.0,
    resolution: int = 120,
) -> None:
    """
    The position x velocity plane coloured by the greedy action.

    :param model: a DFP or EnsembleDFP model trained on MountainCar
    :param env: MountainCar with its DFP measurements (``MountainCarMeasurements``)
    :param path: PNG file to write
    :param goal: the goal to act for (default: the env's)
    :param episode_return: the return measurement fed to the network (the picture is one slice of
        the state space, in the middle of an episode)
    :param resolution: cells per axis
    """
    wrapper = _measurement_wrapper(env)
    if not isinstance(wrapper.measure, MountainCarMeasure):
        raise ValueError("plot_mountain_car_policy needs MountainCar with MountainCarMeasurements.")
    base = env.unwrapped
    positions = np.linspace(base.min_position, base.max_position, resolution)  # type: ignore[attr-defined]
    velocities = np.linspace(-base.max_speed, base.max_speed, resolution)  # type: ignore[attr-defined]
    position, velocity = np.meshgrid(positions, velocities)
    measurements = wrapper.measure.of_state(position, velocity, np.asarray(episode_return))
    states = {
        MEASUREMENTS_KEY: measurements.reshape(-1, wrapper.n_measurements),
        GOAL_KEY: np.tile(_goal(env, goal), (position.size, 1)),
    }
    if wrapper.keep_observation:
        states[OBSERVATION_KEY] = np.stack([position.ravel(), velocity.ravel()], axis=1)
    actions, _ = model.predict({key: value.astype(np.float32) for key, value in states.items()}, deterministic=True)

    figure, axis = plt.subplots(figsize=(7, 5))
    colormap = matplotlib.colors.ListedColormap(MOUNTAIN_CAR_COLORS)
    extent = (positions[0], positions[-1], velocities[0], velocities[-1])
    axis.imshow(
        actions.reshape(position.shape), origin="lower", extent=extent, aspect="auto", cmap=colormap, vmin=-0.5, vmax=2.5
    )
    axis.set_xlabel("position")
    axis.set_ylabel("velocity")
    axis.legend(handles=[Patch(color=c, label=n) for c, n in zip(MOUNTAIN_CAR_COLORS, MOUNTAIN_CAR_ACTIONS, strict=True)])
    axis.set_title("Greedy policy")
    figure.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(figure)


def plot_predictions(model: DFP, env: gym.Env, path: str | Path, seed: int = 0, goal: Sequence[float] | None = None) -> None:
    """
    Predicted against actual future changes of every measurement along one greedy episode, one
    panel per measurement and offset. The actual change at step t and offset k is
    ``m[t + k] - m[t]``; past the episode's end it is missing (NaN, not drawn) where a time limit
    cut the episode (the future is unknown), and the change to the last measurement where the
    episode terminated (the measurements stay, as in DFP's targets): see
    :func:`~sb3_dfp.common.evaluation.actual_future_changes`.

    :param model: a DFP or EnsembleDFP model
    :param env: an env like the one it was trained on, with its DFP measurements (not its training
        env, whose goal this sets)
    :param path: PNG file to write
    :param seed: the episode's seed
    :param goal: the goal to act for (default: the env's)
    """
    (evaluation,) = evaluate_goals(model, env, [_goal(env, goal)], n_eval_episodes=1, seed=seed, return_predictions=True)
    assert evaluation.predictions is not None
    (episode,) = evaluation.predictions
    # The predictions for the action taken
    predictions = episode.predicted_changes[np.arange(len(episode.actions)), episode.actions]
    actual, future_steps = episode.actual_changes, list(model.future_steps)

    n_measurements = actual.shape[2]
    figure, axes = plt.subplots(
        n_measurements, len(future_steps), figsize=(3 * len(future_steps), 2.4 * n_measurements), squeeze=False
    )
    for j in range(n_measurements):
        for index, k in enumerate(future_steps):
            axis = axes[j, index]
            axis.plot(predictions[:, index, j], label="predicted", color="tab:blue")
            axis.plot(actual[:, index, j], label="actual", color="black", linestyle="--")
            axis.set_title(f"measurement {j}, offset {k}", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    figure.supxlabel("step of the episode")
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


def plot_policy(model: DFP, env: gym.Env, path: str | Path, goal: Sequence[float] | None = None) -> None:
    """The thesis' policy picture for the env: a MiniGrid map or MountainCar."""
    if isinstance(env.unwrapped, TwoGoalMap):
        plot_minigrid_policy(model, env, path, goal)
    elif isinstance(_measurement_wrapper(env).measure, MountainCarMeasure):
        plot_mountain_car_policy(model, env, path, goal)
    else:
        raise ValueError("Policy pictures exist for the thesis' MiniGrid maps and MountainCar; use --kind predictions.")


class PolicyPictureCallback(BaseCallback):
    """
    Save the policy picture (see :func:`plot_policy`) every ``save_freq`` calls while training,
    as ``<save_path>/policy_<timesteps>.png``. Usable as an RL Zoo ``callback:`` entry::

        callback:
          - sb3_dfp.visualize.PolicyPictureCallback:
              env_id: MiniGridDFP-Medium-v0
              save_freq: 10000

    :param env_id: the env to picture (a MiniGrid map or MountainCar-v0), made with its DFP measurements
    :param save_freq: calls (steps of each env) between pictures
    :param save_path: folder of the pictures
    :param goal: the goal to act for (default: the env's)
    :param verbose: 1 to print where each picture goes
    """

    def __init__(
        self,
        env_id: str,
        save_freq: int = 10_000,
        save_path: str = "policy_pictures",
        goal: Sequence[float] | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        if save_freq < 1:
            raise ValueError(f"save_freq must be a positive number of calls, got {save_freq}.")
        self.env_id = env_id
        self.save_freq = save_freq
        self.save_path = Path(save_path)
        self.goal = goal

    def _init_callback(self) -> None:
        self.save_path.mkdir(parents=True, exist_ok=True)
        self.picture_env = make_dfp_env(self.env_id)

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            path = self.save_path / f"policy_{self.num_timesteps}.png"
            plot_policy(self.model, self.picture_env, path, self.goal)  # type: ignore[arg-type]
            if self.verbose >= 1:
                print(f"Saved the policy picture to {path}")
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a saved DFP or EnsembleDFP model (.zip)")
    parser.add_argument("--env", required=True, help="env id (MiniGridDFP-*, MountainCar-v0...)")
    parser.add_argument("--goal", type=float, nargs="+", default=None, help="goal weights (default: the env's)")
    parser.add_argument("--kind", choices=("policy", "predictions"), default="policy")
    parser.add_argument("--out", required=True, help="PNG file to write")
    args = parser.parse_args()

    model = load_model(args.model)
    env = make_dfp_env(args.env)
    if args.kind == "policy":
        plot_policy(model, env, args.out, args.goal)
    else:
        plot_predictions(model, env, args.out, goal=args.goal)
    print(f"Wrote {args.out}")


if __name__ == "__main__":
    main()
