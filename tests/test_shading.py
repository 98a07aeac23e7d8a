"""The paint tests on produce we did not render: blobs cut from the independently rendered foreign
clip (tests/data/bodies)."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from daemon.vision.shading import fit_shading
from daemon.vision.shadow import ShadowSide, ring_lean

BODIES = Path(__file__).parent / "data" / "bodies"
NAMES = sorted(p.name[: -len(".mask.png")] for p in BODIES.glob("*.mask.png"))
RING_PX = 5.0  # 1 cm at the clip's 10 px/cm, on the detector's half-resolution image


def _blob(name: str):
    image = cv2.imread(str(BODIES / f"{name}.bgr.png"))
    mask = (cv2.imread(str(BODIES / f"{name}.mask.png"), cv2.IMREAD_GRAYSCALE) > 0).astype(np.uint8)
    belt = cv2.imread(str(BODIES / f"{name}.belt.png")).astype(np.float32)
    free = np.where(cv2.imread(str(BODIES / f"{name}.fg.png"), cv2.IMREAD_GRAYSCALE) > 0, 0, 255)
    ys, xs = np.nonzero(mask)
    x, y = int(xs.min()), int(ys.min())
    return mask[y : ys.max() + 1, x : xs.max() + 1], x, y, image, belt, free.astype(np.uint8)


def test_the_real_blobs_are_there_dark_and_light():
    assert len(NAMES) == 10
    assert sum(fit_shading(*_blob(n)[:5]).lightness < 1.0 for n in NAMES) == 6


@pytest.mark.parametrize("name", NAMES)
def test_real_produce_is_shaded_beyond_doubt(name):
    piece, x, y, image, belt, _ = _blob(name)
    shading = fit_shading(piece, x, y, image, belt)
    assert shading is not None
    assert shading.spread >= 0.02 * 2  # shaded beyond doubt: it teaches the shadow side


def test_real_shadows_fall_on_one_side():
    leans = []
    for name in NAMES:
        piece, x, y, image, belt, free = _blob(name)
        lean = ring_lean(piece, x, y, image, free, belt, RING_PX)
        assert lean is not None
        leans.append(lean)
    side = ShadowSide()
    for _ in range(4):  # as if each body were seen in four frames
        for lean in leans:
            side.learn(lean)
    assert side.towards_light() is not None
    assert all(side.shadowed(lean) for lean in leans)
    # The belt beside a blob with its darker side opposite (a stain beside a mark) is no shadow.
    assert not any(side.shadowed(-lean) for lean in leans)
