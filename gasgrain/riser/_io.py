"""Small CSV reader with validation, shared by the loaders and the ``riser`` CLI.

A header cell may carry its unit in brackets (``"P_s [Pa]"``); the column is then known by the
bare name (``"P_s"``) and its unit is kept. Every problem is reported as a :class:`ValueError`
whose message names the file and the column (the CLI turns it into a one-line user error).
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import numpy as np

_HEADER = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[([^\]]*)\])?\s*$")


def split_header(cell: str) -> tuple[str, str]:
    """``"P_s [Pa]"`` → ``("P_s", "Pa")``; ``"x"`` → ``("x", "")``."""
    m = _HEADER.match(cell)
    if not m or not m.group(1):
        raise ValueError(f"bad header cell {cell!r}")
    return m.group(1), (m.group(2) or "").strip()


def read_columns(
    path: str | os.PathLike,
    required: tuple[str, ...],
    optional: tuple[str, ...] = (),
    *,
    min_rows: int = 1,
) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a numeric CSV; return ``(columns, units)`` keyed by bare column name.

    Raises
    ------
    ValueError
        When the file is missing or empty, a required column is absent, a cell is not a
        finite number, a row has the wrong length, or there are fewer than ``min_rows`` rows.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: file not found")
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header with {', '.join(required)})")
    try:
        names, units = zip(*(split_header(c) for c in rows[0]))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    missing = [c for c in required if c not in names]
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {', '.join(missing)} (header has {', '.join(names)})"
        )
    wanted = [c for c in (*required, *optional) if c in names]
    idx = {c: names.index(c) for c in wanted}
    data = {c: [] for c in wanted}
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != len(names):
            raise ValueError(f"{path}: line {lineno} has {len(row)} fields, expected {len(names)}")
        for c in wanted:
            text = row[idx[c]].strip()
            try:
                val = float(text)
            except ValueError:
                raise ValueError(f"{path}: line {lineno}, column {c}: not a number: {text!r}") from None
            if not np.isfinite(val):
                raise ValueError(f"{path}: line {lineno}, column {c}: value {text!r} is not finite")
            data[c].append(val)
    n = len(rows) - 1
    if n < min_rows:
        raise ValueError(f"{path}: {n} data rows, at least {min_rows} needed")
    return {c: np.asarray(v, dtype=float) for c, v in data.items()}, {c: units[idx[c]] for c in wanted}
