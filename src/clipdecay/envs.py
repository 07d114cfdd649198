"""Import this module to register clipdecay's Gymnasium ids, as a Gymnasium package of environments:

    import clipdecay.envs, gymnasium
    gymnasium.make("Pendulum-v0")

or ``python -m rl_zoo3.train --env Pendulum-v0 --gym-packages clipdecay.envs ...``. The ids and
the environments are in ``clipdecay.registry`` (gymnasium only); this name is kept because users
pass it to rl-zoo3 and ``clipdecay run --gym-packages``.
"""

from clipdecay.registry import PENDULUM_V0, PendulumV0Env

__all__ = ["PENDULUM_V0", "PendulumV0Env"]
