"""``NAME=value`` words (Sinumerik / ISG addresses with digits: ``X1=``, ``A3=``, ``I1=``) beside RS274 words.

The RS274 grammar (``grammars/gcode.lark``) has single-letter words only and refuses ``=``; the
readers that accept such words take them out of the line first, with :func:`split`, and hand the
rest (the words blanked with spaces, so every column stays where it was) to the RS274 parser.

Syntax: a name (a letter, then letters, digits, ``_``), optional blanks, ``=``, optional blanks,
a number as the grammar writes it (optional sign, digits with at most one ``.``; no exponent, no
expression). Only the code part of a line counts: ``( )`` comments and what follows ``;`` are
never read for words (:func:`code_part`). What a reader does with a name (read it, warn, refuse)
is its own rule; a ``NAME=`` that does not match (``A3=[1]``) is left in the line, where the
grammar refuses it with its column.
"""

from __future__ import annotations

import re
from typing import NamedTuple

_ASSIGN = re.compile(r"([A-Za-z][A-Za-z0-9_]*)[ \t]*=[ \t]*([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))")


class Assignment(NamedTuple):
    """One ``NAME=value`` word: ``name`` upper case, ``value`` as written, ``text`` the number,
    ``column`` the 1-based column of its first letter."""

    name: str
    value: float
    text: str
    column: int


def code_part(text: str) -> str:
    """The line up to its first ';' comment, with '( )' comments blanked (columns kept)."""
    if "(" not in text:
        end = text.find(";")
        return text if end < 0 else text[:end]
    out = []
    depth = 0
    for ch in text:
        if depth == 0 and ch == ";":
            break
        if ch == "(":
            depth += 1
        out.append(" " if depth else ch)
        if ch == ")" and depth:
            depth -= 1
    return "".join(out)


def split(text: str) -> tuple[str, list[Assignment]]:
    """The line with its ``NAME=value`` words blanked, and those words in source order."""
    if "=" not in text:
        return text, []
    found: list[Assignment] = []
    for m in _ASSIGN.finditer(code_part(text)):
        found.append(Assignment(m.group(1).upper(), float(m.group(2)), m.group(2), m.start() + 1))
        text = text[:m.start()] + " " * (m.end() - m.start()) + text[m.end():]
    return text, found


__all__ = ["Assignment", "code_part", "split"]
