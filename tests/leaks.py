"""What a test leaves running: threads and child processes started during it and still alive
after it. conftest.py checks every test with these (the `no_leaks` fixture)."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

# Started once per interpreter by the standard library and kept for its whole life: not a test's
# leak. (multiprocessing's spawn context starts the resource tracker on the first Queue or Lock.)
_SINGLETON_CHILDREN = ("multiprocessing.resource_tracker", "multiprocessing.forkserver")


def live_children() -> dict[int, str]:
    """This process's live (non-zombie) children, pid -> command line, from /proc."""
    me = str(os.getpid())
    kids: dict[int, str] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            if fields[1] != me or fields[0] == "Z":
                continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:  # it exited between listdir and open
            continue
        kids[int(entry)] = cmdline
    return kids


def _describe_thread(t: threading.Thread) -> str:
    target = getattr(t, "_target", None)  # private, but the only way to name what it runs
    what = getattr(target, "__qualname__", None) or type(t).__qualname__
    module = getattr(target, "__module__", None) or type(t).__module__
    return f"thread {t.name!r} ({module}.{what}{', daemon' if t.daemon else ''})"


def _describe_child(pid: int, cmdline: str) -> str:
    return f"process {pid} ({cmdline[:160] or '?'})"


@dataclass
class Snapshot:
    threads: set[threading.Thread]
    children: set[int]

    @classmethod
    def now(cls) -> Snapshot:
        return cls(set(threading.enumerate()), set(live_children()))

    def leaks_since(self, grace_s: float) -> list[str]:
        """What was started since this snapshot and is still running after `grace_s` seconds
        (threads get a join; a child gets until the deadline to exit)."""
        deadline = time.monotonic() + grace_s
        for t in threading.enumerate():
            if t not in self.threads and t is not threading.current_thread():
                t.join(max(0.0, deadline - time.monotonic()))
        while True:
            kids = {pid: cmd for pid, cmd in live_children().items()
                    if pid not in self.children
                    and not any(s in cmd for s in _SINGLETON_CHILDREN)}
            if not kids or time.monotonic() >= deadline:
                break
            time.sleep(0.02)
        threads = [t for t in threading.enumerate() if t not in self.threads and t.is_alive()]
        return [_describe_thread(t) for t in threads] + [
            _describe_child(pid, cmd) for pid, cmd in sorted(kids.items())
        ]
