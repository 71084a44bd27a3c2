"""Background imports (bimanual._preload)."""

from __future__ import annotations

import subprocess
import sys


def test_preload_imports_in_the_background_and_wait_joins():
    code = """
import sys, threading
from bimanual._preload import preload
wait = preload("json.tool", "no_such_module_for_bimanual_tests", "colorsys")
wait()
print("json.tool" in sys.modules, "colorsys" in sys.modules,
      "no_such_module_for_bimanual_tests" in sys.modules,
      [t.name for t in threading.enumerate() if t.name == "bimanual-preload"])
try:
    import no_such_module_for_bimanual_tests
except ImportError as exc:
    print("caller sees", type(exc).__name__)
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True)
    # every module that exists is imported, a missing one is left for the caller's import
    assert out.stdout.split("\n")[:2] == ["True True False []", "caller sees ModuleNotFoundError"]
    assert out.stderr == ""
