import cv2
import numpy as np

from daemon.vision.crops import crop_object
from daemon.vision.detect import Blob


def test_rotated_box_comes_out_upright_square_and_padded_black():
    img = np.full((480, 640, 3), 90, np.uint8)
    box = ((320, 240), (120, 40), 30.0)
    pts = cv2.boxPoints(box).astype(np.int32)
    cv2.fillPoly(img, [pts], (0, 0, 255))
    crop = crop_object(img, Blob(320, 240, 120, 40, 30.0, 4800, False), 64)
    assert crop.shape == (64, 64, 3)
    red = (crop[:, :, 2] > 200) & (crop[:, :, 1] < 50)
    ys, xs = np.nonzero(red)
    assert xs.max() - xs.min() >= 58  # long side spans the square
    assert 16 <= ys.max() - ys.min() + 1 <= 26  # 40/120 of 64, upright
    assert crop[:10].max() == 0 and crop[-10:].max() == 0  # padding, not the belt
