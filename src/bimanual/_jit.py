"""numba's decorators with the package's options, for its compiled modules.

``jit`` is ``numba.njit(cache=True, nogil=True, error_model="numpy")``: compiled once and
cached on disk, releasing the GIL (threads and Ctrl-C, :mod:`bimanual.attention.solver`), and
with NumPy's floating-point semantics (inf/nan instead of exceptions). ``jit_parallel`` adds
``parallel=True`` for ``prange`` loops. The Python twin of the compiled modules
(:func:`bimanual.attention.solver.python_twin`) runs the same source with these names bound
to plain functions instead, so a compiled module imports them from here and nothing else
about how it runs. It imports its compiled siblings' functions by name, by relative imports
(``from .kernel import factor``: the twin resolves them to its own members; not
``from . import kernel``, which reads the package front, ``tests/test_imports.py``).
"""

from __future__ import annotations

from numba import njit, prange

__all__ = ["jit", "jit_parallel", "prange"]

jit = njit(cache=True, nogil=True, error_model="numpy")
jit_parallel = njit(cache=True, nogil=True, error_model="numpy", parallel=True)
