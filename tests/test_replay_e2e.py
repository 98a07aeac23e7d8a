"""End to end: a simulated minute through `vegbot replay`, scored against its truth."""

import json

from daemon.config import load_config
from daemon.evaluate.score import score
from daemon.evaluate.truth import load_truth
from daemon.events import read_events
from daemon.runtime.replay import run_replay


def test_replay_scores_on_a_simulated_minute(sim_minute, replayed_minute):
    events, summary = replayed_minute
    assert summary.frames == {"anterior": 1800, "posterior": 1800}
    result = score(load_truth(sim_minute / "truth.json"), read_events(events))
    assert result.detection_in_view is not None
    for cam in ("anterior", "posterior"):
        assert result.detection_in_view[cam].accuracy >= 0.99, (cam, result.lines())
        # Strict also counts slivers at the image edge that no detector sees.
        assert result.detection[cam].accuracy >= 0.9, (cam, result.lines())
    labels = result.labels
    assert labels.judged >= 50
    assert labels.accuracy >= 0.98, result.lines()
    assert labels.recall >= 0.9
    assert summary.labels == sum(1 for e in read_events(events) if e["type"] == "label")
    assert 45.0 <= summary.speed_cm_s <= 55.0


def test_replay_is_deterministic_byte_for_byte(sim_minute, replayed_minute, tmp_path):
    first, _ = replayed_minute
    run_replay(load_config(sim_minute / "scene.toml"), tmp_path / "again.jsonl", progress=False)
    assert first.read_bytes() == (tmp_path / "again.jsonl").read_bytes()


def test_events_follow_the_contract(replayed_minute):
    events, _ = replayed_minute
    lines = events.read_text().splitlines()
    kinds = {}
    for line in lines:
        e = json.loads(line)
        kinds.setdefault(e["type"], e)
    assert set(kinds["detection"]) >= {
        "type",
        "camera",
        "frame",
        "t",
        "cx",
        "cy",
        "w",
        "h",
        "angle",
        "track",
    }
    assert set(kinds["label"]) >= {"type", "track", "removed", "frame", "t"}
    anterior_ids = {json.loads(x)["track"] for x in lines if '"camera":"anterior"' in x}
    labelled = [json.loads(x)["track"] for x in lines if '"type":"label"' in x]
    assert set(labelled) <= anterior_ids and len(labelled) == len(set(labelled))


def test_replay_runs_on_a_mirrored_belt_at_another_scale(sim_minute, tmp_path):
    """Nothing may assume our simulator's direction or scale: flip both videos left-right
    (the belt now runs -x), halve them, and describe that in scene.toml."""
    import cv2

    from tests.synth import write_video

    for cam in ("anterior", "posterior"):
        cap = cv2.VideoCapture(str(sim_minute / f"{cam}.mp4"))
        frames = []
        while len(frames) < 900:
            ok, f = cap.read()
            if not ok:
                break
            frames.append(cv2.resize(cv2.flip(f, 1), (320, 240), interpolation=cv2.INTER_AREA))
        write_video(tmp_path / f"{cam}.mp4", frames)
    text = (sim_minute / "scene.toml").read_text()
    text = text.replace('direction = "+x"', 'direction = "-x"').replace(
        "px_per_cm = 12.0", "px_per_cm = 6.0"
    )
    text = text.replace("roi = [0, 60, 640, 420]", "roi = [0, 30, 320, 210]")
    (tmp_path / "scene.toml").write_text(text)
    truth = json.loads((sim_minute / "truth.json").read_text())
    for o in truth["objects"]:
        for cam, rows in o["frames"].items():
            o["frames"][cam] = [
                [f, half(639 - x), half(y), r / 2] for f, x, y, r in rows if f < 900
            ]
    truth.update(width=320, height=240)
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    run_replay(load_config(tmp_path / "scene.toml"), tmp_path / "ev.jsonl", progress=False)
    result = score(load_truth(tmp_path / "truth.json"), read_events(tmp_path / "ev.jsonl"))
    assert result.detection_in_view is not None
    assert result.detection_in_view["anterior"].accuracy >= 0.97, result.lines()
    assert result.detection["anterior"].accuracy >= 0.9, result.lines()  # edge slivers too
    assert result.labels.accuracy >= 0.95, result.lines()


def half(v: float) -> float:
    """Pixel-index coordinate after halving (pixel i is centred on i at both scales)."""
    return (v + 0.5) / 2 - 0.5
