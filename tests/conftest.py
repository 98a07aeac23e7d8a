"""Shared fixtures: every test is checked for threads and processes it leaves running; one
simulated minute of the paper set-up is rendered once per test session."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from daemon.sim.scenario import SimOptions, simulate
from tests.leaks import Snapshot

LEAK_GRACE_S = 3.0  # a thread told to stop may still be finishing its last loop or join


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail a test that leaves threads or child processes running. Autouse and function-scoped,
    so it is set up before and torn down after every other fixture of the test: what those
    fixtures start and stop is not a leak; what a session or module fixture keeps is not seen."""
    before = Snapshot.now()
    yield
    leaks = before.leaks_since(LEAK_GRACE_S)
    if leaks:
        pytest.fail(f"left running {LEAK_GRACE_S:g} s after the test: {'; '.join(leaks)}",
                    pytrace=False)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", help="also run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def sim_minute(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("sim_minute")
    # Truth as the contract says: an object is listed while any part of it is in view.
    simulate(folder, SimOptions(minutes=1.0, seed=5, task=1, truth_edges=True))
    return folder


@pytest.fixture(scope="session")
def sim_short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the same belt, for tests that need a replay with a served model but not a
    minute's worth of labels."""
    folder = tmp_path_factory.mktemp("sim_short")
    simulate(folder, SimOptions(minutes=20 / 60, seed=5, task=1))
    return folder


@dataclass(frozen=True)
class ReplayedMinute:
    """What one replay with learning leaves behind."""

    events: Path  # events.jsonl
    summary: Any  # the ReplaySummary
    state: Path  # the learner's state dir: models/, checkpoint.pt
    recording: Path  # rec.npz: what the learner was given, for `vegbot study`


@pytest.fixture(scope="session")
def learned_minute(sim_minute: Path, tmp_path_factory: pytest.TempPathFactory) -> ReplayedMinute:
    """The simulated minute replayed once with learning. Several test files read this one replay
    instead of each paying for its own; a test that changes `state` works on a copy."""
    from daemon.config import load_config
    from daemon.runtime.replay import run_replay

    folder = tmp_path_factory.mktemp("replayed")
    summary = run_replay(load_config(sim_minute / "scene.toml"), folder / "events.jsonl",
                         progress=False, state_dir=folder / "state", record=folder / "rec.npz")
    return ReplayedMinute(folder / "events.jsonl", summary, folder / "state", folder / "rec.npz")


@pytest.fixture(scope="session")
def replayed_minute(learned_minute: ReplayedMinute) -> tuple[Path, Any]:
    """The simulated minute replayed once: (events file, replay summary)."""
    return learned_minute.events, learned_minute.summary
