"""RoI-align as two matrix products per image: the values of the sample-by-sample bilinear definition (the
brute force of test_network) to float32 rounding, on channels-last maps too, and exact gradients."""

from __future__ import annotations

import torch

from posecnn.roi_align import roi_align

from .test_network import brute_roi_align

BOXES = torch.tensor([[5.0, 3.0, 40.0, 30.0], [-20.0, -10.0, 60.0, 70.0], [13.3, 7.1, 14.2, 9.9],
                      [30.0, 20.0, 90.0, 80.0], [-30.0, -30.0, -12.0, -12.0]])  # the last: outside, zeros


def test_separable_pooling_matches_the_samples_on_channels_last_maps():
    torch.manual_seed(3)
    feat = torch.randn(3, 5, 6, 7).contiguous(memory_format=torch.channels_last)  # the network's layout
    bidx = torch.tensor([2, 0, 2, 1, 0])
    out = roi_align(feat, bidx, BOXES, 1 / 8, output_size=4, sampling=2)
    assert out.shape == (5, 5, 4, 4) and out.is_contiguous()
    for r in range(len(BOXES)):
        ref = brute_roi_align(feat, int(bidx[r]), BOXES[r].tolist(), 1 / 8, 4, 2)
        assert torch.allclose(out[r].double(), ref, atol=2e-6), r
    assert torch.equal(out[4], torch.zeros(5, 4, 4))
    assert torch.allclose(roi_align(feat.contiguous(), bidx, BOXES, 1 / 8, 4, 2), out, atol=1e-6)


def test_gradients_into_the_features_are_exact():
    torch.manual_seed(4)
    feat = torch.randn(2, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    bidx = torch.tensor([1, 0, 1, 0, 1])
    assert torch.autograd.gradcheck(lambda f: roi_align(f, bidx, BOXES, 1 / 8, output_size=2, sampling=2), (feat,))
    roi_align(feat, bidx, BOXES, 1 / 8, output_size=2, sampling=2).sum().backward()
    assert feat.grad[0].abs().sum() > 0 and feat.grad[1].abs().sum() > 0


def test_one_image_batches_take_the_rows_as_they_are():
    """B = 1 (inference): the boxes' rows are used without picking them by image; the same values and
    gradients as the definition."""
    torch.manual_seed(5)
    feat = torch.randn(1, 4, 6, 7).contiguous(memory_format=torch.channels_last)
    bidx = torch.zeros(len(BOXES), dtype=torch.long)
    out = roi_align(feat, bidx, BOXES, 1 / 8, output_size=3, sampling=2)
    for r in range(len(BOXES)):
        ref = brute_roi_align(feat, 0, BOXES[r].tolist(), 1 / 8, 3, 2)
        assert torch.allclose(out[r].double(), ref, atol=2e-6), r
    two = torch.cat([torch.randn_like(feat), feat]).contiguous(memory_format=torch.channels_last)
    assert torch.allclose(roi_align(two, bidx + 1, BOXES, 1 / 8, 3, 2), out, atol=1e-6)
    f64 = feat.double().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda f: roi_align(f, bidx, BOXES, 1 / 8, output_size=2, sampling=2), (f64,))


def test_inference_without_gradient_gives_the_same_values():
    """Without gradient (inference) on the CPU the compiled pooling runs where numba is installed (the taps
    with a weight only): the definition's values to float32 rounding, on several images, boxes reaching
    past the map and one outside it (zeros)."""
    torch.manual_seed(6)
    feat = torch.randn(3, 9, 6, 7).contiguous(memory_format=torch.channels_last)
    bidx = torch.tensor([2, 0, 2, 1, 0])
    with torch.no_grad():
        out = roi_align(feat, bidx, BOXES, 1 / 8, output_size=4, sampling=2)
        out16 = roi_align(feat, bidx, BOXES * 2, 1 / 16, output_size=3, sampling=3)
    assert out.shape == (5, 9, 4, 4) and out.is_contiguous()
    for r in range(len(BOXES)):
        assert torch.allclose(out[r].double(), brute_roi_align(feat, int(bidx[r]), BOXES[r].tolist(), 1 / 8, 4, 2),
                              atol=2e-6), r
        assert torch.allclose(out16[r].double(), brute_roi_align(feat, int(bidx[r]), (BOXES[r] * 2).tolist(), 1 / 16,
                                                                 3, 3), atol=2e-6), r
    assert torch.equal(out[4], torch.zeros(9, 4, 4))
    assert torch.allclose(out, roi_align(feat, bidx, BOXES, 1 / 8, output_size=4, sampling=2).detach(), atol=1e-6)
