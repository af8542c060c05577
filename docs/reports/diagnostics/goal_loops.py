"""
Where a goal-agnostic model on a MiniGrid map stops reaching goals: its greedy episodes asked for
one goal (the test episodes of ``minigrid_maps.py``), and, per episode, the step of its
last goal and what the agent does after it. A tail of more than 20 steps with no goal is a stall;
the actions and the few (cell, heading) states it repeats tell a greedy self-loop (turning on the
spot, or left and right in turn) from a slow walk::

    PYTHONPATH=benchmarks python docs/reports/diagnostics/goal_loops.py \\
        benchmark_logs/medium/ensemble_dfp/seed_4/model.zip --goal 1 -1

``--epsilon 0.05`` takes a random action with that probability instead of the greedy one (as DQN's
Atari evaluations do), which breaks a loop between near-tied actions: how much of a weak goal is
loops. ``--out`` appends the episodes' means as a JSON line.
"""

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
from benchmark_utils import goal_test_env, load_entry, report
from minigrid.core.actions import Actions

from sb3_dfp.common.contract import MEASUREMENTS_KEY
from sb3_dfp.visualize import load_model
from sb3_dfp.zoo import ALGORITHMS

STALL_STEPS = 20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path, help="a saved DFP or EnsembleDFP model (.zip)")
    parser.add_argument("--env", default="MiniGridDFP-Medium-v0")
    parser.add_argument("--goal", type=float, nargs="+", required=True)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--epsilon", type=float, default=0.0, help="probability of a random action instead of the greedy one")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    parser.add_argument("--out", type=Path, default=None, help="append the result as a JSON line")
    args = parser.parse_args()
    if not 0.0 <= args.epsilon <= 1.0:
        raise ValueError(f"--epsilon is a probability, got {args.epsilon}: pass a value in [0, 1].")
    rng = np.random.default_rng(args.seed)

    model = load_model(args.model)
    # The entry of the model's own algorithm makes its env (wrapper and env kwargs)
    algo = next(name for name, algorithm in ALGORITHMS.items() if type(model) is algorithm)
    env = goal_test_env(load_entry(algo, args.env, None), args.env, args.goal)
    observation = env.reset()
    totals, stalls = [], 0
    for episode in range(args.episodes):
        states, actions, last_goal, done = [], [], 0, False
        while not done:
            agent = env.envs[0].unwrapped
            states.append((tuple(agent.agent_pos), agent.agent_dir))
            measurements = observation[MEASUREMENTS_KEY][0].copy()
            action, _ = model.predict(observation, deterministic=True)
            if rng.random() < args.epsilon:
                action = rng.integers(env.action_space.n, size=1)
            actions.append(Actions(int(action[0])).name)
            observation, _, dones, infos = env.step(action)
            done = bool(dones[0])
            # At the episode's end the observation is the next episode's first
            if not done and not np.array_equal(observation[MEASUREMENTS_KEY][0], measurements):
                last_goal = len(actions)
        goals = infos[0]["goals_reached"]
        totals.append(goals)
        tail_states, tail_actions = states[last_goal:], actions[last_goal:]
        if len(tail_actions) > STALL_STEPS:
            stalls += 1
            print(
                f"episode {episode}: goals {goals.tolist()}, none after step {last_goal}, then "
                f"{len(set(tail_states))} (cell, heading) states in {len(tail_actions)} steps, "
                f"actions {Counter(tail_actions).most_common(3)}"
            )
    goals_per_episode = np.mean(totals, axis=0).round(2).tolist()
    print(f"goals per episode {goals_per_episode}; episodes with a stall: {stalls} of {args.episodes}")
    if args.out is not None:
        result = dict(model=str(args.model), goal=args.goal, epsilon=args.epsilon, seed=args.seed, episodes=args.episodes)
        report(dict(result, goals_per_episode=goals_per_episode, stalls=stalls), args.out)


if __name__ == "__main__":
    main()
