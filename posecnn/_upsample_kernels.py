"""numba kernels of posecnn.upsample (imported only where numba is installed; compiled on first use with
``cache=True``).

A depthwise transposed convolution with stride s, kernel 2s and padding p on channels-last arrays:
input x (B, h, w, C), weights k (2s, 2s, C), output y (B, s h, s w, C) with
``y[b, Y - p, X - p, c] += x[b, i, j, c] k[Y - s i, X - s j, c]`` for every tap inside the kernel and the
output. Each output pixel has at most 2 x 2 taps; the channel loop is innermost (contiguous).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def forward(x, k, s, p, y):
    """y (B, s h, s w, C) = the deconvolution of x (B, h, w, C) with k (2s, 2s, C)."""
    B, h, w, C = x.shape
    H, W = y.shape[1], y.shape[2]
    for b in range(B):
        for oy in range(H):
            Y = oy + p
            a = Y // s
            r = Y - s * a
            for ox in range(W):
                X = ox + p
                e = X // s
                q = X - s * e
                out = y[b, oy, ox]
                for c in range(C):
                    out[c] = 0.0
                for di in range(2):
                    i = a - di
                    if i < 0 or i >= h:
                        continue
                    for dj in range(2):
                        j = e - dj
                        if j < 0 or j >= w:
                            continue
                        xi = x[b, i, j]
                        kk = k[r + s * di, q + s * dj]
                        for c in range(C):
                            out[c] += xi[c] * kk[c]


@nb.njit(cache=True)
def backward(x, k, s, p, gy, gx, gk):
    """Gradients of the deconvolution: gx (B, h, w, C) of the input and gk (2s, 2s, C, float64
    accumulator) of the weights, from gy (B, s h, s w, C), the output's gradient."""
    B, h, w, C = x.shape
    H, W = gy.shape[1], gy.shape[2]
    n = 2 * s
    for b in range(B):
        for i in range(h):
            for j in range(w):
                xi = x[b, i, j]
                g_in = gx[b, i, j]
                for c in range(C):
                    g_in[c] = 0.0
                for ky in range(n):
                    oy = s * i + ky - p
                    if oy < 0 or oy >= H:
                        continue
                    for kx in range(n):
                        ox = s * j + kx - p
                        if ox < 0 or ox >= W:
                            continue
                        g = gy[b, oy, ox]
                        kk = k[ky, kx]
                        acc = gk[ky, kx]
                        for c in range(C):
                            g_in[c] += g[c] * kk[c]
                            acc[c] += g[c] * xi[c]
