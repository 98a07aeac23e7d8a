"""Where the daemon's log goes: the journal, with structured fields, when systemd runs us; stderr
otherwise.

Fields are passed as `extra={"CAMERA": "anterior", "TRACK": 12}`; journald keeps them as
searchable fields (`journalctl -u vegbot TRACK=12`), the stderr format ignores them, so every
message must read whole without its fields."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Mapping

JOURNAL_SOCKET = "/run/systemd/journal/socket"


def under_systemd(env: Mapping[str, str] | None = None) -> bool:
    """systemd sets $INVOCATION_ID for every unit it starts, and $JOURNAL_STREAM when stdout or
    stderr is connected to the journal. A journal that is not there would swallow messages
    silently (systemd-python does not report it), so its socket must exist too."""
    env = os.environ if env is None else env
    asked = bool(env.get("JOURNAL_STREAM") or env.get("INVOCATION_ID"))
    return asked and os.path.exists(JOURNAL_SOCKET)


def setup_logging(verbose: bool = False, env: Mapping[str, str] | None = None) -> str:
    """Configure the "vegbot" logger tree for the daemon; returns "journal" or "stderr"."""
    logger = logging.getLogger("vegbot")
    for h in list(logger.handlers):
        logger.removeHandler(h)
    handler: logging.Handler
    where = "stderr"
    if under_systemd(env):
        from systemd.journal import JournalHandler

        handler = JournalHandler(SYSLOG_IDENTIFIER="vegbot")
        handler.setFormatter(logging.Formatter("%(message)s"))
        where = "journal"
    else:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("vegbot: %(name)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False  # the CLI's basicConfig handler on the root would print it twice
    return where
