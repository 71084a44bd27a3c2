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
Coupled actuators (beyond the paper, docs/coupling.md)
    :class:`Coupling`, :func:`coupled_coordination`
Rallies (§V-C)
    :class:`RallyConfig`, :class:`PaddleConfig`, :func:`simulate_rally`,
    :func:`simulate_rallies`, :func:`load_scenario`, :func:`scenario_names`
Results
    :class:`AttentionResult`, :class:`Status`, :class:`RallyResult`,
    :class:`NotConvergedWarning` (silence it with ``warnings.filterwarnings("ignore",
    category=bimanual.NotConvergedWarning)``)
Compiling
    :class:`CompileWarning`: the compiled solver is being built, once (numba caches it on
    disk), announced once per process by every path that needs it (solves, batches,
    rallies, sweeps; on Dask by the client); silence it with
    ``warnings.filterwarnings("ignore", category=bimanual.CompileWarning)``

Figures are in :mod:`bimanual.figures` (matplotlib), file formats in :mod:`bimanual.io`.
Long work (rallies, studies, ``reproduce``, the animation) takes one kind of progress
callback, ``progress(done, total, stage)`` (:mod:`bimanual._progress`).
``import bimanual`` stays light: the compiled solver (numba), the lower layer's module and the
rally simulator are imported on first use.
"""

from typing import TYPE_CHECKING

from . import _log  # noqa: F401  (the library logger's NullHandler, at import)
from ._errors import BimanualError, CompileWarning, DimensionError, TaskError
from ._lazy import lazy_names
from ._version import __version__
from .attention import (
    collision_error,
    collision_error_gradient,
    coordination_terms,
    coupled_coordination,
    estimate_next_attention,
    solve_attention,
    solve_many,
    solve_tracking,
)
from .config import (
    Coordination,
    CoordinationTerms,
    Coupling,
    PaddleConfig,
    RallyConfig,
    SolverOptions,
    TrackingTask,
)
from .model.dynamics import (
    PaddleModel,
    ball_positions,
    collide,
    lifted_matrices,
    paddle_matrices,
)
from .results import AttentionResult, NotConvergedWarning, RallyResult, Status

#: names imported on first use: the lower layer's module also holds the solver's compiled
#: closed forms (numba), the rally simulator and the scenario files are not needed to solve
_LAZY = {"lq_tracking": "model.lq", "lq_tracking_input": "model.lq",
         "tracking_weights": "model.lq", "simulate_rally": "rally.simulator",
         "simulate_rallies": "rally.simulator", "load_scenario": "rally.scenarios",
         "scenario_names": "rally.scenarios"}


if TYPE_CHECKING:  # what a type checker sees of the names imported on first use
    from .model.lq import lq_tracking, lq_tracking_input, tracking_weights
    from .rally.scenarios import load_scenario, scenario_names
    from .rally.simulator import simulate_rallies, simulate_rally


__getattr__, __dir__ = lazy_names(__name__, _LAZY)


__all__ = [
    "AttentionResult",
    "BimanualError",
    "CompileWarning",
    "Coordination",
    "CoordinationTerms",
    "Coupling",
    "DimensionError",
    "NotConvergedWarning",
    "PaddleConfig",
    "PaddleModel",
    "RallyConfig",
    "RallyResult",
    "SolverOptions",
    "Status",
    "TaskError",
    "TrackingTask",
    "__version__",
    "ball_positions",
    "collide",
    "collision_error",
    "collision_error_gradient",
    "coordination_terms",
    "coupled_coordination",
    "estimate_next_attention",
    "lifted_matrices",
    "load_scenario",
    "lq_tracking",
    "lq_tracking_input",
    "paddle_matrices",
    "scenario_names",
    "simulate_rallies",
    "simulate_rally",
    "solve_attention",
    "solve_many",
    "solve_tracking",
    "tracking_weights",
]
