import gymnasium as gym

from sb3_dfp.envs.mountain_car import MountainCarMeasure, MountainCarMeasurements

# String entry points: minigrid is only imported when a map is made
for _map_name in ("Small", "Medium", "Large"):
    gym.register(
        f"MiniGridDFP-{_map_name}-v0",
        entry_point="sb3_dfp.envs.minigrid_maps:make_map",
        kwargs={"map_name": _map_name.lower()},
    )

for _scenario in ("HealthGathering", "HealthGatheringSupreme"):
    gym.register(
        f"VizdoomDFP-{_scenario}-v1",
        entry_point="sb3_dfp.envs.vizdoom:make_health_gathering",
        kwargs={"env_id": f"Vizdoom{_scenario}-v1"},
    )

__all__ = ["MountainCarMeasure", "MountainCarMeasurements"]
