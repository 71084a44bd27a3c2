"""bimanual: two-layer attention optimization for bimanual coordination.

A reproduction and extension of *Two-Layer Attention Optimization for Bimanual Coordination*
(Ting & Li). Public API by task:

Model (§II)
    :func:`paddle_matrices`, :func:`lifted_matrices`, :class:`PaddleModel`,
    :func:`ball_positions`, :func:`collide`
Lower layer (§III)
    :func:`lq_tracking_input`, :func:`lq_tracking`
Upper layer (§IV)
    :class:`TrackingTask`, :class:`Coordination`, :func:`solve_tracking`,
    :func:`solve_attention`, :func:`solve_many`, :func:`collision_error`,
    :func:`coordination_terms`, :func:`estimate_next_attention`, :class:`SolverOptions`
Results
    :class:`AttentionResult`, :class:`Status`
"""

from ._errors import BimanualError, DimensionError, TaskError
from .attention import (
    Coordination,
    CoordinationTerms,
    SolverOptions,
    TrackingTask,
    collision_error,
    collision_error_gradient,
    coordination_terms,
    estimate_next_attention,
    solve_attention,
    solve_many,
    solve_tracking,
)
from .model.dynamics import (
    PaddleModel,
    ball_positions,
    collide,
    lifted_matrices,
    paddle_matrices,
)
from .results import AttentionResult, Status

__version__ = "0.1.0"

_LAZY = {"lq_tracking": "model.lq", "lq_tracking_input": "model.lq", "tracking_weights": "model.lq"}


def __getattr__(name: str):
    # the lower layer's module also holds the solver's compiled closed forms (numba); it is
    # imported on first use so that ``import bimanual`` stays light
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "AttentionResult",
    "BimanualError",
    "Coordination",
    "CoordinationTerms",
    "DimensionError",
    "PaddleModel",
    "SolverOptions",
    "Status",
    "TaskError",
    "TrackingTask",
    "ball_positions",
    "collide",
    "collision_error",
    "collision_error_gradient",
    "coordination_terms",
    "estimate_next_attention",
    "lifted_matrices",
    "lq_tracking",
    "lq_tracking_input",
    "paddle_matrices",
    "solve_attention",
    "solve_many",
    "solve_tracking",
    "tracking_weights",
]
