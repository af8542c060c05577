"""
What drives EnsembleDFP's exploration on the large map's lava corridor: for saved models along a
training run (``minigrid_maps.py large --algo ensemble_dfp --checkpoint-every N``), the agent is put
on every cell of the corridor facing the blue goal, and on the cell before its entrance, with no
goal reached yet. For each action there:

- the thesis' exploration score (``most_uncertain_action``: the variance of all the members'
  predictions, each action's divided by their largest absolute value unless it is below v_l),
  split by the law of total variance into the members' **disagreement** (their variance per
  predicted output, averaged over the outputs) and the **spread** of the members' mean prediction
  over the outputs (offsets and measurements: not a disagreement at all);
- the largest absolute prediction, against v_l (``min_prediction_scale``);
- this script's own diagnostic ``disagreement_score``: the members' variance per output in scaled
  units, averaged over the outputs, no v_l (the package's ``"disagreement"`` score before 1.0, which
  removed it; git history keeps it), and the action each score picks;
- the members' mean and standard deviation of the blue prediction at every offset (after a visit
  to blue, does the corridor predict it?).

With ``--rollouts N``, also N episodes of the training rule acting alone (epsilon 0, no goal-directed
episodes) per model: how far right it gets, the goals it reaches, the share of turns.

One JSON line per model and cell (and per model for the rollouts), and a picture (``--plot``):
per model, the score of each action along the corridor (its disagreement part dashed), and the
blue disagreement of "forward" per cell and offset::

    PYTHONPATH=benchmarks python docs/reports/diagnostics/ensemble_exploration.py \\
        benchmark_logs/large/ensemble_dfp/seed_0/checkpoints/*.zip \\
        --plot docs/images/ensemble_corridor.png --out docs/results/ensemble_corridor.jsonl
"""

import argparse
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import torch as th
from benchmark_utils import report

from sb3_dfp import EnsembleDFP
from sb3_dfp.visualize import FORWARD, TURN_LEFT, TURN_RIGHT, _minigrid_observation

ENV_ID = "MiniGridDFP-Large-v0"
ACTION_NAMES = {TURN_LEFT: "left", TURN_RIGHT: "right", FORWARD: "forward"}
BLUE = 1
# The large map's corridor row and its cells, from the one before the entrance to the one before blue
CORRIDOR_ROW, CORRIDOR_CELLS = 3, range(4, 17)


def score_parts(predictions: th.Tensor, min_prediction_scale: float) -> dict[str, th.Tensor]:
    """
    The thesis' score per action and its two parts.

    :param predictions: (batch, ensemble_size, n_actions, n_future_steps, n_measurements), scaled units
    :return: ``score``, ``disagreement``, ``spread`` and ``largest`` (the largest absolute
        prediction), each of shape (batch, n_actions); ``score == disagreement + spread``
    """
    per_action = predictions.transpose(1, 2).flatten(3)  # (batch, n_actions, ensemble_size, n_outputs)
    largest = per_action.abs().amax(dim=(2, 3))
    scale = th.where(largest < min_prediction_scale, th.ones_like(largest), largest)
    normalised = per_action / scale[..., None, None]
    return dict(
        score=normalised.flatten(2).var(dim=2, unbiased=False),
        disagreement=normalised.var(dim=2, unbiased=False).mean(dim=2),
        spread=normalised.mean(dim=2).var(dim=2, unbiased=False),
        largest=largest,
    )


def corridor_observations(goal: list[float]) -> dict[str, np.ndarray]:
    """The DFP observations of the corridor's cells, facing the blue goal, no goal reached yet."""
    env = gym.make(ENV_ID, goal=goal)
    env.reset(seed=0)
    base: Any = env.unwrapped
    observations = []
    for x in CORRIDOR_CELLS:
        base.agent_pos, base.agent_dir = (x, CORRIDOR_ROW), 0
        observations.append(_minigrid_observation(env, np.zeros(2, dtype=np.float32), np.asarray(goal, dtype=np.float32)))
    return {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}


def model_step(path: Path) -> int:
    """The training step of a CheckpointCallback file (model_<steps>_steps.zip), -1 for another name."""
    match = re.search(r"_(\d+)_steps", path.name)
    return int(match.group(1)) if match else -1


