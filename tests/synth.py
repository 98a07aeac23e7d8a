"""Small hand-made frames for unit tests: discs (flat paint, or shaded bodies) and ellipses on a
lightly textured belt."""

from __future__ import annotations

import cv2
import numpy as np

W, H = 640, 480


def belt(seed: int = 0, level: int = 90) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grey = (rng.normal(0, 3, (H, W)) + level).clip(0, 255).astype(np.uint8)
    return np.dstack([grey] * 3)


def disc(img: np.ndarray, cx: float, cy: float, r: float, colour=(0, 0, 200),
         shaded: bool = False) -> np.ndarray:
    """A flat disc of paint, or (shaded) a round body lit from above."""
    if shaded:
        shape = np.zeros(img.shape[:2], np.uint8)
        cv2.circle(shape, (int(cx * 16), int(cy * 16)), int(r * 16), 255, -1, cv2.LINE_AA, shift=4)
        yy, xx = np.mgrid[: img.shape[0], : img.shape[1]]
        depth = 1 - ((xx - cx) ** 2 + (yy - cy) ** 2) / max(r * r, 1e-6)
        return _body(img, shape, depth, colour)
    out = img.copy()
    cv2.circle(out, (int(cx * 16), int(cy * 16)), int(r * 16), colour, -1, cv2.LINE_AA, shift=4)
    return out


# A 3D body lit from above turns its surface away from the light towards its rim (Lambert), so
# its brightness falls from its top to this share of it at the outline.
RIM_LIGHT = 0.6


def _body(img: np.ndarray, shape: np.ndarray, depth: np.ndarray, colour) -> np.ndarray:
    """img with a body drawn in: shape its anti-aliased outline (0-255), depth 1 at the top of
    the body and 0 at its outline."""
    light = RIM_LIGHT + (1 - RIM_LIGHT) * np.sqrt(np.clip(depth, 0.0, 1.0))
    paint = np.asarray(colour, np.float32)[None, None, :] * light[..., None]
    a = shape[..., None].astype(np.float32) / 255
    return np.clip(img * (1 - a) + paint * a, 0, 255).astype(np.uint8)


def shadow(img: np.ndarray, cx: float, cy: float, r: float, dx: float, dy: float,
           opacity: float = 0.35, soft: float = 4.0) -> np.ndarray:
    """The belt darkened where a body at (cx, cy) of radius r casts its soft shadow, offset by
    (dx, dy): draw it before the body."""
    cover = np.zeros(img.shape[:2], np.float32)
    cv2.circle(cover, (int(round(cx + dx)), int(round(cy + dy))), int(round(r)), 1.0, -1)
    cover = cv2.GaussianBlur(cover, (0, 0), soft)
    return np.clip(img * (1 - opacity * cover[..., None]), 0, 255).astype(np.uint8)


def ellipse(img, cx, cy, a, b, angle, colour=(0, 200, 200)) -> np.ndarray:
    out = img.copy()
    cv2.ellipse(out, ((cx, cy), (2 * a, 2 * b), angle), colour, -1, cv2.LINE_AA)
    return out


def write_video(path, frames, fps: float = 30.0) -> None:
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
    assert vw.isOpened()
    for f in frames:
        vw.write(f)
    vw.release()
