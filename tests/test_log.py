"""The ``bimanual`` logger (bimanual._log): silent by default, warns on not_converged."""

from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys

import numpy as np

import bimanual
import bimanual.attention.problems as problems
import bimanual.rally.simulator as rally
from bimanual._log import logger
from bimanual.rally.scenarios import load_scenario


def _unconverged(solve):
    """Wrap a batch solve so that its first task reports status 2 (not converged)."""
    def wrapped(*args, **kwargs):
        res = solve(*args, **kwargs)
        status = res.status.copy()
        status[0] = 2
        return dataclasses.replace(res, status=status)
    return wrapped


def test_logger_has_a_null_handler_and_no_output_by_default():
    assert logging.getLogger("bimanual") is logger
    assert any(isinstance(h, logging.NullHandler) for h in logger.handlers)
    # in a fresh interpreter (pytest installs its own handlers): without the NullHandler,
    # logging's last-resort handler would print the warning to stderr
    code = ("import logging, bimanual; logging.getLogger('bimanual').warning('library message');"
            "logging.getLogger('elsewhere').warning('app message')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "library message" not in out.stderr
    assert "app message" in out.stderr  # the control: unconfigured loggers do print


def test_solve_many_warns_on_not_converged(monkeypatch, caplog):
    monkeypatch.setattr(problems, "solve_arrays", _unconverged(problems.solve_arrays))
    tasks = [bimanual.TrackingTask(ball_position=0.3), bimanual.TrackingTask(ball_position=0.4)]
    with caplog.at_level(logging.WARNING, logger="bimanual"):
        res = bimanual.solve_many(tasks)
    assert [r.status.label for r in res] == ["not_converged", "optimal"]
    recs = [r for r in caplog.records if r.name == "bimanual"]
    assert len(recs) == 1 and recs[0].levelno == logging.WARNING
    assert "solve_many (task 0 of 2): not converged" in recs[0].getMessage()
    assert res[0].message in recs[0].getMessage()  # the result's own message


def test_converged_solves_log_nothing(caplog):
    with caplog.at_level(logging.DEBUG, logger="bimanual"):
        bimanual.solve_many([bimanual.TrackingTask(ball_position=0.3)])
        rally.simulate_rally(load_scenario("strong-coordination"), collisions=2)
    assert not [r for r in caplog.records if r.name.startswith("bimanual")]


def test_rally_warns_per_unconverged_collision(monkeypatch, caplog):
    monkeypatch.setattr(rally, "solve_arrays", _unconverged(rally.solve_arrays))
    with caplog.at_level(logging.WARNING, logger="bimanual"):
        res = rally.simulate_rally(load_scenario("strong-coordination"), collisions=3)
    msgs = [r.getMessage() for r in caplog.records if r.name == "bimanual"]
    assert len(msgs) == 3  # one rally, one task per batch: every collision is flagged
    assert msgs[0].startswith("rally 'strong-coordination', collision 1 (right paddle): "
                              "not converged after")
    assert "collision 2 (left paddle)" in msgs[1]
    assert [c.status for c in res.collisions] == ["not_converged"] * 3
    assert np.isfinite(res.totals()["attention"])
