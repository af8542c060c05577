"""
DFP on an env the package does not ship, gymnasium's Acrobot-v1: the worked example of the guide
page "DFP on your own env" (docs/guide/own_env.md; reports docs/reports/own_env_acrobot.md and
own_env_acrobot_action_repeat.md).

Three setups, trained on the given seeds for the same budget in *env steps* (``--action-repeat n``
gives the example n times fewer actions), then the FINAL policy is evaluated greedily:

- ``dfp-defaults``: DFP with every default on the plain env (its cumulative reward is the one
  measurement, goal [1], an action every env step), the baseline that never sees the goal;
- ``dfp-example``: the worked example: measurements [tip height, mechanical energy, return]
  (:class:`AcrobotMeasure`), an action every env step (``--action-repeat`` wraps the env in
  ``gymnasium.wrappers.RepeatAction``), a goal drawn per episode in [-1, 1]^3, the scales and
  settings of ``EXAMPLE_HYPERPARAMETERS``; the same model is tested with every goal of ``--goals``;
- ``dqn``: the RL Zoo's DQN entry for Acrobot-v1 (rl_zoo3's hyperparams/dqn.yml), budget replaced.

Each run appends a JSON line to ``--out`` with the manifest (commit, resolved hyperparameters,
command, seeds, date, machine), the evaluation per goal (mean, sd and every episode's return, the
share of episodes that reach the goal, the mean tip height and energy, the first episodes' tip
heights) and the logged ``train/objective_spread`` (DFP). ``--plot`` draws the tip heights per goal
of the ``dfp-example`` lines of a results file instead of training.

    python benchmarks/own_env.py --setup dfp-example --seeds 0 1 2 --out results.jsonl
    python benchmarks/own_env.py --setup dfp-defaults dfp-example dqn --seeds 100 101 102 --out results.jsonl
    python benchmarks/own_env.py --plot results.jsonl --picture goals.png

The measure is the package's :class:`sb3_dfp.envs.AcrobotMeasure` (the zoo entry's
``sb3_dfp.envs.AcrobotMeasurements``).
"""

import argparse
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from benchmark_utils import (
    load_entry,
    make_model,
    manifest,
    monitored_env_steps,
    read_results,
    report,
    resolved_hyperparameters,
)
from gymnasium import spaces
from gymnasium.wrappers import RepeatAction
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import DFP, MeasurementWrapper, evaluate_goals
from sb3_dfp.common.contract import GOAL_KEY, MEASUREMENTS_KEY, OBSERVATION_KEY
from sb3_dfp.common.utils import objective_statistics
from sb3_dfp.envs import AcrobotMeasure

ENV_ID = "Acrobot-v1"
SETUPS = ("dfp-defaults", "dfp-example", "dqn")
BUDGET = 50_000  # env steps, for every setup (the default of --budget)
ACTION_REPEAT = 1  # the example's: an action every env step (docs/reports/own_env_acrobot_action_repeat.md)
EVALUATION_SEED = 10_000  # episode i of every evaluation starts from reset(seed=EVALUATION_SEED + i)
TRACED_EPISODES = 3  # the first episodes' tip heights go to the results, for the picture

# The worked example's settings: chosen on seeds 0-2 (docs/reports/own_env_acrobot.md), then an action every
# env step and learning from 1,000, and weight averaging (own_env_acrobot_action_repeat.md); 50,000 actions
EXAMPLE_HYPERPARAMETERS: dict[str, Any] = dict(
    # The targets' scales, which trade the energy's J against the return's env steps whatever the repeat
    measurement_scales=[1.0, 5.0, 50.0],
    # The levels the network reads: height in [-2, 2], energy in [-20, 20] J, return down to -500
    measurement_input_scales=[1.0, 10.0, 100.0],
    learning_rate=2e-4,
    batch_size=128,
    buffer_size=50_000,  # every action of the run
    train_freq=4,
    gradient_steps=2,
    learning_starts=1000,
    exploration_fraction=0.2,
    exploration_final_eps=0.05,
    temporal_coefficients="uniform",
    weight_averaging_tau=0.001,  # the greedy policy acts with averaged weights: a narrower spread over seeds
)
GOAL_SPACE = "pos-neg"
# Goals the example is tested with, in [height, energy, return]: "top" (energy and return) was the best of
# [0, 0, 1], [1, 0, 1], [0, 1, 1] and [1, 1, 1] on seeds 0-2, and stayed when [0, 1, 2] lost on fresh seeds
# (docs/reports/own_env_acrobot.md, own_env_acrobot_action_repeat.md); the return alone is shown for comparison
EXAMPLE_GOALS = {
    "top": [0.0, 1.0, 1.0],
    "low": [-1.0, 0.0, 0.0],
    "still": [0.0, -1.0, 0.0],
    "return only": [0.0, 0.0, 1.0],
}


