"""The leak check that conftest.py runs after every test: it must name what is left running and
let a thread that is finishing finish."""

from __future__ import annotations

import subprocess
import threading
import time

from tests.leaks import Snapshot


def test_a_finishing_thread_is_given_its_grace() -> None:
    before = Snapshot.now()
    threading.Thread(target=time.sleep, args=(0.2,), name="finishing").start()
    assert before.leaks_since(2.0) == []


def test_a_running_thread_and_child_are_named() -> None:
    before = Snapshot.now()
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, name="stuck-worker", daemon=True)
    thread.start()
    child = subprocess.Popen(["sleep", "30"])
    try:
        t0 = time.monotonic()
        leaks = before.leaks_since(0.3)
        assert time.monotonic() - t0 < 2.0  # the grace is a bound, not a wait for the end
    finally:
        stop.set()
        thread.join()
        child.kill()
        child.wait()
    assert leaks == [
        "thread 'stuck-worker' (threading.Event.wait, daemon)",
        f"process {child.pid} (sleep 30)",
    ]
    assert before.leaks_since(0.5) == []  # stopped and reaped: nothing left
