"""`vegbot run`: the live daemon, as systemd's vegbot.service starts it: it labels, learns, and
fires the jets in assist or active mode ([jets], docs/jets.md)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from daemon.errors import EX_USAGE, VegbotError

DESCRIPTION = """\
Watch the belt with both cameras of --config: detect, track, label which objects the worker
removed, and record each labelled object in the audit log (STATE_DIR/audit.db). The labels
train the net in a learner process (not those the jets may have caused), and each new model
serves the predictions from then on. The jets fire
per [jets] mode: "observe" (the default) never fires, "assist" fires while the trust gate is
open, "active" at every predicted removal (docs/jets.md).

A camera `source` under /dev/ (/dev/videoN, /dev/v4l/by-id/...) or a bare number N is a V4L2
webcam. Anything else (a video file or an image folder, e.g. a scene.toml from `vegbot
simulate`) is played paced at its recorded frame rate and stamped like a live camera, for
trying the daemon without webcams; when the footage ends, the daemon stops (exit 0).

Under systemd (Type=notify) it sends READY=1 once both cameras deliver, WATCHDOG=1 while
frames are being processed, and STATUS= lines; it logs to the journal. It stops cleanly on
SIGTERM or SIGINT. A webcam that stops delivering (unplugged) is reopened by its stable
/dev/v4l/by-id/ or by-path/ name, with backoff, while the other camera goes on; STATUS= and the
journal name it, and objects it missed get no label. A webcam missing at start exits 66; a bad
config exits 78 (not restarted by the unit)."""


class UsageError(VegbotError):
    exit_code = EX_USAGE


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="the live daemon: both cameras, labels, learning, jets (per [jets] mode)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", required=True, help="scene/daemon config (TOML)")
    p.add_argument(
        "--state-dir",
        help="where the audit log lives (default: $STATE_DIRECTORY, which systemd's "
        "StateDirectory= sets)",
    )
    p.add_argument("--events", help="also write the event stream here (JSON lines, as replay)")
    p.set_defaults(func=cmd_run)


def check_unit_grants(io: object, path: str) -> None:
    from daemon.errors import ConfigError
    from firmware_io.config import IoConfig, IoConfigError, check_realtime_grantable

    assert isinstance(io, IoConfig)
    try:
        check_realtime_grantable(io)
    except IoConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def cmd_run(args: argparse.Namespace) -> int:
    from daemon.config import load_config

    # The config is checked before anything else is opened or logged, so a bad one costs one
    # line on stderr and exit 78.
    cfg = load_config(args.config)
    if cfg.io is not None and os.environ.get("INVOCATION_ID"):
        # Started by systemd: this process' RLIMIT_RTPRIO is the unit's LimitRTPRIO=.
        check_unit_grants(cfg.io, args.config)
    state = args.state_dir or os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    if not state:
        raise UsageError("--state-dir is required outside systemd (no $STATE_DIRECTORY)")

    from daemon.runtime.live import run_live
    from daemon.runtime.logsetup import setup_logging

    setup_logging(verbose=getattr(args, "verbose", False))
    return run_live(cfg, Path(state), args.events)
