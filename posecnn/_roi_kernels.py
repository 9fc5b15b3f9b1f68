"""numba kernel of posecnn.roi_align's inference (imported only where numba is installed; compiled on first
use with ``cache=True``): the two separable contractions of RoI-align over the taps whose weights are not
zero, on a channels-last feature map."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def pooled(features, batch_index, rows, columns):
    """(R, P, P, C) float32: ``rows[r] @ features[b] @ columns[r]^T`` per channel for each box r of image
    ``b = batch_index[r]`` (features (B, h, w, C) float32, rows (R, P, h) and columns (R, P, w) float32 bin
    weights), the rows contracted first, each sum over the taps with a weight in their order (a bin's taps
    are 2-4 pixels: 15-20x fewer products than the dense matrices)."""
    R, P, h = rows.shape
    w, C = features.shape[2], features.shape[3]
    out = np.zeros((R, P, P, C), np.float32)
    along = np.empty((w, C), np.float32)  # one bin row's contraction over the image rows
    for r in range(R):
        b = batch_index[r]
        lo, hi = w, 0  # the columns any bin of the box weighs
        for px in range(P):
            for j in range(w):
                if columns[r, px, j] != 0.0:
                    lo, hi = min(lo, j), max(hi, j + 1)
        for py in range(P):
            along[lo:hi] = 0.0
            for i in range(h):
                a = rows[r, py, i]
                if a != 0.0:
                    for j in range(lo, hi):
                        for c in range(C):
                            along[j, c] += a * features[b, i, j, c]
            for px in range(P):
                for j in range(lo, hi):
                    a = columns[r, px, j]
                    if a != 0.0:
                        for c in range(C):
                            out[r, py, px, c] += a * along[j, c]
    return out
