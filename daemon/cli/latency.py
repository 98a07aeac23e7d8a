"""`vegbot latency`: measure a camera's stamp latency with a light on a jet coil.

Commissioning, with the daemon stopped: wire an LED (or the valve's indicator) to a spare
transistor output of the I/O module, put it in the camera's view where the belt's objects pass,
and run

    vegbot latency --config vegbot.toml --camera anterior --lane 3 --roi 300,200,320,220

The coil is switched at random phases against the camera's frames; the command prints the
latency to set as `[cameras.anterior] latency_ms` (daemon/sources/latency.py says how).
"""

from __future__ import annotations

import argparse
import math
import random
import threading
import time
from typing import Any

import numpy as np

from daemon.config import Config, load_config
from daemon.errors import ConfigError, DeviceUnavailable, SourceError
from daemon.sources.capture import clock_origin
from daemon.sources.latency import LatencyEstimate, estimate_latency
from daemon.sources.source import FrameSource

SETTLE_S = 1.0  # frames before the first edge: the camera's exposure control settles
FRAME_WAIT_S = 2.0  # a camera silent this long is stuck or gone
TAIL_S = 0.3  # frames after the last edge, to see it


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "latency",
        help="measure a camera's stamp latency with an LED on a jet coil",
        description="Switch a coil whose light the camera sees, at random phases against its "
        "frames, and print how much later than the middle of its exposure the camera stamps "
        "a frame: the value for [cameras.NAME] latency_ms. Stop the daemon first.",
    )
    p.add_argument("--config", required=True, help="vegbot.toml with [io] and the camera")
    p.add_argument("--camera", choices=("anterior", "posterior"), required=True)
    p.add_argument("--lane", type=int, required=True, help="the [io] lane the light is on")
    p.add_argument("--roi", required=True, metavar="X0,Y0,X1,Y1",
                   help="the light's box in the camera's pixels")
    p.add_argument("--edges", type=int, default=60, help="coil edges to time (default 60)")
    p.add_argument("--on-ms", type=float, default=200.0,
                   help="how long the light stays on (and at least as long off); more than "
                   "twice the latency (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the edges' random phases")
    p.set_defaults(func=cmd_latency)


