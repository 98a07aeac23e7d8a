"""The command line as a packhouse engineer meets it: exit codes and one-line errors."""

import re
import subprocess
import sys
import tomllib

import pytest

from daemon.cli import DESCRIPTION, main


def vegbot(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "daemon", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def one_line_error(result, code, *needles):
    assert result.returncode == code, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_every_command_the_help_teaches_is_one_that_runs(capsys):
    # The description's "Start here" block is prose anyone can edit; the command list under it is
    # what argparse registered. They must agree, and each command must answer its own --help.
    r = vegbot("--help")
    assert r.returncode == 0, r.stderr
    taught = set(re.findall(r"^  vegbot ([a-z-]+)", DESCRIPTION, re.MULTILINE))
    listing = r.stdout.split("\n  COMMAND\n", 1)[1].split("\n\n", 1)[0]
    registered = set(re.findall(r"^    ([a-z-]+)", listing, re.MULTILINE))
    assert taught == registered
    for command in sorted(registered):
        assert main([command, "--help"]) == 0
        assert capsys.readouterr().out.startswith(f"usage: vegbot {command} "), command


def test_no_command_prints_the_help_and_is_a_usage_error():
    r = vegbot()
    assert r.returncode == 64
    assert r.stdout.startswith("usage: vegbot ") and "Start here:" in r.stdout


def test_check_config_good_and_bad(tmp_path, sim_minute):
    r = vegbot("check-config", str(sim_minute / "scene.toml"))
    assert r.returncode == 0, r.stderr
    # It prints the values it read, so a checker that read nothing could not pass.
    scene = tomllib.loads((sim_minute / "scene.toml").read_text())
    belt, cams = scene["belt"], scene["cameras"]
    assert r.stdout == (
        f"{sim_minute / 'scene.toml'}: ok (belt {belt['speed_cm_s']:g} cm/s {belt['direction']}, "
        f"cameras {cams['distance_cm']:g} cm apart at {cams['px_per_cm']:g} px/cm, "
        f"{cams['fps']:g} fps)\n"
    )
    bad = tmp_path / "bad.toml"
    bad.write_text((sim_minute / "scene.toml").read_text().replace("fps = 30.0", "fps = 0"))
    one_line_error(vegbot("check-config", str(bad)), 78, "cameras.fps", "0 is out of range (0..240")
    bad.write_text((sim_minute / "scene.toml").read_text() + "\n[detect]\nhistroy = 5\n")
    one_line_error(vegbot("check-config", str(bad)), 78, "detect.histroy: unknown key")
    bad.write_text((sim_minute / "scene.toml").read_text() + "\n[detect]\nmin_shading = 0.8\n")
    one_line_error(vegbot("check-config", str(bad)), 78, "detect.min_shading: 0.8 is out of range")


def test_replay_with_a_missing_video(tmp_path, sim_minute):
    scene = tmp_path / "scene.toml"
    # Learning off: what is under test is how the sources meet a cut file.
    scene.write_text((sim_minute / "scene.toml").read_text() + "\n[learn]\nenabled = false\n")
    (tmp_path / "anterior.mp4").symlink_to(sim_minute / "anterior.mp4")
    one_line_error(
        vegbot("replay", "--config", str(scene), "--quiet"),
        66,
        "posterior.mp4: video file not found",
    )


def test_replay_of_a_truncated_video(tmp_path, sim_minute):
    scene = tmp_path / "scene.toml"
    # Learning off: what is under test is how the sources meet a cut file.
    scene.write_text((sim_minute / "scene.toml").read_text() + "\n[learn]\nenabled = false\n")
    (tmp_path / "anterior.mp4").symlink_to(sim_minute / "anterior.mp4")
    data = (sim_minute / "posterior.mp4").read_bytes()
    # An MP4 keeps its index at the end: cut short, it cannot be opened at all.
    (tmp_path / "posterior.mp4").write_bytes(data[: len(data) // 3])
    one_line_error(
        vegbot("replay", "--config", str(scene), "--quiet"),
        66,
        "posterior.mp4: OpenCV cannot open this as a video",
    )
    # A streamable container cut short replays what it has and ends cleanly.
    avi = tmp_path / "posterior.avi"
    _transcode_to_mjpg_avi(sim_minute / "posterior.mp4", avi, 300)
    data = avi.read_bytes()
    avi.write_bytes(data[: int(len(data) * 0.6)])
    scene.write_text(scene.read_text().replace("posterior.mp4", "posterior.avi"))
    r = vegbot("replay", "--config", str(scene), "--events", str(tmp_path / "ev.jsonl"))
    assert r.returncode == 0, r.stderr
    assert "1800 anterior" in r.stdout
    posterior_frames = int(r.stdout.split(" anterior, ")[1].split(" posterior")[0])
    assert 100 < posterior_frames < 300


def _transcode_to_mjpg_avi(src, dst, n):
    import cv2

    cap = cv2.VideoCapture(str(src))
    vw = cv2.VideoWriter(str(dst), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (640, 480))
    for _ in range(n):
        ok, f = cap.read()
        assert ok
        vw.write(f)
    vw.release()


def test_score_with_bad_inputs(tmp_path, sim_minute):
    one_line_error(
        vegbot("score", "--truth", str(tmp_path / "none.json"), "--events", "x"),
        65,
        "none.json: truth file not found",
    )
    ev = tmp_path / "ev.jsonl"
    ev.write_text('{"type": "detection"}\nnot json\n')
    one_line_error(
        vegbot("score", "--truth", str(sim_minute / "truth.json"), "--events", str(ev)),
        65,
        "ev.jsonl:2",
    )


@pytest.mark.parametrize("roi", ["1,2,3", "5,5,1,1", "a,b,c,d"])
def test_detect_bad_roi(roi, sim_minute):
    one_line_error(
        vegbot("detect", "--source", str(sim_minute / "anterior.mp4"), "--roi", roi), 78, "--roi"
    )


def test_detect_missing_device():
    one_line_error(vegbot("detect", "--source", "/dev/video93"), 66, "/dev/video93")


def test_unknown_command_is_a_usage_error():
    r = vegbot("frobnicate")
    assert r.returncode == 64
    assert "invalid choice: 'frobnicate'" in r.stderr.strip().splitlines()[-1]


def test_detect_writes_annotated_video_and_events(tmp_path, sim_minute):
    out, ev = tmp_path / "a.mp4", tmp_path / "a.jsonl"
    r = vegbot(
        "detect",
        "--source",
        str(sim_minute / "anterior.mp4"),
        "--config",
        str(sim_minute / "scene.toml"),
        "--out",
        str(out),
        "--events",
        str(ev),
    )
    assert r.returncode == 0, r.stderr
    import cv2

    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 1800
    tracks = {line.split('"track":')[1].rstrip("}") for line in ev.read_text().splitlines()}
    assert 50 <= len(tracks) <= 90


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ("kernel = 4", "learn.kernel: 4 must be odd"),
        ("lr = 0.0", "learn.lr"),
        ("buffer_frames = 0", "learn.buffer_frames"),
        ("bufer_frames = 100", "learn.bufer_frames: unknown key"),
    ],
)
def test_bad_learn_keys(tmp_path, sim_minute, table, needle):
    bad = tmp_path / "scene.toml"
    bad.write_text((sim_minute / "scene.toml").read_text() + f"\n[learn]\n{table}\n")
    one_line_error(vegbot("check-config", str(bad)), 78, needle)


def test_resume_needs_a_state_dir_and_a_readable_checkpoint(tmp_path, sim_minute):
    one_line_error(
        vegbot("replay", "--config", str(sim_minute / "scene.toml"), "--resume"), 78, "--state-dir"
    )
    state = tmp_path / "state"
    state.mkdir()
    (state / "checkpoint.pt").write_bytes(b"\x80\x02garbage")
    r = vegbot("replay", "--config", str(sim_minute / "scene.toml"), "--quiet",
               "--state-dir", str(state), "--resume")
    one_line_error(r, 65, "checkpoint.pt: unreadable checkpoint")
    assert (state / "checkpoint.pt").read_bytes() == b"\x80\x02garbage"  # nothing lost


def test_demo_simulates_learns_scores_and_draws_its_curve(tmp_path):
    import cv2

    curve = tmp_path / "curve.png"
    r = vegbot("demo", "--replay", "--minutes", "0.5", "--curve", str(curve))
    assert r.returncode == 0, r.stderr
    for needle in ("Table I", "Labels", "Table II", "learning ", str(curve)):
        assert needle in r.stdout, r.stdout
    image = cv2.imread(str(curve))
    assert image is not None and image.shape[0] > 300


def test_demo_refuses_a_bad_length_in_one_line():
    r = vegbot("demo", "--minutes", "0")
    one_line_error(r, 78, "demo: --minutes must be > 0")
