"""Eigen-analysis of the return map's Jacobian (the tangent of the translation, the
transverse spectrum, the verdict) and the settled set ``S`` (:mod:`bimanual.studies.stability`)."""

from __future__ import annotations

import math

import numpy as np

from ...attention import SolverOptions
from ...rally.simulator import RallyConfig
from .jacobian import return_jacobian
from .maps import (
    DRIFT_DECAY,
    DRIFT_MATCH,
    PL,
    PR,
    RADIUS_TOL,
    STATE_LABELS,
    TRANSLATION,
    VL,
    VR,
    VY,
    Y,
    _other,
)

__all__ = ["settled_set", "in_settled_set", "transverse_eigenvalues", "classify"]


def _tangent(config: RallyConfig, jac: np.ndarray, dead_band: bool) -> np.ndarray:
    """Orthonormal basis ``(6, d)`` of the directions along which the settled motions form a
    family (eigenvalue 1 by construction): the common shift when it is an exact symmetry
    (``c = 1`` or no coordination), and the ball and paddle positions inside the dead band."""
    if dead_band:
        basis = np.eye(6)[:, [Y, PL, PR]]
    elif (not config.coordination) or config.centering == 1.0:
        basis = TRANSLATION[:, None]
    else:
        return np.zeros((6, 0))
    q, _ = np.linalg.qr(basis)
    return q


def transverse_eigenvalues(jac: np.ndarray, tangent: np.ndarray) -> tuple[np.ndarray, float]:
    """Eigenvalues of ``jac`` on the quotient by the invariant subspace ``tangent``, and the
    invariance residual ``‖(I - TT^T) J T‖`` (0 when ``J T ⊆ T``)."""
    d = tangent.shape[1]
    perp = _perp(tangent)
    resid = float(np.abs(perp.T @ jac @ tangent).max()) if d else 0.0
    return np.linalg.eigvals(perp.T @ jac @ perp), resid


def classify(radius: float, drift: float, drift_tol: float, tol: float = RADIUS_TOL,
             drift_rate: float = math.nan) -> str:
    """The verdict from the transverse spectral radius of the return map and the drift
    (m per collision): ``diverges`` (``ρ > 1 + tol``), ``converges`` (``ρ < 1 - tol`` and no
    lasting drift: within ``drift_tol``, or decaying with ``drift_rate < 1 -``
    :data:`DRIFT_DECAY` per return map and within :data:`DRIFT_MATCH` of ``radius``, so
    that the ball's total displacement is finite), ``neutral`` otherwise."""
    if radius > 1 + tol:
        return "diverges"
    # the drift of an approach falls at the approach's own rate: a drift that falls at
    # another rate (a steady drift behind a decaying transient) is not taken for one
    decays = (math.isfinite(drift_rate) and drift_rate < 1 - DRIFT_DECAY
              and abs(drift_rate - radius) <= DRIFT_MATCH)
    if radius < 1 - tol and (abs(drift) <= drift_tol or decays):
        return "converges"
    return "neutral"


