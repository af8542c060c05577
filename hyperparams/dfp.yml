# RL Zoo hyperparameters of DFP (python -m rl_zoo3.train --algo dfp --env ENV_ID).
# Unlisted parameters take DFP's defaults, the thesis' (lr 1e-4 decayed x0.2 at half of the training,
# buffer 20000, batch 64, offsets 1..32 with temporal coefficients [0, 0, 0, 0.5, 0.5, 1]).

# The thesis' measurements [position, velocity, return] never see the flag from the valley within
# 32 steps; the mechanical energy changes within the horizon while the car swings up.
# Tuned with the Optuna route (trial 44 of 65 at 40k steps, docs/results/optuna_mountain_car.md),
# then an action every 4 env steps (the DFP paper's frame skip): the 32-step offset sees 128 env
# steps. At the same env steps as before (docs/reports/mountain_car_action_repeat.md): the
# schedules, the random warm-up (1000 env steps) and 4 gradient steps per 16 env steps; 80k env
# steps in all.
MountainCar-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  # [position, velocity, energy, return]; the goal weighs the return four times the energy (pure
  # energy pumping scores -120, so the energy's short-term gains must not decide): [0, 0, 1, 2]
  # ended solved in 3 of 5 fresh seeds through the zoo, this goal in 5 of 5 (docs/reports/mountain_car_entry.md)
  env_wrapper:
    - gymnasium.wrappers.RepeatAction:
        num_repeats: 4
    - sb3_dfp.envs.MountainCarEnergyMeasurements:
        goal: [0.0, 0.0, 1.0, 4.0]
  measurement_scales: [0.5, 0.05, 0.0005, 10.0]
  # The measurements are the state here (no perception input): read at these scales, as tuned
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
  # (no perception_arch: the measurements are the only input)
  policy_kwargs: "dict(measurement_arch=[128, 128], goal_arch=[128, 128], stream_arch=[1024])"

# [distance of the cart to the track's edge, return], goal [1, 1]: with the return alone the cart
# drifted to an end of the track over more steps than the offsets see, and the pole fell there.
# Chosen on seeds 0-2 by a rule written before the runs (final greedy return 493.9 against 433.2,
# docs/reports/benchmark_standard_envs.md); 1 m nearer the centre weighs as 10 steps of balance
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  env_wrapper: sb3_dfp.envs.CartPoleMeasurements
  measurement_scales: [1.0, 10.0]
  measurement_input_scales: [1.0, 10.0]
  learning_rate: !!float 1e-3
  exploration_fraction: 0.2
  exploration_final_eps: 0.05

# The guide's worked example (docs/guide/own_env.md): measurements [tip height, energy, return], the
# env's observation as the perception input, its scales and settings (chosen on seeds 0-2, confirmed at
# 50k env steps on seeds 100-114, docs/reports/own_env_acrobot_action_repeat.md). Here at DQN's zoo
# budget, the schedules at the example's env steps (exploration over 10k, the rate decayed at 25k), the
# buffer every action, and the goal fixed at the guide's test goal "top" (energy and return) so that
# the zoo's evaluations score the task (the example draws a goal per episode to test others too)
Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  env_wrapper: sb3_dfp.envs.AcrobotMeasurements
  measurement_scales: [1.0, 5.0, 50.0]
  measurement_input_scales: [1.0, 10.0, 100.0]
  learning_rate: !!float 2e-4
  lr_decay_fraction: 0.25
  batch_size: 128
  buffer_size: 100000
  train_freq: 4
  gradient_steps: 2
  learning_starts: 1000
  exploration_fraction: 0.1
  exploration_final_eps: 0.05
  temporal_coefficients: 'uniform'
  weight_averaging_tau: 0.001

# Extra [box2d]: the cumulative reward is the one measurement (goal [1]). An action every 4 env steps
# (100k env steps: the 32-action offset sees a landing's crash, and a quarter of the updates); acting
# every env step, the final policies crashed (docs/reports/benchmark_standard_envs.md). Predicted in tens of reward
# points, read in hundreds; the optimiser, buffer and exploration are the zoo's DQN entry's (in actions)
LunarLander-v3:
  n_timesteps: !!float 2.5e4
  policy: 'MlpPolicy'
  env_wrapper:
    - gymnasium.wrappers.RepeatAction:
        num_repeats: 4
    - sb3_dfp.MeasurementWrapper
  measurement_scales: [10.0]
  measurement_input_scales: [100.0]
  learning_rate: !!float 6.3e-4
  batch_size: 128
  buffer_size: 50000
  train_freq: 4
  gradient_steps: 4
  exploration_fraction: 0.12
  exploration_final_eps: 0.1

