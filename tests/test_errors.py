"""bimanual._errors: silencing the package's own warnings per thread."""

from __future__ import annotations

import threading
import warnings

import pytest

from bimanual import CompileWarning, NotConvergedWarning
from bimanual._errors import silenced, warn


def test_silenced_drops_only_its_categories_and_only_inside_the_block():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        with silenced(NotConvergedWarning):
            warn("a", NotConvergedWarning)
            warn("b", CompileWarning)
            with silenced(CompileWarning):  # nested blocks add up
                warn("c", CompileWarning)
                warn("d", NotConvergedWarning)
            warn("e", CompileWarning)
        warn("f", NotConvergedWarning)
    assert [str(w.message) for w in rec] == ["b", "e", "f"]


def test_a_block_in_another_thread_neither_silences_nor_unsilences_this_one():
    """A Dask worker thread silencing a rally's warnings while the caller records its own:
    the caller's record keeps what the caller warns, whatever the worker does meanwhile
    (``warnings.catch_warnings`` in the worker would have restored, on leaving, the filters
    it saved before the caller's block began, and lost the caller's record)."""
    entered, recording, left = threading.Event(), threading.Event(), threading.Event()

    def worker() -> None:
        with silenced(NotConvergedWarning):
            entered.set()
            recording.wait(5)
            warn("worker", NotConvergedWarning)  # silenced here
        left.set()

    t = threading.Thread(target=worker)
    t.start()
    entered.wait(5)
    with pytest.warns(NotConvergedWarning, match="caller") as rec:
        recording.set()
        left.wait(5)
        warn("caller", NotConvergedWarning)  # not silenced: another thread's block
    t.join(5)
    assert [str(w.message) for w in rec] == ["caller"]


def test_warn_points_at_the_given_frame():
    import inspect

    def library_call():
        warn("here", NotConvergedWarning, stacklevel=2)  # the caller of library_call

    with pytest.warns(NotConvergedWarning) as rec:
        line = inspect.currentframe().f_lineno + 1
        library_call()
    assert (rec[0].filename, rec[0].lineno) == (__file__, line)
