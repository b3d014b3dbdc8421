"""A minimal text progress bar for long sweeps (stderr; silent when not a terminal or in CI)."""

from __future__ import annotations

import os
import sys
import time


def progress_bar(items, desc: str = "", disable: bool = False):
    """Yield ``items`` while drawing ``desc [#####.....] k/n  elapsed`` on stderr."""
    items = list(items)
    n = len(items)
    show = not disable and n > 1 and (sys.stderr.isatty() or os.environ.get("GASGRAIN_PROGRESS"))
    t0 = time.perf_counter()
    for k, item in enumerate(items):
        if show:
            _draw(desc, k, n, t0)
        yield item
    if show:
        _draw(desc, n, n, t0)
        sys.stderr.write("\n")
        sys.stderr.flush()


def _draw(desc, k, n, t0):
    width = 30
    fill = int(width * k / max(n, 1))
    elapsed = time.perf_counter() - t0
    eta = elapsed / k * (n - k) if k else 0.0
    sys.stderr.write(
        f"\r{desc} [{'#' * fill}{'.' * (width - fill)}] {k}/{n}  {elapsed:5.1f}s  eta {eta:5.1f}s"
    )
    sys.stderr.flush()
