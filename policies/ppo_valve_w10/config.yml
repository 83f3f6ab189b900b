algo: ppo
config_file: train/configs/ppo-valve-w10.yml
policy: MlpPolicy
n_timesteps: 1000000
n_envs: 32
normalize:
  norm_obs: true
  norm_reward: false
frame_stack: 1
env_kwargs:
  window_frames: 10
eval_freq: 100000
eval_scenarios: 48
checkpoint_freq: 500000
save_replay_buffer: false
initial_keep_probability: 0.995
features: valve_residual
hyperparameters:
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
    activation_fn: tanh
seed: 0
num_timesteps: 500000
