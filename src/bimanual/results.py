"""Result types: one per problem, one vocabulary (``x``-like fields, ``status``, ``message``).

* :class:`AttentionResult` — a solve of the tracking problem (eq. 10) or the full attention
  problem (eq. 24).
* :class:`RallyResult` — a multi-collision rally (§V-C); defined in :mod:`bimanual.rally.simulator`.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ._log import warn_not_converged

__all__ = ["Status", "AttentionResult", "warn_unconverged", "cli_message"]

#: The library's advice for a non-converged solve (part of its default message) ...
_API_ADVICE = "raise SolverOptions.max_iterations."
#: ... and what a command-line user can do instead (the CLI cannot set SolverOptions).
_CLI_ADVICE = ("the command line uses the default iteration limit: check the task's scale "
               "(positions in m, velocities in m/step, margin in m), or solve it from the "
               "Python API with a larger iteration limit (bimanual.SolverOptions).")


def cli_message(message: str) -> str:
    """``message`` with advice a command-line user can follow (see ``bimanual track``)."""
    return message.replace(_API_ADVICE, _CLI_ADVICE) if _API_ADVICE in message else message


class Status(enum.Enum):
    """Outcome of an attention solve. Each member carries a readable default message."""

    OPTIMAL = (0, "optimal",
               "Optimal: |E| <= margin at minimum attention (KKT conditions met).")
    INFEASIBLE = (
        1, "infeasible",
        "Infeasible: no admissible attention brings the paddle within the margin of the ball.",
    )
    NOT_CONVERGED = (
        2, "not_converged",
        "The solver stopped before certifying an optimum (KKT residual above 1e-6); the plan "
        "is feasible but may not be the cheapest; raise SolverOptions.max_iterations.",
    )

    def __init__(self, code: int, label: str, message: str) -> None:
        self.code = code  # the integer status of bimanual.attention.method
        self.label = label
        self.default_message = message

    @classmethod
    def from_code(cls, code: int) -> Status:
        """The member of a status code of :mod:`bimanual.attention.method` (the one map)."""
        return _BY_CODE.get(int(code), cls.NOT_CONVERGED)

    def __str__(self) -> str:
        return self.label


_BY_CODE = {s.code: s for s in Status}


@dataclass(frozen=True)
class AttentionResult:
    r"""Solution of an attention problem for one paddle and one flight.

    Attributes
    ----------
    status : Status
    message : str
    attention : (N-1,) ndarray
        ``q_p[2..N]`` (zeros outside the free entries when truncated).
    velocity_attention : float
        ``q_v[N]`` (0 for the tracking problem, eq. 10).
    cost : float
        Attention cost ``q_p^T q_p`` (``J_pA``).
    objective : float
        The minimised objective: ``J_pA`` for eq. (10), ``J_A = J_pA + J_vA`` for eq. (24).
    error : float
        ``E = e_1^T xi_p[N] - x_p[N]`` (m) at the solution.
    control : (N-1,) ndarray
        ``u[1..N-1]`` from eq. (9).
    control_cost : float
        ``r u^T u``.
    paddle_position, paddle_velocity : (N-1,) ndarray
        ``x_p[2..N]`` and ``x_v[2..N]``.
    estimated_next_attention : float
        ``q_hat_pL`` of eq. (20) (0 without coordination).
    iterations : int
        Newton iterations of the interior-point method (0 when ``q = 0`` is optimal).
    kkt_residual : float
        Relative KKT residual at the returned point (0 when trivially optimal).
    multiplier : float
        Lagrange multiplier of ``|E| <= margin``.
    attention_dims : int
        Number of free entries at the end of ``q_p`` (``N-1`` = full horizon).
    """

    status: Status
    message: str
    attention: np.ndarray
    velocity_attention: float
    cost: float
    objective: float
    error: float
    control: np.ndarray
    control_cost: float
    paddle_position: np.ndarray
    paddle_velocity: np.ndarray
    estimated_next_attention: float
    iterations: int
    kkt_residual: float
    multiplier: float
    attention_dims: int
    extra: dict = field(default_factory=dict, compare=False)

    @classmethod
    def _unchecked(cls, **fields) -> AttentionResult:
        """Build from every field but ``extra`` without the dataclass ``__init__`` (the
        batch paths make tens of thousands of results; a frozen ``__init__`` sets each
        field through ``object.__setattr__``)."""
        res = object.__new__(cls)
        d = res.__dict__
        d.update(fields)
        d["extra"] = {}
        return res

    @property
    def success(self) -> bool:
        return self.status is Status.OPTIMAL

    @property
    def fun(self) -> float:
        """Alias of :attr:`objective` (scipy vocabulary)."""
        return self.objective

    @property
    def nit(self) -> int:
        """Alias of :attr:`iterations` (scipy vocabulary)."""
        return self.iterations

    def to_dict(self) -> dict:
        """The public JSON contract of ``bimanual track --json`` (plus extra keys)."""
        return {
            "status": self.status.label,
            "attention": [float(v) for v in self.attention],
            "cost": float(self.cost),
            "error": float(self.error),
            "control": [float(v) for v in self.control],
            "paddle_position": [float(v) for v in self.paddle_position],
            "iterations": int(self.iterations),
            "message": self.message,
            "velocity_attention": float(self.velocity_attention),
            "objective": float(self.objective),
            "control_cost": float(self.control_cost),
            "estimated_next_attention": float(self.estimated_next_attention),
            "kkt_residual": float(self.kkt_residual),
            "attention_dims": int(self.attention_dims),
        }

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: status, message, costs and ``q_p[t]`` per step."""
        from ._tables import attention_html

        return attention_html(self)

    def __repr__(self) -> str:  # compact: arrays are long
        q = np.array2string(np.asarray(self.attention), precision=4, max_line_width=120)
        return (
            f"AttentionResult(status={self.status.label}, cost={self.cost:.6g}, "
            f"error={self.error:.4g}, iterations={self.iterations}, attention={q})"
        )


def warn_unconverged(results: Iterable[AttentionResult], where: str) -> int:
    """Log a warning on the ``bimanual`` logger for every ``not_converged`` result.

    Called by :func:`bimanual.solve_many`, through which :func:`bimanual.solve_tracking` and
    :func:`bimanual.solve_attention` solve (so all three public solves are covered). Silent unless logging is configured
    (:mod:`bimanual._log`).

    Parameters
    ----------
    results : iterable of AttentionResult
    where : str
        The caller's name, e.g. ``"solve_many"``.

    Returns
    -------
    int
        Number of warnings logged.
    """
    results = list(results)
    bad = [i for i, r in enumerate(results) if r.status is Status.NOT_CONVERGED]
    for i in bad:
        r = results[i]
        task = f" (task {i} of {len(results)})" if len(results) > 1 else ""
        warn_not_converged(f"{where}{task}", r.message, r.iterations)
    return len(bad)