def analyse(path: Path, goal: list[float]) -> list[dict[str, Any]]:
    model = EnsembleDFP.load(path, device="cpu")
    observation, _ = model.policy.obs_to_tensor(corridor_observations(goal))
    with th.no_grad():
        predictions = model.policy.member_predictions(observation)
    parts = score_parts(predictions, model.min_prediction_scale)
    # This script's diagnostic: the members' variance per output, averaged over the outputs (no v_l)
    parts["disagreement_score"] = predictions.transpose(1, 2).flatten(3).var(dim=2, unbiased=False).mean(dim=2)
    blue = predictions[..., BLUE]  # (cells, ensemble_size, n_actions, n_future_steps)
    blue_mean, blue_disagreement = blue.mean(dim=1), blue.std(dim=1, unbiased=False)
    rows = []
    for cell, x in enumerate(CORRIDOR_CELLS):
        row: dict[str, Any] = {"model": str(path), "step": model_step(path), "x": x}
        row["thesis_action"] = ACTION_NAMES[int(parts["score"][cell].argmax())]
        row["disagreement_action"] = ACTION_NAMES[int(parts["disagreement_score"][cell].argmax())]
        for action, name in ACTION_NAMES.items():
            row[name] = {key: round(float(value[cell, action]), 5) for key, value in parts.items()}
            row[name]["blue_mean"] = [round(float(value), 5) for value in blue_mean[cell, action]]
            row[name]["blue_std"] = [round(float(value), 5) for value in blue_disagreement[cell, action]]
        row["below_min_prediction_scale"] = [
            name for action, name in ACTION_NAMES.items() if parts["largest"][cell, action] < model.min_prediction_scale
        ]
        rows.append(row)
    return rows


def rule_rollouts(path: Path, n_episodes: int) -> dict[str, Any]:
    """Episodes of the model's training rule alone (the most uncertain action, epsilon 0)."""
    model = EnsembleDFP.load(path, device="cpu")
    env = gym.make(ENV_ID, goal_space="pos-neg")
    farthest, goals, actions = [], [], []
    for episode in range(n_episodes):
        observation, _ = env.reset(seed=episode)
        done, x_max = False, 0
        while not done:
            # The policy's own rule, on its scaled predictions (no epsilon: that is the algorithm's)
            action = int(model.policy.predict(observation, deterministic=False)[0])
            observation, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            actions.append(action)
            x_max = max(x_max, int(env.unwrapped.agent_pos[0]))  # type: ignore[attr-defined]
        farthest.append(x_max)
        goals.append(info["goals_reached"])
    return {
        "model": str(path),
        "step": model_step(path),
        "rollouts": n_episodes,
        "farthest_x": farthest,
        "green_blue_per_episode": np.mean(goals, axis=0).round(2).tolist(),
        "turn_share": round(float(np.isin(actions, [TURN_LEFT, TURN_RIGHT]).mean()), 3),
    }


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    steps = sorted({row["step"] for row in rows})
    figure, axes = plt.subplots(len(steps), 2, figsize=(11, 2.6 * len(steps)), squeeze=False)
    for (score_axis, blue_axis), step in zip(axes, steps, strict=True):
        at_step = [row for row in rows if row["step"] == step]
        cells = [row["x"] for row in at_step]
        for name, color in zip(ACTION_NAMES.values(), ("tab:gray", "tab:purple", "tab:red"), strict=True):
            score_axis.plot(cells, [row[name]["score"] for row in at_step], color=color, label=f"{name}: score")
            score_axis.plot(
                cells, [row[name]["disagreement"] for row in at_step], "--", color=color, label=f"{name}: disagreement"
            )
        score_axis.set_yscale("log")
        score_axis.set_title(f"step {step}: exploration score along the corridor")
        score_axis.set_xlabel("corridor cell x (entrance at 5, blue at 17)")
        blue = np.array([row["forward"]["blue_std"] for row in at_step]).T
        image = blue_axis.imshow(
            blue, aspect="auto", origin="lower", extent=(cells[0] - 0.5, cells[-1] + 0.5, -0.5, len(blue) - 0.5)
        )
        blue_axis.set_title("forward: members' std of the blue prediction")
        blue_axis.set_ylabel("offset index")
        blue_axis.set_xlabel("corridor cell x")
        figure.colorbar(image, ax=blue_axis)
    axes[0, 0].legend(fontsize=7, ncol=3)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", type=Path, nargs="+", help="saved EnsembleDFP models trained on the large map")
    parser.add_argument("--goal", type=float, nargs=2, default=[1.0, 1.0], help="the goal input (the score ignores it)")
    parser.add_argument("--rollouts", type=int, default=0, help="episodes of the training rule alone per model")
    parser.add_argument("--plot", type=Path, default=None, help="PNG file of the scores and the blue disagreement")
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the rows to")
    args = parser.parse_args()
    th.set_num_threads(1)

    models = sorted(args.models, key=model_step)
    rows = [row for path in models for row in analyse(path, args.goal)]
    for row in rows:
        report(row, args.out)
    for path in models if args.rollouts else []:
        report(rule_rollouts(path, args.rollouts), args.out)
    if args.plot is not None:
        plot(rows, args.plot)


if __name__ == "__main__":
    main()
