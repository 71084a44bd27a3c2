"""A tiny sweep file and how the sweep tests write one (tests/test_sweeps*.py)."""

from __future__ import annotations

import tomllib
from pathlib import Path

# 6 points (3 x 2 grid), 3 collisions each, 3 chunks of 2.
TINY = """
name = "tiny"
base = "strong-coordination"
collisions = 3
chunk_size = 2

[grid]
asymmetry = [0.0, 1.0, 0.8]  # d0 ± a/2 stays >= 0 with the shipped base damping 0.66
"coordination.centering" = [0.6, 1.0]
"""


def tiny(**changes) -> dict:
    data = tomllib.loads(TINY)
    data.update(changes)
    return data


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path
