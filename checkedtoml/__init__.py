"""Strict reading of TOML tables, shared by the daemon and firmware_io (which must not import
the daemon: the daemon depends on it, not the other way round).

Every key is read with its type and bounds, numbers must be finite (TOML allows `nan` and `inf`,
and a NaN compares false with every bound, so it would pass any range check), and any key left
unread is an error naming it — a typo in a packhouse's config fails loudly instead of being
silently ignored (Klipper's `getfloat(minval=, maxval=)` and `check_unused()`). Every error is
one line that names the key, the value and what is allowed.

`recording()` collects the name of every key the readers ask for, so the list of keys a
config may hold is built from the readers themselves (see tests/test_config_schema.py)."""

from __future__ import annotations

import contextlib
import contextvars
import difflib
import math
import re
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

_MISSING: Any = object()
_recorder: contextvars.ContextVar[set[str] | None] = contextvars.ContextVar(
    "checkedtoml_recorder", default=None
)


class TableError(ValueError):
    """A bad config value; str() is one line that starts with the key."""


@contextlib.contextmanager
def recording() -> Iterator[set[str]]:
    """Collect every key read inside the block, array items written as `lanes[]`."""
    keys: set[str] = set()
    token = _recorder.set(keys)
    try:
        yield keys
    finally:
        _recorder.reset(token)


def describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f'"{value}" (a string)'
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return repr(value)


def num(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


class Table:
    """A view of one TOML table that remembers which keys were read. Subclasses may set
    `error` to their own TableError subclass; sub-tables keep the class."""

    error: type[TableError] = TableError

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, Mapping):
            raise self.error(f"{where or 'config'}: {describe(data)} is not a table")
        self._data = data
        self.where = where
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def has(self, name: str) -> bool:
        return name in self._data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._used.add(name)
        keys = _recorder.get()
        if keys is not None:
            keys.add(re.sub(r"\[\d+\]", "[]", self.key(name)))
        if name not in self._data:
            if default is _MISSING:
                raise self.error(f"{self.key(name)}: required key is missing")
            return default
        return self._data[name]

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        lo: float | None = None,
        hi: float | None = None,
        *,
        integer: bool = False,
        lo_open: bool = False,
    ) -> Any:
        """A finite number in lo..hi (lo excluded with lo_open); None = no bound that side."""
        if default is not _MISSING and not self.has(name):
            return self.raw(name, default)
        value = self.raw(name)
        kind = "an integer" if integer else "a number"
        allowed = _range(lo, hi, lo_open)
        ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
        if isinstance(value, bool) or not ok_type:
            raise self.error(f"{self.key(name)}: {describe(value)} is not {kind}{allowed}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.error(f"{self.key(name)}: {value} is not a finite number{allowed}")
        low = lo is not None and (value <= lo if lo_open else value < lo)
        if low or (hi is not None and value > hi):
            raise self.error(f"{self.key(name)}: {num(value)} is out of range{allowed}")
        return value if integer else float(value)

    def getfloat(
        self,
        name: str,
        default: float = _MISSING,
        *,
        minval: float | None = None,
        maxval: float | None = None,
        above: float | None = None,
    ) -> float:
        lo, lo_open = (above, True) if above is not None else (minval, False)
        return float(self.number(name, default, lo, maxval, lo_open=lo_open))

    def getint(
        self,
        name: str,
        default: int = _MISSING,
        *,
        minval: int | None = None,
        maxval: int | None = None,
    ) -> int:
        return int(self.number(name, default, minval, maxval, integer=True))

    def getbool(self, name: str, default: bool = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(f"{self.key(name)}: {describe(value)} is not true or false")
        return value

    def choice(self, name: str, default: Any, allowed: Sequence[Any]) -> Any:
        value = self.raw(name, default)
        if isinstance(value, bool) or value not in allowed:
            names = ", ".join(f'"{a}"' if isinstance(a, str) else str(a) for a in allowed)
            raise self.error(f"{self.key(name)}: {describe(value)} is not one of {names}")
        return value

    def getstr(self, name: str, default: str = _MISSING, *, choices: Sequence[str] = ()) -> str:
        if choices:
            return str(self.choice(name, default, choices))
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(f"{self.key(name)}: {describe(value)} is not a string")
        return value

    def string(self, name: str, default: str | None, what: str) -> str | None:
        """A non-blank string, described as `what` in the error; default when absent."""
        value = self.raw(name, None)
        if value is None:
            return default
        if not isinstance(value, str) or not value.strip():
            raise self.error(f"{self.key(name)}: {describe(value)} is not {what}")
        return value

    def table(self, name: str, *, required: bool = False) -> Table:
        return type(self)(self.raw(name, _MISSING if required else {}), self.key(name))

    def check_unused(self, known: Sequence[str] = ()) -> None:
        """Every key of the table was read; `known` adds names for the hint (keys read only
        under other settings)."""
        names = sorted(set(known) | self._used)
        for name in self._data:
            if name in self._used:
                continue
            hint = difflib.get_close_matches(name, names, n=1)
            also = f'; did you mean "{hint[0]}"?' if hint else ""
            raise self.error(
                f"{self.key(name)}: unknown key{also} (known keys here: "
                f"{', '.join(names) or 'none'})"
            )

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)


def _range(lo: float | None, hi: float | None, lo_open: bool) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if lo_open else '>='} {num(lo)}" if lo is not None else ""
    if lo is None:
        return f" <= {num(hi)}"
    return f" ({num(lo)}..{num(hi)}]" if lo_open else f" {num(lo)}..{num(hi)}"


def load_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's document; a missing, unreadable or malformed file is a TableError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TableError(f"{p}: config file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise TableError(f"{p}: cannot read config file: {e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise TableError(f"{p}: not valid TOML: {e}") from None
