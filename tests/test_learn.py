"""The learner on its own: training memory, convergence, export parity, refused models, resume."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from daemon.config import LearnConfig
from daemon.learn.memory import TrainingMemory
from daemon.learn.trainer import CheckpointError, Trainer
from daemon.serve.infer import Predictor
from daemon.serve.modelstore import ModelStore
from daemon.serve.preprocess import to_nchw

SIZE = 32


def small_cfg(**kw: object) -> LearnConfig:
    return replace(LearnConfig(), input_size=SIZE, conv1=8, conv2=16, fc=32, **kw)


def produce(rng: np.random.Generator, n: int, spotted: bool) -> np.ndarray:
    """Round orange 'fruit' on black; the removed class carries a dark spot somewhere on it."""
    yy, xx = np.mgrid[:SIZE, :SIZE]
    out = np.zeros((n, SIZE, SIZE, 3), np.uint8)
    for i in range(n):
        r = rng.uniform(9, 14)
        cx, cy = rng.uniform(13, 19, 2)
        body = (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        colour = np.array([40, 140, 230]) + rng.integers(-20, 20, 3)
        img = np.where(body[..., None], colour, 0)
        if spotted:
            a = rng.uniform(0, 2 * np.pi)
            sx, sy = cx + 0.5 * r * np.cos(a), cy + 0.5 * r * np.sin(a)
            spot = ((xx - sx) ** 2 + (yy - sy) ** 2 <= 9) & body
            img = np.where(spot[..., None], np.array([20, 40, 60]), img)
        out[i] = np.clip(img + rng.normal(0, 6, img.shape), 0, 255)
    return out


def test_buffer_keeps_only_the_last_iota_frames() -> None:
    mem = TrainingMemory(buffer_frames=100, per_class=0, recent_fraction=1.0)
    crops = np.zeros((2, SIZE, SIZE, 3), np.uint8)
    mem.add(10, False, crops)
    mem.add(60, True, crops)
    mem.advance(109)
    assert [s.frame for s in mem.recent] == [10, 60]
    mem.advance(110)
    assert [s.frame for s in mem.recent] == [60]
    mem.advance(160)
    assert not mem.recent and not mem.ready()


def test_batches_are_class_balanced_from_memory() -> None:
    mem = TrainingMemory(buffer_frames=10, per_class=50, recent_fraction=0.5)
    rng = np.random.default_rng(0)
    for f in range(20):  # one removed object in ten, like the belt
        mem.add(f * 20, f % 10 == 0, np.zeros((4, SIZE, SIZE, 3), np.uint8))
    mem.advance(1000)  # the recent buffer is empty now; the memory remains
    _, labels = mem.batch(32, rng)
    assert len(labels) == 32 and labels.sum() == 16


def test_paper_buffer_alone_follows_the_label_mix() -> None:
    mem = TrainingMemory(buffer_frames=1000, per_class=0, recent_fraction=0.5)
    mem.add(1, False, np.zeros((6, SIZE, SIZE, 3), np.uint8))
    mem.add(2, True, np.full((2, SIZE, SIZE, 3), 255, np.uint8))
    images, labels = mem.batch(400, np.random.default_rng(1))
    assert 60 < labels.sum() < 140  # about a quarter
    assert np.all(images[labels == 1] == 255) and np.all(images[labels == 0] == 0)


def test_the_default_memory_keeps_a_rare_class_in_every_batch() -> None:
    """At the defaults a batch is half each class whatever the belt brought lately: one defect
    among hundreds of sound objects, with the iota buffer full of sound ones, still fills half of
    every batch, and the sound memory holds its newest crops only."""
    cfg = LearnConfig()
    mem = TrainingMemory(cfg.buffer_frames, cfg.memory_per_class, cfg.recent_fraction)
    mem.add(0, True, np.full((8, SIZE, SIZE, 3), 255, np.uint8))
    n_kept = cfg.memory_per_class // 8 + 50  # more sound crops than the memory holds
    for i in range(n_kept):
        mem.add(20 + 2 * i, False, np.full((8, SIZE, SIZE, 3), i % 250, np.uint8))
    assert len(mem.recent) == cfg.buffer_frames // 2  # the buffer is all sound objects now
    rng = np.random.default_rng(0)
    for _ in range(20):
        images, labels = mem.batch(cfg.batch, rng)
        assert len(labels) == cfg.batch and 2 * int(labels.sum()) == cfg.batch
        assert np.all(images[labels == 1] == 255)
    kept, removed = mem.class_arrays()
    assert removed is not None and len(removed) == 8
    assert kept is not None and len(kept) == cfg.memory_per_class
    assert kept[0, 0, 0, 0] == (n_kept - cfg.memory_per_class // 8) % 250  # the oldest went


def test_learner_converges_on_a_small_synthetic_set(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    trainer = Trainer(small_cfg(lr=1e-3, buffer_frames=50), tmp_path)
    for f in range(60):  # one object labelled every 5 frames, one in five spotted
        trainer.add(5 * f, f % 5 == 0, produce(rng, 8, f % 5 == 0))
    for _ in range(250):
        trainer.step(300)
    test_x = np.concatenate([produce(rng, 100, False), produce(rng, 100, True)])
    truth = np.r_[np.zeros(100), np.ones(100)]
    trainer.net.eval()
    with torch.no_grad():
        said = trainer.net(torch.from_numpy(to_nchw(test_x))).argmax(1).numpy()
    accuracy = float((said == truth).mean())
    recall = float(said[100:].mean())
    assert accuracy >= 0.95, accuracy
    assert recall >= 0.95, recall


def trained(tmp_path: Path, steps: int = 5, **kw: object) -> Trainer:
    rng = np.random.default_rng(0)
    trainer = Trainer(small_cfg(**kw), tmp_path)
    for f in range(6):
        trainer.add(f, f % 2 == 0, produce(rng, 8, f % 2 == 0))
    for _ in range(steps):
        trainer.step(6)
    return trainer


def test_export_matches_torch_and_serves(tmp_path: Path) -> None:
    trainer = trained(tmp_path)
    manifest = trainer.export()
    assert manifest.version == 1 and manifest.step == 5
    assert manifest.parity < 1e-4
    crops = produce(np.random.default_rng(9), 8, True)
    served = trainer.exportable().eval()
    with torch.no_grad():
        p_torch = torch.softmax(served(torch.from_numpy(to_nchw(crops))), 1)[:, 1].mean()
    predictor = Predictor(ModelStore(tmp_path / "models"))
    predictor.refresh()
    got = predictor.predict(crops)
    assert got.model == 1
    assert abs(got.p_remove - float(p_torch)) < 1e-5


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip-a-byte"])
def test_a_damaged_model_is_refused_and_the_previous_one_kept(
    tmp_path: Path, damage: str, caplog: pytest.LogCaptureFixture
) -> None:
    trainer = trained(tmp_path)
    trainer.export()
    store = ModelStore(tmp_path / "models")
    predictor = Predictor(store)
    predictor.refresh()
    crops = produce(np.random.default_rng(2), 4, False)
    before = predictor.predict(crops)
    trainer.step(6)
    m2 = trainer.export()
    path = store.root / m2.file
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\x00not a model" * (len(data) // 12))
    else:
        path.write_bytes(data[:1000] + bytes([data[1000] ^ 0xFF]) + data[1001:])
    with caplog.at_level(logging.ERROR, logger="vegbot.infer"):
        predictor.refresh()
    assert predictor.version == 1
    assert predictor.predict(crops) == before
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "model 2 refused" in errors[0] and m2.file in errors[0]
    predictor.refresh()  # a refused version is not retried (nor logged again)
    assert len([r for r in caplog.records if r.levelno >= logging.ERROR]) == 1


def test_a_model_without_its_manifest_is_not_published(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    store.model_path(1).write_bytes(b"half-published")
    assert store.current() is None
    predictor = Predictor(store)
    predictor.refresh()
    assert predictor.predict(np.zeros((1, SIZE, SIZE, 3), np.uint8)).model == 0


def test_resume_continues_exactly_where_it_stopped(tmp_path: Path) -> None:
    straight = trained(tmp_path / "a", steps=10)
    for _ in range(10):
        straight.step(6)

    first = trained(tmp_path / "b", steps=10)
    first.export()
    first.save_checkpoint()
    second = Trainer(small_cfg(), tmp_path / "b")
    assert second.load_checkpoint()
    assert (second.step_count, second.version) == (10, 1)
    for _ in range(10):
        second.step(6)
    for a, b in zip(straight.net.state_dict().values(), second.net.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)
    assert second.export().version == 2
    for a, b in zip(straight.exportable().state_dict().values(),
                    second.exportable().state_dict().values(), strict=True):
        assert torch.equal(a, b)  # the served average resumes too


def test_a_resumed_learner_steps_at_the_configs_rate_not_the_checkpoints(
        tmp_path: Path) -> None:
    """A checkpoint written under lr 1e-4 resumed under 1e-3 steps as 1e-3 does: the optimiser
    state carries over, its settings do not."""
    old = trained(tmp_path / "a", steps=10)  # small_cfg(): the default lr
    old.save_checkpoint()
    slow = replace(small_cfg(), lr=1e-4)
    assert small_cfg().lr != slow.lr
    resumed = Trainer(slow, tmp_path / "a")
    assert resumed.load_checkpoint()
    assert [g["lr"] for g in resumed.optimiser.param_groups] == [slow.lr]
    assert resumed.optimiser.state_dict()["state"].keys() == old.optimiser.state_dict()[
        "state"].keys()
    w0 = [p.detach().clone() for p in resumed.net.parameters()]
    resumed.step(6)
    moved = max(float((p.detach() - q).abs().max()) for p, q in zip(resumed.net.parameters(), w0,
                                                           strict=True))
    # RMSProp moves a weight by about lr per step: 1e-4 here, not the checkpoint's 1e-3
    assert moved < 5 * slow.lr


def test_served_weights_average_out_a_burst_of_wrong_labels(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    trainer = Trainer(small_cfg(lr=1e-3, average_decay=0.99), tmp_path)
    for f in range(40):
        trainer.add(5 * f, f % 5 == 0, produce(rng, 8, f % 5 == 0))
    for _ in range(300):
        trainer.step(200)
    before = trainer.exportable().eval()
    clean = produce(rng, 64, False)
    for f in range(3):  # the worker takes three clean ones in a row
        trainer.add(205 + f, True, clean[8 * f : 8 * f + 8])
    for _ in range(20):
        trainer.step(210)
    x = torch.from_numpy(to_nchw(clean[24:]))
    with torch.no_grad():
        raw = torch.softmax(trainer.net.eval()(x), 1)[:, 1].mean()
        served = torch.softmax(trainer.exportable().eval()(x), 1)[:, 1].mean()
        was = torch.softmax(before(x), 1)[:, 1].mean()
    assert served - was < 0.5 * (raw - was), (float(was), float(served), float(raw))


def test_a_checkpoint_for_another_net_is_refused(tmp_path: Path) -> None:
    trained(tmp_path).save_checkpoint()
    other = Trainer(replace(small_cfg(), conv1=12), tmp_path)
    with pytest.raises(CheckpointError, match="conv1"):
        other.load_checkpoint()


CHECKPOINT_WRITER = """
import sys
from dataclasses import replace
from pathlib import Path
import numpy as np
from daemon.config import LearnConfig
from daemon.learn.trainer import CheckpointError, Trainer

