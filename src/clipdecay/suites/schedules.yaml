# Clip schedules the paper did not try, on its classic-control tasks at its settings with today's
# time-limit bootstrap (paper-modern): is it the decay's shape or its end value that matters, and does
# a clip range that follows the measured KL beat one fixed in advance? Every schedule starts at the
# task's eps0 (0.2 on all three tasks). End values (at the last update):
#   constant 0.2 | linear 0 | exponential (0.99) 0.073 | exponential-0.95 0.0012 | exponential-0.999 0.181
#   cosine 0 | step 0.05 | linear-to-0.1 0.1 | kl-adaptive wherever the KL took it
# The jax engine runs a task's 9 schedules x 10 seeds as one compiled program.
name: schedules
description: Nine clip schedules (shape against end value, and KL feedback) on the paper's classic-control tasks.
extends: paper-modern
engine: jax
seeds: 10

schedules:
  constant: {type: constant}
  linear: {type: linear}
  exponential: {type: exponential, alpha: 0.99}
  exponential-0.95: {type: exponential, alpha: 0.95}
  exponential-0.999: {type: exponential, alpha: 0.999}
  cosine: {type: cosine, final: 0.0}
  step: {type: step, at: [0.5, 0.75], values: [0.1, 0.05]}
  # shrink when the last epoch's approx_kl is above 0.02, grow when below 0.005, by 1.5 per update,
  # within [0.02, 0.5]: a band around the d_targ = 0.01 of PPO's adaptive-KL-penalty variant, which
  # moves its penalty when d leaves [d_targ / 1.5, d_targ * 1.5] (Schulman et al. 2017, sec. 4)
  kl-adaptive: {type: kl-adaptive, kl_low: 0.005, kl_high: 0.02, factor: 1.5, minimum: 0.02, maximum: 0.5}
  linear-to-0.1: {type: linear, final: 0.1}

tasks:
  CartPole-v1:
  Acrobot-v1:
  Pendulum-v0:
