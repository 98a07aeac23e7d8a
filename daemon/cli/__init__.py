"""The `vegbot` command. Each subcommand is a thin shell over a module that does the work."""

from __future__ import annotations

import os

# FFmpeg inside OpenCV prints its own complaints ("moov atom not found") straight to stderr;
# our one-line error says it better. Must be set before cv2 is first imported.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from daemon.errors import EX_USAGE, VegbotError  # noqa: E402

DESCRIPTION = """\
vegbot learns which items packhouse workers pick off a conveyor belt by watching them with two
cameras (anterior: before the picking area; posterior: after it), then does the picking itself
with air jets.

Start here:
  vegbot demo                                   the closed-loop twin: learn, open the gate, jet
  vegbot simulate --out DIR --minutes 5         render two-camera footage with ground truth
  vegbot replay --config DIR/scene.toml --events ev.jsonl
                                                run the pipeline on recorded footage
  vegbot score --truth DIR/truth.json --events ev.jsonl
                                                Table I (detection) and label accuracy
  vegbot detect --source VIDEO --roi x0,y0,x1,y1 --out annotated.mp4
                                                one camera, for aiming it (commissioning)
  vegbot study --labels rec.npz --events ev.jsonl --set lr=1e-3
                                                re-run the learner on a replay's labels
  vegbot check-config scene.toml                validate a config without running anything
  vegbot curves --truth DIR/truth.json --events ev.jsonl --out curve.png
                                                learning curves (Figs 9-11), runs overlaid
  vegbot sweep --clip DIR --out SWEEPDIR        buffer-size and stride sweeps (Figs 9, 10)
  vegbot errors --truth DIR/truth.json --events ev.jsonl
                                                Table I's errors sorted into kinds
  vegbot run --config vegbot.toml --state-dir DIR
                                                the live daemon under systemd
  vegbot audit hourly --since 7d                the audit log: last, hourly, models, export
  vegbot io status --config vegbot.toml         check the Modbus jet outputs
  vegbot io pulse --config vegbot.toml --lane 0 fire one jet to check the wiring
  vegbot latency --config vegbot.toml --camera anterior --lane 3 --roi X0,Y0,X1,Y1
                                                a camera's stamp latency, from an LED on a coil

Exit codes: 0 ok, 64 usage, 65 bad data, 66 missing input, 69 device unavailable,
74 I/O error, 76 the I/O module refused, 78 bad configuration."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vegbot", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug detail to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from daemon.cli import commands

    commands.add_subcommands(sub)
    from daemon.cli.simulate import add_subcommand as add_simulate

    add_simulate(sub)
    from firmware_io.cli import add_subcommand as add_io

    add_io(sub)
    from daemon.cli.run import add_subcommand as add_run

    add_run(sub)
    from daemon.cli.curves import add_subcommand as add_curves
    from daemon.cli.detection_errors import add_subcommand as add_errors
    from daemon.cli.sweep import add_subcommand as add_sweep

    add_curves(sub)
    add_sweep(sub)
    add_errors(sub)
    from daemon.cli.audit import add_subcommand as add_audit

    add_audit(sub)
    from daemon.cli.study import add_subcommand as add_study

    add_study(sub)
    from daemon.cli.latency import add_subcommand as add_latency

    add_latency(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse has printed its own one-line message
        return EX_USAGE if e.code not in (0, None) else 0
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="vegbot: %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return EX_USAGE
    try:
        return int(args.func(args))
    except VegbotError as e:
        print(f"vegbot: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
