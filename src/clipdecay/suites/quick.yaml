# A few minutes on 2 cores: the paper's CartPole-v1 at its full budget (1e5 steps), 3 schedules x 5 seeds.
name: quick
description: The paper's CartPole-v1 at its budget, 3 schedules x 5 seeds.
extends: paper
seeds: 5
tasks:
  CartPole-v1: {}