def _perp(tangent: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the complement of ``tangent`` ``(6, 6 - d)``."""
    d = tangent.shape[1]
    full = np.linalg.qr(np.concatenate([tangent, np.eye(6)], axis=1))[0][:, :6]
    if d:
        full[:, :d] = tangent
    return full[:, d:]


def _kind(lam: complex) -> str:
    if abs(lam.imag) > 1e-9:
        return "oscillation"
    if abs(lam.real - 1) <= RADIUS_TOL:
        return "neutral"
    if lam.real < 0 and abs(lam.real) > 1e-9:
        return "alternation"
    return "monotone" if abs(lam) > 1e-9 else "dead"


def _directions(jac: np.ndarray, tangent: np.ndarray) -> list[dict]:
    """The eigen-directions of the return map: the tangent ones (eigenvalue 1 by
    construction: ``drift`` for the common shift, ``settled-set tangent`` in the dead band)
    and the transverse eigenpairs with what they do (``monotone`` decay or growth,
    ``alternation`` (negative: the state flips every return), ``oscillation`` (complex),
    ``neutral`` (``|λ| = 1``))."""
    out = []
    for j in range(tangent.shape[1]):
        v = tangent[:, j]
        lam = complex(v @ jac @ v)
        top = np.argsort(-np.abs(v))[:3]
        out.append({"eigenvalue": [lam.real, lam.imag], "modulus": abs(lam),
                    "kind": "drift" if tangent.shape[1] == 1 else "settled-set tangent",
                    "period_collisions": None,
                    "dominant": [STATE_LABELS[i] for i in top.tolist() if abs(v[i]) > 1e-9]})
    perp = _perp(tangent)
    vals, vecs = np.linalg.eig(perp.T @ jac @ perp)
    for i in np.argsort(-np.abs(vals)).tolist():
        lam = complex(vals[i])
        v = perp @ vecs[:, i]
        v = np.abs(v) / (np.abs(v).max() or 1.0)
        kind = _kind(lam)
        ang = abs(math.atan2(lam.imag, lam.real))
        top = np.argsort(-v)[:2]
        out.append({"eigenvalue": [lam.real, lam.imag], "modulus": abs(lam), "kind": kind,
                    "period_collisions": (4 * math.pi / ang if kind in
                                          ("oscillation", "alternation") and ang > 0 else None),
                    "dominant": [STATE_LABELS[j] for j in top.tolist()]})
    return out


def spectrum_along(config: RallyConfig, path: np.ndarray, upto: int, step: int = 2,
                   options: SolverOptions | None = None) -> list[dict]:
    """The transverse spectrum of the return map at collisions ``0, step, ... < upto`` of a
    simulated rally ``path`` (``(K+1, 6)``): how the rally approaches its settled state."""
    out = []
    for k in range(0, min(upto, path.shape[0] - 3) + 1, step):
        s = path[k]
        if not np.all(np.isfinite(path[k:k + 3])):
            break
        side = config.toward if k % 2 == 0 else _other(config.toward)
        jac, plans = return_jacobian(config, s, side, options)
        dead = all(p["free"] == 0 for p in plans)
        trans, _ = transverse_eigenvalues(jac, _tangent(config, jac, dead))
        i = int(np.argmax(np.abs(trans)))
        osc = [complex(v) for v in trans if abs(v.imag) > 1e-9]
        top = max(osc, key=abs) if osc else None
        out.append({"collision": k, "in_dead_band": dead,
                    "spectral_radius": float(np.abs(trans[i])),
                    "dominant": [float(trans[i].real), float(trans[i].imag)],
                    "oscillation": None if top is None else [top.real, abs(top.imag)]})
    return out


def settled_set(config: RallyConfig) -> dict:
    """The fixed points of the return map (module docstring): their dimension, bounds, and
    the coasting map's eigenvalues inside (``G`` at a point of the set)."""
    m = float(config.margin)
    if config.coordination:
        m = min(m, float(config.coordination_margin))
    s = np.zeros(6)
    jac, _ = return_jacobian(config, s, config.toward)
    if not np.all(np.isfinite(jac)):
        # the constrained reading of eq. (24) needs q_hat >= 0, i.e. |z_pL| >= ε_c: where
        # the next hit would be free the plan is infeasible and the rally ends
        return {"dimension": 0, "free": [], "zero": [], "bound": m,
                "description": f"none: at the states where neither hand needs attention the "
                               f"rally fails (estimate reading "
                               f"'{config.estimate}': the plan is "
                               f"infeasible when the next hit is within {m:g} m)",
                "eigenvalues": [], "jordan_block": ""}
    return {"dimension": 3, "free": ["ball_position", "left_position", "right_position"],
            "zero": ["ball_velocity", "left_velocity", "right_velocity"],
            "bound": m,
            "description": f"v_y = x_vL = x_vR = 0, |y - x_pL| <= {m:g} m, |y - x_pR| <= "
                           f"{m:g} m (min of the hit margin and the coordination margin)",
            "eigenvalues": [[float(v.real), float(v.imag)] for v in np.linalg.eigvals(jac)],
            "jordan_block": "ball_velocity -> ball_position: a residual ball velocity v "
                            f"moves the ball {2 * config.horizon} v per return (neutral)"}


def in_settled_set(config: RallyConfig, states, velocity_tol: float = 0.0) -> np.ndarray:
    """Whether map states lie in the settled set (velocities within ``velocity_tol``)."""
    s = np.atleast_2d(np.asarray(states, dtype=float))
    m = float(config.margin)
    if config.coordination:
        m = min(m, float(config.coordination_margin))
    vel = np.abs(s[:, [VY, VL, VR]]).max(axis=1) <= velocity_tol
    return vel & (np.abs(s[:, Y] - s[:, PL]) <= m) & (np.abs(s[:, Y] - s[:, PR]) <= m)
