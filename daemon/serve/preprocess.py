"""Crops as the served model and the learner both take them, in numpy only.

This sits in serve/ rather than beside the net because the main process needs it for every
prediction and label, and must not import torch (≈ 1.45 s and ≈ 330 MB RSS) to get it."""

from __future__ import annotations

import cv2
import numpy as np


def prepare(crops: list[np.ndarray] | tuple[np.ndarray, ...], size: int) -> np.ndarray:
    """Crops (H x W x 3 uint8 BGR) as one uint8 batch N x size x size x 3: the form the learner
    stores and both torch and ONNX Runtime are fed from, so the two see the same pixels."""
    out = np.empty((len(crops), size, size, 3), np.uint8)
    for i, c in enumerate(crops):
        out[i] = c if c.shape[0] == size else cv2.resize(c, (size, size),
                                                         interpolation=cv2.INTER_AREA)
    return out


def to_nchw(batch: np.ndarray) -> np.ndarray:
    """N x H x W x 3 uint8 to N x 3 x H x W float32, the model's input."""
    return np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32)
