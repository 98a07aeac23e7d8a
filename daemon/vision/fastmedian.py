"""The median of a 1-D array, exactly as np.median gives it, at a fraction of its cost.

np.median spends most of its time on generality (axes, NaN checks, a second partition): on the
few thousand pixels of a frame's sample it costs 60 us against 10 for the partition it rests
on, and the detector takes several medians a frame (docs/speed.md)."""

from __future__ import annotations

import math

import numpy as np


def median(values: np.ndarray) -> float:
    """np.median(values) as a float, for a 1-D array of integers, float32 or float64 without
    NaNs: the middle element, or the mean of the two middle ones taken in the array's own
    precision as np.mean takes it (float64 for integers), so the value is bit for bit the same.
    Empty, it is NaN, as np.median's is. (Not for float16, whose mean np.mean takes in float32;
    not for NaNs, which np.median passes on and a partition does not.)"""
    n = values.size
    if n == 0:
        return math.nan
    k = n // 2
    part = np.partition(values, k)
    if n % 2:
        return float(part[k])
    # Everything before k is no larger than part[k]: the other middle element is their largest.
    lower, upper = part[:k].max(), part[k]
    if values.dtype.kind in "iub":
        return (float(lower) + float(upper)) / 2.0
    return float((lower + upper) / values.dtype.type(2))
