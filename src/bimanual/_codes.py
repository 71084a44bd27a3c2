"""Status codes, estimate codes, column layouts and limits shared by the compiled method
(:mod:`bimanual.attention.method`) and the Python around it, importable without numba.

The compiled method freezes these constants at compile time, and numba's on-disk cache
checks only the time stamp of ``attention/method.py``: after changing one here, touch
``method.py`` (or clear its ``__pycache__``), or a cached build keeps the old value."""

from typing import Any

#: status codes of the method (:class:`bimanual.results.Status` maps them to members)
OPTIMAL, INFEASIBLE, NOT_CONVERGED = 0, 1, 2

#: Largest horizon ``N`` accepted anywhere (tasks, batches, scenarios, files): beyond it a
#: single solve needs minutes and ``O(N^2)`` memory. Documented in docs/limits.md.
MAX_HORIZON = 5000

#: Input limits of task and scenario files (docs/limits.md): beyond them the model's numbers
#: leave double precision (a ball at 1e300 m overflows ``E``) or lose all meaning. The
#: library constructors (:class:`bimanual.TrackingTask`, ...) do not apply them. The state
#: limit is 10^5 workspaces of 1 m, where a horizon-5000 solve stays bounded in time
#: (docs/limits.md, ``benchmarks/extreme_tasks.py``): eq. (24)'s charge grows with the square
#: of the states, and Newton's method needs more iterations to cross it.
STATE_LIMIT = 1e5  # |position| (m), |velocity| (m/step) of paddles and ball
DAMPING_LIMIT = 1e6  # damping (1/step)
PENALTY_RANGE = (1e-12, 1e12)  # control penalty r
MARGIN_MIN = 1e-12  # margin (m)
#: most collisions of one rally in a scenario or sweep file
MAX_COLLISIONS = 100_000

#: ``|E|`` within :func:`margin_tolerance` of the margin ``ε`` is on it: a relative slack of
#: ``ε`` (the rally's hit rule and the method's certificate alike) plus the rounding of ``E``,
#: which the lower layer forms as ``z - C u`` and so knows to about ``E_ULPS`` ulp of the
#: largest zero-input error (the Riccati recursion cancels ``z`` itself)
MARGIN_SLACK, E_ULPS = 1e-9, 64


def margin_tolerance(eps: Any, scale: Any) -> Any:  # floats or arrays (numba types it)
    """How far ``|E|`` may lie beyond (or, for activity, inside) the margin ``eps`` and still
    be on it: ``MARGIN_SLACK eps + E_ULPS ulp scale`` with ``scale`` the largest zero-input
    error of the computation (m). Plain arithmetic: compiled by the method, called on arrays
    by the rally."""
    return MARGIN_SLACK * eps + E_ULPS * 2.220446049250313e-16 * scale


#: batches smaller than this run on one thread (a parallel launch costs ~ms under load)
PARALLEL_MIN_BATCH = 64

#: kinds of attention-space data (:func:`bimanual.attention.kernel.kind`): the dense Gram
#: matrix (``O(m^3)`` per Newton step) or the data of the Riccati recursion of
#: :mod:`bimanual.model.lq` (``O(N)`` per product)
DENSE, RICCATI = 0, 1
#: tasks with more free attention weights than this use the :data:`RICCATI` kind: the dense
#: Newton step costs ``O(m^3)``, a Riccati product ``O(N)``; at 60 weights both take about
#: the same time per step
RICCATI_THRESHOLD = 60

# coordination vector: [gamma_left, gamma_right, alpha, beta, margin, estimate]
COORD_SIZE = 6
#: ``estimate`` entry of the coordination vector (the reading of eq. 20 in eq. 24, reading
#: note 3): ``q_hat = max(0, raw)`` (clamped), the raw value (signed, so that ``q_hat^2``
#: also penalises a miss distance below ``ε_c``) or ``q_hat = raw >= 0`` as a constraint of
#: the plan (constrained, eq. 24 literally)
ESTIMATE_CLAMPED, ESTIMATE_SIGNED, ESTIMATE_CONSTRAINED = 0.0, 1.0, 2.0
#: ``estimate`` code of exact coordination: the plan is charged the opposing
#: paddle's optimal tracking attention ``J*_L`` itself, a tabulated curve in ``μ`` of eq. (19)
#: carried by the coordination vector (layout: :data:`EXACT_TABLE`)
ESTIMATE_EXACT = 3.0
#: the readings of the estimate by name (scenario key ``reading.estimate``)
ESTIMATE_CODES = {"clamped": ESTIMATE_CLAMPED, "signed": ESTIMATE_SIGNED,
                  "constrained": ESTIMATE_CONSTRAINED, "exact": ESTIMATE_EXACT}
#: first entry of the exact reading's table in the coordination vector (after the six
#: entries and one spare); the table is ``[K, μ_0..μ_{K-1},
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


# coupling columns (b, 6): the idle paddle of a coupled plan (docs/coupling.md): coupling
# strength κ, its mode (:data:`IDLE_PASSIVE`, :data:`IDLE_ACTIVE`), damping, control
# penalty and its state at t = 1 of the flight
COUPLING_COLUMNS = ("strength", "idle", "damping", "control_penalty", "paddle_velocity",
                    "paddle_position")
#: the idle paddle under coupling (``coupling.idle``): no input, dragged by ``κ u_R``
#: (passive), or acting at its own control penalty to stay at its coasting position at
#: ``t = N`` (active)
IDLE_PASSIVE, IDLE_ACTIVE = 0.0, 1.0
IDLE_CODES = {"passive": IDLE_PASSIVE, "active": IDLE_ACTIVE}
#: most balls of a juggling rally (docs/juggling.md)
MAX_BALLS = 5
#: the layout vector of a plan with several targets (juggling; :func:`bimanual.attention.
#: assembly.assemble_plan`): ``[kind, balls, capacity, m, 0...]`` (``kind`` 1; a one-flight task
#: has ``kind`` 0 and no more), then per ball ``[offset, k_j, velocity weight, error row]``
#: (``-1``: none) from :data:`PLAN_HEAD`, then the plan step of every weight from
#: :data:`PLAN_STEPS` (the capacity's groups)
PLAN_HEAD, PLAN_BLOCK = 8, 4
PLAN_STEPS = PLAN_HEAD + PLAN_BLOCK * MAX_BALLS
