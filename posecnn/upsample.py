"""The CPU network's depthwise x``factor`` deconvolutions, computed without torch's grouped transposed
convolution.

A transposed convolution with stride s, kernel 2s and padding s/2 gives output pixel ``s a + r - s/2``
(r in [0, s)) from input pixels a and a - 1 only, weighted by kernel taps r and r + s (per axis). Two forms
of that same linear map (the same weights and state_dict as ``nn.ConvTranspose2d``; outputs and gradients
agree with it to float32 rounding: tests/posecnn/test_upsample.py):

- on a CPU with numba installed (the ``fast`` extra), compiled loops over channels-last arrays
  (``_upsample_kernels``): each output pixel's 2 x 2 taps, and one pass over the output's gradient for
  both gradients;
- on a CPU without numba, each of the s x s output phases (r, q) is a 2 x 2 convolution of the input
  padded by one pixel: one grouped 2 x 2 convolution with s^2 outputs per channel, a pixel shuffle and a
  crop.

On other devices the layer is torch's ConvTranspose2d itself.

On a CPU torch's grouped transposed-convolution backward was the slowest layer of a training step
(benchmarks/RESULTS.md, "Training step speed").
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ycbvideo.compiled import kernels_module


def _kernels() -> ModuleType | None:
    """The compiled kernels module, or None where numba is not installed."""
    return kernels_module("._upsample_kernels", __package__)


class _CompiledDeconv(torch.autograd.Function):
    """The depthwise deconvolution of a CPU float tensor with the compiled kernels (channels-last)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: torch.Tensor, stride: int, padding: int) -> torch.Tensor:
        kernels = _kernels()
        xl = x.detach().permute(0, 2, 3, 1).contiguous()  # (B, h, w, C): free for a channels-last x
        k = weight.detach()[:, 0].permute(1, 2, 0).contiguous()  # (2s, 2s, C)
        B, h, w, C = xl.shape
        y = torch.empty((B, stride * h, stride * w, C), dtype=x.dtype)
        kernels.forward(xl.numpy(), k.numpy(), stride, padding, y.numpy())
        ctx.save_for_backward(xl, k)
        ctx.stride, ctx.padding = stride, padding
        return y.permute(0, 3, 1, 2)  # (B, C, s h, s w), channels-last in memory

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        xl, k = ctx.saved_tensors
        gy = grad.permute(0, 2, 3, 1).contiguous()
        gx = torch.empty_like(xl)
        gk = np.zeros(k.shape, dtype=np.float64)
        _kernels().backward(xl.numpy(), k.numpy(), ctx.stride, ctx.padding, gy.numpy(), gx.numpy(), gk)
        g_weight = torch.from_numpy(gk).to(k.dtype).permute(2, 0, 1)[:, None].contiguous()  # (C, 1, 2s, 2s)
        return gx.permute(0, 3, 1, 2), g_weight, None, None


class DepthwiseUpsample(nn.ConvTranspose2d):
    """x``factor`` upsampling of each of ``channels`` channels on its own (``factor`` even): a
    ``ConvTranspose2d(channels, channels, 2 factor, stride=factor, padding=factor // 2, groups=channels,
    bias=False)`` computed by one of the module's two forms. (B, C, h, w) -> (B, C, factor h, factor w)."""

    def __init__(self, channels: int, factor: int) -> None:
        if factor < 2 or factor % 2:
            raise ValueError(f"DepthwiseUpsample needs an even factor, got {factor}")
        super().__init__(channels, channels, 2 * factor, stride=factor, padding=factor // 2, groups=channels,
                         bias=False)

    def phase_kernels(self) -> torch.Tensor:
        """(C s^2, 1, 2, 2) kernels: output channel c s^2 + r s + q holds phase (r, q) of channel c; its tap
        (i, j) reads input pixel (a + i - 1, b + j - 1), i.e. deconvolution tap (r + s (1 - i), q + s (1 - j))."""
        s, c = self.stride[0], self.in_channels
        w = self.weight[:, 0].reshape(c, 2, s, 2, s)  # (c, row half, r, column half, q)
        return w.flip(1, 3).permute(0, 2, 4, 1, 3).reshape(c * s * s, 1, 2, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.device.type != "cpu":
            return super().forward(x)  # torch's own layer on an accelerator (not measured against these forms)
        s, p = self.stride[0], self.padding[0]
        if x.dtype in (torch.float32, torch.float64) and _kernels() is not None:
            return _CompiledDeconv.apply(x, self.weight, s, p)
        h, w = x.shape[-2:]
        phases = F.conv2d(F.pad(x, (1, 1, 1, 1)), self.phase_kernels(), groups=self.in_channels)
        return F.pixel_shuffle(phases, s)[..., p: p + s * h, p: p + s * w]
