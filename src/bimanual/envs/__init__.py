"""Gymnasium environments of the pong task (needs the ``env`` extra: ``pip install bimanual[env]``).

Importing this package registers ``bimanual/Pong-v0``::

    import gymnasium as gym
    import bimanual.envs

    env = gym.make("bimanual/Pong-v0", scenario="strong-coordination")
    policy = bimanual.envs.TwoLayerPolicy(env)   # the paper's two-layer controller
    obs, info = env.reset()
    obs, reward, terminated, truncated, info = env.step(policy(obs, info))

With the scenario alone, the policy plays ``simulate_rally(load_scenario(scenario))``. For
batches use ``gym.make_vec("bimanual/Pong-v0", num_envs=64, vectorization_mode="sync", ...)``;
``TwoLayerPolicy`` of a vector environment plans all copies in one batched solve. Spaces,
units, reward and termination: :mod:`bimanual.envs.pong`; frames: :mod:`bimanual.envs.frames`;
``docs/environment.md``.
"""

from __future__ import annotations

try:
    import gymnasium as gym
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("bimanual.envs needs gymnasium: pip install 'bimanual[env]'") from exc

from .policy import TwoLayerPolicy
from .pong import ACTION_MODES, DEFAULT_MAX_INPUT, OBSERVATION_NAMES, PongEnv

__all__ = ["ENV_ID", "PongEnv", "TwoLayerPolicy", "OBSERVATION_NAMES", "ACTION_MODES",
           "DEFAULT_MAX_INPUT"]

#: the registered id
ENV_ID = "bimanual/Pong-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="bimanual.envs.pong:PongEnv")
