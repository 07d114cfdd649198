# The paper suite with today's Stable-Baselines3 behaviour at time limits: the value is bootstrapped
# when an episode is cut by its time limit (SB3 >= 1.4). Everything else is the paper suite.
name: paper-modern
description: The paper suite, but a time-limit cut bootstraps the value (SB3 >= 1.4).
extends: paper
overrides:
  bootstrap_timeouts: true
