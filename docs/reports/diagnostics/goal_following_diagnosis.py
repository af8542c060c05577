"""
Why a DFP model trained with sampled goals did not act for the goal it was given: the corridor
of the goal-following issue (9 cells, green at the left end, blue at the right one, respawn in the
middle, 60 steps, so 15 goals of one colour at best), measurements [green, blue], goals drawn in
[-1, 1]^2, DFP's default settings otherwise.

For each setting of the measurement inputs and each seed, one model is trained and then:

- tested with the goals [1, 0], [0, 1], [1, 1], [1, -1] and [-1, 1] (the env and the greedy policy
  are deterministic: one episode each), with the greedy actions of the [1, 0] and [0, 1] episodes
  and the step after which the policy reaches no more goals;
- asked for [0, 1] in the cell next to the blue end, with every blue count from 0 to 15 as the
  measurement input: the greedy action and the objective's margin of "right" (reach blue) over
  the best other action. The counter says nothing about the future change, yet where the network
  reads it at full size, a count that early training rarely reached flips the action to a self-loop.

    PYTHONPATH=benchmarks python docs/reports/diagnostics/goal_following_diagnosis.py \\
        --seeds 0 1 --out docs/results/goal_following_diagnosis.jsonl

``--hyperparams "{temporal_coefficients: uniform}"`` changes DFP's settings (the temporal
coefficients: docs/dfp.md, "A one-step delay the objective cannot see").
"""

import argparse
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import add_run_arguments, manifest, report, resolved_hyperparameters
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import DFP, MeasurementWrapper
from sb3_dfp.common.policies import goal_objective
from sb3_dfp.envs.corridor import RIGHT, TwoGoalCorridor, goal_counts

LENGTH, MAX_STEPS = 9, 60
TEST_GOALS = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]]
# What the measurement module reads: the counters as they are (what DFP did before, with the
# targets' scales of 1), or at DFP's default input scale (100, the DFP paper's)
INPUT_SCALES = {"counters at full size": [1.0, 1.0], "default input scale": None}


def make_corridor(**kwargs: Any) -> MeasurementWrapper:
    return MeasurementWrapper(TwoGoalCorridor(LENGTH, MAX_STEPS), goal_counts, n_measurements=2, **kwargs)


def greedy_episode(model: DFP, goal: list[float]) -> tuple[list[float], str, int]:
    """Goals reached, the actions (L, S, R), and the step after which no goal is reached."""
    env = make_corridor(goal=goal)
    obs, _ = env.reset(seed=0)
    actions, last_goal_step = [], 0
    for step in range(1, MAX_STEPS + 1):
        action, _ = model.predict(obs, deterministic=True)
        actions.append("LSR"[int(action)])
        previous = obs["measurements"].sum()
        obs, _, _, _, _ = env.step(action)
        if obs["measurements"].sum() > previous:
            last_goal_step = step
    return obs["measurements"].tolist(), "".join(actions), last_goal_step


def counter_sweep(model: DFP) -> dict[str, list[Any]]:
    """Next to the blue end, goal [0, 1]: the greedy action and the margin of "right" for blue counts 0..15."""
    blue_counts = np.arange(16, dtype=np.float32)
    observations = {
        "measurements": np.stack([np.zeros_like(blue_counts), blue_counts], axis=1),
        "goal": np.tile(np.array([0.0, 1.0], dtype=np.float32), (len(blue_counts), 1)),
        "observation": np.full(len(blue_counts), LENGTH - 2),
    }
    with th.no_grad():
        obs_tensor, _ = model.policy.obs_to_tensor(observations)
        objective = goal_objective(model.policy(obs_tensor), obs_tensor["goal"], model.policy.temporal_coefficients).numpy()
    others = np.delete(objective, RIGHT, axis=1).max(axis=1)
    return {
        "greedy_action": ["LSR"[action] for action in objective.argmax(axis=1)],
        "margin_of_right": np.round(objective[:, RIGHT] - others, 3).tolist(),
    }


def run(setting: str, seed: int, steps: int, overrides: dict[str, Any]) -> dict[str, Any]:
    env = make_vec_env(make_corridor, n_envs=1, seed=seed, env_kwargs=dict(goal_space="pos-neg"))
    model = DFP("MlpPolicy", env, measurement_input_scales=INPUT_SCALES[setting], seed=seed, **overrides)
    model.learn(steps)
    result: dict[str, Any] = {"setting": setting, "seed": seed, "steps": steps, "overrides": overrides, "goals_reached": {}}
    for goal in TEST_GOALS:
        reached, actions, last_goal_step = greedy_episode(model, goal)
        result["goals_reached"][str(goal)] = reached
        if goal in ([1.0, 0.0], [0.0, 1.0]):
            result[f"actions {goal}"] = actions
            result[f"last goal step {goal}"] = last_goal_step
    result["next to blue, goal [0, 1], blue counts 0..15"] = counter_sweep(model)
    corridor = "sb3_dfp.envs.corridor.TwoGoalCorridor, goal_space pos-neg"
    result["manifest"] = manifest([seed], resolved_hyperparameters(model), env=corridor)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--settings", nargs="+", default=list(INPUT_SCALES), choices=list(INPUT_SCALES))
    add_run_arguments(parser, default_seeds=[0, 1])
    args = parser.parse_args()
    th.set_num_threads(1)
    for setting in args.settings:
        for seed in args.seeds:
            report(run(setting, seed, args.steps, args.hyperparams), args.out)


if __name__ == "__main__":
    main()
