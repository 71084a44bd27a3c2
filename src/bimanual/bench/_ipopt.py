"""CasADi + IPOPT as every reference of :mod:`bimanual.bench` runs it: tolerance 1e-12
(1e-11 on the constraints), the exact Hessian, no relaxation of the bounds, quiet. CasADi is
an optional dependency (``pip install bimanual[reference]``), imported on first use."""

from __future__ import annotations

from typing import Any

__all__ = ["FEAS_TOL", "casadi", "nlp_solver"]

FEAS_TOL = 1e-7  # relative slack on |E| <= margin for a reference verdict "feasible"


def casadi() -> Any:
    """The ``casadi`` module, or an :class:`ImportError` naming the extra that installs it."""
    try:
        import casadi as ca
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the IPOPT references of bimanual.bench need CasADi: pip install "
                          "bimanual[reference]") from exc
    return ca


def nlp_solver(name: str, nlp: dict, max_iter: int) -> Any:
    """``casadi.nlpsol(name, "ipopt", nlp, ...)`` with the options of the module and at most
    ``max_iter`` iterations."""
    opts = {"print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "constr_viol_tol": 1e-11,
                      "acceptable_tol": 1e-10, "max_iter": max_iter, "bound_relax_factor": 0.0,
                      "hessian_approximation": "exact", "mu_strategy": "adaptive"}}
    return casadi().nlpsol(name, "ipopt", nlp, opts)
