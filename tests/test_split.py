from pathlib import Path

import cv2
import numpy as np
import pytest

from daemon.vision.split import split_blob


def mask_of(*shapes):
    m = np.zeros((200, 300), np.uint8)
    for kind, *args in shapes:
        if kind == "disc":
            cx, cy, r = args
            cv2.circle(m, (cx, cy), r, 1, -1)
        else:
            cx, cy, a, b, angle = args
            cv2.ellipse(m, ((cx, cy), (2 * a, 2 * b), angle), 1, -1)
    return m


def test_two_touching_discs_of_unequal_size():
    parts = split_blob(mask_of(("disc", 90, 100, 45), ("disc", 160, 100, 28)), 3.0)
    assert len(parts) == 2
    areas = sorted(int(p.sum()) for p in parts)
    assert abs(areas[0] - np.pi * 28**2) < 0.15 * np.pi * 28**2
    assert abs(areas[1] - np.pi * 45**2) < 0.1 * np.pi * 45**2


def test_three_in_a_row():
    parts = split_blob(
        mask_of(("disc", 60, 100, 30), ("disc", 118, 100, 30), ("disc", 176, 100, 30)), 3.0
    )
    assert len(parts) == 3


def test_single_shapes_stay_whole():
    for shape in [
        ("disc", 150, 100, 50),
        ("ellipse", 150, 100, 110, 22, 10),
        ("ellipse", 150, 100, 60, 35, 70),
    ]:
        assert len(split_blob(mask_of(shape), 3.0)) == 1


def test_curved_banana_stays_whole():
    m = np.zeros((200, 300), np.uint8)
    cv2.ellipse(m, (150, 40), (110, 110), 0, 50, 130, 1, 28)
    assert len(split_blob(m, 3.0)) == 1


def test_wide_overlap_is_one_object():
    # Centres 0.6 radii apart: one lumpy object, not two.
    assert len(split_blob(mask_of(("disc", 130, 100, 40), ("disc", 154, 100, 40)), 3.0)) == 1


def test_thin_object_lying_along_a_round_one_is_cut_off():
    # A cucumber (inscribed radius 7) pressed against a tomato (radius 20): the distance
    # transform gives the cucumber no core of its own; the outline's two concavities do.
    m = np.zeros((120, 160), np.uint8)
    cv2.circle(m, (60, 60), 20, 1, -1)
    cv2.ellipse(m, ((60, 88), (90, 14), 0), 1, -1)
    parts = split_blob(m, 3.0)
    assert len(parts) == 2
    small, big = sorted(int(p.sum()) for p in parts)
    assert abs(big - np.pi * 20**2) < 0.1 * np.pi * 20**2
    assert abs(small - np.pi * 45 * 7) < 0.2 * np.pi * 45 * 7


def shaded_lab(parts, bgr, bruise=None):
    """Render each part (a 0/1 mask) in its colour, brightest in its middle and shaded towards
    its own rim as lit produce is, on a grey belt; returns (mask, Lab image)."""
    h, w = parts[0].shape
    img = np.full((h, w, 3), 60, np.float32)
    for part, colour in zip(parts, bgr, strict=True):
        d = cv2.distanceTransform(part, cv2.DIST_L2, 5)
        light = 0.55 + 0.45 * np.minimum(1.0, d / (0.6 * d.max()))
        for c in range(3):
            img[:, :, c] = np.where(part > 0, colour[c] * light, img[:, :, c])
    if bruise is not None:
        cx, cy, r = bruise
        spot = np.zeros((h, w), np.uint8)
        cv2.circle(spot, (cx, cy), r, 1, -1)
        img[spot > 0] *= np.array([0.35, 0.45, 0.55], np.float32)  # towards a dark brown
    mask = (np.maximum.reduce(parts) > 0).astype(np.uint8)
    return mask, cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_BGR2LAB)


def test_bruise_between_two_cores_does_not_cut_a_banana():
    # The bruise dips the lightness between two of the banana's cores by half, as two rims
    # would; but no notch stands beside it.
    m = np.zeros((200, 300), np.uint8)
    cv2.ellipse(m, (150, 40), (110, 110), 0, 50, 130, 1, 28)
    yellow = (40, 200, 230)
    mask, lab = shaded_lab([m], [yellow], bruise=(157, 149, 5))
    assert len(split_blob(mask, 3.0, lab)) == 1


TOUCHING = Path(__file__).parent / "data" / "touching"
# Blobs cut from the simulator's touching-groups footage (and one bruised banana from the bruise
# task), as the detector hands them over: a half-resolution mask and its colours. The name says
# what lies in the blob and how many objects it is. The splitter before this one (notches and
# mean colours only) got every one wrong.
CASES = sorted(".".join(p.name.split(".")[:2]) for p in TOUCHING.glob("*.mask.png"))
MIN_RADIUS = 0.7 * 12.0 * 0.5  # the detector's, at 12 px/cm and half scale


@pytest.mark.parametrize("case", CASES)
def test_real_touching_blobs(case):
    mask = (cv2.imread(str(TOUCHING / f"{case}.mask.png"), cv2.IMREAD_GRAYSCALE) > 0).astype(
        np.uint8
    )
    lab = cv2.cvtColor(cv2.imread(str(TOUCHING / f"{case}.bgr.png")), cv2.COLOR_BGR2LAB)
    expected = int(case.split(".")[1])
    parts = split_blob(mask, MIN_RADIUS, lab)
    assert len(parts) == expected
    assert int(sum(p.sum() for p in parts)) == int(mask.sum())  # every pixel goes somewhere


SINGLE = Path(__file__).parent / "data" / "single"
# Real blobs of single bananas and cucumbers from footage rendered outside this project (see the
# README there), at 10 px/cm and half scale.
SINGLES = sorted(p.name.split(".")[0] for p in SINGLE.glob("*.mask.png"))


@pytest.mark.parametrize("case", SINGLES)
def test_single_elongated_and_curved_objects_are_never_split(case):
    mask = (cv2.imread(str(SINGLE / f"{case}.1.mask.png"), cv2.IMREAD_GRAYSCALE) > 0).astype(
        np.uint8
    )
    lab = cv2.cvtColor(cv2.imread(str(SINGLE / f"{case}.1.bgr.png")), cv2.COLOR_BGR2LAB)
    assert len(split_blob(mask, 0.7 * 10.0 * 0.5, lab)) == 1


def test_the_single_object_footage_is_all_there():
    assert len(SINGLES) >= 19 and {c.split("_")[0] for c in SINGLES} == {"banana", "cucumber"}


def test_a_seed_at_the_crotch_of_two_objects_does_not_cut_one_of_them():
    # A cucumber against a tomato (20-minute hard clip): the distance transform peaks where they
    # meet, and that seed's core is half tomato. Judged by its core, the rim test cut the
    # cucumber in two; it is one cucumber and one tomato.
    name = Path(__file__).parent / "data" / "crotch" / "cucumber_tomato.2"
    mask = (cv2.imread(f"{name}.mask.png", cv2.IMREAD_GRAYSCALE) > 0).astype(np.uint8)
    lab = cv2.cvtColor(cv2.imread(f"{name}.bgr.png"), cv2.COLOR_BGR2LAB)
    parts = split_blob(mask, MIN_RADIUS, lab)
    assert len(parts) == 2
    small, big = sorted(int(p.sum()) for p in parts)
    assert small > 0.3 * mask.sum()  # the whole cucumber, not its tip
