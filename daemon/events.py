"""The replay event stream (docs/contracts.md, "Replay events"): one JSON object per line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any

from daemon.errors import DataError, VegbotError


class EventWriter:
    def __init__(self, path: str | Path | None) -> None:
        self._fh: IO[str] | None = None
        if path is not None:
            try:
                self._fh = open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
            except OSError as e:
                raise VegbotError(f"{path}: cannot write events: {e.strerror}") from None

    def write(self, event: dict[str, Any]) -> None:
        if self._fh is not None:
            self._fh.write(json.dumps(event, separators=(",", ":")) + "\n")

    def write_all(self, events: list[dict[str, Any]]) -> None:
        for e in events:
            self.write(e)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_events(path: str | Path) -> list[dict[str, Any]]:
    events = []
    try:
        with open(path, encoding="utf-8") as fh:
            for n, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    event = json.loads(line)
                except json.JSONDecodeError as e:
                    raise DataError(f"{path}:{n}: not a JSON object: {e.msg}") from None
                if not isinstance(event, dict) or "type" not in event:
                    raise DataError(f'{path}:{n}: event has no "type"')
                events.append(event)
    except FileNotFoundError:
        raise DataError(f"{path}: events file not found") from None
    except OSError as e:
        raise DataError(f"{path}: cannot read events: {e.strerror}") from None
    return events
