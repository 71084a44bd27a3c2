"""Write the batch example files of ``bimanual track`` from the shipped example tasks.

    python examples/make_task_files.py [--out src/bimanual/examples]

writes ``tasks.jsonl`` (one task object per line, the format of docs/batch-io.md) and, when
pyarrow is installed, ``tasks.parquet`` (the same tasks, one row each, dotted columns). The
tasks are built from the three shipped example tasks, nothing typed in by hand:

* ``task.json`` (the 10-step example flight) started 0.45 m lower, then 0.1 m higher each
  time: the ball reaches the collision at 0, 0.1, ..., 0.8 m. The first is already in the
  coasting paddle's way, so zero attention is optimal; the others need more and more;
* ``easy.json`` and ``hard.json`` (the Easy and Hard tasks of §V-A, calibrated);
* ``task.json`` attending to its last 4 steps only (``attention_dims = 4``);
* ``hard.json`` with ``max_attention = 1`` (its optimum has weights above 10): out of
  reach, which is a result (``status: infeasible``), not an error.

``tests/test_readme.py`` checks that the shipped files are what this script writes.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "src" / "bimanual" / "examples"
COLUMNS = ("horizon", "damping", "control_penalty", "margin", "paddle.position",
           "paddle.velocity", "ball.position", "ball.velocity", "attention_dims",
           "max_attention")


def tasks(examples: Path = EXAMPLES) -> list[dict]:
    """The example tasks of the module docstring, as task objects."""
    base, easy, hard = (json.loads((examples / f"{n}.json").read_text())
                        for n in ("task", "easy", "hard"))
    out = []
    for k in range(9):
        t = copy.deepcopy(base)
        t["ball"]["position"] = round(base["ball"]["position"] - 0.75 + 0.1 * k, 2)
        out.append(t)
    out += [easy, hard]
    last4 = copy.deepcopy(base)
    last4["attention_dims"] = 4
    out.append(last4)
    bounded = copy.deepcopy(hard)
    bounded["max_attention"] = 1.0
    out.append(bounded)
    return out


def jsonl_text(records: list[dict]) -> str:
    return "".join(json.dumps(r, separators=(", ", ": ")) + "\n" for r in records)


def table(records: list[dict]):
    """The tasks as a pyarrow table with the dotted columns of docs/batch-io.md."""
    import pyarrow as pa

    def get(r: dict, column: str):
        head, _, tail = column.partition(".")
        return r.get(head) if not tail else r[head][tail]

    types = {"horizon": pa.int64(), "attention_dims": pa.int64()}
    return pa.table({c: pa.array([get(r, c) for r in records], types.get(c, pa.float64()))
                     for c in COLUMNS})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=EXAMPLES, help="directory to write into")
    args = ap.parse_args(argv)
    records = tasks()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tasks.jsonl").write_text(jsonl_text(records))
    print(f"wrote {len(records)} tasks to {args.out / 'tasks.jsonl'}")
    try:
        import pyarrow.parquet as pq
    except ImportError:
        print("pyarrow is not installed: tasks.parquet not written (pip install 'bimanual[io]')")
        return 0
    pq.write_table(table(records), args.out / "tasks.parquet")
    print(f"wrote {len(records)} tasks to {args.out / 'tasks.parquet'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
