"""posecnn.upsample: both forms of the depthwise deconvolution against torch's ConvTranspose2d (float64, to
rounding), gradients included, on odd sizes and both memory layouts; the state_dict is ConvTranspose2d's."""

from __future__ import annotations

import pytest
import torch
import torch.nn as nn

import posecnn.upsample as upsample
from posecnn.network import NetworkConfig, PoseCNN
from posecnn.upsample import DepthwiseUpsample


def _pair(channels: int, factor: int, seed: int) -> tuple[DepthwiseUpsample, nn.ConvTranspose2d]:
    torch.manual_seed(seed)
    ours = DepthwiseUpsample(channels, factor).double()
    nn.init.normal_(ours.weight)
    ref = nn.ConvTranspose2d(channels, channels, 2 * factor, stride=factor, padding=factor // 2, groups=channels,
                             bias=False).double()
    ref.load_state_dict(ours.state_dict())
    return ours, ref


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("factor, size, channels_last", [(8, (3, 5), True), (2, (4, 7), False), (4, (1, 1), True)])
def test_same_map_and_gradients_as_conv_transpose(monkeypatch, compiled, factor, size, channels_last):
    if compiled and upsample._kernels() is None:
        pytest.skip("numba is not installed (the fast extra)")
    if not compiled:
        monkeypatch.setattr(upsample, "_kernels", lambda: None)
    ours, ref = _pair(3, factor, seed=factor)
    x = torch.randn(2, 3, *size, dtype=torch.float64)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    x.requires_grad_()
    y, y_ref = ours(x), ref(x)
    assert y.shape == (2, 3, factor * size[0], factor * size[1]) == y_ref.shape
    assert torch.allclose(y, y_ref, rtol=0, atol=1e-12)
    g = torch.randn_like(y_ref)
    gx, gw = torch.autograd.grad(y, (x, ours.weight), g)
    gx_ref, gw_ref = torch.autograd.grad(y_ref, (x, ref.weight), g)
    assert torch.allclose(gx, gx_ref, rtol=0, atol=1e-11) and torch.allclose(gw, gw_ref, rtol=0, atol=1e-11)


def test_compiled_form_passes_gradcheck():
    if upsample._kernels() is None:
        pytest.skip("numba is not installed (the fast extra)")
    ours, _ = _pair(2, 2, seed=3)
    x = torch.randn(1, 2, 3, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, w: upsample._CompiledDeconv.apply(a, w, 2, 1), (x, ours.weight))


def test_float32_network_outputs_match_conv_transpose_layers():
    """The cpu network with its depthwise upsamplings swapped for ConvTranspose2d layers holding the same
    weights gives the same dense outputs to float32 rounding (the weights still load as before)."""
    torch.manual_seed(0)
    net = PoseCNN(NetworkConfig.cpu(num_classes=4, input_width=64, input_height=48)).eval()
    ref = PoseCNN(NetworkConfig.cpu(num_classes=4, input_width=64, input_height=48)).eval()
    for branch in (ref.semantic, ref.center):
        for name in ("up2", "up8"):
            old = getattr(branch, name)
            setattr(branch, name, nn.ConvTranspose2d(old.in_channels, old.out_channels, old.kernel_size, stride=old.stride,
                                                     padding=old.padding, groups=old.groups, bias=False))
    ref.load_state_dict(net.state_dict())
    images = torch.randn(1, 3, 48, 64)
    with torch.no_grad():
        a, b = net.dense(images), ref.dense(images)
    for ours, theirs in zip(a[:2], b[:2]):
        assert torch.allclose(ours, theirs, rtol=1e-5, atol=1e-5)
    assert isinstance(net.center.up8, DepthwiseUpsample) and not isinstance(ref.center.up8, DepthwiseUpsample)


def test_odd_factor_refused():
    with pytest.raises(ValueError, match="even factor"):
        DepthwiseUpsample(4, 3)
