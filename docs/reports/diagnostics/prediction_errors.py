"""
How well a trained DFP model predicts what its own greedy policy then does, against how far apart
its actions are: for each test goal, greedy episodes on the medium map (the goals of each colour
per episode), and at every step

- the error of the objective predicted for the action taken (``sum_k sum_j temporal[k] * goal[j]
  * (prediction[k, j] - (m[t + k] - m[t])[j])``, offsets past the episode's end left out), and the
  per-offset, per-measurement prediction errors (root mean square);
- the action gap: the predicted objective of the chosen action minus the best other one's.

When the gaps are smaller than the errors, the argmax is decided by the error, and a greedy
policy can settle into a loop that its predictions (learned from epsilon-greedy data, which
breaks loops) do not foresee. Also counts the steps spent without progress: in a cell and
direction visited before in the same episode since the last goal (turning back and forth,
walking into a wall).

    PYTHONPATH=benchmarks python docs/reports/diagnostics/prediction_errors.py \\
        benchmark_logs/medium/dfp/seed_4/model.zip --goals "[[1, 0], [0.97, 0.26]]"
"""

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from benchmark_utils import goal_test_env, load_entry, report
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_dfp import DFP, evaluate_goals
from sb3_dfp.common.evaluation import actual_future_changes

ENV_ID = "MiniGridDFP-Medium-v0"


class PlaceLog(VecEnvWrapper):
    """Where the agent of a VecEnv of one map acts: its (cell x, cell y, direction) at every step, one list per episode."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.episodes: list[list[tuple[int, int, int]]] = []

    def _place(self) -> tuple[int, int, int]:
        (agent,) = self.venv.get_attr("unwrapped")
        return (*agent.agent_pos, agent.agent_dir)

    def reset(self) -> VecEnvObs:
        observation = self.venv.reset()
        self.episodes.append([self._place()])
        return observation

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        if dones[0]:
            self.episodes.append([])  # the VecEnv has reset the env: this is the next episode's first place
        self.episodes[-1].append(self._place())
        return observations, rewards, dones, infos


def episode_statistics(episode: dict[str, np.ndarray], model: DFP, goal: np.ndarray) -> dict[str, np.ndarray]:
    """Per-step objective errors, per-offset errors (NaN past the end), action gaps and no-progress flags."""
    predictions, actions, measurements = episode["predictions"], episode["actions"], episode["measurements"]
    n_steps = len(actions)
    temporal = np.asarray(model.policy.temporal_coefficients)
    errors = predictions[np.arange(n_steps), actions] - actual_future_changes(measurements, model.future_steps)
    weights = temporal[:, None] * goal[None, :]
    # The objective's error where every offset is known (NaN in the episode's last future_steps[-1] steps)
    objective_errors = (errors * weights).sum(axis=(1, 2))
    objectives = (predictions * weights).sum(axis=(2, 3))
    chosen = objectives[np.arange(n_steps), actions]
    others = np.where(np.arange(objectives.shape[1])[None, :] == actions[:, None], -np.inf, objectives)
    gaps = chosen - others.max(axis=1)
    # A place seen before since the last goal: no progress was made in between
    seen: set[tuple[int, ...]] = set()
    no_progress = np.zeros(n_steps, dtype=bool)
    for step, place in enumerate(map(tuple, episode["places"])):
        no_progress[step] = place in seen
        seen.add(place)
        if (measurements[step + 1] != measurements[step]).any():
            seen.clear()
    return dict(objective_errors=objective_errors, errors=errors, gaps=gaps, no_progress=no_progress)


def goal_statistics(model: DFP, entry: dict[str, Any], goal: list[float], n_episodes: int) -> dict[str, Any]:
    env = PlaceLog(goal_test_env(entry, ENV_ID, goal))
    (evaluation,) = evaluate_goals(model, env, [goal], n_eval_episodes=n_episodes, return_predictions=True)
    assert evaluation.predictions is not None
    episodes = [
        dict(
            predictions=episode.predicted_changes, actions=episode.actions, measurements=measurements, places=np.array(places)
        )
        for episode, measurements, places in zip(
            evaluation.predictions, evaluation.episode_measurements, env.episodes[:n_episodes], strict=True
        )
    ]
    statistics = [episode_statistics(episode, model, np.asarray(goal)) for episode in episodes]
    goals_reached = evaluation.final_measurements.mean(axis=0)
    joined = {key: np.concatenate([episode[key] for episode in statistics]) for key in statistics[0]}
    rms_errors = np.sqrt(np.nanmean(joined["errors"] ** 2, axis=0))
    objective_error_rms = float(np.sqrt(np.nanmean(joined["objective_errors"] ** 2)))
    return {
        "goals_per_episode": [round(float(value), 2) for value in goals_reached],
        "objective_error_rms": round(objective_error_rms, 3),
        "objective_error_mean": round(float(np.nanmean(joined["objective_errors"])), 3),
        "action_gap_median": round(float(np.median(joined["gaps"])), 3),
        "action_gap_below_error": round(float(np.mean(joined["gaps"] < objective_error_rms)), 3),
        "no_progress_fraction": round(float(joined["no_progress"].mean()), 3),
        "error_rms_per_offset": {
            measurement: [round(float(value), 3) for value in rms_errors[:, index]]
            for index, measurement in enumerate(("green", "blue"))
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", type=Path, nargs="+", help="DFP models saved by minigrid_maps.py medium")
    parser.add_argument("--goals", type=yaml.safe_load, default=[[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]])
    parser.add_argument("--episodes", type=int, default=10, help="greedy episodes per goal")
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the results to")
    args = parser.parse_args()
    th.set_num_threads(1)
    entry = load_entry("dfp", ENV_ID)

    for path in args.models:
        model = DFP.load(path)
        for goal in args.goals:
            goal = [float(weight) for weight in goal]
            result = {"model": str(path), "goal": goal, "episodes": args.episodes}
            report({**result, **goal_statistics(model, entry, goal, args.episodes)}, args.out)


if __name__ == "__main__":
    main()
