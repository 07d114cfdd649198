# Gymnasium's MuJoCo v5 locomotion tasks with rl-zoo3's tuned PPO entries and the paper's three
# schedules. With these entries Hopper-v5 learns to stand, not to hop (evaluation returns near 1,000,
# the healthy bonus; rl-zoo3's users report the same, DLR-RM/rl-baselines3-zoo#376): the `mujoco`
# suite, on CleanRL's recipe, is the one to compare schedules on. This one keeps that finding
# reproducible. Needs `pip install 'clipdecay[mujoco]'`.
#
# Hyperparameters: rl-zoo3 2.9.2, rl_zoo3/hyperparams/ppo.yml, the tuned entries Hopper-v4,
# Walker2d-v4 and HalfCheetah-v4 (v5 has no entries of its own; v5 changes the model files' defaults
# little). `normalize: true` there is VecNormalize of observations and rewards; policy_kwargs are
# spelled out as fields; Walker2d-v4 gives none, so SB3's defaults (64x64 tanh). eps0 is each task's
# tuned clip_range. Evaluation as rl-zoo3's train.py defaults: 5 episodes every 25,000 steps.
# Time-limit cuts bootstrap the value, as SB3 >= 1.4 does.
#
# Both engines run it: sb3, and jax through its host-stepped path (MuJoCo is no JAX environment).
name: mujoco-zoo
description: Hopper, Walker2d and HalfCheetah v5 (MuJoCo) with rl-zoo3's tuned PPO entries, the paper's three schedules.
engine: sb3
seeds: 3

schedules:
  constant: {type: constant}
  linear: {type: linear}
  exponential: {type: exponential, alpha: 0.99}

defaults:
  total_timesteps: 1000000
  n_envs: 1
  normalize_obs: true
  normalize_reward: true
  bootstrap_timeouts: true
  eval_freq: 25000
  eval_episodes: 5

tasks:
  Hopper-v5:
    clip_range_initial: 0.2
    batch_size: 32
    n_steps: 512
    gamma: 0.999
    learning_rate: 9.80828e-05
    ent_coef: 0.00229519
    n_epochs: 5
    gae_lambda: 0.99
    max_grad_norm: 0.7
    vf_coef: 0.835671
    log_std_init: -2.0
    ortho_init: false
    activation: relu
    net_arch_pi: [256, 256]
    net_arch_vf: [256, 256]

  Walker2d-v5:
    clip_range_initial: 0.1
    batch_size: 32
    n_steps: 512
    gamma: 0.99
    learning_rate: 5.05041e-05
    ent_coef: 0.000585045
    n_epochs: 20
    gae_lambda: 0.95
    max_grad_norm: 1.0
    vf_coef: 0.871923

  HalfCheetah-v5:
    clip_range_initial: 0.1
    batch_size: 64
    n_steps: 512
    gamma: 0.98
    learning_rate: 2.0633e-05
    ent_coef: 0.000401762
    n_epochs: 20
    gae_lambda: 0.92
    max_grad_norm: 0.8
    vf_coef: 0.58096
    log_std_init: -2.0
    ortho_init: false
    activation: relu
    net_arch_pi: [256, 256]
    net_arch_vf: [256, 256]
