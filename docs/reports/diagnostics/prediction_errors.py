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

from sb3_dfp import DFP

ENV_ID = "MiniGridDFP-Medium-v0"


def greedy_episode(model: DFP, env: Any) -> dict[str, np.ndarray]:
    """Predictions (measurement units), actions, measurements and (cell, direction) of one greedy episode."""
    observation = env.reset()
    predictions, actions, measurements, places = [], [], [observation["measurements"][0]], []
    done = np.array([False])
    while not done[0]:
        agent = env.envs[0].unwrapped
        places.append((*agent.agent_pos, agent.agent_dir))
        predictions.append(model.predict_future(observation)[0])
        action, _ = model.predict(observation, deterministic=True)
        observation, _, done, infos = env.step(action)
        actions.append(int(action[0]))
        # The last step's measurements are in the terminal observation
        measurements.append(infos[0]["terminal_observation"]["measurements"] if done[0] else observation["measurements"][0])
    return dict(
        predictions=np.array(predictions),
        actions=np.array(actions),
        measurements=np.array(measurements),
        places=np.array(places),
    )


def episode_statistics(episode: dict[str, np.ndarray], model: DFP, goal: np.ndarray) -> dict[str, np.ndarray]:
    """Per-step objective errors, per-offset errors (NaN past the end), action gaps and no-progress flags."""
    predictions, actions, measurements = episode["predictions"], episode["actions"], episode["measurements"]
    n_steps = len(actions)
    future_steps = np.asarray(model.future_steps)
    temporal = np.asarray(model.policy.temporal_coefficients)
    future_rows = np.arange(n_steps)[:, None] + future_steps[None, :]
    known = future_rows <= n_steps
    actual = measurements[np.minimum(future_rows, n_steps)] - measurements[:n_steps, None, :]
    taken = predictions[np.arange(n_steps), actions]
    errors = np.where(known[..., None], taken - actual, np.nan)
    weights = temporal[:, None] * goal[None, :]
    # The objective's error where every offset is known (not in the episode's last future_steps[-1] steps)
    objective_errors = np.where(known.all(axis=1), np.nansum(errors * weights, axis=(1, 2)), np.nan)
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
    env = goal_test_env(entry, ENV_ID, goal)
    episodes = [greedy_episode(model, env) for _ in range(n_episodes)]
    statistics = [episode_statistics(episode, model, np.asarray(goal)) for episode in episodes]
    goals_reached = np.mean([episode["measurements"][-1] for episode in episodes], axis=0)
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
