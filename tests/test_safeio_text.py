"""Tests of ``bimanual._safeio.text``: echoed text never sends terminal control sequences."""

from __future__ import annotations

from bimanual._safeio import (
    given,
    printable,
    short,
)

# ---------------------------------------------------------------- text


def test_printable_escapes_control_characters_and_lone_surrogates():
    assert printable("plain é 中") == "plain é 中"
    assert printable("a\x1b[31mb\x00c\ud800") == "a\\x1b[31mb\\x00c\\ud800"
    printable("\ud800\x07").encode("utf-8")  # always encodable
    assert short("\x1b" * 100, 10) == "\\x1b..."  # an escape is never cut in half
    assert short("abcdefghijkl", 10) == "abcdefg..."
    assert given("3") == '"3"' and given(3) == "3" and given(True) == "true"
    assert given("x\x1b") == '"x\\u001b"'
