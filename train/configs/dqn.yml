# DQN on the native batch (rl-zoo3 layout). Every key besides the run keys (policy, n_timesteps,
# n_envs, normalize, frame_stack, env_kwargs, eval_freq, eval_scenarios, checkpoint_freq,
# save_replay_buffer) is a DQN argument.
HydroOMF/ElevatorOMF-v0:
  policy: MlpPolicy
  n_timesteps: !!float 2e6
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {window_frames: 50}
  buffer_size: 100000          # 100k x 2 x 450 float32 = 360 MB
  learning_starts: 20000
  batch_size: 256
  learning_rate: !!float 1e-4
  gamma: 0.995
  train_freq: 1                # one gradient step per batched env step (16 transitions)
  gradient_steps: 1
  target_update_interval: 10000
  # a random action passivates 2 times in 3: epsilon must stay small or no flight lasts past
  # a few steps (a 10 s flight is 500 decisions)
  exploration_fraction: 0.25
  exploration_initial_eps: 0.01
  exploration_final_eps: 0.001
  policy_kwargs: {net_arch: [64, 64]}
  eval_freq: 250000
  eval_scenarios: 48
  checkpoint_freq: 500000
  save_replay_buffer: false
