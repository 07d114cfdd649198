# Gymnasium's MuJoCo v5 locomotion tasks on CleanRL's PPO recipe, with the paper's three schedules.
# Needs `pip install 'clipdecay[mujoco]'`.
#
# The recipe is CleanRL's cleanrl/ppo_continuous_action.py (vwxyzjn/cleanrl, commit fe8d8a0), whose
# Open RL Benchmark runs reach, at 1M steps on the v4 tasks, Hopper 2,383 +- 272, Walker2d
# 2,288 +- 572 and HalfCheetah 1,443 +- 46 (3 seeds). Its arguments, as RunSpec fields:
#   num_envs 1, num_steps 2048             -> n_envs 1, n_steps 2048
#   num_minibatches 32, update_epochs 10   -> batch_size 2048 / 32 = 64, n_epochs 10
#   learning_rate 3e-4, anneal_lr          -> learning_rate {type: linear, initial: 3e-4} (to 0)
#   gamma 0.99, gae_lambda 0.95, norm_adv  -> the same (advantages normalized per minibatch)
#   clip_coef 0.2, clip_vloss              -> the clip schedule's initial 0.2, clip_range_vf 0.2 and
#                                             value_clip_loss max (the larger of the clipped and
#                                             unclipped losses, CleanRL's v_loss_max)
#   ent_coef 0, max_grad_norm 0.5          -> the same
#   vf_coef 0.5 on 0.5 * the squared error -> vf_coef 0.25 on SB3's mean squared error (same gradient)
#   64x64 tanh actor and critic, orthogonal init (sqrt 2; 0.01 actor head, 1.0 critic head), zero
#   biases, state-independent log std starting at 0, Adam eps 1e-5 -> SB3's MlpPolicy defaults
#   NormalizeObservation + clip 10, NormalizeReward(gamma) + clip 10 -> VecNormalize (clip 10 both), with
#                                             normalize_reward_reset termination: the running return
#                                             goes on through a time-limit cut, as NormalizeReward's
#   ClipAction                             -> SB3 clips Box actions before the env step
#   a time-limit cut ends the episode (next_done = terminated or truncated) -> bootstrap_timeouts false
#
# What the engines do otherwise, and cannot avoid doing:
# * The sb3 engine has SB3's value loss only, the clipped prediction's alone: it runs this suite with
#   --set value_clip_loss=clipped, and says so when it is not given. The jax engine is the default.
# * While the policy's clip range decays, the value clip stays at 0.2 (SB3's clip_range_vf is its own
#   setting); CleanRL has one clip_coef for both, and no schedule for it.
# * The learning rate is SB3's schedule, evaluated after each rollout: the first update uses
#   3e-4 * (1 - 2048 / 1e6); CleanRL anneals before the rollout, from exactly 3e-4.
# * SB3 trains while num_timesteps < total: 489 rollouts, 1,001,472 steps; CleanRL's 1M // 2048 = 488.
# * At a termination VecNormalize restarts the running return after adding that step's reward,
#   Gymnasium's NormalizeReward before it; and NormalizeObservation's statistics also take in each
#   episode's last observation, which VecNormalize's do not (it sees the reset one in its place).
# * Gymnasium v5 tasks, where the Open RL Benchmark ran v4.
# Evaluation, which CleanRL's training loop has none of, is rl-zoo3's default: 5 deterministic episodes
# every 25,000 steps, on a copy of the normalization statistics.
#
# The jax engine runs it through its host-stepped path (MuJoCo is no JAX environment).
name: mujoco
description: Hopper, Walker2d and HalfCheetah v5 (MuJoCo) on CleanRL's PPO recipe, the paper's three schedules.
engine: jax
seeds: 10

schedules:
  constant: {type: constant}
  linear: {type: linear}
  exponential: {type: exponential, alpha: 0.99}

defaults:
  total_timesteps: 1000000
  n_envs: 1
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  learning_rate: {type: linear, initial: 3.0e-4}
  gamma: 0.99
  gae_lambda: 0.95
  clip_range_vf: 0.2
  value_clip_loss: max
  ent_coef: 0.0
  vf_coef: 0.25
  max_grad_norm: 0.5
  net_arch_pi: [64, 64]
  net_arch_vf: [64, 64]
  activation: tanh
  ortho_init: true
  log_std_init: 0.0
  normalize_obs: true
  normalize_reward: true
  normalize_reward_reset: termination
  bootstrap_timeouts: false
  eval_freq: 25000
  eval_episodes: 5

tasks:
  Hopper-v5: {clip_range_initial: 0.2}
  Walker2d-v5: {clip_range_initial: 0.2}
  HalfCheetah-v5: {clip_range_initial: 0.2}
