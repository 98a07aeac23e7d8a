"""Drawing for the commissioning view: region of interest, boxes, track ids."""

from __future__ import annotations

import cv2
import numpy as np

from daemon.config import Point
from daemon.vision.detect import Blob

_ROI = (255, 200, 0)
_BOX = (0, 255, 0)
_CLIPPED = (0, 165, 255)


def draw(
    image: np.ndarray,
    roi: tuple[Point, ...] | None,
    blobs: list[tuple[Blob, int | None]],
    caption: str,
) -> np.ndarray:
    out = image.copy()
    if roi is not None:
        cv2.polylines(out, [np.array(roi, np.int32)], True, _ROI, 2)
    for blob, track in blobs:
        box = cv2.boxPoints((blob.box_centre, (blob.w, blob.h), blob.angle))
        colour = _CLIPPED if blob.clipped else _BOX
        cv2.polylines(out, [np.round(box).astype(np.int32)], True, colour, 2)
        if track is not None:
            cv2.putText(
                out,
                f"#{track}",
                (int(blob.cx) - 12, int(blob.cy) + 5),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5,
                colour,
                2,
                cv2.LINE_AA,
            )
    cv2.putText(
        out, caption, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 2, cv2.LINE_AA
    )
    return out