def example_wrapper(env: gym.Env, goal_space: str | None = GOAL_SPACE, action_repeat: int = ACTION_REPEAT) -> gym.Env:
    """The example's wrappers around Acrobot-v1: an action every ``action_repeat`` env steps, the three measurements."""
    repeated = RepeatAction(env, num_repeats=action_repeat) if action_repeat > 1 else env
    return MeasurementWrapper(repeated, AcrobotMeasure, goal_space=goal_space)


def build(
    setup: str, seed: int, overrides: dict[str, Any], budget: int = BUDGET, action_repeat: int = ACTION_REPEAT
) -> tuple[BaseAlgorithm, int, dict[str, Any]]:
    """
    The setup's model on its training env.

    :param budget: in env steps
    :param action_repeat: the example's env steps per action

    :return: the model, its budget in model timesteps (env steps / action repeat), how its env is made
    """
    if setup == "dfp-defaults":
        env = make_vec_env(ENV_ID, seed=seed)  # DFP wraps it: the cumulative reward, goal [1]
        model: BaseAlgorithm = DFP("MlpPolicy", env, seed=seed, **overrides)
        return model, budget, {"env": ENV_ID, "wrappers": ["sb3_dfp.VecCumulativeReward (DFP's default)"]}
    if setup == "dfp-example":
        # (make_vec_env puts its Monitor under the wrappers: it counts env steps, not actions)
        env = make_vec_env(ENV_ID, seed=seed, wrapper_class=example_wrapper, wrapper_kwargs=dict(action_repeat=action_repeat))
        model = DFP("MlpPolicy", env, seed=seed, **{**EXAMPLE_HYPERPARAMETERS, **overrides})
        wrappers = [f"gymnasium.wrappers.RepeatAction(num_repeats={action_repeat})"] if action_repeat > 1 else []
        wrappers.append(f"sb3_dfp.MeasurementWrapper(measure=sb3_dfp.envs.AcrobotMeasure, goal_space={GOAL_SPACE!r})")
        return model, budget // action_repeat, {"env": ENV_ID, "wrappers": wrappers}
    if setup == "dqn":
        entry = load_entry("dqn", ENV_ID, overrides)
        model = make_model("dqn", entry, make_vec_env(ENV_ID, seed=seed), seed)
        return model, budget, {"env": ENV_ID, "wrappers": [], "zoo_entry": entry}
    raise ValueError(f"Unknown setup {setup!r}: choose among {SETUPS}.")


