import gymnasium as gym

from sb3_dfp.envs.mountain_car import MountainCarEnergyMeasurements, MountainCarMeasure, MountainCarMeasurements

# String entry points: minigrid is only imported when a map is made. (The module's name avoids
# "minigrid": the RL Zoo evaluates envs whose entry point has it with stochastic actions.)
for _map_name in ("Small", "Medium", "Large"):
    gym.register(
        f"MiniGridDFP-{_map_name}-v0",
        entry_point="sb3_dfp.envs.two_goal_maps:make_map",
        kwargs={"map_name": _map_name.lower()},
    )

for _scenario in ("HealthGathering", "HealthGatheringSupreme"):
    gym.register(
        f"VizdoomDFP-{_scenario}-v1",
        entry_point="sb3_dfp.envs.vizdoom:make_health_gathering",
        kwargs={"env_id": f"Vizdoom{_scenario}-v1"},
    )

gym.register("VizdoomDFP-DefendTheCenter-v1", entry_point="sb3_dfp.envs.vizdoom:make_defend_the_center")

__all__ = ["MountainCarEnergyMeasurements", "MountainCarMeasure", "MountainCarMeasurements"]
