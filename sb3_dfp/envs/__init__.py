from sb3_dfp.envs.mountain_car import MountainCarMeasure, MountainCarMeasurements

__all__ = ["MountainCarMeasure", "MountainCarMeasurements"]
