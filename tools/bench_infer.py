"""Inference latency per object: one track's crops through ONNX Runtime, p50 and p99, while the
learner trains in its own process (as live), and the learner's step time beside it.

    .venv/bin/python tools/bench_infer.py --core 0 --trainer-core 1 [--config scene.toml]
        [--paper] [--objects 2000] [--crops 8] [--no-training]

--core pins inference to one core, --trainer-core the learner process (as live, where the
learner has its own process); the same core for both measures them sharing one."""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import LearnConfig, load_config

PAPER = {"input_size": 64, "kernel": 5, "conv1": 32, "conv2": 64, "fc": 384}


def _train_forever(cfg: LearnConfig, state: str, stop: Any, steps: Any, core: int | None) -> None:
    from daemon.learn.trainer import Trainer

    if core is not None:
        os.sched_setaffinity(0, {core})

    trainer = Trainer(cfg, Path(state))
    rng = np.random.default_rng(0)
    size = cfg.input_size
    for f in range(200):
        trainer.add(f, f % 7 == 0, rng.integers(0, 255, (8, size, size, 3), dtype=np.uint8))
    while not stop.is_set():
        trainer.step(200)
        with steps.get_lock():
            steps.value += 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", help="take [learn] from this config (default: the defaults)")
    ap.add_argument("--paper", action="store_true", help="the paper-size net (conv 32/64 5x5, "
                    "fc 384, 64x64)")
    ap.add_argument("--objects", type=int, default=2000)
    ap.add_argument("--crops", type=int, default=8, help="crops per track (config per_track)")
    ap.add_argument("--no-training", action="store_true", help="no trainer running beside")
    ap.add_argument("--core", type=int, help="pin inference to this core")
    ap.add_argument("--trainer-core", type=int, help="pin the trainer process to this core")
    args = ap.parse_args()

    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    cfg = load_config(args.config).learn if args.config else LearnConfig()
    if args.paper:
        cfg = replace(cfg, **PAPER)
    from daemon.learn.trainer import Trainer
    from daemon.serve.infer import Predictor
    from daemon.serve.modelstore import ModelStore

    with tempfile.TemporaryDirectory() as tmp:
        exporter = Trainer(cfg, Path(tmp) / "export")
        rng = np.random.default_rng(1)
        size = cfg.input_size
        exporter.add(0, True, rng.integers(0, 255, (8, size, size, 3), dtype=np.uint8))
        exporter.step(0)
        exporter.export()
        predictor = Predictor(ModelStore(Path(tmp) / "export" / "models"), cfg.infer_threads)
        predictor.refresh()

        ctx = mp.get_context("spawn")
        stop, steps = ctx.Event(), ctx.Value("i", 0)
        trainer = None
        if not args.no_training:
            trainer = ctx.Process(
                target=_train_forever, args=(cfg, tmp, stop, steps, args.trainer_core)
            )
            trainer.start()
            while steps.value < 3:  # the trainer is warm
                time.sleep(0.05)
        batches = [rng.integers(0, 255, (args.crops, size, size, 3), dtype=np.uint8)
                   for _ in range(16)]
        for b in batches:
            predictor.predict(b)
        lat = []
        s0, t0 = steps.value, time.perf_counter()
        for i in range(args.objects):
            a = time.perf_counter()
            predictor.predict(batches[i % len(batches)])
            lat.append(time.perf_counter() - a)
            time.sleep(0.002)  # objects arrive apart; back-to-back calls would hide cache misses
        wall = time.perf_counter() - t0
        trained = steps.value - s0
        stop.set()
        if trainer is not None:
            trainer.join()

    lat_ms = np.array(lat) * 1000
    shape = f"{cfg.input_size}x{cfg.input_size}, conv {cfg.conv1}/{cfg.conv2} {cfg.kernel}x" \
            f"{cfg.kernel}, fc {cfg.fc}"
    print(f"net            {shape}")
    print(f"objects        {args.objects} x {args.crops} crops, {cfg.infer_threads} ORT thread(s)")
    print(f"latency        p50 {np.percentile(lat_ms, 50):.3f} ms, p99 "
          f"{np.percentile(lat_ms, 99):.3f} ms, max {lat_ms.max():.3f} ms per object")
    if trainer is not None:
        print(f"training beside {trained / wall:.1f} steps/s "
              f"({1000 * wall / max(trained, 1):.0f} ms per step of {cfg.batch})")
    else:
        print("training beside none")
    print(f"mean           {statistics.fmean(lat_ms):.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
