"""Assertion helpers shared by the test modules."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

import bimanual


def cli_runner() -> CliRunner:
    """A CliRunner that keeps stderr apart from stdout (the default from click 8.2 on)."""
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 always keeps stderr apart
        return CliRunner()


def assert_solved(
    res: bimanual.AttentionResult,
    fun: float | None = None,
    x: np.ndarray | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-9,
) -> None:
    """Assert that an attention solve succeeded (and optionally hit a reference).

    On failure the message always carries ``res.status`` and ``res.message`` so that a
    failing solve explains itself.

    Parameters
    ----------
    res : bimanual.AttentionResult
    fun : float, optional
        Reference objective value, compared with ``res.objective``.
    x : array_like, optional
        Reference attention ``q_p``, compared with ``res.attention``.
    rtol, atol : float
        Tolerances of the comparisons.
    """
    info = f"status={res.status!s}, message={res.message!r}"
    assert res.status is bimanual.Status.OPTIMAL, f"solve did not succeed: {info}"
    if fun is not None:
        assert np.isclose(res.objective, fun, rtol=rtol, atol=atol), (
            f"objective {res.objective!r} != reference {fun!r} (rtol={rtol}); {info}"
        )
    if x is not None:
        x = np.asarray(x, dtype=float)
        got = np.asarray(res.attention, dtype=float)
        assert got.shape == x.shape, f"attention shape {got.shape} != {x.shape}; {info}"
        assert np.allclose(got, x, rtol=rtol, atol=atol), (
            f"attention {got!r} != reference {x!r} (rtol={rtol}); {info}"
        )
