"""RoI pooling in plain PyTorch: RoI-align by bilinear sampling as matrix products (no compiled extension).

Coordinates: a box ``(x1, y1, x2, y2)`` is in input-image pixels and spans pixel centres inclusively
(``x2`` is the last column of the object, as ``ycbvideo.formats.frame.boxes_from_label`` gives), so it covers
the continuous extent ``[x1 - 0.5, x2 + 0.5]``. A feature map at ``spatial_scale`` s (1/8, 1/16) has
feature pixel j covering image extent ``[j / s - 0.5, (j + 1) / s - 0.5]``.

Each of the ``output_size`` x ``output_size`` bins averages ``sampling`` x ``sampling`` bilinear samples
placed uniformly inside it (RoI-align, He et al. 2017, "aligned" half-pixel convention). Samples more
than one feature pixel outside the map read zero; others are clamped to the border. Gradients flow into
the features; none into the boxes.

Bilinear sampling is separable, and so is the bins' mean: each box's bins are one (P, h) matrix of row
weights and one (P, w) matrix of column weights (each bin's mean tap weights along that axis), and the pooled
features are ``rows @ F @ columns^T`` per channel, two matrix products (the same values as
summing the S x S samples' four taps, to float32 rounding: the sums go in another order); the row products
are taken for every image of the batch in one and each box's image picked from them. Without gradient on the
CPU, with numba installed, a compiled loop takes the same two contractions over the taps with a weight only
(posecnn._roi_kernels: 2-4 pixels a bin), the same values to float32 rounding.
"""

from __future__ import annotations

from types import ModuleType

import torch

from ycbvideo.compiled import kernels_module


def _sample_coords(lo: torch.Tensor, hi: torch.Tensor, bins: int, sampling: int) -> torch.Tensor:
    """(R, bins * sampling) sample positions in feature edge coordinates between ``lo`` and ``hi`` (R,)."""
    steps = torch.arange(bins * sampling, device=lo.device, dtype=lo.dtype)
    frac = (steps + 0.5) / (bins * sampling)  # uniform inside each bin, bins of equal width
    return lo[:, None] + frac[None, :] * (hi - lo)[:, None]


def _bilinear_taps(pos: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Integer taps (i0, i1) and weights (w0, w1) of positions ``pos`` (pixel-centre coordinates) on an
    axis of ``size`` pixels; weights are 0 for positions further than one pixel outside."""
    inside = (pos >= -1.0) & (pos <= size)
    p = pos.clamp(0.0, size - 1)
    i0 = p.floor().long().clamp(max=size - 1)
    i1 = (i0 + 1).clamp(max=size - 1)
    w1 = p - i0.to(p.dtype)
    w0 = 1.0 - w1
    mask = inside.to(p.dtype)
    return i0, i1, w0 * mask, w1 * mask


def roi_align(
    features: torch.Tensor,
    batch_index: torch.Tensor,
    boxes: torch.Tensor,
    spatial_scale: float,
    output_size: int = 7,
    sampling: int = 2,
) -> torch.Tensor:
    """Pool ``features`` inside each box.

    Args:
        features: (B, C, h, w) feature maps.
        batch_index: (R,) int64 image of each box.
        boxes: (R, 4) float ``(x1, y1, x2, y2)`` input-image pixels (inclusive pixel-centre span).
        spatial_scale: feature pixels per input pixel (1/8 for conv4_3, 1/16 for conv5_3).
        output_size: bins per side P.
        sampling: samples per bin per side.
    Returns:
        (R, C, P, P) pooled features (dtype and device of ``features``).
    """
    C, h, w = features.shape[1:]
    R = boxes.shape[0]
    if R == 0:
        return features.new_zeros((0, C, output_size, output_size))
    boxes = boxes.detach().to(features.dtype)
    s = float(spatial_scale)
    # edge coordinates on the feature map, then pixel-centre coordinates (minus 0.5)
    xs = _sample_coords(boxes[:, 0] * s, (boxes[:, 2] + 1.0) * s, output_size, sampling) - 0.5
    ys = _sample_coords(boxes[:, 1] * s, (boxes[:, 3] + 1.0) * s, output_size, sampling) - 0.5
    columns = _axis_weights(xs, w, output_size, sampling)  # (R, P, w)
    rows = _axis_weights(ys, h, output_size, sampling)  # (R, P, h)
    kernels = _kernels(features)
    if kernels is not None:  # inference: the taps with a weight only
        out = kernels.pooled(features.permute(0, 2, 3, 1).contiguous().numpy(), batch_index.long().numpy(),
                             rows.contiguous().numpy(), columns.contiguous().numpy())
        return torch.from_numpy(out).permute(0, 3, 1, 2).contiguous()  # (R, P, P, C) -> (R, C, P, P)
    # rows first, for every image at once (one product; the boxes' images picked after), then the columns
    B, P = features.shape[0], output_size
    f = features.permute(2, 0, 3, 1).reshape(h, B * w * C)  # (h, B, w, C): a view where B = 1 and channels last
    along_rows = (rows.reshape(R * P, h) @ f).view(R, P, B, w * C)
    if B == 1:  # every box on the one image: its rows as they are (picking them would copy them all)
        mine = along_rows.view(R, P, w, C)
    else:
        mine = along_rows[torch.arange(R, device=boxes.device), :, batch_index.long()].view(R, P, w, C)
    return (columns[:, None] @ mine).permute(0, 3, 1, 2).contiguous()  # (R, P, P, C) -> (R, C, P, P)


def _kernels(features: torch.Tensor) -> ModuleType | None:
    """The compiled pooling (posecnn._roi_kernels) for ``features`` without gradient: float32 on the CPU where
    numba is installed; else None (the matrix products)."""
    if features.device.type != "cpu" or features.dtype != torch.float32 or torch.is_grad_enabled():
        return None
    return kernels_module("._roi_kernels", __package__)


def _axis_weights(pos: torch.Tensor, size: int, bins: int, sampling: int) -> torch.Tensor:
    """(R, bins, size) each bin's weight on each pixel of an axis of ``size`` pixels: the mean over its
    ``sampling`` samples (``pos``: (R, bins * sampling) pixel-centre coordinates, bin after bin) of their
    two bilinear taps' weights."""
    i0, i1, w0, w1 = _bilinear_taps(pos, size)
    weights = pos.new_zeros(pos.shape + (size,))
    weights.scatter_add_(2, i0[..., None], w0[..., None]).scatter_add_(2, i1[..., None], w1[..., None])
    return weights.view(pos.shape[0], bins, sampling, size).mean(dim=2)
