"""The learner proper: RMSProp steps on the training memory, exports and checkpoints.

It runs in the learner process (process.py) and knows nothing of cameras: labelled crops
come in, ONNX models and checkpoints go out. Every random draw comes from one generator seeded
by the config, and torch runs single-threaded by default, so the same inputs give the same
weights — replay is deterministic."""

from __future__ import annotations

import copy
import io
import json
import logging
import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from daemon.config import COLOUR_INPUTS, HEADS, LearnConfig
from daemon.errors import DataError
from daemon.learn.augment import Jitter, jitter, mix_within_class
from daemon.learn.export import parity, to_onnx
from daemon.learn.memory import TrainingMemory
from daemon.learn.net import ColourInput, ProduceNet, build_net
from daemon.serve.modelstore import Manifest, ModelStore, remove_stale_temporaries, write_atomic
from daemon.serve.preprocess import to_nchw
from daemon.storage import StorageGuard

log = logging.getLogger("vegbot.learn")

CHECKPOINT = "checkpoint.pt"
MEMORY = "memory.pt"
# 2: numpy parts stored as tensors (loads with weights_only=True), memories in memory.pt.
CHECKPOINT_FORMAT = 2
KEEP_SET_ASIDE = 3  # unusable checkpoints kept for a person to look at
PRIOR_WINDOW = 500  # labels (and steps) over which the class mixes are measured
OLD_DETAIL_SPAN = 8.0  # the detail input's span before [learn] detail_span existed
PLATT_WINDOW = 300  # objects whose prequential margins the Platt fit uses (about 5 min of belt)
PLATT_MIN = 40  # objects, of both classes, before the fit replaces the prior shift
RIDGE = 1.0  # weight of the Platt fit's pull towards the identity, in objects


class ExportError(Exception):
    """An export that must not be served (ONNX Runtime disagrees with torch)."""


class CheckpointError(DataError):
    """A checkpoint that cannot be resumed: unreadable, or for another net."""


@dataclass
class StepResult:
    step: int
    loss: float
    seconds: float


