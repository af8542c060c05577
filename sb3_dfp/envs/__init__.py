import gymnasium as gym

from sb3_dfp.envs.mountain_car import MountainCarMeasure, MountainCarMeasurements

# String entry points: minigrid is only imported when a map is made
for _map_name in ("Small", "Medium", "Large"):
    gym.register(
        f"MiniGridDFP-{_map_name}-v0",
        entry_point="sb3_dfp.envs.minigrid_maps:make_map",
        kwargs={"map_name": _map_name.lower()},
    )

__all__ = ["MountainCarMeasure", "MountainCarMeasurements"]
