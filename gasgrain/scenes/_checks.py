"""Typed, range-checked fields for the scene tables (private machinery of :mod:`.spec`).

Each field of a scene table is declared with one of the helpers below (:func:`real`,
:func:`integer`, :func:`flag`, :func:`choice`, :func:`reals`). The helper stores a :class:`Rule`
in the dataclass field's metadata; :class:`Table.__post_init__` then coerces every value
(int -> float, list -> tuple) and checks its type and range, raising :class:`SceneError` with a
single line that names the dotted key (``material.e``) and the allowed range or choices.

Pure Python, no JAX: scenes are static configuration, loaded before anything is traced.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, ClassVar


__all__ = ["SceneError", "Rule", "Table", "real", "integer", "flag", "choice", "reals", "suggest"]


class SceneError(ValueError):
    """A scene that cannot be built: one line naming the dotted key and what is allowed.

    ``key`` holds the dotted key at fault (``"material.e"``), or ``None`` for file-level errors.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


def suggest(word: str, candidates) -> str:
    """`` (did you mean 'x'?)`` for the nearest candidate (difflib), or an empty string."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


@dataclasses.dataclass(frozen=True)
class Rule:
    """How one scene field is typed and bounded (``kind``: real, int, bool, choice, reals)."""

    kind: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    length: int = 0
    doc: str = ""

    def describe(self) -> str:
        """The allowed values in words, e.g. ``(0, 0.6)`` or ``one of: a, b``."""
        if self.kind in ("real", "int"):
            left = "(" if self.lo_open or math.isinf(self.lo) else "["
            hi_closed = (self.allow_inf and math.isinf(self.hi)) or not (
                self.hi_open or math.isinf(self.hi)
            )
            right = "]" if hi_closed else ")"
            return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}"
        if self.kind == "choice":
            return "one of: " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        return f"a list of {self.length} finite numbers"

    def _in_range(self, x: float) -> bool:
        lo_ok = x > self.lo if self.lo_open else x >= self.lo
        hi_ok = x < self.hi if self.hi_open else x <= self.hi
        return lo_ok and hi_ok

    def coerce(self, key: str, value: Any) -> Any:
        """Return ``value`` in canonical form, or raise :class:`SceneError` naming ``key``."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise SceneError(f"{key} must be true or false, got {_show(value)}", key)
            return value
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                hint = suggest(value, self.choices) if isinstance(value, str) else ""
                raise SceneError(
                    f"{key}={_show(value)} is not {self.describe()}{hint}", key
                )
            return value
        if self.kind == "reals":
            if not isinstance(value, (list, tuple)) or len(value) != self.length:
                raise SceneError(f"{key} must be {self.describe()}, got {_show(value)}", key)
            out = tuple(self._number(f"{key}[{i}]", v) for i, v in enumerate(value))
            for i, v in enumerate(out):
                if not math.isfinite(v):
                    raise SceneError(f"{key}[{i}]={_fmt(v)} must be finite", key)
            return out
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise SceneError(f"{key} must be an integer, got {_show(value)}", key)
            if not self._in_range(value):
                raise SceneError(
                    f"{key}={value} is outside the allowed range {self.describe()}"
                    f"{self._why()}", key
                )
            return int(value)
        x = self._number(key, value)
        bad = math.isnan(x) or (math.isinf(x) and not (self.allow_inf and x > 0))
        if bad or not self._in_range(x):
            raise SceneError(
                f"{key}={_fmt(x)} is outside the allowed range {self.describe()}{self._why()}",
                key,
            )
        return x

    def _why(self) -> str:
        return f" ({self.doc})" if self.doc else ""

    def _number(self, key: str, value: Any) -> float:
        if isinstance(value, str) and self.allow_inf and value.strip().lower() in (
            "inf", "+inf", "infinity"
        ):
            return math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{key} must be a number, got {_show(value)}", key)
        return float(value)


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    return repr(value)


def real(default: float, lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False,
         allow_inf=False, why: str = ""):
    """A float field; ``allow_inf`` admits +inf (``stokes = inf``). ``why`` explains the bound."""
    rule = Rule("real", float(lo), float(hi), lo_open, hi_open, allow_inf, doc=why)
    return dataclasses.field(default=default, metadata={"rule": rule})


def integer(default: int, lo=-math.inf, hi=math.inf, *, why: str = ""):
    """An integer field in ``[lo, hi]``."""
    return dataclasses.field(default=default, metadata={"rule": Rule("int", lo, hi, doc=why)})


def flag(default: bool):
    """A boolean field."""
    return dataclasses.field(default=default, metadata={"rule": Rule("bool")})


def choice(default: str, *choices: str):
    """A string field restricted to ``choices``."""
    return dataclasses.field(default=default, metadata={"rule": Rule("choice", choices=choices)})


def reals(default: tuple[float, ...]):
    """A fixed-length tuple of finite floats (TOML list)."""
    rule = Rule("reals", length=len(default))
    return dataclasses.field(default=tuple(default), metadata={"rule": rule})


class Table:
    """Mixin for one frozen TOML table: coerces and checks every field after ``__init__``.

    Subclasses are ``@dataclasses.dataclass(frozen=True)`` and set the class variable ``table``
    (the TOML table name); they may add cross-field checks in ``_check``.
    """

    table: ClassVar[str] = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            rule = f.metadata["rule"]
            value = rule.coerce(f"{self.table}.{f.name}", getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._check()

    def _check(self) -> None:
        """Cross-field checks within the table (override where needed)."""

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def rules(cls) -> dict[str, Rule]:
        return {f.name: f.metadata["rule"] for f in dataclasses.fields(cls)}
