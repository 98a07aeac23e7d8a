"""The detector's fast paths give exactly what the plain forms give: a speed-up that changed a
value would change detections silently (tools/bench_pipeline.py measures the speed)."""

import cv2
import numpy as np
import pytest

from daemon.config import DetectConfig
from daemon.vision.belt_model import BeltModel
from daemon.vision.detect import Detector, label_type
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


def test_the_fast_median_of_nothing_is_nan_as_numpys_is():
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        assert np.isnan(np.median(np.zeros(0, np.uint8)))
    assert np.isnan(median(np.zeros(0, np.uint8)))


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
        f = disc(f, 110, 200 + 3 * k, 22, (40, 160, 40))  # the band's left edge
        yield f


@pytest.mark.parametrize(("direction", "faint_bodies", "min_shading"),
                         [("+x", False, 0.0), ("+x", True, 0.0), ("+x", False, 0.02),
                          ("+y", False, 0.0)])
def test_working_on_the_regions_box_finds_the_blobs_the_whole_image_finds(
        direction, faint_bodies, min_shading):
    # The box is inside the image on all four sides, so both its offsets count; along y the
    # band test sums its lines along the other axis (the objects' own motion does not matter).
    roi = ((100, 100), (540, 100), (540, 380), (100, 380))
    cfg = DetectConfig(faint_bodies=faint_bodies, min_shading=min_shading)
    boxed = Detector(cfg, (640, 480), roi, PPC, direction)
    whole = Detector(cfg, (640, 480), roi, PPC, direction)
    rows, cols = boxed._work
    assert rows.start > 0 and cols.start > 0 and rows.stop < 240 and cols.stop < 320
    whole._work = (slice(0, 240), slice(0, 320))  # this one works on the whole image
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


@pytest.mark.parametrize(("h", "w"), [(3, 2 * 32767 - 1), (1, 2 * 65534 - 1)])
def test_blob_labels_are_16_bit_up_to_the_most_blobs_opencv_can_label_in_16_bits(h, w):
    # The worst masks: one pixel in every 2 x 2, 65 534 blobs; one more and it takes 32 bits.
    specks = np.zeros((h, w), np.uint8)
    specks[::2, ::2] = 255
    assert label_type(h, w) == cv2.CV_16U
    n, *_ = cv2.connectedComponentsWithStats(specks, connectivity=8, ltype=label_type(h, w))
    assert n - 1 == 65534
    assert label_type(h, w + 2) == cv2.CV_32S
    wider = np.zeros((h, w + 2), np.uint8)
    wider[::2, ::2] = 255
    n, *_ = cv2.connectedComponentsWithStats(wider, connectivity=8, ltype=label_type(h, w + 2))
    assert n - 1 == -(-h // 2) * -(-(w + 2) // 2) > 65534


def test_a_detector_labels_its_own_window_in_16_bits_and_a_large_one_in_32():
    assert Detector(DetectConfig(), (640, 480), None, PPC)._label_type == cv2.CV_16U
    assert Detector(DetectConfig(scale=1.0), (1280, 960), None, PPC)._label_type == cv2.CV_32S
