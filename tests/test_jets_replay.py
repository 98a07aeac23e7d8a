"""Replay with jets: a scene config with only the contract's [jets] keys replays and writes
`reject` events (decisions only), and `vegbot score` scores them."""

from __future__ import annotations

import json
from pathlib import Path

from daemon.config import load_config
from daemon.evaluate.score import score
from daemon.evaluate.truth import load_truth
from daemon.events import read_events
from daemon.runtime.replay import run_replay


def _scene(sim_minute: Path, tmp_path: Path, mode: str) -> Path:
    scene = tmp_path / "scene.toml"
    text = (sim_minute / "scene.toml").read_text()
    for name in ("anterior.mp4", "posterior.mp4"):
        text = text.replace(f'"{name}"', json.dumps(str(sim_minute / name)))
    scene.write_text(text + f'\n[jets]\nmode = "{mode}"\ndistance_cm = 40.0\n')
    return scene


def test_active_replay_writes_rejects_after_their_predictions(sim_minute: Path,
                                                              tmp_path: Path) -> None:
    cfg = load_config(_scene(sim_minute, tmp_path, "active"))
    ev = tmp_path / "events.jsonl"
    run_replay(cfg, ev, progress=False)
    events = read_events(ev)
    rejects = [e for e in events if e["type"] == "reject"]
    assert rejects, "a model served within the minute fires at something in active mode"
    assert len({r["track"] for r in rejects}) == len(rejects)  # one pulse per object
    pred_t = {e["track"]: e["t"] for e in events if e["type"] == "prediction"}
    for r in rejects:
        assert set(r) >= {"track", "lane", "t_fire"} and r["lane"] == 0
        assert pred_t[r["track"]] <= r["t"] < r["t_fire"]  # decided, then scheduled ahead
    result = score(load_truth(sim_minute / "truth.json"), events, after_minute=0.0)
    assert result.jets is not None and result.jets.rejects == len(rejects)
    assert any(line.startswith("Jets - rejects") for line in result.lines())


def test_assist_with_the_contract_keys_alone_replays(sim_short: Path, tmp_path: Path) -> None:
    cfg = load_config(_scene(sim_short, tmp_path, "assist"))
    ev = tmp_path / "events.jsonl"
    summary = run_replay(cfg, ev, progress=False)
    assert summary.labels > 0
    # 20 simulated seconds are far too short for the gate to open: a model must first prove itself
    assert not [e for e in read_events(ev) if e["type"] == "reject"]
