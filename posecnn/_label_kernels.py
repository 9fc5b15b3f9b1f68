"""numba kernel of posecnn.predict's labels (imported only where numba is installed; compiled on first use
with ``cache=True``): the argmax of each pixel's class scores, laid out channels last, over the allowed
classes only, with torch's ties and NaNs."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def allowed_argmax(scores, allowed):
    """(P,) int64 for each row of the (P, n) float ``scores`` the index of its largest entry, the entries of
    classes not ``allowed`` ((n,) bool) taken as -inf: the first of equals, and a NaN above any number (the
    first NaN wins), as torch's argmax of the masked scores gives."""
    rows, n = scores.shape
    out = np.empty(rows, np.int64)
    for p in range(rows):
        row = scores[p]
        best, top = 0, row[0] if allowed[0] else -np.inf
        for c in range(1, n):
            v = row[c] if allowed[c] else -np.inf
            if v > top or (v != v and top == top):
                best, top = c, v
        out[p] = best
    return out
