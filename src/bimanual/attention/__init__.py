"""Upper controller (paper §IV): attention problems and their solver."""

from .problems import (
    Coordination,
    CoordinationTerms,
    TrackingTask,
    collision_error,
    collision_error_gradient,
    coordination_terms,
    coupled_coordination,
    estimate_next_attention,
    solve_attention,
    solve_many,
    solve_tracking,
)
from .solver import SolverOptions

__all__ = [
    "Coordination",
    "CoordinationTerms",
    "SolverOptions",
    "TrackingTask",
    "collision_error",
    "collision_error_gradient",
    "coordination_terms",
    "coupled_coordination",
    "estimate_next_attention",
    "solve_attention",
    "solve_many",
    "solve_tracking",
]
