"""The ``bimanual`` logger (bimanual._log): silent by default, enabled with logging as usual.

Not-converged solves are Python warnings (tests/test_results.py), not log records."""

from __future__ import annotations

import logging
import subprocess
import sys

import bimanual
from bimanual._log import get_logger, logger
from bimanual.rally.scenarios import load_scenario
from bimanual.rally.simulator import simulate_rally


def test_logger_has_a_null_handler_and_no_output_by_default():
    assert logging.getLogger("bimanual") is logger
    assert get_logger("solver") is logger.getChild("solver")
    assert any(isinstance(h, logging.NullHandler) for h in logger.handlers)
    # in a fresh interpreter (pytest installs its own handlers): without the NullHandler,
    # logging's last-resort handler would print the warning to stderr
    code = ("import logging, bimanual; logging.getLogger('bimanual').warning('library message');"
            "logging.getLogger('elsewhere').warning('app message')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "library message" not in out.stderr
    assert "app message" in out.stderr  # the control: unconfigured loggers do print


def test_converged_solves_log_nothing(caplog):
    with caplog.at_level(logging.DEBUG, logger="bimanual"):
        bimanual.solve_many([bimanual.TrackingTask(ball_position=0.3)])
        simulate_rally(load_scenario("strong-coordination"), collisions=2)
    assert not [r for r in caplog.records if r.name.startswith("bimanual")]
