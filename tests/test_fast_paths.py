"""The detector's fast paths give exactly what the plain forms give: a speed-up that changed a
value would change detections silently (tools/bench_pipeline.py measures the speed)."""

import cv2
import numpy as np
import pytest

from daemon.config import DetectConfig
from daemon.vision.belt_model import BeltModel
from daemon.vision.detect import Detector
from daemon.vision.fastmedian import median
from tests.synth import belt, disc, ellipse

PPC = 12.0


@pytest.mark.parametrize("dtype", [np.uint8, np.int32, np.float32, np.float64])
def test_the_fast_median_is_numpys_to_the_bit(dtype):
    rng = np.random.default_rng(4)
    for n in [1, 2, 3, 4, 5, 100, 101, 4800]:
        for ties in (False, True):
            values = rng.random(n) * 300
            if ties:
                values = np.round(values / 20)
            a = values.astype(dtype)
            assert median(a) == float(np.median(a)), (dtype, n, ties)


def test_the_fast_median_refuses_an_empty_array():
    with pytest.raises(ValueError):
        median(np.zeros(0, np.float32))


@pytest.mark.parametrize("shape", [(240, 320), (241, 321), (239, 320)])
def test_the_belt_grid_is_every_other_pixel_of_an_image_and_a_mask(shape):
    h, w = shape
    model = BeltModel(((h + 1) // 2, (w + 1) // 2))
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    mask = rng.integers(0, 2, (h, w), dtype=np.uint8) * 255
    assert np.array_equal(model.coarse(image), image[::2, ::2])
    assert np.array_equal(model.coarse(mask), mask[::2, ::2])


def _frames():
    """Objects crossing a belt band, some touching its edges (where cleaning reaches out of
    the region of interest), one wholly off it."""
    bg = belt()
    for k in range(40):
        f = bg.copy()
        x = 20 + 15 * k
        f = disc(f, x, 104, 30, (0, 0, 200))  # straddles the band's top edge
        f = ellipse(f, 600 - x, 375, 45, 18, 10, (0, 200, 200))  # its bottom edge
        f = disc(f, x + 60, 240, 26, (200, 60, 0), shaded=True)
        f = disc(f, 300, 40, 25)  # off the belt: never a blob
        yield f


@pytest.mark.parametrize("faint_bodies", [False, True])
def test_working_on_the_regions_box_finds_the_blobs_the_whole_image_finds(faint_bodies):
    roi = ((0, 100), (640, 100), (640, 380), (0, 380))
    cfg = DetectConfig(faint_bodies=faint_bodies)
    boxed = Detector(cfg, (640, 480), roi, PPC)
    whole = Detector(cfg, (640, 480), roi, PPC)
    rows, cols = boxed._work
    assert rows.stop - rows.start < 240  # the box is smaller than the image ...
    whole._work = (slice(0, 240), slice(0, 320))  # ... and this one is the whole image
    bg = belt()
    for _ in range(30):
        boxed.detect(bg)
        whole.detect(bg)
    found = 0
    for f in _frames():
        a, b = boxed.detect(f), whole.detect(f)
        assert a == b
        found += len(a)
    assert found >= 80


def test_blob_labels_are_16_bit_only_where_no_mask_can_overflow_them():
    small = Detector(DetectConfig(), (640, 480), None, PPC)  # 320 x 240: at most 19 200 blobs
    large = Detector(DetectConfig(scale=1.0), (1280, 960), None, PPC)  # at most 307 200
    assert small._label_type == cv2.CV_16U
    assert large._label_type == cv2.CV_32S
    # The worst mask the small one can see, one pixel in every 2 x 2, is labelled in full.
    specks = np.zeros((240, 320), np.uint8)
    specks[::2, ::2] = 255
    n, *_ = cv2.connectedComponentsWithStats(specks, connectivity=8, ltype=small._label_type)
    assert n - 1 == 120 * 160
