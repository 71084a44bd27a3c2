r"""Stability of the rally: the collision-to-collision map, its settled set and its Jacobian.

The paper's last sentence asks for a way to *guarantee* the stability of the rally (§V-C);
this module answers it for each scenario with a linearisation that is checked against the
simulator.

The state of the map
--------------------
A rally (``bimanual.rally.simulator``) is a sequence of flights. Just after a hit (``t = 1``
of the next flight) everything that decides the future is

.. math:: s = (y,\; v_y,\; x_{vL},\; x_{pL},\; x_{vR},\; x_{pR})

the ball's vertical position (m) and velocity (m/step) and both paddles' velocity (m/step)
and position (m), plus which paddle receives next. This is minimal: the planning problem
(eq. 24) reads ``y, v_y`` (the ball's flight, eq. 5), the receiving paddle's full state
``x_R[1]`` (eqs. 3, 19) and the opposing paddle's position at ``t = N``, which depends on its
velocity as well because the idle paddle coasts (reading note 6, docs/reading-notes.md).
The horizontal motion only sets ``N``.

``F_side(s)`` is one collision with ``side`` receiving (plan with eq. 10 or 24, execute eq. 9,
hit with eqs. 7–8, and coast the idle paddle); :func:`collision_map` evaluates it with the
simulator itself (``bimanual.rally.simulator._Rallies``, one batched solve per collision).
The *return map* ``G = F_other ∘ F_side`` brings the ball back to the same receiving hand;
it is the map whose fixed points are the rally's settled states for asymmetric hands
(handedness: the two hands have different ``F``).

The settled set
---------------
A fixed point of ``G`` at which neither plan attends needs ``v_y = 0`` and both paddles at
rest (a coasting paddle slows down, a moving ball moves). Fixed points *with* attention (an
input that restores a paddle's state every return) are not excluded by this argument (the
relative equilibrium below is not one: it moves). With
the dead band ``|E| ≤ ε`` a ball within ``ε`` of the coasting receiving paddle needs no
attention, and with coordination the estimate (20) vanishes when the opposing paddle's miss
distance is within ``ε_c``. So the settled set is

.. math:: S = \{v_y = x_{vL} = x_{vR} = 0,\ |y - x_{pL}| ≤ m,\ |y - x_{pR}| ≤ m\},
          \qquad m = \min(ε, ε_c)\ (\text{or } ε \text{ without coordination})

a 3-dimensional polytope (``y`` free, each paddle within ``m`` of the ball). Inside it ``G``
is the coasting map (no input): a linear map with eigenvalue 1 along ``y, x_pL, x_pR``
(tangent to ``S``), eigenvalue 1 again for ``v_y`` in a Jordan block with ``y`` (a residual
ball velocity ``v`` makes the ball drift ``N v`` per collision) and ``e^{-2Nδ}`` for each
paddle's velocity (it coasts ``2N`` steps per return). ``S`` is therefore *neutrally* stable, never asymptotically: a ball
settled with residual velocity ``v`` drifts inside the band until it leaves it after about
``(m - |y - x_p|)/(N |v|)`` collisions, and attention starts again.

The Jacobian (implicit differentiation of the optimal plans)
------------------------------------------------------------
Outside ``S`` each collision solves eq. (24): minimise ``f(w) = Σ q_p² + q_v² + \hat q²``
(eq. 20) over the free weights ``w`` subject to ``|E(w)| ≤ ε`` and ``0 ≤ w ≤ q_max``. At the
solver's optimum we read the active set (the weights at a bound, and whether ``|E| = ε``) and
the multiplier ``λ``; on the free weights ``I`` the KKT conditions

.. math:: R(w_I, λ; s) = \begin{bmatrix} ∇_I f + λ σ ∇_I E \\ σ E - ε \end{bmatrix} = 0,
          \qquad σ = \operatorname{sign} E

hold, so ``d(w_I, λ)/ds = -(∂R/∂(w_I, λ))^{-1} ∂R/∂s`` (implicit function theorem; without an
active margin only the first block with ``λ = 0``). ``∇E`` is the closed form of reading
note 8 (:func:`bimanual.attention.kernel.error_terms`), ``∇f`` the estimate (20) and its
derivative (:func:`bimanual.attention.objective.estimate`); the partial derivatives of ``R`` are
taken by central differences of these closed forms (the solver itself is not differentiated).
For fixed ``w`` the lower layer (eq. 9), the hit and the coasting are linear in ``s``, so
``dF/ds = Φ_s + Φ_w dw/ds``. The chain rule over two collisions gives ``dG/ds``.
:func:`jacobian_fd` differentiates ``G`` by central differences of the simulator instead;
the two agree to solver precision (tests/test_stability.py).

Eigen-directions, drift and the verdict
---------------------------------------
With ``c = 1`` (no centering) the whole rally is invariant under a common shift of the
ball and both paddles, so ``t = (1, 0, 0, 1, 0, 1)`` is an exact eigenvector with eigenvalue
1 (the *drift* direction). A *relative equilibrium* ``G(s*) = s* + d t`` moves along it:
the steady drift of weak coordination (Fig. 6b). In ``S`` the tangent directions of ``S``
join it. The *transverse* eigenvalues (of ``G`` on the quotient by these tangent directions)
decide the fate of perturbations: the verdict is ``converges`` when their spectral radius
``ρ`` is below ``1 - tol`` and the settled motion does not drift, ``diverges`` when
``ρ > 1 + tol``, and ``neutral`` otherwise (``ρ ≈ 1``: the dead band, or a transversally
attracting motion that drifts along ``t`` without bound). Negative or complex transverse
eigenvalues are oscillations (period ``2π/|arg λ|`` return maps, i.e. twice that in
collisions); the predicted convergence rate per collision is ``ρ^{1/2}``.
"""

from __future__ import annotations

from .analysis import (
    FALLING_RATIO,
    SETTLE_ATTENTION,
    StabilityResult,
    analyze,
    basin,
    implicit_dims,
    report_section,
    series_rate,
)
from .jacobian import collision_jacobian, return_jacobian
from .maps import (
    DRIFT_DECAY,
    MAX_IMPLICIT_DIMS,
    PL,
    PR,
    RADIUS_TOL,
    RATE_AGREEMENT,
    STATE_LABELS,
    TRANSLATION,
    VL,
    VR,
    VY,
    Y,
    collision_map,
    initial_state,
    jacobian_fd,
    orbit,
    return_map,
)
from .spectrum import classify, in_settled_set, settled_set, transverse_eigenvalues

__all__ = [
    "STATE_LABELS", "TRANSLATION", "StabilityResult", "initial_state", "collision_map",
    "return_map", "orbit", "collision_jacobian", "return_jacobian", "jacobian_fd",
    "settled_set", "in_settled_set", "transverse_eigenvalues", "classify", "analyze", "basin",
    "implicit_dims", "report_section", "series_rate", "MAX_IMPLICIT_DIMS", "DRIFT_DECAY",
    "RADIUS_TOL", "RATE_AGREEMENT", "SETTLE_ATTENTION", "FALLING_RATIO", "Y", "VY", "VL",
    "PL", "VR", "PR",
]
