"""The stability analysis of a scenario (:func:`analyze`), its basin, the reproduce
report's section and the rate of a simulated series (:mod:`bimanual.studies.stability`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..._tables import short_repr, summary_html
from ...attention import SolverOptions
from ...rally.simulator import RallyConfig
from .jacobian import return_jacobian
from .maps import (
    MAX_IMPLICIT_DIMS,
    RADIUS_TOL,
    RATE_AGREEMENT,
    STATE_LABELS,
    VY,
    Y,
    initial_state,
    jacobian_fd,
    orbit,
)
from .spectrum import (
    _directions,
    _perp,
    _tangent,
    classify,
    settled_set,
    spectrum_along,
    transverse_eigenvalues,
)

__all__ = ["StabilityResult", "analyze", "basin", "implicit_dims", "report_section", "series_rate"]


@dataclass(frozen=True)
class StabilityResult:
    """The stability analysis of one scenario (:func:`analyze`). Units: m, m/step; rates
    per return map (two collisions) unless ``_per_collision``."""

    scenario: str
    collisions: int  # collisions simulated from the start
    survived: int
    ended: str  # "completed" or the failure
    linearised_at: int  # collision index of the linearisation point (even)
    state: tuple[float, ...]  # map state there (STATE_LABELS)
    regime: str
    eigenvalues: tuple[complex, ...]  # of the return-map Jacobian (implicit)
    transverse: tuple[complex, ...]
    spectral_radius: float  # transverse
    spectral_radius_full: float
    jacobian_error: float  # max |implicit - finite differences| / max |J|
    drift: float  # ball displacement per collision at the linearisation point (m)
    verdict: str
    simulated_rate: float  # perturbation growth per return map in the simulator
    simulated_verdict: str
    directions: tuple[dict, ...]
    settled: dict
    in_dead_band: bool
    plans: tuple[dict, ...]
    residual_velocity: float
    approach: tuple[dict, ...] = field(default=())
    notes: tuple[str, ...] = field(default=())
    #: the drift's rate per return map (about 1: a relative equilibrium; below 1: the drift
    #: of an approach, which ends); NaN when the ball does not move
    drift_rate: float = math.nan

    def _items(self) -> list[tuple[str, object]]:
        return [("verdict", self.verdict), ("simulated_verdict", self.simulated_verdict),
                ("spectral_radius", self.spectral_radius),
                ("simulated_rate", self.simulated_rate), ("survived", self.survived),
                ("ended", self.ended), ("regime", self.regime)]

    def __repr__(self) -> str:
        return short_repr("StabilityResult", self.scenario, self._items())

    def _repr_html_(self) -> str:
        return summary_html("StabilityResult", self._items(),
                            title=f"{self.scenario}: the collision map's stability")

    @property
    def predicted_rate_per_collision(self) -> float:
        return math.sqrt(self.spectral_radius)

    @property
    def simulated_rate_per_collision(self) -> float:
        return math.sqrt(max(self.simulated_rate, 0.0))

    def to_dict(self) -> dict:
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "scenario": self.scenario, "collisions": self.collisions,
            "survived": self.survived, "ended": self.ended,
            "linearised_at": self.linearised_at,
            "state": dict(zip(STATE_LABELS, (num(v) for v in self.state), strict=True)),
            "regime": self.regime,
            "eigenvalues": [[num(v.real), num(v.imag)] for v in self.eigenvalues],
            "transverse_eigenvalues": [[num(v.real), num(v.imag)] for v in self.transverse],
            "spectral_radius": num(self.spectral_radius),
            "spectral_radius_full": num(self.spectral_radius_full),
            "predicted_rate_per_collision": num(self.predicted_rate_per_collision),
            "simulated_rate": num(self.simulated_rate),
            "simulated_rate_per_collision": num(self.simulated_rate_per_collision),
            "jacobian_error": num(self.jacobian_error),
            "drift_per_collision": num(self.drift),
            "drift_rate": num(self.drift_rate),
            "verdict": self.verdict, "simulated_verdict": self.simulated_verdict,
            "in_dead_band": self.in_dead_band,
            "residual_ball_velocity": num(self.residual_velocity),
            "directions": list(self.directions), "settled_set": self.settled,
            "plans": list(self.plans), "approach": list(self.approach),
            "notes": list(self.notes),
        }


def _perturbation_rate(config, s, side, jac, tangent, returns, options
                       ) -> tuple[float, float, float]:
    """Grow a small perturbation along the dominant transverse eigen-direction in the
    simulator for ``returns`` return maps; its growth per return map (least-squares slope of
    ``log ‖P⊥ δ‖``), the drift of the unperturbed ball (m per collision) and the drift's
    own rate per return map (least-squares slope of ``log |Δy|``: about 1 when the motion is
    a relative equilibrium that drifts for ever, below 1 when the drift is the transient of
    an approach that still moves the ball)."""
    perp = _perp(tangent)
    vals, vecs = np.linalg.eig(perp.T @ jac @ perp)
    i = int(np.argmax(np.abs(vals)))
    dirs = [perp @ vecs[:, i].real]
    if abs(vals[i].imag) > 1e-12:
        dirs.append(perp @ vecs[:, i].imag)
    scale = max(1e-3, float(np.abs(s).max()))
    eta = 1e-6 * scale
    pts = [s] + [s + eta * v / np.linalg.norm(v) for v in dirs]
    full_path, _, att = orbit(config, np.array(pts), side, 2 * returns, options)
    path = full_path[:, ::2]
    base = path[0]
    # the linearisation holds while the base stays on its branch (attention on or off)
    pattern = np.nan_to_num(att[0], nan=-1.0) > 0
    change = np.flatnonzero(pattern != pattern[0])
    keep = max(2, int(change[0]) // 2 + 1) if change.size else path.shape[1]
    path = path[:, :keep]
    base = path[0]
    drift = float((base[1, Y] - base[0, Y]) / 2) if np.isfinite(base[1, Y]) else math.nan
    moves = np.abs(np.diff(base[:, Y]))
    ks = np.flatnonzero(np.isfinite(moves) & (moves > 0))
    # per return map: 1 for a relative equilibrium, < 1 on an approach
    drift_rate = series_rate(moves) if ks.size == moves.size else math.nan
    norms = np.zeros(path.shape[1])
    for k in range(1, path.shape[0]):
        norms += np.linalg.norm((path[k] - base) @ perp, axis=1) ** 2
    norms = np.sqrt(norms)
    ok = np.isfinite(norms) & (norms > 0)
    ks = np.flatnonzero(ok)
    if ks.size < 2:
        return math.nan, drift, drift_rate
    slope = np.polyfit(ks, np.log(norms[ks]), 1)[0]
    return float(math.exp(slope)), drift, drift_rate


def implicit_dims(config: RallyConfig) -> int:
    """Number of attention weights of one plan (``q_p`` entries, plus ``q_v[N]`` with
    coordination): the size of the implicit Jacobian's KKT system."""
    k = config.horizon - 1 if config.attention_dims is None else int(config.attention_dims)
    return k + (1 if config.coordination else 0)


