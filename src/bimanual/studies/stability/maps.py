"""The collision-to-collision map of the rally and its state, evaluated by the simulator
(:mod:`bimanual.studies.stability`: the state ``s``, ``F_side`` and ``G``)."""

from __future__ import annotations

import math

import numpy as np

from ...attention import SolverOptions
from ...rally.simulator import SIDES, RallyConfig, _Rallies

__all__ = ["STATE_LABELS", "TRANSLATION", "initial_state", "collision_map", "return_map", "orbit",
           "jacobian_fd", "MAX_IMPLICIT_DIMS"]


#: components of the map's state, in order (m, m/step)
STATE_LABELS = ("ball_position", "ball_velocity", "left_velocity", "left_position",
                "right_velocity", "right_position")


Y, VY, VL, PL, VR, PR = range(6)


#: the common shift of ball and paddles (exact symmetry of the map when centering c = 1)
TRANSLATION = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])


#: tolerance on the transverse spectral radius of the return map for the verdict
RADIUS_TOL = 1e-3


#: a drift that falls by more than this fraction per return map is the transient of an
#: approach (the ball's total displacement is then at most ``2 / DRIFT_DECAY`` times the
#: present drift), not the steady drift of a relative equilibrium (whose rate is 1 to about
#: 1e-4: weak coordination)
DRIFT_DECAY = 0.01


#: and it must fall at the rate of the transverse spectral radius to within this (the
#: calibrated approaches: 0.952-0.958 against 0.952); a steady drift behind a decaying
#: transient (1 + 10 · 0.9^k) fits a rate of 0.92 over 20 return maps
DRIFT_MATCH = 0.05


#: most free attention weights the implicit Jacobian handles: its KKT matrix and the closed
#: forms it differentiates are dense in them (``O(k^3)`` per evaluation, hundreds of
#: evaluations); a full horizon of thousands of steps would run for hours
MAX_IMPLICIT_DIMS = 500


#: predicted and simulated rates per return map further apart than this factor get a note
RATE_AGREEMENT = 1.05


_VEL = {"left": VL, "right": VR}


_POS = {"left": PL, "right": PR}


def initial_state(config: RallyConfig) -> np.ndarray:
    """The scenario's start as a map state (``t = 1`` of the first flight)."""
    return np.array([config.ball_position, config.ball_velocity, config.left.velocity,
                     config.left.position, config.right.velocity, config.right.position],
                    dtype=float)


def _other(side: str) -> str:
    return "left" if side == "right" else "right"


def _load(state: _Rallies, states: np.ndarray, side: str) -> None:
    state.ball_y[:] = states[:, Y]
    state.ball_v[:] = states[:, VY]
    state.velocity[:, 0], state.position[:, 0] = states[:, VL], states[:, PL]
    state.velocity[:, 1], state.position[:, 1] = states[:, VR], states[:, PR]
    state.side[:] = SIDES.index(side)


def _read(state: _Rallies) -> np.ndarray:
    return np.stack([state.ball_y, state.ball_v, state.velocity[:, 0], state.position[:, 0],
                     state.velocity[:, 1], state.position[:, 1]], axis=1)


def orbit(config: RallyConfig, states, side: str | None = None, collisions: int = 2,
          options: SolverOptions | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterate the collision map from each row of ``states`` with the simulator.

    Parameters
    ----------
    config : RallyConfig
        The scenario (its paddles, margins, coordination); its initial state is replaced.
    states : (6,) or (b, 6) array_like
        Map states (:data:`STATE_LABELS`) at ``t = 1`` of a flight.
    side : {"left", "right"}, optional
        The receiving paddle of the first flight (default: the scenario's ``toward``).
    collisions : int
        Number of collisions.

    Returns
    -------
    path : (b, collisions + 1, 6) ndarray
        The states after 0, 1, ... collisions (NaN after the rally failed).
    survived : (b,) int ndarray
        Successful collisions of each row.
    attention : (b, collisions) ndarray
        Attention cost ``q_p^T q_p + q_v[N]^2`` of each collision (NaN after a failure).
    """
    s0 = np.atleast_2d(np.asarray(states, dtype=float))
    side = config.toward if side is None else side
    b = s0.shape[0]
    state = _Rallies([config] * b, [int(collisions)] * b)
    _load(state, s0, side)
    path = np.full((b, collisions + 1, 6), math.nan)
    path[:, 0] = s0
    att = np.full((b, collisions), math.nan)
    for k in range(collisions):
        running = state.collide(options)
        if not running.any():
            break
        now = _read(state)
        ok = state.live & running
        path[ok, k + 1] = now[ok]
        for i in np.flatnonzero(ok).tolist():
            rec = state.records[i][-1]
            att[i, k] = rec.attention_cost + rec.velocity_attention ** 2
    state.warn("orbit")
    survived = np.array([sum(1 for r in recs if r.status in ("optimal", "not_converged"))
                         for recs in state.records], dtype=int)
    return path, survived, att


def collision_map(config: RallyConfig, states, side: str,
                  options: SolverOptions | None = None) -> np.ndarray:
    """``F_side``: the state after the next hit (NaN where the hit fails), ``(b, 6)``."""
    return orbit(config, states, side, 1, options)[0][:, 1]


def return_map(config: RallyConfig, states, side: str,
               options: SolverOptions | None = None) -> np.ndarray:
    """``G = F_other ∘ F_side``: two collisions, back to the same receiving paddle."""
    return orbit(config, states, side, 2, options)[0][:, 2]


def jacobian_fd(config: RallyConfig, state, side: str, steps: int = 2,
                rel_step: float = 1e-6, options: SolverOptions | None = None) -> np.ndarray:
    """Central finite differences of ``F`` (``steps = 1``) or ``G`` (``steps = 2``) through
    the simulator (the optimiser re-solved at every perturbed state), ``(6, 6)``."""
    s = np.asarray(state, dtype=float)
    scale = np.maximum(1e-3, np.abs(s)).max()
    h = rel_step * scale
    pts = np.concatenate([s + h * np.eye(6), s - h * np.eye(6)])
    out = orbit(config, pts, side, steps, options)[0][:, steps]
    return ((out[:6] - out[6:]) / (2 * h)).T
