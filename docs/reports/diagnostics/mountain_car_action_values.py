"""
Does a trained DFP model on MountainCar-v0 know what each of its actions is worth? Along greedy
episodes of the model, at every step and for every action, the objective the model predicts
(``sum_k sum_j temporal[k] * goal[j] * prediction[a, k, j]``, scaled units) is set against the
objective that action actually earns: the car is put in the same state, takes the action, then
follows the model's greedy policy, and the measurements' changes at the offsets are weighed the
same way (a finished episode repeats its last measurement, as the replay buffer's targets do).
The models are those of the entry before its action repeat (one env step per action, as the
counterfactual car steps): the probes of docs/dfp.md.

Reported per model: the prediction error of the action chosen and of the others (mean, root mean
square), the true gap between the best and the second-best action, how often the chosen action is
not the truly best one and what that costs (regret), and the greedy episodes' length. When the
errors of the actions not chosen are larger than the true gaps, the argmax is decided by the
errors. Steps whose offsets reach past the 200-step time limit are left out.

    PYTHONPATH=benchmarks python docs/reports/diagnostics/mountain_car_action_values.py \\
        benchmark_logs/dfp/seed_10/model.zip --episodes 5
"""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from benchmark_utils import load_entry, make_env, report

from sb3_dfp import DFP
from sb3_dfp.envs.mountain_car import MountainCarMeasure

ENV_ID = "MountainCar-v0"
TIME_LIMIT = 200
# The shipped entry's measurements without its action repeat
ONE_STEP_PER_ACTION = {"env_wrapper": "sb3_dfp.envs.MountainCarEnergyMeasurements"}


class Counterfactual:
    """A bare MountainCar that can be put in any state and rolled on with the model's greedy policy."""

    def __init__(self, model: DFP, measure: MountainCarMeasure, goal: np.ndarray) -> None:
        self.model, self.measure, self.goal = model, measure, goal.astype(np.float32)
        self.car: Any = gym.make(ENV_ID).unwrapped
        self.car.reset(seed=0)
        temporal = np.asarray(model.policy.temporal_coefficients)
        self.weights = temporal[:, None] * goal[None, :] / np.asarray(model.policy.measurement_scales)[None, :]

    def observation(self, state: np.ndarray, episode_return: float) -> dict[str, np.ndarray]:
        measurements = self.measure.of_state(state[0], state[1], np.asarray(episode_return))
        return {"measurements": measurements.astype(np.float32), "goal": self.goal}

    def predicted_objectives(self, state: np.ndarray, episode_return: float) -> np.ndarray:
        """The model's objective of every action, shape (n_actions,)."""
        return (self.model.predict_future(self.observation(state, episode_return)) * self.weights).sum(axis=(1, 2))

    def actual_objective(self, state: np.ndarray, episode_return: float, action: int) -> float:
        """The objective earned by ``action`` in ``state``, the greedy policy after it."""
        self.car.state = np.array(state, dtype=np.float64)
        start = self.observation(state, episode_return)["measurements"]
        measurements, finished = [start], False
        for offset in range(1, max(self.model.future_steps) + 1):
            if not finished:
                if offset > 1:
                    action = int(self.model.predict(self.observation(self.car.state, episode_return), deterministic=True)[0])
                _, reward, finished, _, _ = self.car.step(action)
                episode_return += float(reward)
            measurements.append(self.observation(self.car.state, episode_return)["measurements"])
        changes = np.array(measurements)[list(self.model.future_steps)] - start
        return float((changes * self.weights).sum())


def action_values(model_path: Path, n_episodes: int, seed: int) -> dict[str, Any]:
    model = DFP.load(model_path, device="cpu")
    env = make_env(load_entry("dfp", ENV_ID, ONE_STEP_PER_ACTION), ENV_ID, seed)
    measure, goal = env.get_attr("measure")[0], env.get_attr("goal")[0]
    counterfactual = Counterfactual(model, measure, goal)
    return_index = measure.names.index("return")
    chosen_errors, other_errors, gaps, regrets, not_best, lengths = [], [], [], [], [], []
    for _ in range(n_episodes):
        observation, done, step = env.reset(), False, 0
        while not done:
            state = np.array(env.envs[0].unwrapped.state)
            episode_return = float(observation["measurements"][0, return_index])
            action = int(model.predict(observation, deterministic=True)[0][0])
            if step + max(model.future_steps) < TIME_LIMIT:
                predicted = counterfactual.predicted_objectives(state, episode_return)
                actual = np.array([counterfactual.actual_objective(state, episode_return, a) for a in range(len(predicted))])
                errors = predicted - actual
                chosen_errors.append(errors[action])
                other_errors.extend(np.delete(errors, action))
                ranked = np.sort(actual)
                gaps.append(ranked[-1] - ranked[-2])
                regrets.append(actual.max() - actual[action])
                not_best.append(actual[action] < actual.max())
            observation, _, dones, _ = env.step(np.array([action]))
            done, step = bool(dones[0]), step + 1
        lengths.append(step)

    def rms(values: list[float]) -> float:
        return round(float(np.sqrt(np.mean(np.square(values)))), 3)

    return {
        "model": str(model_path),
        "episodes": n_episodes,
        "steps_examined": len(chosen_errors),
        "greedy_episode_length": round(float(np.mean(lengths)), 1),
        "chosen_error_mean": round(float(np.mean(chosen_errors)), 3),
        "chosen_error_rms": rms(chosen_errors),
        "others_error_mean": round(float(np.mean(other_errors)), 3),
        "others_error_rms": rms(other_errors),
        "true_gap_median": round(float(np.median(gaps)), 3),
        "chosen_not_best": round(float(np.mean(not_best)), 3),
        "regret_mean": round(float(np.mean(regrets)), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", type=Path, nargs="+", help="DFP models of MountainCar-v0's entry, one env step per action")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=10_000, help="seed of the episodes' starts")
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the results to")
    args = parser.parse_args()
    th.set_num_threads(1)
    for model_path in args.models:
        report(action_values(model_path, args.episodes, args.seed), args.out)


if __name__ == "__main__":
    main()
