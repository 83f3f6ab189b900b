# RecurrentPPO (sb3-contrib) on the native batch (rl-zoo3 layout). Every key besides the run keys
# (policy, n_timesteps, n_envs, normalize, frame_stack, env_kwargs, eval_freq, eval_scenarios,
# checkpoint_freq, initial_keep_probability) is a RecurrentPPO argument.
HydroOMF/ElevatorOMF-v0:
  policy: MlpLstmPolicy
  n_timesteps: !!float 2e6
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {window_frames: 10}   # the LSTM carries the memory; each step's 10 frames are new
  initial_keep_probability: 0.995
  n_steps: 128
  batch_size: 1024
  n_epochs: 5
  learning_rate: !!float 3e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.001
  policy_kwargs: {lstm_hidden_size: 64, net_arch: [64], activation_fn: tanh}
  eval_freq: 250000
  eval_scenarios: 48
  checkpoint_freq: 500000
