# PPO on the native batch (rl-zoo3 layout: hyperparameters under the env id).
# Run keys: policy, n_timesteps, n_envs, normalize, frame_stack, env_kwargs, eval_freq, eval_scenarios,
# checkpoint_freq, save_replay_buffer, initial_keep_probability; every other key is a PPO argument.
# ppo.yml plus the valve-model features of force_fight (monitors/features.py) appended to the observation.
HydroOMF/ElevatorOMF-v0:
  policy: MlpPolicy
  n_timesteps: !!float 3e6
  n_envs: 32
  # observation scales differ by orders (LVDT noise vs. pressures); rewards are already in budget units
  normalize: {norm_obs: true, norm_reward: false}
  # 100 ms of computer frames per observation: long enough for a force-fight persistence (0.1 s)
  env_kwargs: {window_frames: 50}
  # start near "keep": passivations are rare exploratory events from the first update on
  initial_keep_probability: 0.995
  # force_fight's valve-model residuals and force-fight counter (monitors/features.py), normalised with the rest
  features: valve_residual
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.995          # 20 ms steps: a ~4 s horizon, the time an OMF takes to spend the budget
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: tanh}
  eval_freq: 100000
  eval_scenarios: 48
  checkpoint_freq: 500000