def cmd_latency(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    roi = parse_box(args.roi)
    if args.edges < 10:
        raise ConfigError(f"--edges {args.edges}: at least 10 are needed")
    io = _io_config(cfg)
    if not 0 <= args.lane < len(io.lanes):
        raise ConfigError(f"--lane {args.lane}: no such lane; io.lanes has 0..{len(io.lanes) - 1}")
    _check_on_ms(args.on_ms, cfg.cameras.fps, io)
    cam = getattr(cfg.cameras, args.camera)
    source_name = cfg.resolve_source(cam.source)
    if not (source_name.startswith("/dev/") or source_name.isdigit()):
        raise ConfigError(f"cameras.{args.camera}.source: {source_name} is no camera; a "
                          "recording's stamps are what they are")
    from daemon.sources.source import V4L2Source
    from firmware_io.outputs import open_outputs

    # Latency 0: the stamps as the driver gives them, whatever the config says now.
    source = V4L2Source(source_name, cfg.cameras.fps)
    watcher: _LightWatcher | None = None
    try:
        outputs = open_outputs(io)
        try:
            watcher = _LightWatcher(source, roi)
            est, _ = measure_latency(watcher, outputs, args.lane, edges=args.edges,
                                     on_s=args.on_ms / 1000, fps=cfg.cameras.fps,
                                     seed=args.seed, target=io.target())
        finally:
            outputs.close()
    finally:
        # A camera stuck inside grab() keeps its thread: releasing the capture under it is
        # not safe in OpenCV, and the thread (a daemon) ends with the process.
        if watcher is None or not watcher.alive():
            source.close()
    print(est.line(args.camera))
    if cam.latency_ms:
        print(f"(the config has latency_ms = {cam.latency_ms:g} now)")
    return 0


def _check_on_ms(on_ms: float, fps: float, io: Any) -> None:
    """The widest pulse (on_ms plus a frame period) within io.max_on_ms, and the busiest duty
    window within io.max_duty: a pulse the writer cuts short or refuses ends at no planned edge."""
    widest = (on_ms + 1000 / fps) / 1000
    if not math.isfinite(on_ms) or on_ms <= 0 or widest * 1000 > io.max_on_ms:
        raise ConfigError(f"--on-ms {on_ms:g}: with a frame period added it must stay "
                          f"within io.max_on_ms ({io.max_on_ms:g})")
    spacing = 3 * on_ms / 1000  # pulse starts are at least this far apart (measure_latency)
    window = io.duty_window_s
    busiest = (math.floor(window / spacing) + 1) * widest
    if min(busiest, window) > io.max_duty * window:
        raise ConfigError(f"--on-ms {on_ms:g}: its pulses could use {busiest / window:.0%} of "
                          f"a {window:g} s window, over io.max_duty ({io.max_duty:g})")


def parse_box(text: str) -> tuple[int, int, int, int]:
    try:
        x0, y0, x1, y1 = (int(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--roi {text!r}: expected X0,Y0,X1,Y1 in integer pixels") from None
    if not (0 <= x0 < x1 and 0 <= y0 < y1):
        raise ConfigError(f"--roi {text!r}: needs 0 <= X0 < X1 and 0 <= Y0 < Y1")
    return x0, y0, x1, y1


def _io_config(cfg: Config) -> Any:
    if cfg.io is None or cfg.io.backend == "dry-run":
        raise ConfigError(f"{cfg.path}: io.backend: the dry-run backend drives no coil; the "
                          "light needs the module's ([io] backend = \"tcp\" or \"rtu\")")
    return cfg.io


def measure_latency(
    watcher: _LightWatcher, outputs: Any, lane: int, *, edges: int, on_s: float, fps: float,
    seed: int = 0, target: str = "the I/O module",
) -> tuple[LatencyEstimate, list[tuple[float, bool]]]:
    """Pulse `lane` edges // 2 times (on for on_s, off for 2 on_s, each plus a random part of
    a frame period, so the edges fall at every phase of the camera's frames) and estimate the
    latency from the frames the watcher reads (stamped on time.monotonic(), as V4L2Source
    is). Returns the estimate and the edges as planned (time.monotonic() s, on after it)."""
    if not outputs.wait_ready(5.0):
        raise DeviceUnavailable(f"{target}: not ready: {outputs.health().get('last_error')}")
    watcher.start()
    try:
        if not watcher.first.wait(FRAME_WAIT_S):
            raise SourceError(f"{watcher.source.name}: no frame in {FRAME_WAIT_S:g} s")
        if watcher.error is not None:  # before any pulse: a bad --roi fires nothing
            raise watcher.error
        rng = random.Random(seed)
        t = time.monotonic() + SETTLE_S
        planned: list[tuple[float, bool]] = []
        for _ in range(edges // 2):
            # Both edges of a pulse at phases of their own: a width of whole frame periods
            # would put the off-edge where the on-edge was and halve what the edges sample.
            width = on_s + rng.uniform(0, 1 / fps)
            outputs.pulse(lane, width * 1000, at=t)
            planned += [(t, True), (t + width, False)]
            t += width + 2 * on_s + rng.uniform(0, 1 / fps)
        end = planned[-1][0] + TAIL_S
        while time.monotonic() < end and watcher.error is None:
            if time.monotonic() - watcher.last_frame_at > FRAME_WAIT_S:
                raise SourceError(f"{watcher.source.name}: no frame for {FRAME_WAIT_S:g} s")
            time.sleep(0.05)
        idle = outputs.wait_idle(1.0)
    finally:
        watcher.stop()
    if watcher.error is not None:
        raise watcher.error
    h = outputs.health()
    if not idle or not h.get("writer_alive", True) or not h.get("connected", True):
        raise DeviceUnavailable(f"{target}: the writer lost the module during the measurement: "
                                f"{h.get('last_error') or 'no answer'}")
    bad = {k: h.get(k) for k in ("late_skipped", "failed_writes", "duty_limited", "forced_off")}
    if any(bad.values()):
        raise DeviceUnavailable(f"{target}: lane {lane}'s edges were not all switched as planned "
                                f"({', '.join(f'{v} {k}' for k, v in bad.items() if v)})")
    return estimate_latency(planned, watcher.frames), planned


class _LightWatcher:
    """A thread reading frames: each one's stamp (time.monotonic() s) and the box's mean grey."""

    def __init__(self, source: FrameSource, roi: tuple[int, int, int, int]) -> None:
        self.source = source
        self.roi = roi
        self.frames: list[tuple[float, float]] = []
        self.last_frame_at = time.monotonic()
        self.first = threading.Event()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="latency-frames", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        origin = clock_origin(self.source) or 0.0
        x0, y0, x1, y1 = self.roi
        try:
            for frame in self.source:
                box = frame.image[y0:y1, x0:x1]
                if box.size == 0:
                    h, w = frame.image.shape[:2]
                    raise ConfigError(f"--roi {x0},{y0},{x1},{y1}: outside the {w}x{h} image")
                self.frames.append((origin + frame.t, float(np.mean(box))))
                self.last_frame_at = time.monotonic()
                self.first.set()
                if self._stop.is_set():
                    return
        except BaseException as e:  # noqa: BLE001 (handed to the caller's thread)
            self.error = e
            self.first.set()