class Trainer:
    def __init__(self, cfg: LearnConfig, state_dir: Path) -> None:
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        torch.set_num_threads(cfg.train_threads)
        self.net = build_net(cfg).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        # L2 regularisation as weight decay: RMSProp adds l2 * w to each gradient, which is the
        # gradient of (l2 / 2) * |w|^2 added to the loss.
        self.optimiser = torch.optim.RMSprop(
            self.net.parameters(), lr=cfg.lr, alpha=cfg.beta, eps=cfg.eps, weight_decay=cfg.l2
        )
        self.loss_fn = nn.CrossEntropyLoss(label_smoothing=cfg.label_smoothing)
        # The served weights are an exponential moving average of the trained ones: a few
        # mislabelled objects (the worker errs about 1 time in 100) sit in the iota buffer for
        # 20 steps and pull the raw weights towards their mistake; the average barely moves.
        self.average = copy.deepcopy(self.net) if cfg.average_decay > 0 else None
        self.memory = TrainingMemory(cfg.buffer_frames, cfg.memory_per_class, cfg.recent_fraction)
        self.rng = np.random.default_rng(cfg.seed)
        self.jitter = Jitter(cfg.jitter_degrees, cfg.jitter_scale, cfg.jitter_shift,
                             cfg.jitter_gain)
        self.step_count = 0
        self.version = 0
        self.state_dir = Path(state_dir)
        self.store = ModelStore(self.state_dir / "models")
        self.guard = StorageGuard(self.state_dir, cfg.min_free_mb)
        self.exported: Exported | None = None  # the newest export, until the next one
        # Only one learner runs per state directory, so any temporary file here is a leftover.
        remove_stale_temporaries(self.state_dir)
        remove_stale_temporaries(self.store.root)
        self.probe: np.ndarray | None = None  # fixed after the first labels, for parity checks
        # Class mixes for calibration: the labels as the belt brings them, the batches as drawn.
        self.label_mix: deque[bool] = deque(maxlen=PRIOR_WINDOW)
        self.batch_mix: deque[float] = deque(maxlen=PRIOR_WINDOW)
        # Platt scaling: (the served net's margins on an object's crops, its label), measured
        # before the object is trained on, so they are the margins of unseen objects.
        self.margins: deque[tuple[np.ndarray, bool]] = deque(maxlen=PLATT_WINDOW)

    def add(self, frame: int, removed: bool, crops: np.ndarray) -> None:
        if self.cfg.platt and self.step_count > 0:
            self.margins.append((self._margins(crops), removed))
        self.memory.add(frame, removed, crops)
        self.label_mix.append(removed)
        if self.probe is None:
            self.probe = to_nchw(crops[:4])

    def step(self, frame: int) -> StepResult | None:
        """One RMSProp step on a batch drawn at anterior frame `frame`; None if nothing to learn."""
        self.memory.advance(frame)
        if not self.memory.ready():
            return None
        t0 = time.perf_counter()
        images, labels = self.memory.batch(self.cfg.batch, self.rng)
        x = torch.from_numpy(to_nchw(images))
        if self.cfg.augment:
            x = self._flip(x)
        if self.jitter.active:
            x = jitter(x, self.rng, self.jitter)
        y = torch.from_numpy(labels)
        if self.cfg.mix_within_class:
            x = mix_within_class(x, y, self.rng, self.cfg.mix_within_class)
        x = x.contiguous(memory_format=torch.channels_last)
        self.batch_mix.append(float(labels.mean()))
        self.net.train()
        self.optimiser.zero_grad(set_to_none=True)
        loss = self.loss_fn(self.net(x), y)
        loss.backward()
        self.optimiser.step()
        self._update_average()
        self.step_count += 1
        return StepResult(self.step_count, loss.item(), time.perf_counter() - t0)

    def _flip(self, x: torch.Tensor) -> torch.Tensor:
        """Each crop flipped left-right and/or upside down at random: produce has neither."""
        n = x.shape[0]
        h = torch.from_numpy(self.rng.random(n) < 0.5)
        v = torch.from_numpy(self.rng.random(n) < 0.5)
        x = torch.where(h[:, None, None, None], x.flip(3), x)
        return torch.where(v[:, None, None, None], x.flip(2), x)

    def prior_shift(self) -> float:
        """What to add to the removed logit so p_remove is a probability for the belt's class
        mix rather than for the balanced batches it was trained on (Bayes' rule: the odds scale
        with the prior odds). 0 until both mixes are measured."""
        if not self.cfg.calibrate or len(self.label_mix) < 20 or not self.batch_mix:
            return 0.0
        belt = sum(self.label_mix) / len(self.label_mix)
        trained = sum(self.batch_mix) / len(self.batch_mix)
        return _logit(belt) - _logit(trained)

    def _served_raw(self) -> ProduceNet:
        return self.average if self.average is not None else self.net

    def _margins(self, crops: np.ndarray) -> np.ndarray:
        net = self._served_raw()
        was = net.training
        net.eval()
        with torch.no_grad():
            z = net(torch.from_numpy(to_nchw(crops)).contiguous(memory_format=torch.channels_last))
        net.train(was)
        return (z[:, 1] - z[:, 0]).numpy().astype(np.float64)

    def platt_fit(self) -> tuple[float, float] | None:
        """(a, b) with sigmoid(a * margin + b) fitted to the recent prequential margins, each
        crop weighted 1/crops so every object counts once; None until both classes are seen."""
        if len(self.margins) < PLATT_MIN:
            return None
        labels = [y for _, y in self.margins]
        if all(labels) or not any(labels):
            return None
        m = np.concatenate([z for z, _ in self.margins])
        y = np.concatenate([np.full(len(z), float(lab)) for z, lab in self.margins])
        w = np.concatenate([np.full(len(z), 1.0 / len(z)) for z, _ in self.margins])
        return _logistic_1d(m, y, w)

    def _update_average(self) -> None:
        if self.average is None:
            return
        # Early on the average would remember the random start: use 1/(n+1) until that is
        # smaller than 1 - decay.
        d = min(self.cfg.average_decay, (1 + self.step_count) / (10 + self.step_count))
        with torch.no_grad():
            for a, w in zip(self.average.parameters(), self.net.parameters(), strict=True):
                a.lerp_(w, 1.0 - d)
            for a, w in zip(self.average.buffers(), self.net.buffers(), strict=True):
                a.copy_(w)  # BatchNorm statistics are averages already

    def exportable(self) -> ProduceNet:
        """The net as it is served: the weight average (or the weights), with the prior shift
        folded into its last bias."""
        net = copy.deepcopy(self.average if self.average is not None else self.net)
        fit = self.platt_fit() if self.cfg.platt else None
        with torch.no_grad():
            last = net.classifier[-1]
            if fit is None:
                last.bias[1] += self.prior_shift()
            else:
                # a * (z1 - z0) + b as the difference of two logits: scale both, shift one.
                a, b = fit
                last.weight.mul_(a)
                last.bias.mul_(a)
                last.bias[1] += b
        return net

    def export(self, version: int | None = None, *, persist: bool = True) -> Manifest:
        """The current weights as model `version` (default: the next one), checked against ONNX
        Runtime. The schedule in the main process numbers exports, so a failed one leaves a gap
        rather than a reused number. persist=False keeps it off the disk: the learner process
        hands it over in memory and writes only the one serving at each checkpoint."""
        t0 = time.perf_counter()
        net = self.exportable()
        model = to_onnx(net, self.cfg.input_size)
        probe = self.probe if self.probe is not None else np.zeros(
            (1, 3, self.cfg.input_size, self.cfg.input_size), np.float32
        )
        diff = parity(net, model, probe)
        if not diff < 1e-3:
            raise ExportError(f"ONNX Runtime differs from torch by {diff:.3g}; not published")
        self.version = self.version + 1 if version is None else version
        manifest = self.store.describe(self.version, self.step_count, model, diff)
        self.exported = Exported(manifest, model)
        if persist:
            self.persist_model()
        log.debug(
            "model %d exported at step %d: %d bytes, parity %.2g, %.0f ms",
            self.version, self.step_count, len(model), diff, 1000 * (time.perf_counter() - t0),
        )
        return manifest

    def persist_model(self) -> bool:
        """Write the newest export to the model store, unless it is there already."""
        e = self.exported
        if e is None or e.persisted:
            return False
        self.guard.require(e.manifest.bytes)
        self.store.publish(e.manifest, e.model)
        e.persisted = True
        return True

    def set_aside_checkpoint(self) -> Path:
        """Move an unusable checkpoint out of the way, kept for a person to look at; only the
        newest few set-aside files are kept."""
        path = self.state_dir / CHECKPOINT
        aside = path.with_name(f"{CHECKPOINT}.bad-{time.strftime('%Y%m%dT%H%M%S')}")
        path.rename(aside)
        (self.state_dir / MEMORY).unlink(missing_ok=True)  # it belonged to that checkpoint
        for old in sorted(self.state_dir.glob(f"{CHECKPOINT}.bad-*"))[:-KEEP_SET_ASIDE]:
            old.unlink(missing_ok=True)
        return aside

    def _shape(self) -> tuple[int, ...]:
        c = self.cfg
        shape = (c.input_size, c.kernel, c.conv1, c.conv2, c.fc, int(c.global_pool))
        # The colour input joins the shape only when it is not plain rgb, so checkpoints written
        # before input_colour existed (all rgb) still resume under input_colour = "rgb"; under
        # the default they are refused as another net's (docs/learning.md, "The colour input").
        # Likewise the head after it, and the detail input's span (in tenths) after that, each
        # only when it or one after it is not the old value: the detail's blur changes what the
        # net sees without changing a tensor's shape, so only this tells the two nets apart.
        span = c.detail_span if c.input_colour in ColourInput.LOCAL else OLD_DETAIL_SPAN
        extra = [COLOUR_INPUTS.index(c.input_colour), HEADS.index(c.head), round(10 * span)]
        old = [0, 0, round(10 * OLD_DETAIL_SPAN)]
        while extra and extra[-1] == old[len(extra) - 1]:
            extra.pop()
        return shape + tuple(extra)

    def save_checkpoint(self, memory: bool = True) -> list[Path]:
        """Weights, optimiser, counters, random state and the iota buffer in checkpoint.pt (a
        few MB); with `memory`, the class memories too, in memory.pt (tens of MB, so the
        schedule writes it less often). Also the newest export, so a restart serves it. Each
        file is written atomically: a kill -9 mid-write leaves the previous one whole. Raises
        StorageLow (nothing written) when the disk is too full for it, OSError if it fills up
        while writing (the temporary file is removed)."""
        ck = self._checkpoint_bytes()
        mem = self._memory_bytes() if memory else b""
        self.guard.require(len(ck) + len(mem))
        written = [self.state_dir / CHECKPOINT]
        if memory:
            write_atomic(self.state_dir / MEMORY, mem)
            written.insert(0, self.state_dir / MEMORY)
        write_atomic(self.state_dir / CHECKPOINT, ck)
        self.persist_model()
        return written

    def _checkpoint_bytes(self) -> bytes:
        # Only tensors, plain numbers, strings, lists and dicts: torch.load(weights_only=True)
        # then reads it without running any code from the file.
        buf = io.BytesIO()
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "net": self.net.state_dict(),
                "average": None if self.average is None else self.average.state_dict(),
                "optimiser": self.optimiser.state_dict(),
                "step": self.step_count,
                "version": self.version,
                "rng": json.dumps(self.rng.bit_generator.state),
                "torch_rng": torch.get_rng_state(),
                "recent": [
                    [s.frame, s.removed, torch.from_numpy(s.crops)] for s in self.memory.recent
                ],
                "now": self.memory.now,
                "labels_seen": self.memory.labels_seen,
                "probe": None if self.probe is None else torch.from_numpy(self.probe),
                "label_mix": list(self.label_mix),
                "batch_mix": list(self.batch_mix),
                "shape": list(self._shape()),
            },
            buf,
        )
        return buf.getvalue()

    def _memory_bytes(self) -> bytes:
        buf = io.BytesIO()
        kept, removed = self.memory.class_arrays()
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "input_size": self.cfg.input_size,
                "kept": None if kept is None else torch.from_numpy(kept),
                "removed": None if removed is None else torch.from_numpy(removed),
            },
            buf,
        )
        return buf.getvalue()

    def load_checkpoint(self) -> bool:
        """Continue from STATE/checkpoint.pt (and memory.pt if there is one); False when there
        is no checkpoint."""
        path = self.state_dir / CHECKPOINT
        if not path.exists():
            return False
        ck = _load(path)
        shape = self._shape()
        if ck.get("format") != CHECKPOINT_FORMAT or tuple(ck.get("shape", ())) != shape:
            raise CheckpointError(
                f"{path}: checkpoint is format {ck.get('format')} for a net of shape "
                f"{tuple(ck.get('shape', ()))}, this vegbot needs format {CHECKPOINT_FORMAT} and "
                f"the config asks for {shape} (input_size, kernel, conv1, conv2, fc, global_pool"
                "[, input_colour: 1 centred, 2 rgb+centred, 3 detail, 4 rgb+detail, 5 ratio, "
                "6 rgb+ratio"
                "[, head: 1 flat+max, 2 flat+anomaly[, detail_span x 10]]])"
            )
        try:
            self.net.load_state_dict(ck["net"])
            if self.average is not None:
                self.average.load_state_dict(ck["average"] or ck["net"])
            self.optimiser.load_state_dict(ck["optimiser"])
            # load_state_dict also brings back the step size and decays the checkpoint was
            # trained with: the config's win, or a changed lr (or a new default) would never
            # take effect on an appliance that resumes. The running averages stay.
            for group in self.optimiser.param_groups:
                group.update(lr=self.cfg.lr, alpha=self.cfg.beta, eps=self.cfg.eps,
                             weight_decay=self.cfg.l2)
            self.step_count = int(ck["step"])
            # Models exported after this checkpoint keep their numbers: versions only go up.
            current = self.store.current()
            self.version = max(int(ck["version"]), current.version if current else 0)
            self.rng.bit_generator.state = json.loads(ck["rng"])
            torch.set_rng_state(ck["torch_rng"])
            self.memory.restore_recent(
                [(int(f), bool(r), c.numpy()) for f, r, c in ck["recent"]],
                int(ck["now"]), int(ck["labels_seen"]),
            )
            self.probe = None if ck["probe"] is None else ck["probe"].numpy()
            self.label_mix.extend(ck["label_mix"])
            self.batch_mix.extend(ck["batch_mix"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(f"{path}: damaged checkpoint: {type(e).__name__}: {e}") from None
        self._load_memory()
        return True

    def _load_memory(self) -> None:
        """The class memories are training data, not state: a missing, damaged or mismatched
        memory.pt is logged and learning goes on with an empty memory."""
        path = self.state_dir / MEMORY
        if not path.exists():
            return
        try:
            mem = _load(path)
            if (mem.get("format"), mem.get("input_size")) != (CHECKPOINT_FORMAT,
                                                              self.cfg.input_size):
                raise CheckpointError(f"{path}: memory is for another input size or format")
            self.memory.restore_classes(
                *(None if mem[k] is None else mem[k].numpy() for k in ("kept", "removed"))
            )
        except (CheckpointError, KeyError, AttributeError) as e:
            log.warning("%s; the class memories start empty", e)


@dataclass
class Exported:
    manifest: Manifest
    model: bytes
    persisted: bool = False


def _load(path: Path) -> dict[str, Any]:
    try:
        ck = torch.load(path, weights_only=True)
    except Exception as e:  # torch raises many kinds for a damaged or unsafe file
        # torch's messages run to a paragraph; the error is one line (the first says what).
        first = next((line.strip() for line in str(e).splitlines() if line.strip()), "")
        why = first or type(e).__name__
        raise CheckpointError(f"{path}: unreadable checkpoint: {why}") from None
    if not isinstance(ck, dict):
        raise CheckpointError(f"{path}: not a vegbot checkpoint")
    return ck


def _logistic_1d(m: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted logistic regression of y on m by Newton's method, with a weak ridge towards the
    identity (a = 1, b = 0, worth one object) so that separable data gives a finite fit. Not
    Platt's softened targets: on a task the net separates they hold every p_remove away from 0
    and 1 and cost calibration (ECE 0.09 on the kind task, where the objects really are sure)."""
    a, b = 1.0, 0.0
    for _ in range(50):
        p = 1.0 / (1.0 + np.exp(-np.clip(a * m + b, -30.0, 30.0)))
        g = w * (p - y)
        h = w * p * (1 - p)
        grad = np.array([(g * m).sum() + RIDGE * (a - 1.0), g.sum() + RIDGE * b])
        hess = np.array([[(h * m * m).sum() + RIDGE, (h * m).sum()],
                         [(h * m).sum(), h.sum() + RIDGE]])
        step = np.linalg.solve(hess, grad)
        step *= min(1.0, 2.0 / max(1e-12, float(np.abs(step).max())))  # no leap past the data
        a, b = a - float(step[0]), b - float(step[1])
        if abs(step).max() < 1e-6:
            break
    return max(a, 1e-3), b  # never invert the net's ranking


def _logit(p: float) -> float:
    p = min(max(p, 0.01), 0.99)
    return math.log(p / (1 - p))
