"""Object framing: each rotated box cut from the full-resolution frame, turned upright, padded to
a square and resized — one warpAffine per object, so no intermediate images are made."""

from __future__ import annotations

import cv2
import numpy as np

from daemon.vision.detect import Blob


def crop_object(image: np.ndarray, blob: Blob, size: int) -> np.ndarray:
    """A size x size BGR image: the box's long side spans the square, the rest is black padding."""
    long_side = max(blob.w, blob.h, 1.0)
    scale = size / long_side
    cx, cy = blob.box_centre
    m = cv2.getRotationMatrix2D((cx, cy), blob.angle, scale)
    m[0, 2] += size / 2 - cx
    m[1, 2] += size / 2 - cy
    out = cv2.warpAffine(
        image, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    # Black out what lies outside the box itself: neighbours and belt do not belong to the object.
    bw, bh = blob.w * scale, blob.h * scale
    x0, x1 = int(round((size - bw) / 2)), int(round((size + bw) / 2))
    y0, y1 = int(round((size - bh) / 2)), int(round((size + bh) / 2))
    if x0 > 0:
        out[:, :x0] = 0
        out[:, x1:] = 0
    if y0 > 0:
        out[:y0] = 0
        out[y1:] = 0
    return out
