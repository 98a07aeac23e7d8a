"""torch to ONNX, checked against ONNX Runtime before it is published.

The TorchScript exporter (dynamo=False) is used: it needs no extra package, writes one file and
takes 30-190 ms here; the dynamo exporter needs onnxscript, takes seconds the first time and may
write a separate weights file (docs/method.md)."""

from __future__ import annotations

import io
import warnings

import numpy as np
import torch

from daemon.learn.net import ProduceNet
from daemon.serve.session import INPUT, OUTPUT, session


def to_onnx(net: ProduceNet, size: int) -> bytes:
    was_training = net.training
    net.eval()
    buf = io.BytesIO()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(
                net,
                (torch.zeros(1, 3, size, size),),
                buf,  # type: ignore[arg-type]
                input_names=[INPUT],
                output_names=[OUTPUT],
                dynamic_axes={INPUT: {0: "n"}, OUTPUT: {0: "n"}},
                opset_version=17,
                dynamo=False,
            )
    finally:
        net.train(was_training)
    return buf.getvalue()


def parity(net: ProduceNet, model: bytes, probe: np.ndarray) -> float:
    """Max |ONNX Runtime - torch| over the logits of a probe batch (N x 3 x S x S float32)."""
    was_training = net.training
    net.eval()
    try:
        with torch.no_grad():
            expected = net(torch.from_numpy(probe)).numpy()
    finally:
        net.train(was_training)
    got = session(model).run([OUTPUT], {INPUT: probe})[0]
    return float(np.max(np.abs(got - expected)))
