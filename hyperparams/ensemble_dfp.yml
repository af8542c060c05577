# RL Zoo hyperparameters of EnsembleDFP (python -m rl_zoo3.train --algo ensemble_dfp --env ENV_ID).
# Unlisted parameters take EnsembleDFP's defaults: the thesis' 5 members and v_l (min_prediction_scale)
# 0.05, and DFP's (lr 1e-4 decayed x0.2 at half of the training, buffer 20000, batch 64, offsets 1..32
# with temporal coefficients [0, 0, 0, 0.5, 0.5, 1]).

# DFP's MountainCar entry (hyperparams/dfp.yml: [position, velocity, energy, return], the goal
# weighing the return four times the energy, an action every 4 env steps), and half of the
# training episodes acting for their goal: exploring by uncertainty in every episode, the greedy
# policy ended at -136 and -132 on seeds 69 and 70 (DFP: -104, -101); with these, seeds 69-72
# and fresh seeds 73-78 end solved, 10 of 10 as DFP (docs/reports/ensemble_mountain_car.md)
MountainCar-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  env_wrapper:
    - gymnasium.wrappers.RepeatAction:
        num_repeats: 4
    - sb3_dfp.envs.MountainCarEnergyMeasurements:
        goal: [0.0, 0.0, 1.0, 4.0]
  measurement_scales: [0.5, 0.05, 0.0005, 10.0]
  measurement_input_scales: [0.5, 0.05, 0.0005, 10.0]
  learning_rate: !!float 1e-4
  batch_size: 256
  buffer_size: 50000
  train_freq: 16
  gradient_steps: 16
  learning_starts: 250
  exploration_fraction: 0.1505
  exploration_final_eps: 0.086
  lr_decay_fraction: 0.25
  temporal_coefficients: 'uniform'
  goal_directed_probability: 0.5
  # (no perception_arch: the measurements are the only input)
  policy_kwargs: "dict(measurement_arch=[128, 128], goal_arch=[128, 128], stream_arch=[1024])"

# The cumulative reward is the one measurement (goal [1]): a starting point with no runs of its own
# yet (DFP's CartPole entry has since added the edge distance)
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  env_wrapper: sb3_dfp.MeasurementWrapper
  measurement_scales: [10.0]
  # as DFP's first CartPole entry, before its edge distance: the return read at / 10
  measurement_input_scales: [10.0]
  learning_rate: !!float 1e-3
  exploration_fraction: 0.2
  exploration_final_eps: 0.05

# The thesis' maps: measurements [green, blue] goals reached. Scaled, the counters stay
# well-sized inputs as a good policy reaches 20 (small map, seed 0: the optimal 20 goals per
# episode from 15k to 25k steps, against 15k to 20k unscaled). Those are DFP's runs: EnsembleDFP
# has none on this map yet
MiniGridDFP-Small-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  learning_starts: 1000
  measurement_scales: [5.0, 5.0]

# DFP's goal-following entry (hyperparams/dfp.yml), and half of the episodes acting for their goal:
# with the thesis' purely exploring training, the greedy policy follows no single goal (seeds 0
# and 1: 0.2 and 13.3 green asked for green; docs/reports/ensemble_medium_map_goal_following.md, the thesis' multi-task test);
# with three quarters, [1, 0] collects more green (93% of the fixed-goal model's, against 80%)
# but seeds 0-4 meet the goal-following criteria 5, 3, 4 and 4 times of 5 (against 5 of 5 each)
MiniGridDFP-Medium-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  measurement_scales: [5.0, 5.0]
  learning_rate: !!float 1e-3
  temporal_coefficients: 'uniform'
  exploration_final_eps: 0.05
  goal_directed_probability: 0.5
  policy_kwargs: "dict(goal_direction_input=True)"
  # The greedy policy acts with a moving average of the weights, as DFP's medium entry: seeds 0-4
  # met the four criteria in 5, 5, 4, 5 of 5 and [1, 0] collected 92% of the fixed-goal model's
  # green, against the same runs' trained weights' 4, 5, 4, 5 and 86%; seeds 5-9 5 of 5 each and
  # 83% (DFP's entry: 97%; docs/reports/ensemble_medium_map_goal_following.md)
  weight_averaging_tau: 0.001
  # Every episode that starts in the last fifth (one buffer length) acts for its goal, so that the
  # final predictions are the futures of the greedy policy's own data: seeds 0-4 met the criteria in
  # 5, 5, 4, 5 of 5 at 93% of the reference's green (explored until the end: 5, 5, 4, 5 and 92%),
  # seeds 5-9 in 5 of 5 each at 92% (before: 83%; DFP's entry: 97%; docs/reports/ensemble_medium_map_goal_following.md).
  # Ending at half the training was worse: 86% on seeds 0-4, 82% on seeds 5-9
  uncertainty_exploration_end: 0.8
  # Goal-agnostic training: any goal works at test time. Drawn per weight, not as DFP's entry now
  # (evenly spread directions: seed 1 then met 2 of the 4 goal-following criteria)
  env_kwargs:
    goal_space: pos-neg

# The counters read at / 5 as before the separate input scales: at / 100 seeds 0 and 1 never
# found blue in 100k steps (at / 5 they did, at 51k and 75k; docs/reports/ensemble_large_map_diagnosis.md).
# Exploration (docs/reports/ensemble_large_map_exploration.md): no epsilon (random turns in the lava
# corridor end the walk), a buffer as long as the run (the few blue visits are not evicted), and
# half of the episodes acting for their goal (they go back to what the members have learned),
# and a quarter of each batch among the rows before a blue visit (event replay: green and blue
# share half of the batch), so that a few visits are learned from before the next ones.
# Seeds 1-5 at 100k steps: without the event replay blue was reached 0-12 times per seed and the
# greedy policy asked for blue got it once per episode in none; with it, 13-135 times and in 4 of 5.
# At 200k steps, the largest budget tried: 36-283 times and in 5 of 5 (docs/ensemble_dfp.md).
MiniGridDFP-Large-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  measurement_scales: [5.0, 5.0]
  measurement_input_scales: [5.0, 5.0]
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  buffer_size: 100000
  goal_directed_probability: 0.5
  event_replay_fraction: 0.5
  env_kwargs:
    goal_space: pos-neg

# The DFP paper's domain (extra [vizdoom]): health, scaled as in the paper; no EnsembleDFP runs yet
VizdoomDFP-HealthGathering-v1:
  n_timesteps: !!float 2e5
  policy: 'CnnPolicy'
  env_kwargs:
    frame_skip: 4
  measurement_scales: [30.0]

# The paper's D2: the same task on a maze with poison vials among the medkits
VizdoomDFP-HealthGatheringSupreme-v1:
  n_timesteps: !!float 2e5
  policy: 'CnnPolicy'
  env_kwargs:
    frame_skip: 4
  measurement_scales: [30.0]
