# The paper's six tasks as its authors ran them (Farsang and Szegletes 2021, "Decaying Clipping Range
# in Proximal Policy Optimization"): the 2020 rl-baselines3-zoo hyperparameters on Stable-Baselines3
# 0.10/0.11, gathered from the authors' public code and logs. Only the clip range differs between arms.
# SB3 0.10 did not bootstrap the value at a time-limit cut: bootstrap_timeouts is false here
# (paper-modern.yaml is the same suite with today's behaviour).
name: paper
description: The paper's six tasks, hyperparameters and budgets as the authors ran them (time-limit cut = terminal).
engine: sb3
seeds: 5

# eq. 5 and 6 of the paper; `initial` is each task's clip_range_initial (eps0)
schedules:
  constant: {type: constant}
  linear: {type: linear}
  exponential: {type: exponential, alpha: 0.99}

# SB3's PPO defaults, used for any field a task leaves out (and for a Gymnasium id that is no task here)
defaults:
  clip_range_initial: 0.2
  total_timesteps: 1000000
  n_envs: 1
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch_pi: [64, 64]
  net_arch_vf: [64, 64]
  activation: tanh
  ortho_init: true
  log_std_init: 0.0
  bootstrap_timeouts: false
  # rl-zoo3's EvalCallback as the authors ran it: 5 deterministic episodes every 10,000 env steps
  eval_freq: 10000
  eval_episodes: 5

tasks:
  CartPole-v1:
    clip_range_initial: 0.2
    n_envs: 8
    total_timesteps: 100000
    n_steps: 32
    batch_size: 256
    n_epochs: 20
    gamma: 0.98
    gae_lambda: 0.8
    learning_rate: {type: linear, initial: 1.0e-3}   # lin_1e-3 in the zoo, the same in all three arms

  Pendulum-v0:
    clip_range_initial: 0.2
    n_envs: 8
    total_timesteps: 2000000
    n_steps: 2048
    batch_size: 64
    n_epochs: 10
    gamma: 0.99
    gae_lambda: 0.95
    learning_rate: 3.0e-4

  Acrobot-v1:
    clip_range_initial: 0.2
    n_envs: 16
    total_timesteps: 1000000
    n_steps: 256
    batch_size: 64
    n_epochs: 4
    gamma: 0.99
    gae_lambda: 0.94
    learning_rate: 3.0e-4
    normalize_obs: true
    normalize_reward: true

  HopperBulletEnv-v0: &pybullet
    clip_range_initial: 0.4
    n_envs: 16
    total_timesteps: 2000000
    n_steps: 512
    batch_size: 128
    n_epochs: 20
    gamma: 0.99
    gae_lambda: 0.92
    learning_rate: 3.0e-5
    normalize_obs: true
    normalize_reward: true
    time_feature: true
    use_sde: true
    sde_sample_freq: 4
    log_std_init: -2.0
    ortho_init: false
    activation: relu
    net_arch_pi: [256, 256]
    net_arch_vf: [256, 256]
    max_grad_norm: 0.5
    vf_coef: 0.5
    ent_coef: 0.0

  Walker2DBulletEnv-v0:
    <<: *pybullet

  HalfCheetahBulletEnv-v0:
    <<: *pybullet
    gae_lambda: 0.9