class ObjectiveSpreadLog(BaseCallback):
    """Keeps every ``train/objective_spread`` the model logs (DFP logs it after each training round)."""

    def __init__(self) -> None:
        super().__init__()
        self.timesteps: list[int] = []
        self.values: list[float] = []

    def _on_rollout_start(self) -> None:
        # The previous round's statistics are still in the logger: it dumps them at episode ends only
        value = self.model.logger.name_to_value.get("train/objective_spread")
        timesteps = self.model.num_timesteps
        if value is not None and (not self.timesteps or self.timesteps[-1] != timesteps):
            self.timesteps.append(timesteps)
            self.values.append(float(value))

    def _on_step(self) -> bool:
        return True

    def summary(self) -> dict[str, Any]:
        """The spread over the last tenth of the training, and ten points along it."""
        if not self.values:
            return {}
        values = np.asarray(self.values)
        points = np.linspace(0, len(values) - 1, 10).round().astype(int)
        return {
            "last_tenth_mean": round(float(values[-max(1, len(values) // 10) :].mean()), 4),
            "along_training": [[self.timesteps[i], round(float(values[i]), 4)] for i in points],
        }


def final_spread(model: DFP, batch_size: int = 1024) -> dict[str, float]:
    """
    The final model's objective spread on a batch of its replay buffer (with the goals the buffer
    holds, in scaled units), beside the typical size of the objective, which makes it comparable
    across setups with other scales: ``relative`` near 0 is no signal.
    """
    samples = model.replay_buffer.sample(batch_size)
    with th.no_grad():
        predictions = model.policy(samples.observations)
    goal = samples.observations[GOAL_KEY].float()
    statistics = objective_statistics(predictions, goal, model.policy.temporal_coefficients)
    spread, size = statistics["objective_spread"], statistics["objective_size"]
    return {"spread": round(spread, 4), "mean_abs_objective": round(size, 4), "relative": round(spread / size, 4)}


class OwnObservation:
    """
    A baseline (DQN on the plain env, or DFP with its defaults) played on the example's test env,
    which measures the tip height and the energy whatever the setup: it is given the observation
    it was trained on.
    """

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model = model

    def predict(
        self, observation: dict[str, np.ndarray], state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        own: dict[str, np.ndarray] | np.ndarray = observation[OBSERVATION_KEY]
        if isinstance(self.model.observation_space, spaces.Dict):
            # DFP's defaults measure the return alone, with goal [1]: the example's last measurement
            returns = observation[MEASUREMENTS_KEY][:, 2:]
            own = {MEASUREMENTS_KEY: returns, GOAL_KEY: np.ones_like(returns), OBSERVATION_KEY: observation[OBSERVATION_KEY]}
        return self.model.predict(own, state, episode_start, deterministic)


def evaluate(
    model: BaseAlgorithm, setup: str, goals: dict[str, list[float] | None], episodes: int, action_repeat: int
) -> tuple[dict[str, dict[str, Any]], str]:
    """
    The greedy policy's episodes under each named goal (None: a baseline's, which reads no goal),
    from the same starts for every model and goal: returns (env reward, -1 per env step until the
    goal), whether the goal was reached, the tip height and the energy after every action (the
    example's measure, whatever the setup measures).

    :return: the evaluation per goal, and how it was evaluated
    """
    # One env per episode, so that episode i starts from reset(seed=EVALUATION_SEED + i)
    wrapper_kwargs = dict(goal_space=None, action_repeat=action_repeat)
    env = make_vec_env(ENV_ID, n_envs=episodes, wrapper_class=example_wrapper, wrapper_kwargs=wrapper_kwargs)
    player = model if setup == "dfp-example" else OwnObservation(model)
    # The test env needs a goal even for a baseline, which does not read it
    weights = [[0.0] * AcrobotMeasure.n_measurements if goal is None else goal for goal in goals.values()]
    results = evaluate_goals(player, env, weights, n_eval_episodes=episodes, seed=EVALUATION_SEED)
    env.close()
    evaluations = {}
    for (name, goal), result in zip(goals.items(), results, strict=True):
        # The measurements after each action (the first row is the reset's)
        after_actions = [measurements[1:] for measurements in result.episode_measurements]
        every_action = np.concatenate(after_actions).astype(np.float64)
        evaluations[name] = {
            "goal": None if goal is None else list(goal),
            "episodes": episodes,
            "mean_return": round(float(np.mean(result.episode_returns)), 2),
            "sd_return": round(float(np.std(result.episode_returns)), 2),
            "returns": result.episode_returns.tolist(),
            "reached": round(float(np.mean(result.terminated)), 3),
            "mean_height": round(float(every_action[:, 0].mean()), 3),
            "mean_energy": round(float(every_action[:, 1].mean()), 2),
            "height_traces": [
                [round(float(height), 2) for height in trace[:, 0]] for trace in after_actions[:TRACED_EPISODES]
            ],
        }
    return evaluations, f"final policy, greedy, {episodes} episodes from reset(seed={EVALUATION_SEED} + i)"


def run(setup: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train one setup on one seed, evaluate its final policy, and return its result line."""
    action_repeat = args.action_repeat if setup == "dfp-example" else 1
    model, timesteps, env_description = build(setup, seed, args.hyperparams, args.budget, action_repeat)
    spreads = ObjectiveSpreadLog()
    start = time.perf_counter()
    model.learn(timesteps, callback=spreads)
    training_seconds = time.perf_counter() - start
    if args.save_folder is not None:
        model.save(args.save_folder / f"{setup}_repeat_{action_repeat}_seed_{seed}")  # for more test goals later
    env_steps = monitored_env_steps(model.get_env())
    goals: dict[str, list[float] | None] = args.goals if setup == "dfp-example" else {"default": None}
    start = time.perf_counter()
    evaluations, evaluation = evaluate(model, setup, goals, args.eval_episodes, action_repeat)
    details = dict(
        setup=setup,
        budget_env_steps=args.budget,
        model_timesteps=timesteps,
        action_repeat=action_repeat,
        overrides=args.hyperparams,
        evaluation=evaluation,
        **env_description,
    )
    result: dict[str, Any] = {
        "setup": setup,
        "seed": seed,
        "env_steps": env_steps,
        "training_seconds": round(training_seconds, 1),
        "evaluation_seconds": round(time.perf_counter() - start, 1),
        "evaluations": evaluations,
    }
    if isinstance(model, DFP):
        result["objective_spread"] = {"logged": spreads.summary(), "final": final_spread(model)}
    result["manifest"] = manifest([seed], resolved_hyperparameters(model), **details)
    return result


def test_saved(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Test a saved ``dfp-example`` model (``--save-folder``) with every goal of ``--goals``, without training."""
    model = DFP.load(path)
    evaluations, evaluation = evaluate(model, "dfp-example", args.goals, args.eval_episodes, args.action_repeat)
    details = dict(setup="dfp-example", model=str(path), action_repeat=args.action_repeat, evaluation=evaluation)
    result = {"setup": "dfp-example", "seed": model.seed, "model": str(path), "evaluations": evaluations}
    result["manifest"] = manifest([model.seed], resolved_hyperparameters(model), **details)
    return result


def plot(results: list[dict[str, Any]], picture: Path, seeds: Sequence[int]) -> None:
    """The tip height along the first test episode per goal, one line per seed, of the ``dfp-example`` lines of ``seeds``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [result for result in results if result["setup"] == "dfp-example" and result["seed"] in seeds]
    names = list(lines[0]["evaluations"])
    rows = math.ceil(len(names) / 2)
    figure, axes = plt.subplots(rows, 2, figsize=(9, 3 * rows), sharey=True, squeeze=False)
    for axis in axes.flat[len(names) :]:
        axis.set_visible(False)
    for axis, name in zip(axes.flat, names, strict=False):
        for result in lines:
            evaluation = result["evaluations"][name]
            trace = evaluation["height_traces"][0]
            env_steps = result["manifest"]["action_repeat"] * (1 + np.arange(len(trace)))
            label = f"seed {result['seed']}: {evaluation['mean_return']:.0f}"
            axis.plot(env_steps, trace, linewidth=1, label=label)
        axis.axhline(1.0, color="black", linestyle="--", linewidth=0.8)
        goal = ", ".join(f"{weight:g}" for weight in lines[0]["evaluations"][name]["goal"])
        axis.set_title(f"goal '{name}' [{goal}]")
        axis.set_xlabel("env step")
        axis.legend(fontsize=7, title="mean return (20 episodes)", title_fontsize=7, loc="upper left")
    for row in axes:
        row[0].set_ylabel("tip height (line: 1)")
    figure.suptitle("The same DFP model per seed, tested with each goal (Acrobot-v1, first test episode)", fontsize=10)
    figure.tight_layout()
    picture.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(picture, dpi=100)


def tables(results: list[dict[str, Any]], seeds: Sequence[int]) -> str:
    """
    The report's tables (markdown) from the lines of ``seeds``: the return per setup and seed (the
    example with its "top" goal), the example's measurements per goal, and the objective spread.
    """
    lines = [result for result in results if result["seed"] in seeds]
    by_setup: dict[str, list[dict[str, Any]]] = {setup: [] for setup in SETUPS}
    for result in lines:
        by_setup[result["setup"]].append(result)
    text = ["| setup | " + " | ".join(f"seed {seed}" for seed in seeds) + " | over seeds (mean ± sd of the seeds' means) |"]
    text.append("|---" * (len(seeds) + 2) + "|")
    for setup, results_of_setup in by_setup.items():
        ordered = sorted(results_of_setup, key=lambda result: result["seed"])
        # The example's row is its "top" goal's; without one (the choice on seeds 0-2) a row per goal
        names = list(ordered[0]["evaluations"]) if ordered else []
        for name in ["top"] if "top" in names else names:
            per_seed = [result["evaluations"][name] for result in ordered]
            cells = [f"{evaluation['mean_return']:.1f} ± {evaluation['sd_return']:.1f}" for evaluation in per_seed]
            means = [evaluation["mean_return"] for evaluation in per_seed]
            label = setup if name == "default" else f"{setup}, goal '{name}'"
            text.append(f"| {label} | " + " | ".join(cells) + f" | **{np.mean(means):.1f} ± {np.std(means):.1f}** |")
    examples = sorted(by_setup["dfp-example"], key=lambda result: result["seed"])
    if examples:
        text += [
            "",
            "| goal [height, energy, return] | return | reached | mean tip height | mean energy (J) |",
            "|---|---|---|---|---|",
        ]
        for name, evaluation in examples[0]["evaluations"].items():
            per_seed = [result["evaluations"][name] for result in examples]

            def over_seeds(key: str, digits: int, per_seed: list[dict[str, Any]] = per_seed) -> str:
                values = [evaluation[key] for evaluation in per_seed]
                return f"{np.mean(values):.{digits}f} ({', '.join(f'{value:.{digits}f}' for value in values)})"

            goal = ", ".join(f"{weight:g}" for weight in evaluation["goal"])
            text.append(
                f"| {name} [{goal}] | {over_seeds('mean_return', 1)} | {over_seeds('reached', 2)} | "
                f"{over_seeds('mean_height', 2)} | {over_seeds('mean_energy', 1)} |"
            )
    spreads = [result for result in lines if "objective_spread" in result]
    if spreads:
        text += ["", "| setup | seed | logged, last tenth | final | final / mean abs(objective) |", "|---|---|---|---|---|"]
        for result in sorted(spreads, key=lambda result: (result["setup"], result["seed"])):
            spread = result["objective_spread"]
            text.append(
                f"| {result['setup']} | {result['seed']} | {spread['logged'].get('last_tenth_mean')} | "
                f"{spread['final']['spread']} | {spread['final']['relative']} |"
            )
    return "\n".join(text)


def named_goal(text: str) -> tuple[str, list[float]]:
    """``top=1,1,1`` as ("top", [1.0, 1.0, 1.0])."""
    name, _, weights = text.partition("=")
    values = [float(weight) for weight in weights.split(",")]
    if not name or len(values) != AcrobotMeasure.n_measurements or not all(map(math.isfinite, values)):
        raise argparse.ArgumentTypeError(f"{text!r}: give NAME=height,energy,return weights, such as top=1,1,1")
    return name, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--setup", nargs="+", choices=SETUPS, default=list(SETUPS), help="which setups to train")
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    parser.add_argument("--budget", type=int, default=BUDGET, help="env steps of training, for every setup")
    parser.add_argument("--action-repeat", type=int, default=ACTION_REPEAT, help="the example's env steps per action")
    parser.add_argument("--eval-episodes", type=int, default=20, help="greedy test episodes of the final policy, per goal")
    parser.add_argument(
        "--goals",
        type=named_goal,
        nargs="+",
        default=list(EXAMPLE_GOALS.items()),
        help="the example's test goals, NAME=height,energy,return (default: "
        + " ".join(f"{name}={','.join(f'{w:g}' for w in goal)}" for name, goal in EXAMPLE_GOALS.items())
        + ")",
    )
    parser.add_argument(
        "--hyperparams",
        type=yaml.safe_load,
        default={},
        help='YAML mapping over the setup\'s settings: "{learning_rate: 3e-4}"',
    )
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the results to")
    parser.add_argument("--save-folder", type=Path, default=None, help="save each final model there")
    parser.add_argument(
        "--test-saved", type=Path, nargs="+", default=None, help="test these saved example models with --goals instead"
    )
    parser.add_argument(
        "--plot", type=Path, default=None, help="draw the example's goals of --seeds from this results file instead"
    )
    parser.add_argument("--picture", type=Path, default=Path("own_env_acrobot_goals.png"), help="where --plot draws")
    parser.add_argument(
        "--table", type=Path, default=None, help="print the report's tables of --seeds from this results file instead"
    )
    args = parser.parse_args()
    args.goals = dict(args.goals)
    if args.plot is not None:
        plot(read_results(args.plot), args.picture, args.seeds)
        return
    if args.table is not None:
        print(tables(read_results(args.table), args.seeds))
        return
    th.set_num_threads(1)
    for path in args.test_saved or []:
        report(test_saved(path, args), args.out)
    if args.test_saved:
        return
    for setup in args.setup:
        for seed in args.seeds:
            report(run(setup, seed, args), args.out)


if __name__ == "__main__":
    main()
