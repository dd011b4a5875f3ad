"""The air-taxi network as a multi-agent RL environment (PettingZoo), and the paper's
controllers as its baselines: a thin adapter over the same ``air/`` and ``control/`` code a run
uses (see docs/rl.md).

May import: every other package (it sits beside the command lines); nothing imports it.
PettingZoo and Gymnasium come with the ``[rl]`` extra.
"""

from atnp_sumo.env.baseline import BaselinePolicy
from atnp_sumo.env.core import CONTROLS, REWARD_WEIGHTS, AirTaxiParallelEnv, env, parallel_env
from atnp_sumo.env.observe import TRAJECTORY_ACTIONS

__all__ = ["CONTROLS", "REWARD_WEIGHTS", "TRAJECTORY_ACTIONS", "AirTaxiParallelEnv",
           "BaselinePolicy", "env", "parallel_env"]
