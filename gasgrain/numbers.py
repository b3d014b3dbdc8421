"""The one strict reader of a number written as text (a command-line option, a ``NAME=VALUE``
item, a CSV cell, a sweep bound).

:func:`read_float` accepts a decimal number (``0.5``, ``-3``, ``1e-4``, ``.5``) and, where
infinity is allowed, the literal ``inf`` / ``+inf`` / ``-inf`` (or ``infinity``, any case).
It rejects empty text, ``nan``, hexadecimal or other non-decimal forms, digit separators
(``1_000``), and a finite-looking number that overflows a float64 (``1e400``), which is never
read as infinity. Errors are :class:`ValueError` with one line naming the text. The scene
files' own numbers are read by TOML and checked in :mod:`gasgrain.scenes._checks` with the
same rules.
"""

from __future__ import annotations

import math
import re

__all__ = ["INF_WORDS", "read_float"]

#: The only spellings of infinity :func:`read_float` accepts (compared case-insensitively).
INF_WORDS = frozenset({"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"})

_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def read_float(text, *, allow_inf: bool = True, name: str | None = None) -> float:
    """``text`` as a float under the rules of the module docstring; :class:`ValueError`
    naming the text (and ``name`` where given) otherwise."""
    where = f"{name}: " if name else ""
    raw = text if isinstance(text, str) else str(text)
    word = raw.strip()
    if word.lower() in INF_WORDS:
        if not allow_inf:
            raise ValueError(f"{where}{raw!r}: must be a finite number")
        return -math.inf if word.startswith("-") else math.inf
    if not word:
        raise ValueError(f"{where}empty text where a number is expected")
    if word.lower().lstrip("+-") == "nan":
        raise ValueError(f"{where}{raw!r} is not a number (nan is not accepted)")
    if not _DECIMAL.fullmatch(word):
        raise ValueError(f"{where}not a number: {raw!r} (a decimal number such as 0.5 "
                         "or 1e-3" + (", or inf" if allow_inf else "") + ")")
    value = float(word)
    if not math.isfinite(value):
        raise ValueError(f"{where}{raw!r} overflows a float64 (largest 1.8e308); only "
                         "the literal inf means infinity")
    return value
