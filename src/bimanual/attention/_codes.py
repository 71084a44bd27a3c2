"""Codes and layouts shared by the method (:mod:`.method`) and its callers, importable
without numba.

The compiled method freezes these constants at compile time, and numba's on-disk cache
checks only the time stamp of ``method.py``: after changing one here, touch ``method.py``
(or clear its ``__pycache__``), or a cached build keeps the old value."""

import numpy as np

OPTIMAL, INFEASIBLE, NOT_CONVERGED = 0, 1, 2

#: batches smaller than this run on one thread (a parallel launch costs ~ms under load)
PARALLEL_MIN_BATCH = 64

#: strictly feasible starts phase I collects (from different descents); the method runs
#: from each and keeps the cheapest certified optimum (the problem is not convex)
PHASE_ONE_STARTS = 3
#: descents phase I tries (4 fixed starts, the rest seeded random points in the box); the
#: box can hold several local minima of sigma E, and phase I is rare (bounded tasks only)
PHASE_ONE_TRIES = 40

#: kernel kinds (see :func:`.method.kernel_kind`): dense attention-space algebra (``O(m^3)``
#: per iteration) or the Riccati/adjoint recursion of :mod:`bimanual.model.lq` (``O(N)`` per
#: product)
DENSE, RICCATI = 0, 1
#: tasks with more free attention weights than this use the :data:`RICCATI` kernel
RICCATI_THRESHOLD = 60

# coordination vector: [gamma_left, gamma_right, alpha, beta, margin, estimate]
COORD_SIZE = 6
#: ``estimate`` entry of the coordination vector (the reading of eq. 20 in eq. 24, reading
#: note 3): ``q_hat = max(0, raw)`` (clamped), the raw value (signed, so that ``q_hat^2``
#: also penalises a miss distance below ``ε_c``) or ``q_hat = raw >= 0`` as a constraint of
#: the plan (constrained, eq. 24 literally)
ESTIMATE_CLAMPED, ESTIMATE_SIGNED, ESTIMATE_CONSTRAINED = 0.0, 1.0, 2.0
#: ``estimate`` code of exact coordination: the plan is charged the opposing
#: paddle's optimal tracking attention ``J*_L`` itself, a tabulated curve in ``μ`` of eq. (22)
#: carried by the coordination vector (layout: :data:`EXACT_TABLE`)
ESTIMATE_EXACT = 3.0
#: the readings of the estimate by name (scenario key ``reading.estimate``)
ESTIMATE_CODES = {"clamped": ESTIMATE_CLAMPED, "signed": ESTIMATE_SIGNED,
                  "constrained": ESTIMATE_CONSTRAINED, "exact": ESTIMATE_EXACT}
#: first entry of the exact reading's table in the coordination vector (after the six
#: entries and the offset of :func:`.method._offset`); the table is ``[K, μ_0..μ_{K-1},
#: J_0..J_{K-1}, J'_0..J'_{K-1}]`` (knots in ``μ``, values of ``J*_L`` and ``dJ*_L/dμ``). In
#: the opposing columns the same table follows the six columns directly.
EXACT_TABLE = COORD_SIZE + 1
#: knots of the exact reading's curve per task (including the dead-band edges of the next
#: flight when they fall inside ``[0, μ_max]``)
EXACT_KNOTS = 33
#: status the method returns for a constrained task whose constraint ``\hat q >= 0`` admits
#: no ``q_v[N]`` in the box (reported as infeasible, with its own message)
INFEASIBLE_ESTIMATE = 3

# task columns (b, 8): the receiving paddle and its flight
TASK_COLUMNS = ("damping", "control_penalty", "margin", "max_attention", "paddle_velocity",
                "paddle_position", "ball_position", "ball_velocity")
# opposing columns (b, 6): damping, control penalty, x_pL[N], ε_c, centering, estimate
OPPOSING_COLUMNS = ("damping", "control_penalty", "position", "margin", "centering",
                    "estimate")


def settings(tolerance: float, max_iterations: int, *, coarse: float = 1e-2,
             mu_factor: float = 0.02, centred_factor: float = 1.0, mu0_factor: float = 1.0,
             mu0_warm: float = 1e-2, active_fraction: float = 1e-2,
             gap_target: float = 0.5, primal_dual: bool = False,
             coordination_starts: bool = True) -> np.ndarray:
    """The settings vector of the method.

    ``tolerance``: relative barrier gap ``n μ / f`` of the final stage; ``coarse``: the gap at
    which the KKT-Newton stage first takes over; ``mu_factor``: reduction of ``μ`` per
    centred step; ``centred_factor``: centred when the Newton decrement² ``<= this · μ``;
    ``mu0_factor`` (``mu0_warm``): initial ``μ = factor · f(w_0) / n`` for a cold (warm)
    start; ``active_fraction``: ``|E|`` within this fraction of ``ε`` counts as active;
    ``gap_target``: a reduction never goes below this fraction of the stage's gap target;
    ``primal_dual``: the barrier's primal-dual steps (``SolverOptions.barrier``);
    ``coordination_starts``: eq. (24) also from the tracking optimum and the coordination
    start (``SolverOptions.coordination_starts``).
    """
    return np.array([max(tolerance, 1e-12), max(tolerance, coarse), float(max_iterations),
                     mu_factor, centred_factor, mu0_factor, mu0_warm, active_fraction,
                     gap_target, 1.0 if primal_dual else 0.0,
                     1.0 if coordination_starts else 0.0])
