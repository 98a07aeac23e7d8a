"""An ONNX Runtime session for a served model, and the names of its input and output.

The learner exports with these names and checks parity through the same session, so both sides
agree on them by construction; nothing here imports torch (the main process serves)."""

from __future__ import annotations

import onnxruntime as ort

INPUT = "crops"
OUTPUT = "logits"


def session(model: bytes, threads: int = 1) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3  # ORT's own warnings would otherwise reach stderr
    return ort.InferenceSession(model, sess_options=opts, providers=["CPUExecutionProvider"])
