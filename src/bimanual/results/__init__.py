r"""Result types: one per problem, one vocabulary (``x``-like fields, ``status``, ``message``),
in modules by record type (:mod:`.status`, :mod:`.attention`, :mod:`.rally`, :mod:`.studies`)
and all importable from here.

* :class:`Status` — the outcome of an attention solve, a string enum (``res.status ==
  "optimal"``) whose members carry their code and message.
* :class:`AttentionResult` — a solve of the tracking problem (eq. 10) or the full attention
  problem (eq. 24); :class:`BatchResult` — ``b`` of them as arrays.
* :class:`PlanSolution` — the plan of one paddle with several balls due (docs/juggling.md).
* :class:`CollisionRecord`, :class:`RallyResult` — a multi-collision rally (§V-C);
  :class:`JugglingResult` — a rally of several balls.
* :class:`NotConvergedWarning` — issued when a solve stops before certifying an optimum.
* The studies' results: :class:`SolverPath`, :class:`TaskSummary` and
  :class:`SingleCollisionReport` (§V-B, Figs. 4–5), :class:`EstimateSamples` and
  :class:`ExactComparison` (the quality of the estimate (20)); computed in
  :mod:`bimanual.studies`, drawn by :mod:`bimanual.figures`.

Not-converged solves
--------------------
A solve that returns ``not_converged`` still returns its (feasible) plan, and the public
solvers and the rally simulator issue a :class:`NotConvergedWarning` (a :class:`UserWarning`),
shown by Python by default once per call site. Silence it with the :mod:`warnings` module::

    import warnings
    import bimanual
    warnings.filterwarnings("ignore", category=bimanual.NotConvergedWarning)

or within a block, ``with warnings.catch_warnings(): warnings.simplefilter("ignore",
bimanual.NotConvergedWarning)``; ``python -W error::bimanual.NotConvergedWarning`` makes it an
error. The command line reports every status itself and does not show the warning.
"""

from .attention import DERIVED_FIELDS as DERIVED_FIELDS
from .attention import AttentionResult, BatchResult, PlanSolution, warn_unconverged
from .rally import RECORD_FIELDS as RECORD_FIELDS
from .rally import TABLE_II_COLLISIONS as TABLE_II_COLLISIONS
from .rally import CollisionRecord, JugglingResult, RallyResult
from .status import NotConvergedWarning, Status, cli_message
from .status import _outside_frames as _outside_frames  # (the compile warning's stacklevel)
from .status import warn_not_converged as warn_not_converged
from .studies import (
    EstimateSamples,
    ExactComparison,
    SingleCollisionReport,
    SolverPath,
    TaskSummary,
)

__all__ = ["Status", "AttentionResult", "BatchResult", "PlanSolution", "CollisionRecord",
           "RallyResult", "JugglingResult", "NotConvergedWarning", "warn_unconverged",
           "cli_message", "SolverPath", "TaskSummary", "SingleCollisionReport",
           "EstimateSamples", "ExactComparison"]