# The thesis' maps: measurements [green, blue] goals reached
# As for the medium map: with the thesis' rate and coefficients 2 of 5 seeds settled on a 14-goal
# path for good (docs/reports/minigrid_small.md)
MiniGridDFP-Small-v0:
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  learning_starts: 1000
  measurement_scales: [5.0, 5.0]
  # Counts reached only in an episode's last steps, where the long offsets' targets are masked by
  # the time limit, swayed the argmax at / 100 (a kept optimum slipped at the end): read at / 1000
  measurement_input_scales: [1000.0, 1000.0]
  learning_rate: !!float 1e-3
  temporal_coefficients: 'uniform'
  exploration_final_eps: 0.05

# Goal following (docs/dfp.md): at this budget the thesis' learning rate is too slow, and the
# uniform coefficients and a low final epsilon keep the greedy policy from dithering between goals;
# the goal module reads the goal's direction, all the policy depends on (goals of any length)
MiniGridDFP-Medium-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  measurement_scales: [5.0, 5.0]
  learning_rate: !!float 1e-3
  temporal_coefficients: 'uniform'
  exploration_final_eps: 0.05
  policy_kwargs: "dict(goal_direction_input=True)"
  # The greedy policy acts with a moving average of the weights: read off the last weights, it
  # looped on one goal or another in 1-2 seeds of 5 (turning on the spot); with the average every
  # goal-following criterion held in >= 4 of 5 seeds on seeds 0-4 and 10-14 (docs/dfp.md)
  weight_averaging_tau: 0.001
  # Goal-agnostic training: any goal works at test time. The goals' directions cover those of
  # [-1, 1]^2 evenly: drawn per weight, goals near the axes ([1, 0]) were half as many as near the
  # diagonals, and [1, 0] took blue on the way in 3 of 10 seeds
  env_kwargs:
    goal_space: pos-neg-sphere

MiniGridDFP-Large-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  measurement_scales: [5.0, 5.0]
  env_kwargs:
    goal_space: pos-neg

# The DFP paper's domain (extra [vizdoom]): health, scaled as in the paper.
# Exploration and the learning-rate decay over the first 10k steps, then 50k more: 95.6, 91.35,
# 93.2, 93.6, 91.6 health at the end on seeds 0-4 (docs/reports/vizdoom_health.md), where the same schedules stretched
# over 200k (epsilon 1 -> 0.15 over 100k) gave 42.6, 67.2, 20.25 on seeds 0-2
VizdoomDFP-HealthGathering-v1:
  n_timesteps: !!float 6e4
  policy: 'CnnPolicy'
  exploration_fraction: 0.16667
  lr_decay_fraction: 0.16667
  env_kwargs:
    frame_skip: 4
  measurement_scales: [30.0]

# The paper's D2: the same task on a maze with poison vials among the medkits. D1's short
# schedules (exploration and the learning-rate decay over the first 10k steps): seeds 0, 1 and 2
# survive 282, 159 and 188 steps (health 12.2, 0.0, 3.3) where the schedules over half gave 117 (seed 0)
VizdoomDFP-HealthGatheringSupreme-v1:
  n_timesteps: !!float 2e5
  policy: 'CnnPolicy'
  exploration_fraction: 0.05
  lr_decay_fraction: 0.05
  env_kwargs:
    frame_skip: 4
  measurement_scales: [30.0]

# Three measurements, [ammo, health, kills], goals drawn per episode in [0, 1]^3 (the env's
# default); the targets scaled as the DFP paper's (ammo / 7.5, health / 30, kills / 1)
VizdoomDFP-DefendTheCenter-v1:
  n_timesteps: !!float 5e4
  policy: 'CnnPolicy'
  env_kwargs:
    frame_skip: 4
  measurement_scales: [7.5, 30.0, 1.0]
