"""TOML out, for configs a tool writes (tomllib only reads): what tomllib.loads returns, written
back so that tomllib.loads gives it again."""

from __future__ import annotations

import datetime as dt
import json
import math
import re
from typing import Any

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def dump_toml(data: dict[str, Any], header: str = "") -> str:
    """Tables as [headers], arrays of tables as [[...]], `header` as # comment lines on top."""
    lines = [f"# {line}" for line in header.splitlines()]
    _table(data, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # JSON's escapes are TOML basic-string escapes
    if isinstance(v, dt.date | dt.time):  # datetime is a date
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(t: dict[str, Any], path: list[str], lines: list[str]) -> None:
    nested = {k: v for k, v in t.items() if isinstance(v, dict) or _is_table_array(v)}
    lines += [f"{_key(k)} = {_value(v)}" for k, v in t.items() if k not in nested]
    for k, v in nested.items():
        name = ".".join(_key(p) for p in [*path, k])
        if isinstance(v, dict):
            if any(not isinstance(x, dict) and not _is_table_array(x) for x in v.values()) or not v:
                lines += ["", f"[{name}]"]
            _table(v, [*path, k], lines)
        else:
            for item in v:
                lines += ["", f"[[{name}]]"]
                _table(item, [*path, k], lines)
