"""The public API as a type checker sees it: ``mypy --strict`` on the package's public
modules (the configuration in pyproject.toml, a step of .ci/run) and on a user's script,
which gets the library's types (``py.typed``; the names imported on first use included),
not ``Any``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mypy")

ROOT = Path(__file__).resolve().parents[1]

GOOD = """
import warnings
import bimanual as bm

task = bm.TrackingTask(ball_position=0.3)
res: bm.AttentionResult = bm.solve_tracking(task)
ok: bool = res.status == "optimal"
many: list[bm.AttentionResult] = bm.solve_many([task], [bm.Coordination(1.0, 1.0, 0.1)])
rally: bm.RallyResult = bm.simulate_rally(bm.load_scenario("strong-coordination"))
rallies: list[bm.RallyResult] = bm.simulate_rallies([bm.RallyConfig()], collisions=3)
names: list[str] = bm.scenario_names()
total: float = rally.totals(12)["attention"]
first: bm.AttentionResult = rally.collisions[0].solution
warnings.filterwarnings("ignore", category=bm.CompileWarning)
"""

BAD = """
import bimanual as bm

rally = bm.simulate_rally("strong-coordination")
n: str = bm.solve_tracking(bm.TrackingTask()).iterations
bm.simulate_rallies([bm.RallyConfig()]).collisions
bm.load_scenario("strong-coordination").no_such_field
"""


def _mypy(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MYPYPATH": str(ROOT / "src")}
    return subprocess.run([sys.executable, "-m", "mypy", "--no-incremental", *args], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=600)


def test_public_api_is_strict_clean_and_users_get_its_types(tmp_path):
    (tmp_path / "good.py").write_text(GOOD)
    (tmp_path / "bad.py").write_text(BAD)
    (tmp_path / "none.ini").write_text("[mypy]\n")  # --strict alone, not the package's files
    out = _mypy("--strict", "--config-file", str(tmp_path / "none.ini"), "good.py", "bad.py",
                cwd=tmp_path)
    errors = [ln for ln in out.stdout.splitlines() if ": error:" in ln]
    # the good script is clean; each mistake of the bad one is caught by its line
    assert [ln.split(":")[:2] for ln in errors] == [["bad.py", "4"], ["bad.py", "5"],
                                                    ["bad.py", "6"], ["bad.py", "7"]], out.stdout
    assert 'expected "RallyConfig"' in errors[0] and '"int", variable has type "str"' in errors[1]
    # the package's own check, as .ci/run runs it (pyproject.toml's [tool.mypy])
    own = _mypy(cwd=ROOT)
    assert own.returncode == 0 and "Success: no issues found" in own.stdout, own.stdout