def analyze(config: RallyConfig, collisions: int = 200, window: int = 20,
            approach: int = 30, options: SolverOptions | None = None) -> StabilityResult:
    """Stability of the scenario's rally (see the module docstring).

    Simulates ``collisions`` from the scenario's start, linearises the return map at the
    last state from which two more hits succeed (implicitly, checked by finite differences),
    and checks the prediction with a perturbation grown in the simulator for ``window``
    return maps. A rally that fails early is linearised half-way to its failure.
    """
    if isinstance(collisions, bool) or int(collisions) < 4:
        raise ValueError(f"collisions must be an integer >= 4, got {collisions!r}")
    dims = implicit_dims(config)
    if dims > MAX_IMPLICIT_DIMS:
        raise ValueError(f"attention_dims: the stability analysis differentiates the plan in "
                         f"its {dims} free attention weights; at most {MAX_IMPLICIT_DIMS} "
                         f"(set attention_dims to truncate the horizon {config.horizon})")
    total = int(collisions) + int(collisions) % 2
    side = config.toward
    s0 = initial_state(config)
    path, surv, _ = orbit(config, s0, side, total, options)
    survived = int(surv[0])
    ended = "completed" if survived >= total else "failed"
    notes: list[str] = []
    if survived >= total:
        k_lin = total
        s = path[0, total]  # an even count: the starting hand receives again
        returns = window
    elif survived < 2:
        # no return map to linearise: the rally fails within its first two hits
        return StabilityResult(
            scenario=config.name, collisions=total, survived=survived, ended=ended,
            linearised_at=0, state=tuple(float(v) for v in s0),
            regime="fails within two hits", eigenvalues=(), transverse=(),
            spectral_radius=math.inf, spectral_radius_full=math.inf, jacobian_error=math.nan,
            drift=math.nan, verdict="diverges", simulated_rate=math.inf,
            simulated_verdict="diverges", directions=(), settled=settled_set(config),
            in_dead_band=False, plans=(), residual_velocity=float(s0[VY]),
            notes=(f"the rally failed after {survived} hit(s): no return map to linearise",))
    else:
        k_lin = 2 * max(0, (survived - 2) // 4)
        s = path[0, k_lin]
        returns = max(1, (survived - k_lin) // 2)
        notes.append(f"the rally failed after {survived} hits; linearised at collision "
                     f"{k_lin}, half-way")
    jac, plans = return_jacobian(config, s, side, options)
    jac_fd = jacobian_fd(config, s, side, 2, options=options)
    jerr = float(np.abs(jac - jac_fd).max() / max(1e-12, np.abs(jac).max()))
    if any("method" in p for p in plans):  # the Jacobian is the finite differences: no check
        jerr = math.nan
        notes.append(f"the Jacobian is by finite differences only (the implicit form does not "
                     f"model the estimate reading '{config.estimate}')")
    bad = sum(int(p.get("fd_unresolved", 0)) for p in plans)
    if bad:
        notes.append(f"{bad} partial derivative(s) of the implicit Jacobian did not settle "
                     "as the difference step shrank (a kink within ~1e-12 of the state)")
    dead = all(p["free"] == 0 for p in plans)
    tangent = _tangent(config, jac, dead)
    trans, inv = transverse_eigenvalues(jac, tangent)
    if inv > 1e-6 * max(1.0, np.abs(jac).max()):
        notes.append(f"the tangent directions are invariant only to {inv:.2g}")
    rho = float(np.abs(trans).max()) if trans.size else 0.0
    rho_full = float(np.abs(np.linalg.eigvals(jac)).max())
    sim_rate, drift, drift_rate = _perturbation_rate(config, s, side, jac, tangent, returns,
                                                     options)
    drift_tol = 1e-3 * float(config.margin)
    verdict = classify(rho, drift, drift_tol, drift_rate=drift_rate)
    if (math.isfinite(sim_rate) and sim_rate > 0 and rho > 0
            and abs(math.log(sim_rate / rho)) > math.log(RATE_AGREEMENT)):
        notes.append(f"the simulated rate {sim_rate:.4g} differs from the predicted "
                     f"{rho:.4g} by more than {RATE_AGREEMENT - 1:.0%}: the linearisation "
                     "point is not a settled state, and the spectrum at one point of a "
                     "moving orbit is not the growth rate along it")
    if ended == "failed":
        sim_verdict = "diverges"
    else:
        sim_verdict = classify(sim_rate, drift, drift_tol, tol=max(RADIUS_TOL, 5e-3),
                               drift_rate=drift_rate)
    if dead:
        regime = "dead band (no attention in either hand)"
    elif rho > 1 + RADIUS_TOL:
        regime = "growing"
    elif rho < 1 - RADIUS_TOL and abs(drift) > drift_tol and verdict == "neutral":
        regime = f"relative equilibrium drifting {drift:.3g} m per collision"
    elif rho < 1 - RADIUS_TOL and abs(drift) > drift_tol:
        regime = (f"approach to the settled set (the ball still moves {drift:.3g} m per "
                  f"collision, a drift falling {drift_rate:.3g} per return map)")
    elif rho < 1 - RADIUS_TOL:
        regime = "approach to the settled set"
    else:
        regime = "neutral: a transverse eigenvalue on the unit circle"
    return StabilityResult(
        scenario=config.name, collisions=total, survived=survived, ended=ended,
        linearised_at=k_lin, state=tuple(float(v) for v in s), regime=regime,
        eigenvalues=tuple(complex(v) for v in np.linalg.eigvals(jac)),
        transverse=tuple(complex(v) for v in trans), spectral_radius=rho,
        spectral_radius_full=rho_full, jacobian_error=jerr, drift=drift, verdict=verdict,
        drift_rate=drift_rate,
        simulated_rate=sim_rate, simulated_verdict=sim_verdict,
        directions=tuple(_directions(jac, tangent)), settled=settled_set(config),
        in_dead_band=dead, plans=tuple(plans), residual_velocity=float(s[VY]),
        approach=tuple(spectrum_along(config, path[0], min(int(approach), survived),
                                      options=options)),
        notes=tuple(notes))


#: mean attention per hit (``q_p^T q_p + q_v[N]^2``) over the last :data:`SETTLE_WINDOW`
#: hits below which :func:`basin` calls a rally settled (the shipped starts pay ~45 at the
#: first hit, weak coordination ~1.9 per hit for ever)
SETTLE_ATTENTION = 1e-2


SETTLE_WINDOW = 10


#: a surviving rally that has not settled is still approaching when the mean attention of
#: its last :data:`SETTLE_WINDOW` hits is below this fraction of the window before (strong
#: coordination converges at ρ ≈ 0.98 per return map: over 60 collisions it falls by about
#: 0.75 per window without reaching :data:`SETTLE_ATTENTION`; weak coordination's relative
#: equilibrium keeps a ratio of 1)
FALLING_RATIO = 0.9


def basin(config: RallyConfig, velocities, positions, collisions: int = 60,
          options: SolverOptions | None = None) -> dict:
    """Outcome of the rally over a grid of initial ball velocity × ball position
    (``toward`` and the paddles as in ``config``), with the batched rally engine.

    Returns arrays ``(len(velocities), len(positions))``: ``outcome`` (0 = the rally fails,
    1 = it settles: mean attention per hit (``q_p^T q_p + q_v[N]^2``, dimensionless) over the
    last :data:`SETTLE_WINDOW` hits below :data:`SETTLE_ATTENTION`, 2 = it survives but keeps
    attending, 3 = not settled but still approaching: that mean below
    :data:`FALLING_RATIO` times the mean of the window before), ``survived`` and
    ``final_attention`` (that mean; NaN for a failed rally).
    """
    from ...rally.simulator import simulate_rallies

    vs = np.asarray(velocities, dtype=float)
    ps = np.asarray(positions, dtype=float)
    cfgs = [replace(config, ball_velocity=float(v), ball_position=float(p))
            for v in vs for p in ps]
    res = simulate_rallies(cfgs, collisions=int(collisions), options=options)
    outcome = np.zeros(len(cfgs), dtype=int)
    surv = np.zeros(len(cfgs), dtype=int)
    final = np.full(len(cfgs), math.nan)
    for i, r in enumerate(res):
        surv[i] = r.survived
        if r.ended != "completed":
            continue
        att = [c.attention_cost + c.velocity_attention ** 2 for c in r.collisions]
        last, before = att[-SETTLE_WINDOW:], att[-2 * SETTLE_WINDOW:-SETTLE_WINDOW]
        a = sum(last) / len(last)
        final[i] = a
        if a < SETTLE_ATTENTION:
            outcome[i] = 1
        elif before and a < FALLING_RATIO * sum(before) / len(before):
            outcome[i] = 3
        else:
            outcome[i] = 2
    shape = (vs.size, ps.size)
    return {"velocities": vs, "positions": ps, "outcome": outcome.reshape(shape),
            "survived": surv.reshape(shape), "final_attention": final.reshape(shape),
            "collisions": int(collisions), "start_velocity": float(config.ball_velocity),
            "start_position": float(config.ball_position)}


#: the scenario whose eigenvalues and basin the report draws
REPORT_SCENARIO = "low-centering"


def report_section(configs, figure_path=None, title: str = "", collisions: int = 120,
                   grid: int = 13, options: SolverOptions | None = None
                   ) -> tuple[list[str], list[dict]]:
    """The stability section of ``bimanual reproduce``: one analysis per scenario (the
    claims it bears on: ``no-coordination-diverges``, ``coordination-converges``,
    ``weak-drifts``, ``centering-removes-drift``, ``centering-oscillates``) and, if
    ``figure_path`` is given, the figure of :data:`REPORT_SCENARIO` with its basin.

    Returns the Markdown lines and the analyses as dicts.
    """
    rows, lines = [], []
    byname = {c.name: c for c in configs}
    for cfg in configs:
        rows.append(analyze(cfg, collisions=collisions, approach=24, options=options))
    lines += ["## Stability of the collision map", "",
              f"`bimanual stability SCENARIO` (here {collisions} collisions per scenario; "
              "the method is in the documentation's `docs/stability.md`): the "
              "return map (two hits) linearised by implicit differentiation of the optimal "
              "plans, checked by finite differences through the simulator, and its verdict "
              "checked by a perturbation grown in the simulator. It bears on the claims "
              "`no-coordination-diverges`, `coordination-converges`, `weak-drifts`, "
              "`centering-removes-drift` and `centering-oscillates`.", "",
              "| scenario | verdict (simulated) | transverse ρ per return (simulated) | "
              "drift per collision (m) | drift's rate per return | complex pair on the "
              "approach | reached |",
              "|---|---|---:|---:|---:|---|---|"]
    for r in rows:
        osc = [a for a in r.approach if a["oscillation"] and not a["in_dead_band"]
               and math.hypot(*a["oscillation"]) > 0.05]
        if osc:
            top = max(osc, key=lambda a: math.hypot(*a["oscillation"]))
            pair = (f"{top['oscillation'][0]:.2f} ± {top['oscillation'][1]:.2f}i "
                    f"(collision {top['collision']})")
        else:
            pair = "none"
        def f(x: float, spec: str) -> str:  # a rally that fails at once has no rates
            return format(x, spec) if math.isfinite(x) else "–"

        lines.append(f"| {r.scenario} | {r.verdict} ({r.simulated_verdict}) | "
                     f"{f(r.spectral_radius, '.4g')} ({f(r.simulated_rate, '.4g')}) | "
                     f"{f(r.drift, '.3g')} | {f(r.drift_rate, '.4g')} | {pair} | "
                     f"{r.regime} |")
    lines += ["", "The settled states form the 3-dimensional set `v_y = x_vL = x_vR = 0`, "
              "both paddles within `min(ε, ε_c)` of the ball; it is neutrally stable "
              "(eigenvalue 1, a Jordan block from the ball's velocity to its position), so "
              "a rally that settles keeps a residual ball velocity (`neutral`). Weak "
              "coordination converges transversally but drifts along the exact symmetry "
              "direction (ball and both paddles shifted together); a complex pair on the "
              "approach is a decaying oscillation. A drift whose rate per return map is "
              "below 0.99 and matches the transverse ρ is the transient of an approach (it "
              "ends); a rate of 1 is a relative equilibrium (it drifts for ever).", ""]
    if figure_path is not None and REPORT_SCENARIO in byname:
        from ...figures.stability_plots import basin_grid, plot_stability

        cfg = byname[REPORT_SCENARIO]
        res = next(r for r in rows if r.scenario == REPORT_SCENARIO)
        v, y = basin_grid(cfg, grid)
        fig = plot_stability(res, basin(cfg, v, y, collisions=40, options=options))
        if title:
            fig.suptitle(title, fontsize=10)
            fig.tight_layout()
        figure_path(fig)
        lines += [f"The figure shows {REPORT_SCENARIO}: eigenvalues at the linearisation "
                  f"point, the transverse spectrum along the approach, and the basin over "
                  f"{grid} × {grid} initial ball velocities × positions (40 collisions).", ""]
    return lines, [r.to_dict() for r in rows]


def series_rate(values, per_return: int = 1) -> float:
    r"""Geometric rate of a per-collision series' magnitude per return map.

    The least-squares slope ``s`` of ``log |x_k|`` against ``k`` over the finite, nonzero
    entries, as ``e^{s · per_return}``: ``per_return = 1`` for a series of one hand's hits
    (consecutive entries are one return map apart), 2 for a series over both hands' hits.
    Below 1 the magnitude decays (the drift of an approach, which ends), about 1 it is
    steady (a relative equilibrium), above 1 it grows: the same quantity as the analysis's
    ``drift_rate`` and simulated growth per return map, for a whole rally's series.

    Returns NaN with fewer than three usable entries.
    """
    x = np.abs(np.asarray(values, dtype=float))
    k = np.flatnonzero(np.isfinite(x) & (x > 0))
    if k.size < 3:
        return math.nan
    slope = np.polyfit(k.astype(float), np.log(x[k]), 1)[0]
    return float(math.exp(slope * per_return))
