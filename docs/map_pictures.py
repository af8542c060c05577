"""Pictures of the three MiniGrid maps for the documentation (``make docs`` runs it)."""

from pathlib import Path

import gymnasium as gym
import matplotlib.image

import sb3_dfp  # noqa: F401 (registers the maps)

IMAGES = Path(__file__).parent / "images"

if __name__ == "__main__":
    for name in ("Small", "Medium", "Large"):
        env = gym.make(f"MiniGridDFP-{name}-v0", render_mode="rgb_array")
        env.reset(seed=0)
        matplotlib.image.imsave(IMAGES / f"minigrid_{name.lower()}.png", env.render())
