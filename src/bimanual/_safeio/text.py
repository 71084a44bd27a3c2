"""Text for messages: control characters escaped (:func:`printable`), long text cut
(:func:`short`), a value shown as the user wrote it in a file (:func:`given`)."""

from __future__ import annotations

import json

__all__ = ["printable", "short", "given"]


def printable(text: str) -> str:
    """``text`` with control characters, lone surrogates and other unprintable characters
    escaped as Python writes them (``\\x1b``, ``\\x00``, ``\\ud800``): a name from a user's file
    never sends terminal control sequences, and the text always encodes as UTF-8."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def short(text: object, limit: int = 60) -> str:
    """``repr``-like text cut to ``limit`` characters (long user input is never echoed),
    control characters escaped (:func:`printable`; an escape is never cut in half)."""
    s = text if isinstance(text, str) else repr(text)
    out = printable(s)
    if len(out) <= limit:
        return out
    pieces, size = [], 0
    for ch in s:
        piece = printable(ch)
        if size + len(piece) > limit - 3:
            break
        pieces.append(piece)
        size += len(piece)
    return "".join(pieces) + "..."


def given(value: object, limit: int = 60) -> str:
    """``value`` as a user wrote it in a TOML or JSON file, for a message: a string in
    double quotes (``"3"``, so that it is not mistaken for the number 3), a boolean as
    ``true``/``false``, anything else as :func:`short`."""
    if isinstance(value, str):
        return short(json.dumps(value, ensure_ascii=False), limit)
    if isinstance(value, bool):
        return "true" if value else "false"
    return short(value, limit)


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__
