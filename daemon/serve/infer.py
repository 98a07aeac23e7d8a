"""Inference on ONNX Runtime, in a thread of its own: one batch per track, p_remove out.

The thread swaps models only between requests, so one object is never judged by two models. A
model that fails its manifest check or does not load is refused with a logged error and the
previous one keeps serving; a refused version is not retried."""

from __future__ import annotations

import logging
import queue
import threading
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from daemon.serve.modelstore import Manifest, ModelRefused, ModelStore
from daemon.serve.preprocess import to_nchw
from daemon.serve.session import INPUT, OUTPUT, session

log = logging.getLogger("vegbot.infer")


@dataclass(frozen=True)
class Prediction:
    p_remove: float
    model: int  # version; 0 when no model has been published yet (p_remove is then 0)


# Models handed over in memory and not yet superseded; replay may still ask for one a few
# exports old (the hand-off delay), nothing older.
OFFERED = 8


class Predictor:
    """Serves the newest model: one handed over in memory by the learner (most exports never
    reach the disk), else the newest in the store (a previous run's)."""

    def __init__(self, store: ModelStore, threads: int = 1) -> None:
        self.store = store
        self.threads = threads
        self.version = 0
        self._session = None
        self._refused: set[int] = set()
        self._lock = threading.Lock()
        self._offered: dict[int, tuple[Manifest, bytes]] = {}

    def offer(self, manifest: Manifest, model: bytes) -> None:
        """A model published by the learner; any thread."""
        with self._lock:
            self._offered[manifest.version] = (manifest, model)
            for v in sorted(self._offered)[:-OFFERED]:
                del self._offered[v]

    def refresh(self) -> None:
        """Live: take the newest published model if it is newer than the one serving."""
        with self._lock:
            newest = max(self._offered, default=0)
        if newest > self.version and newest not in self._refused:
            self._load(*self._offered_model(newest))
            return
        try:
            m = self.store.current()
        except ModelRefused as e:
            log.error("model refused: %s", e)
            return
        if m is not None and m.version > self.version and m.version not in self._refused:
            self._load(m)

    def _offered_model(self, version: int) -> tuple[Manifest, bytes | None]:
        with self._lock:
            m, data = self._offered[version]
        return m, data

    def use(self, version: int) -> None:
        """Replay: serve exactly this version (the schedule decided it)."""
        if version == self.version or version in self._refused or version == 0:
            return
        with self._lock:
            offered = version in self._offered
        try:
            if offered:
                self._load(*self._offered_model(version))
            else:
                self._load(self.store.manifest(version))
        except ModelRefused as e:
            self._refuse(version, str(e))

    def _load(self, m: Manifest, data: bytes | None = None) -> None:
        try:
            model = self.store.read_model(m) if data is None else self.store.check(m, data)
            sess = session(model, self.threads)
            probe = np.zeros((1, 3) + _input_hw(sess), np.float32)
            out = sess.run([OUTPUT], {INPUT: probe})[0]
            if out.shape != (1, 2):
                raise ModelRefused(f"{m.file}: output shape {out.shape}, expected (1, 2)")
        except ModelRefused as e:
            self._refuse(m.version, str(e))
            return
        except Exception as e:  # ONNX Runtime raises its own types for a malformed model
            self._refuse(m.version, f"{self.store.root / m.file}: does not load: {e}")
            return
        self._session = sess
        self.version = m.version
        log.info("serving model %d", m.version, extra={"MODEL_VERSION": m.version})

    def _refuse(self, version: int, why: str) -> None:
        self._refused.add(version)
        log.error(
            "model %d refused, model %d keeps serving: %s", version, self.version, why,
            extra={"MODEL_VERSION": version},
        )

    def predict(self, batch: np.ndarray) -> Prediction:
        """batch: N x S x S x 3 uint8 crops of one track. p_remove is the mean over its crops."""
        if self._session is None:
            return Prediction(0.0, 0)
        logits = self._session.run([OUTPUT], {INPUT: to_nchw(batch)})[0]
        z = logits - logits.max(axis=1, keepdims=True)
        p = np.exp(z)
        p /= p.sum(axis=1, keepdims=True)
        return Prediction(float(p[:, 1].mean()), self.version)


def _input_hw(sess: object) -> tuple[int, int]:
    shape = sess.get_inputs()[0].shape  # type: ignore[attr-defined]
    return int(shape[2]), int(shape[3])


@dataclass
class _Request:
    batch: np.ndarray
    version: int | None  # None: the newest published
    future: Future[Prediction]


class InferenceThread:
    """Requests are served in order; each one's model is fixed before it runs."""

    def __init__(self, predictor: Predictor) -> None:
        self.predictor = predictor
        self._q: queue.Queue[_Request | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="vegbot-infer", daemon=True)
        self._thread.start()

    def submit(self, batch: np.ndarray, version: int | None = None) -> Future[Prediction]:
        fut: Future[Prediction] = Future()
        self._q.put(_Request(batch, version, fut))
        return fut

    def _run(self) -> None:
        while True:
            req = self._q.get()
            if req is None:
                return
            try:
                if req.version is None:
                    self.predictor.refresh()
                else:
                    self.predictor.use(req.version)
                req.future.set_result(self.predictor.predict(req.batch))
            except Exception as e:  # handed to whoever waits on the future
                req.future.set_exception(e)

    def close(self) -> None:
        self._q.put(None)
        self._thread.join(timeout=10)
