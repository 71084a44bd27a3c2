"""Is the paper's code path bit for bit the same as in another checkout of the source?

    git archive <commit> src | tar -x -C /tmp/base
    python benchmarks/paper_path_bitwise.py /tmp/base/src

Runs the seven shipped rallies (40 collisions) with the method as plain Python (the Python
twin of the compiled modules: the same source and the same order of operations in both
processes, no compiler in between) once with this checkout and once with the given ``src``
folder on ``PYTHONPATH``, and compares every record's attention, ``q_v[N]``, control cost,
``E`` and every trajectory array byte for byte (the trajectory keys both runs have).
Coupled actuators (docs/coupling.md) must leave this path untouched at ``κ = 0``.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

_RUN = """
import pickle, sys
from bimanual.config import SolverOptions
from bimanual.rally.scenarios import shipped_scenarios
from bimanual.rally.simulator import simulate_rallies
res = simulate_rallies(shipped_scenarios(), options=SolverOptions(backend="python"))
pickle.dump([(r.ended, [(c.attention.tobytes(), c.velocity_attention, c.control_cost, c.error)
                        for c in r.collisions],
              {k: v.tobytes() for k, v in r.trajectory.items()}) for r in res],
            open(sys.argv[1], "wb"))
"""


def _run(src: str | None, out: Path) -> list:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = src
    subprocess.run([sys.executable, "-c", _RUN, str(out)], check=True, env=env,
                   cwd=tempfile.gettempdir())
    return pickle.loads(out.read_bytes())


def main() -> None:
    base_src = sys.argv[1]
    with tempfile.TemporaryDirectory() as tmp:
        base = _run(base_src, Path(tmp) / "base.pkl")
        mine = _run(None, Path(tmp) / "mine.pkl")
    same = True
    for (ea, ra, ta), (eb, rb, tb) in zip(base, mine, strict=True):
        keys = ta.keys() & tb.keys()
        same &= ea == eb and ra == rb and all(ta[k] == tb[k] for k in keys)
    print("bitwise identical" if same else "DIFFERENT")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
