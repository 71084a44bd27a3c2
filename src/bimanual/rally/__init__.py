"""The rally (§V-C): the multi-collision simulator and the scenarios of Table II.

- :mod:`bimanual.rally.simulator`: :func:`simulate_rally`, :func:`simulate_rallies` (many
  rallies in lockstep, one batched attention solve per collision), :class:`RallyConfig`.
- :mod:`bimanual.rally.scenarios`: scenario TOML files (the seven shipped cases and the user's
  own), also importable as :mod:`bimanual.scenarios`.
"""

from .simulator import (
    CollisionRecord,
    PaddleConfig,
    RallyConfig,
    RallyResult,
    simulate_rallies,
    simulate_rally,
)

__all__ = ["PaddleConfig", "RallyConfig", "CollisionRecord", "RallyResult", "simulate_rally",
           "simulate_rallies"]
