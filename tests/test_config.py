from pathlib import Path

import pytest

from daemon.config import load_config, parse_config
from daemon.errors import ConfigError

SCENE = """
[belt]
speed_cm_s = 50.0
direction = "+x"
[cameras]
fps = 30.0
distance_cm = 90.0
px_per_cm = 4.9
[cameras.anterior]
source = "anterior.mp4"
roi = [0, 60, 640, 420]
[cameras.posterior]
source = "/dev/video2"
roi = [[10, 10], [600, 20], [600, 400], [20, 380]]
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


def test_scene_contract_loads_with_paper_defaults(tmp_path):
    cfg = load_config(write(tmp_path, SCENE))
    assert cfg.cameras.px_per_cm == 4.9
    assert cfg.cameras.anterior.roi == ((0, 60), (640, 60), (640, 420), (0, 420))
    assert len(cfg.cameras.posterior.roi) == 4
    assert cfg.detect.history == 500 and cfg.detect.var_threshold == 16.0
    assert cfg.detect.history_cm == pytest.approx(833.33, abs=0.01)  # 500 frames at 50 cm/s, 30 fps
    assert cfg.observe.tolerance == 1.0
    assert cfg.crops.size == 64
    # Files resolve beside the config, devices stay as they are.
    assert cfg.resolve_source("anterior.mp4") == str(tmp_path / "anterior.mp4")
    assert cfg.resolve_source("/dev/video2") == "/dev/video2"
    assert cfg.cameras.anterior.latency_ms == 0.0  # stamps as the driver gives them


def test_a_cameras_latency_is_read(tmp_path):
    text = SCENE.replace('source = "/dev/video2"', 'source = "/dev/video2"\nlatency_ms = -12.5')
    cfg = load_config(write(tmp_path, text))
    assert cfg.cameras.posterior.latency_ms == -12.5 and cfg.cameras.anterior.latency_ms == 0.0


@pytest.mark.parametrize(
    "edit, message",
    [
        (("[belt]", "[belt]\nspeed = 3"), "belt.speed: unknown key"),
        (("[cameras]", "[camera]\nfps = 1\n[cameras]"), "camera: unknown key"),
        (('direction = "+x"', 'direction = "left"'),
         'belt.direction: "left" (a string) is not one of "+x"'),
        (("fps = 30.0", "fps = -2"), "cameras.fps: -2 is out of range (0..240]"),
        (("fps = 30.0", 'fps = "fast"'), 'cameras.fps: "fast" (a string) is not a number'),
        (("px_per_cm = 4.9", "px_per_cm = 5000.0"),
         "cameras.px_per_cm: 5000 is out of range (0..1000]"),
        (("distance_cm = 90.0\n", ""), "cameras.distance_cm: required key is missing"),
        (("roi = [0, 60, 640, 420]", "roi = [0, 60, 640]"), "cameras.anterior.roi:"),
        (("roi = [0, 60, 640, 420]", "roi = [640, 60, 0, 420]"), "needs 0 <= x0 < x1"),
        (("roi = [0, 60, 640, 420]", "roi = [[1, 2], [3, 4]]"), "at least 3 points"),
        (("[belt]", "[detect]\nscale = 0.0\n[belt]"), "detect.scale: 0 is out of range (0.05..1]"),
        (("[belt]", "[detect]\nhistory_cm = -1\n[belt]"),
         "detect.history_cm: -1 is out of range 0..1e+06"),
        (("[belt]", "[detect]\nmin_shading = 0.8\n[belt]"),
         "detect.min_shading: 0.8 is out of range 0..0.5"),
        (("[belt]", "[detect]\nmin_shading = -0.1\n[belt]"),
         "detect.min_shading: -0.1 is out of range 0..0.5"),
        (("[belt]", "[detect]\nfaint_bodies = 1\n[belt]"),
         "detect.faint_bodies: 1 is not true or false"),
        (("[belt]", "[track]\nmin_hits = true\n[belt]"),
         "track.min_hits: true (a boolean) is not an integer 1..300"),
        (("[belt]", "[observe]\ntolerence = 1\n[belt]"), "observe.tolerence: unknown key"),
        (('source = "anterior.mp4"', 'source = "anterior.mp4"\nlatency_ms = 400'),
         "cameras.anterior.latency_ms: 400 is out of range -200..200"),
        (('source = "anterior.mp4"', 'source = "anterior.mp4"\nlatency_ms = "40 ms"'),
         'cameras.anterior.latency_ms: "40 ms" (a string) is not a number'),
    ],
)
def test_bad_config_is_one_line_naming_the_key(tmp_path, edit, message):
    old, new = edit
    assert old in SCENE
    with pytest.raises(ConfigError) as e:
        load_config(write(tmp_path, SCENE.replace(old, new, 1)))
    text = str(e.value)
    assert message in text
    assert "\n" not in text
    assert str(tmp_path / "scene.toml") in text


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, "[belt\n"))


def test_unknown_key_lists_the_known_ones():
    with pytest.raises(ConfigError) as e:
        parse_config({"belt": {"sped_cm_s": 1}, "cameras": {}})
    assert str(e.value) == (
        'belt.sped_cm_s: unknown key; did you mean "speed_cm_s"? '
        "(known keys here: direction, speed_cm_s, texture_flow)"
    )
