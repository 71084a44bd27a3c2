"""Shared fixtures: a seeded generator, a random tracking-task factory, the compiled solver
loaded."""

from __future__ import annotations

import numpy as np
import pytest

import bimanual


@pytest.fixture(scope="session")
def one_backend() -> None:
    """The compiled solver loaded (or compiled) before a test that compares two runs at
    rounding level: the solver's backend rule runs a process's first small solves as Python
    until the compiled code is loaded, and the two backends agree only to rounding, which a
    local minimum of a rally may amplify."""
    import warnings

    from bimanual.attention.solver import compile_now

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bimanual.CompileWarning)
        compile_now()


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (no global random state)."""
    return np.random.default_rng(12345)


def random_task(
    rng: np.random.Generator,
    horizon: int = 10,
    attention_dims: int | None = None,
    **overrides: object,
) -> bimanual.TrackingTask:
    """A random :class:`bimanual.TrackingTask`.

    Damping ``U[0.2, 4]``, paddle position ``N(0, 0.5)`` and velocity ``N(0, 0.2)``, ball
    position ``N(0, 0.5)`` and vertical velocity ``N(0, 0.1)``, margin 0.03,
    ``r ~ U[0.5, 2]``. Keyword overrides replace any field.
    """
    fields: dict[str, object] = {
        "horizon": int(horizon),
        "damping": float(rng.uniform(0.2, 4.0)),
        "control_penalty": float(rng.uniform(0.5, 2.0)),
        "margin": 0.03,
        "paddle_position": float(rng.normal(0.0, 0.5)),
        "paddle_velocity": float(rng.normal(0.0, 0.2)),
        "ball_position": float(rng.normal(0.0, 0.5)),
        "ball_velocity": float(rng.normal(0.0, 0.1)),
        "attention_dims": attention_dims,
    }
    fields.update(overrides)
    return bimanual.TrackingTask(**fields)
