# PPO on the native batch (rl-zoo3 layout: hyperparameters under the env id).
# Run keys: policy, n_timesteps, n_envs, normalize, frame_stack, env_kwargs, eval_freq, eval_scenarios,
# checkpoint_freq, save_replay_buffer, initial_keep_probability; every other key is a PPO argument.
# Experimental: the lane-symmetric network (monitors/policy_nets.py). Two runs of it (ent_coef 0.001 and
# 0.01, 400k and 500k steps) collapsed to "keep" (docs/training.md); this is the second one.
HydroOMF/ElevatorOMF-v0:
  # the two actuators' symmetry built into the network (monitors/policy_nets.py); MlpPolicy works too
  policy: LaneSymmetricPolicy
  n_timesteps: !!float 1e6
  n_envs: 32
  # observation scales differ by orders (LVDT noise vs. pressures); rewards are already in budget units
  normalize: {norm_obs: true, norm_reward: false}
  # 100 ms of computer frames per observation: long enough for a force-fight persistence (0.1 s)
  env_kwargs: {window_frames: 50}
  # start near "keep": passivations are rare exploratory events from the first update on
  initial_keep_probability: 0.99
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  learning_rate: lin_3e-4
  gamma: 0.995          # 20 ms steps: a ~4 s horizon, the time an OMF takes to spend the budget
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {lane_arch: [64, 64], head_hidden: 64, activation_fn: tanh}
  eval_freq: 250000
  eval_scenarios: 32
  checkpoint_freq: 250000
