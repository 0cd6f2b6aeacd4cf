"""Environments: the boom lift for reinforcement learning (Gymnasium, ``pip install -e
'.[gym]'``).

A layer above the studies, below the command line: it steps the run loop from outside, one
control sample a step, and nothing below it imports it. Importing it registers the id::

    import gymnasium as gym

    env = gym.make("skidsteer.env:skidsteer/BoomLift-v0")  # the module imported, then the id

:mod:`skidsteer.env.boom_lift` holds the environment, :mod:`skidsteer.env.vector` its
vectorised form on one fleet (``gym.make_vec(ENV_ID, num_envs=8,
vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "skidsteer/BoomLift-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="skidsteer.env.boom_lift:BoomLiftEnv",
        vector_entry_point="skidsteer.env.vector:BoomLiftVectorEnv",
    )