cfg = replace(LearnConfig(), input_size=32, conv1=8, conv2=16, fc=32, memory_per_class=20000)
trainer = Trainer(cfg, Path(sys.argv[1]))
rng = np.random.default_rng(0)
for f in range(400):  # a memory of ~10 MB makes each checkpoint take a while to write
    trainer.add(f, f % 2 == 0, rng.integers(0, 255, (8, 32, 32, 3), dtype=np.uint8))
while True:
    trainer.step(400)
    trainer.save_checkpoint()
    print(trainer.step_count, flush=True)
"""


def test_kill_9_during_a_checkpoint_write_leaves_the_previous_one(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "writer.py"
    script.write_text(CHECKPOINT_WRITER)
    state = tmp_path / "state"
    proc = subprocess.Popen(
        [sys.executable, str(script), str(state)], stdout=subprocess.PIPE, text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    try:
        assert proc.stdout is not None
        completed = int(proc.stdout.readline())  # one checkpoint is whole on disk
        deadline = time.monotonic() + 60
        while not list(state.glob(".*.pt.tmp*")):  # the next one is being written
            assert time.monotonic() < deadline and proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert list(state.glob(".*.pt.tmp*")), "the kill came between writes"
    cfg = replace(small_cfg(), memory_per_class=20000)
    resumed = Trainer(cfg, state)
    assert resumed.load_checkpoint()
    assert resumed.step_count >= completed
    assert len(resumed.memory.classes[0]) + len(resumed.memory.classes[1]) == 3200
    assert not list(state.glob(".*.pt.tmp*"))  # the leftover is cleared on start


def test_served_model_is_calibrated_to_the_belts_class_mix(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    trainer = Trainer(
        small_cfg(memory_per_class=500, recent_fraction=0.0, average_decay=0.0), tmp_path
    )
    for f in range(100):  # 10 % removed on the belt; the batches are drawn half and half
        trainer.add(f, f % 10 == 0, produce(rng, 4, f % 10 == 0))
    for _ in range(20):
        trainer.step(100)
    assert trainer.prior_shift() == pytest.approx(np.log(0.1 / 0.9) - 0.0, abs=0.3)
    crops = produce(rng, 8, False)
    x = torch.from_numpy(to_nchw(crops))
    trainer.net.eval()
    with torch.no_grad():
        raw = trainer.net(x)
        served = trainer.exportable()(x)
    # Only the removed logit moves, by exactly the shift.
    assert torch.allclose(served[:, 0], raw[:, 0])
    assert torch.allclose(served[:, 1] - raw[:, 1], torch.full((8,), trainer.prior_shift()))
    off = Trainer(small_cfg(calibrate=False), tmp_path / "off")
    off.add(0, True, crops)
    off.step(0)
    assert off.prior_shift() == 0.0


def test_live_learner_sets_a_bad_checkpoint_aside_and_starts_afresh(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from daemon.learn.process import LearnerProcess

    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with caplog.at_level(logging.ERROR, logger="vegbot.learn"):
        learner = LearnerProcess(small_cfg(), tmp_path, 30.0, resume=True, deterministic=False)
        learner.close()
    aside = list(tmp_path.glob("checkpoint.pt.bad-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == b"not a checkpoint"
    assert any("learning starts afresh" in r.getMessage() for r in caplog.records)
    assert (tmp_path / "checkpoint.pt").exists()  # the fresh learner's own, written at close


def test_a_tracks_crops_combine_as_mean_log_odds_or_worst_crop(tmp_path: Path) -> None:
    trainer = trained(tmp_path)
    trainer.export()
    crops = np.concatenate([produce(np.random.default_rng(3), 3, True),
                            produce(np.random.default_rng(4), 3, False)])
    served = trainer.exportable().eval()
    with torch.no_grad():
        logits = served(torch.from_numpy(to_nchw(crops)))
    p = torch.softmax(logits, 1)[:, 1]
    margin = (logits[:, 1] - logits[:, 0]).mean()
    expected = {"mean": float(p.mean()), "max": float(p.max()),
                "logit": float(torch.sigmoid(margin))}
    got = {}
    for how in expected:
        predictor = Predictor(ModelStore(tmp_path / "models"), aggregate=how)
        predictor.refresh()
        got[how] = predictor.predict(crops).p_remove
        assert abs(got[how] - expected[how]) < 1e-5, how
    assert got["max"] >= got["mean"]



def test_platt_fit_recovers_the_scaling_that_made_the_labels() -> None:
    from daemon.learn.trainer import _logistic_1d

    rng = np.random.default_rng(1)
    m = rng.normal(0, 3, 20000)
    y = (rng.uniform(0, 1, m.size) < 1 / (1 + np.exp(-(0.4 * m - 1.0)))).astype(float)
    a, b = _logistic_1d(m, y, np.ones_like(m))
    assert a == pytest.approx(0.4, abs=0.03) and b == pytest.approx(-1.0, abs=0.06)


def test_platt_folds_into_the_served_model_once_both_classes_were_seen(tmp_path: Path) -> None:
    trainer = trained(tmp_path, platt=True)
    assert trainer.platt_fit() is None  # no prequential margins yet: the prior shift serves
    rng = np.random.default_rng(5)
    for f in range(7, 7 + 60):
        trainer.add(f, f % 3 == 0, produce(rng, 4, f % 3 == 0))
    fit = trainer.platt_fit()
    assert fit is not None
    a, b = fit
    crops = produce(np.random.default_rng(8), 6, True)
    x = torch.from_numpy(to_nchw(crops))
    with torch.no_grad():
        raw = trainer.average.eval()(x)
        served = trainer.exportable().eval()(x)
    assert torch.allclose(served[:, 1] - served[:, 0], a * (raw[:, 1] - raw[:, 0]) + b, atol=1e-4)
