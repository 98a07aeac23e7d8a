"""Subcommands that drive the observer pipeline: replay, score, detect, check-config, demo."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from daemon.config import DIRECTIONS, DetectConfig, TrackConfig, load_config, parse_roi
from daemon.errors import ConfigError


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="run the pipeline on two recorded camera streams",
        description="Run detection, tracking, labelling and online learning on the two "
        "sources of a scene config as fast as the machine allows. Deterministic: the same "
        "footage and config give the same events. Each anterior object gets a prediction "
        "before its label; the learner trains in a process of its own ([learn] in the config; "
        "enabled = false turns it off).",
    )
    p.add_argument("--config", required=True, help="scene.toml (sources are relative to it)")
    p.add_argument("--events", help="write events here (JSON lines)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument(
        "--state-dir",
        help="keep the learner's models and checkpoint here (default: a temporary folder)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue learning from the checkpoint in --state-dir",
    )
    p.add_argument(
        "--after-minute",
        type=float,
        default=10.0,
        help="the summary scores predictions made after this minute of belt (default 10)",
    )
    p.add_argument(
        "--dump-labels",
        metavar="FILE.npz",
        help="keep every crop, label and prediction request the learner got, in order, for "
        "`vegbot study` to re-run the learner on with other settings",
    )
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser(
        "score",
        help="score events against ground truth (Table I, labels, Table II)",
        description="Table I (detection), label accuracy, and Table II (selective "
        "identification from each object's last prediction before its label).",
    )
    p.add_argument("--truth", required=True, help="truth.json from the simulator")
    p.add_argument("--events", required=True, help="events.jsonl from replay")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    p.add_argument(
        "--after-minute",
        type=float,
        default=10.0,
        metavar="M",
        help="Table II: objects entering the anterior view from minute M on (default 10)",
    )
    p.add_argument(
        "--until-minute",
        type=float,
        metavar="M",
        help="Table II: ... and before minute M (default: to the end)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=0.5,
        help="Table II: predict removed when p_remove >= this (default 0.5)",
    )
    p.add_argument(
        "--size",
        metavar="WxH",
        help="image size for the centre-in-view score, where the truth has no width/height",
    )
    p.add_argument(
        "--per-minute",
        action="store_true",
        help="also print label accuracy for each minute of belt (a drifting clock shows here)",
    )
    p.add_argument(
        "--reliability",
        metavar="PNG",
        help="also print the expected calibration error of p_remove against the task and the "
        "worker (objects of Table II's window) and draw the reliability diagram here",
    )
    p.set_defaults(func=cmd_score)

    p = sub.add_parser(
        "detect",
        help="one camera: annotated video + detection events",
        description="Detect and track on one camera's footage or device; writes a "
        "video with the region of interest, boxes and track ids drawn on it.",
    )
    p.add_argument("--source", required=True, help="video file, image folder or /dev/videoN")
    p.add_argument("--roi", help="x0,y0,x1,y1 rectangle or x,y;x,y;x,y;... polygon (pixels)")
    p.add_argument("--out", help="annotated video to write (mp4)")
    p.add_argument("--events", help="detection events to write (JSON lines)")
    p.add_argument("--config", help="take fps, scale, direction and detector settings from here")
    p.add_argument(
        "--camera",
        choices=("anterior", "posterior"),
        default="anterior",
        help="which camera of --config (default anterior)",
    )
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--px-per-cm", type=float, default=5.0, help="image scale on the belt")
    p.add_argument("--direction", choices=DIRECTIONS, default="+x")
    p.add_argument("--min-area-cm2", type=float, help="override the detector's minimum blob area")
    p.add_argument(
        "--no-split",
        action="store_true",
        help="do not split blobs that look like touching objects (printed packets, "
        "anything of many colours or with a waist; the split is tuned for produce)",
    )
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser("check-config", help="validate a config file")
    p.add_argument("file")
    p.set_defaults(func=cmd_check_config)

    p = sub.add_parser(
        "demo",
        help="the closed-loop twin: learn, earn the trust gate, let the jets take over",
        description="A simulated belt rendered live for both cameras, with a worker removing "
        "one kind and air jets on a simulated Modbus I/O module. The whole pipeline runs on it "
        "in real time (detection, tracking, labels, online learning, ONNX inference, the trust "
        "gate, the jet schedule): the gate stays closed while the model learns, opens once it "
        "has proven itself against the worker, the jets take over and the worker's picks drop; "
        "then the worker is told to pick another kind and the gate closes again. About 6 "
        "minutes; needs no hardware and no arguments. The I/O process asks for SCHED_FIFO 10 "
        "(as the systemd unit grants it) and the simulated module for 20; where refused, one "
        "line says so and it runs without. --replay instead simulates footage, "
        "replays it flat out, prints the scores and writes a learning curve.",
    )
    p.add_argument("--minutes", type=float, default=None,
                   help="belt minutes at most (twin: 10; --replay: the clip, 2)")
    p.add_argument("--seed", type=int, default=None, help="(twin: 0; --replay: 1)")
    p.add_argument("--replay", action="store_true",
                   help="the older demo: simulate footage, replay, score, draw the curve")
    p.add_argument("--change-after-open-s", type=float, default=90.0,
                   help="twin: how long the jets run before the worker's task changes")
    p.add_argument("--keep", help="--replay: keep the footage and events in this folder")
    p.add_argument(
        "--curve",
        default="vegbot-demo-curve.png",
        help="--replay: where to write the learning curve (default: ./vegbot-demo-curve.png)",
    )
    p.set_defaults(func=cmd_demo)


def cmd_replay(args: argparse.Namespace) -> int:
    from daemon.runtime.replay import run_replay

    cfg = load_config(args.config)
    if args.resume and not args.state_dir:
        raise ConfigError("--resume needs --state-dir (where the checkpoint is)")
    if args.dump_labels and (args.resume or not cfg.learn.enabled):
        raise ConfigError("--dump-labels needs a fresh learner: [learn] enabled, no --resume")
    summary = run_replay(
        cfg,
        args.events,
        progress=not args.quiet,
        state_dir=Path(args.state_dir) if args.state_dir else None,
        resume=args.resume,
        after_minute=args.after_minute,
        record=Path(args.dump_labels) if args.dump_labels else None,
    )
    if not args.quiet:
        print("\n".join(summary.lines()))
    return 0


def cmd_score(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from daemon.evaluate.score import label_minutes, score
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events

    if args.after_minute < 0:
        raise ConfigError(f"--after-minute must be 0 or more, not {args.after_minute:g}")
    if args.until_minute is not None and args.until_minute <= args.after_minute:
        raise ConfigError(
            f"--until-minute ({args.until_minute:g}) must be after --after-minute "
            f"({args.after_minute:g})"
        )
    if not 0.0 <= args.threshold <= 1.0:
        raise ConfigError(f"--threshold must be between 0 and 1, not {args.threshold:g}")
    truth, events = load_truth(args.truth), read_events(args.events)
    result = score(
        truth,
        events,
        after_minute=args.after_minute,
        until_minute=args.until_minute,
        threshold=args.threshold,
        size=_size(args.size),
    )
    minutes = label_minutes(truth, events) if args.per_minute else []
    if args.json:
        d = result.as_dict()
        if args.per_minute:
            d["label_minutes"] = [{**asdict(m), "accuracy": m.accuracy} for m in minutes]
        print(json.dumps(d, indent=2))
    else:
        print("\n".join(result.lines()))
        for i, m in enumerate(minutes):
            print(
                f"  minute {i:>3}: {100 * m.accuracy:6.2f}% of {m.judged} objects "
                f"({m.unlabelled} unlabelled, {m.spurious} labels on non-objects)"
            )
    if args.reliability:
        _reliability(truth, events, args)
    return 0


def _size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
        raise ConfigError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 640x480), not {text!r}")
    return int(w), int(h)


def _reliability(truth: object, events: list[dict[str, object]], args: argparse.Namespace) -> None:
    from daemon.evaluate import calibration
    from daemon.evaluate.score import object_records

    records = [r for r in object_records(truth, events)  # type: ignore[arg-type]
               if args.until_minute is None or r.t_enter < 60.0 * args.until_minute]
    curves = {a: calibration.of_records(records, args.after_minute, a) for a in ("task", "worker")}
    calibration.write_reliability(curves, args.reliability)
    print(f"Calibration of p_remove, objects entering from minute {args.after_minute:g} "
          f"(reliability diagram: {args.reliability})")
    for name, c in curves.items():
        print("\n".join(calibration.lines(c, f"against the {name}")))


def cmd_detect(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from daemon.cli.detect import SingleCamera, run_detect

    roi = _roi_arg(args.roi) if args.roi else None
    if args.config:
        cfg = load_config(args.config)
        camcfg = getattr(cfg.cameras, args.camera)
        cam = SingleCamera(
            args.source,
            cfg.cameras.fps,
            cfg.cameras.px_per_cm,
            cfg.belt.direction,
            cfg.belt.speed_cm_s,
            roi or camcfg.roi,
            cfg.detect,
            cfg.track,
            args.camera,
        )
    else:
        if args.fps <= 0 or args.px_per_cm <= 0:
            raise ConfigError("--fps and --px-per-cm must be greater than 0")
        cam = SingleCamera(
            args.source,
            args.fps,
            args.px_per_cm,
            args.direction,
            50.0,
            roi,
            DetectConfig(),
            TrackConfig(),
            args.camera,
        )
    if args.min_area_cm2 is not None:
        cam = replace(cam, detect=replace(cam.detect, min_area_cm2=args.min_area_cm2))
    if args.no_split:
        cam = replace(cam, detect=replace(cam.detect, split_touching=False))
    summary = run_detect(cam, args.out, args.events)
    print("\n".join(summary.lines()))
    return 0


def _roi_arg(text: str) -> tuple[tuple[int, int], ...] | None:
    try:
        if ";" in text:
            value: list = [[int(c) for c in p.split(",")] for p in text.split(";") if p.strip()]
        else:
            value = [int(c) for c in text.split(",")]
    except ValueError:
        raise ConfigError(f"--roi: {text!r} is not x0,y0,x1,y1 or x,y;x,y;x,y") from None
    return parse_roi(value, "--roi")


def cmd_check_config(args: argparse.Namespace) -> int:
    cfg = load_config(args.file)
    print(
        f"{args.file}: ok (belt {cfg.belt.speed_cm_s:g} cm/s {cfg.belt.direction}, cameras "
        f"{cfg.cameras.distance_cm:g} cm apart at {cfg.cameras.px_per_cm:g} px/cm, "
        f"{cfg.cameras.fps:g} fps)"
    )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    if not args.replay:
        return _demo_twin(args)
    args.minutes = 2.0 if args.minutes is None else args.minutes
    args.seed = 1 if args.seed is None else args.seed
    return _demo_replay(args)


def _demo_twin(args: argparse.Namespace) -> int:
    import logging

    from daemon.sim.loop import LoopOptions, run_loop

    opts = LoopOptions(minutes=10.0 if args.minutes is None else args.minutes,
                       seed=0 if args.seed is None else args.seed,
                       change_after_open_s=args.change_after_open_s)
    if not (opts.minutes > 0 and opts.change_after_open_s >= 0):
        raise ConfigError("demo: --minutes must be > 0 and --change-after-open-s >= 0")
    # The story lines below say what the gate does; its own warnings would say it twice.
    logging.getLogger("vegbot.jets").setLevel(logging.ERROR)
    print(f"A belt at 50 cm/s, rendered live for both cameras ({opts.width}x{opts.height}, "
          f"{opts.fps:g} fps); the worker removes kind {opts.task} (tomatoes) and errs "
          f"{100 * opts.worker_error:g} %; jets at {opts.jet_cm:g} cm on a simulated Modbus "
          f"module, [jets] mode = \"assist\". The model learns from the worker; the jets "
          "fire only once the trust gate opens. Real time, about 6 minutes.", flush=True)
    with tempfile.TemporaryDirectory(prefix="vegbot-demo-") as tmp:
        result = run_loop(opts, Path(tmp), say=lambda line: print(line, flush=True))
    print("\n".join(result.report()))
    return 0


def _demo_replay(args: argparse.Namespace) -> int:
    from daemon.evaluate.curves import write_curve
    from daemon.evaluate.score import object_records, score
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events
    from daemon.runtime.replay import run_replay
    from daemon.sim.scenario import SimOptions, simulate

    with tempfile.TemporaryDirectory(prefix="vegbot-demo-") as tmp:
        folder = Path(args.keep) if args.keep else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print(f"Simulating {args.minutes:g} minutes of belt (worker removes kind 1) ...")
        sim = simulate(folder, SimOptions(minutes=args.minutes, seed=args.seed, task=1))
        print(f"  {sim.objects} objects, {sim.removed} removed by the worker")
        print("Watching it with both cameras ...")
        cfg = load_config(folder / "scene.toml")
        events = folder / "events.jsonl"
        after = args.minutes / 2
        summary = run_replay(cfg, events, progress=sys.stderr.isatty(), after_minute=after)
        print("\n".join("  " + line for line in summary.lines()))
        truth, stream = load_truth(folder / "truth.json"), read_events(events)
        result = score(truth, stream, after_minute=after)
        print("\n".join(result.lines()))
        curve = write_curve(
            {"learner": object_records(truth, stream)},
            args.curve,
            f"vegbot demo: {args.minutes:g} min, seed {args.seed}, worker removes kind 1",
            window_s=20.0,
            metric="accuracy",
        )
        print(f"Learning curve (moving accuracy against the worker): {curve}")
        if args.keep:
            print(f"Footage, truth and events are in {folder}")
    return 0
