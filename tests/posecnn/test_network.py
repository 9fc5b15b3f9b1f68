"""The PoseCNN network: layer sizes against VGG16's published counts, pixel alignment of the
upsampling, RoI-align against hand-worked values and a brute-force loop, ImageNet weight loading."""

from __future__ import annotations

import math

import pytest
import torch

from posecnn.network import (
    NetworkConfig,
    PoseCNN,
    _upsample,
    count_parameters,
    pointwise,
    load_vgg16_weights,
    normalize_image,
)
from posecnn.roi_align import roi_align
from ycbvideo.errors import BadInputError, MissingFileError

# torchvision's vgg16().features: the 13 convolutions' indices
VGG16_CONV_INDICES = (0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28)


def tiny_config(**kw) -> NetworkConfig:
    base = dict(input_width=64, input_height=48, width_multiplier=1 / 16, semantic_channels=4,
                center_channels=6, fc_width=16, num_classes=4)
    base.update(kw)
    return NetworkConfig.cpu(**base)


def test_paper_configuration_has_vgg16_sizes_and_output_shapes():
    with torch.device("meta"):  # no memory: shapes and parameter counts only
        net = PoseCNN(NetworkConfig.paper())
        images = torch.zeros(1, 3, 480, 640)
        out = net(images, torch.zeros(3, dtype=torch.long), torch.zeros(3, 4), torch.ones(3, dtype=torch.long))
    # VGG16's 13 convolutions hold 14,714,688 parameters (Simonyan & Zisserman; torchvision's features)
    assert count_parameters(net.features) == 14_714_688
    convs = [i for i, m in enumerate(net.features) if isinstance(m, torch.nn.Conv2d)]
    pools = [i for i, m in enumerate(net.features) if isinstance(m, torch.nn.MaxPool2d)]
    assert tuple(convs) == VGG16_CONV_INDICES and len(pools) == 4
    # fc6 takes the 7 x 7 x 512 RoI features as VGG16's first FC layer does; fc7 4096 -> 4096
    assert count_parameters(net.rotation.fc6) == 7 * 7 * 512 * 4096 + 4096
    assert count_parameters(net.rotation.fc7) == 4096 * 4096 + 4096
    assert net.rotation.fc_quat.out_features == 4 * 22
    assert net.semantic.embed8.out_channels == 64 and net.center.embed8.out_channels == 128
    assert out["semantic"].shape == (1, 22, 480, 640)
    assert out["center"].shape == (1, 66, 480, 640)
    assert out["quaternion"].shape == (3, 4)


def test_backbone_feature_strides_and_cpu_widths():
    cfg = NetworkConfig.cpu()
    assert cfg.vgg_channels == (16, 32, 64, 128, 128)
    assert (cfg.input_width, cfg.input_height) == (320, 240)
    net = PoseCNN(tiny_config())
    f8, f16 = net.backbone(torch.zeros(2, 3, 48, 64))
    assert f8.shape == (2, 32, 6, 8) and f16.shape == (2, 32, 3, 4)


def test_he_initialisation_keeps_the_signal_through_the_backbone():
    # torch's default initialisation shrinks the activations ~100x by conv5_3 (0.01 for unit inputs);
    # He (fan-in) keeps them of order one
    torch.manual_seed(3)
    net = PoseCNN(NetworkConfig.cpu())
    f8, f16 = net.backbone(torch.randn(1, 3, 96, 128))
    assert 0.3 < f8.std().item() < 30 and 0.3 < f16.std().item() < 30
    assert torch.count_nonzero(net.features[0].bias) == 0


def test_forward_any_size_unit_quaternions_and_gradients():
    torch.manual_seed(0)
    net = PoseCNN(tiny_config())
    images = torch.randn(2, 3, 37, 50)  # not multiples of 16: padded inside, cropped back
    boxes = torch.tensor([[3.0, 4.0, 20.0, 30.0], [0.0, 0.0, 49.0, 36.0]])
    out = net(images, torch.tensor([0, 1]), boxes, torch.tensor([1, 3]))
    assert out["semantic"].shape == (2, 4, 37, 50) and out["center"].shape == (2, 12, 37, 50)
    assert torch.allclose(out["quaternion"].norm(dim=1), torch.ones(2), atol=1e-6)
    out["quaternion"][:, 0].sum().backward()
    assert net.features[0].weight.grad.abs().sum() > 0  # rotation loss reaches the backbone
    assert net.rotation.fc6.weight.grad.abs().sum() > 0
    # the quaternion of a box is its own class's 4 outputs
    net.eval()
    with torch.no_grad():
        a = net(images, torch.tensor([0]), boxes[:1], torch.tensor([1]))["quaternion"]
        b = net(images, torch.tensor([0]), boxes[:1], torch.tensor([2]))["quaternion"]
    assert not torch.allclose(a, b)


@pytest.mark.parametrize("depthwise", [False, True])
def test_upsampling_is_pixel_aligned_bilinear(depthwise):
    # feature pixel j at 1/8 covers image pixels 8j .. 8j+7, its centre at 8j + 3.5: a ramp f(j) = j
    # upsampled bilinearly is (u - 3.5) / 8 at image pixel u (away from the borders)
    ramp = torch.arange(6.0).view(1, 1, 1, 6).repeat(1, 3, 6, 1)
    up8 = _upsample(3, 8, depthwise)(ramp)[0, :, 24]
    u = torch.arange(8, 36, dtype=torch.float32)
    assert torch.allclose(up8[:, 8:36], ((u - 3.5) / 8).expand(3, -1), atol=1e-5)
    up2 = _upsample(3, 2, depthwise)(ramp)[0, :, 6]
    u = torch.arange(2, 10, dtype=torch.float32)
    assert torch.allclose(up2[:, 2:10], ((u - 0.5) / 2).expand(3, -1), atol=1e-5)


def test_centre_channels_of_some_classes_are_the_full_maps():
    """centers_of(ids): the full centre map's channels of those classes, in their order, in either layout
    (the 1x1 score computed for those outputs only), with and without gradients; dense's map is all of them."""
    torch.manual_seed(5)
    model = PoseCNN(tiny_config(num_classes=6)).eval()
    images = torch.randn(2, 3, 40, 56)  # padded inside to 48 x 64, cropped back
    for x in (images, images.contiguous(memory_format=torch.channels_last)):
        with torch.no_grad():
            _, full, _, _ = model.dense(x)
            f8, f16 = model.padded_backbone(x)
            part = model.centers_of(f8, f16, [4, 1], (40, 56))
            assert torch.equal(model.centers_of(f8, f16, None, (40, 56)), full)
        assert full.shape == (2, 18, 40, 56) and part.shape == (2, 6, 40, 56)
        assert torch.allclose(part, full[:, [12, 13, 14, 3, 4, 5]], rtol=1e-5, atol=1e-6)
    assert model.centers_of(f8, f16, [], (40, 56)).shape == (2, 0, 40, 56)  # nothing labelled
    with pytest.raises(BadInputError, match="centre ids"):
        model.centers_of(f8, f16, [6], (40, 56))
    f8, f16 = model.padded_backbone(images)
    grad = model.centers_of(f8, f16, [2], (40, 56))
    grad.sum().backward()
    assert model.center.score.weight.grad[6:9].abs().sum() > 0 and model.center.score.weight.grad[:6].abs().sum() == 0


def test_training_forward_can_leave_the_centre_score_to_the_loss():
    """forward(center_features=True): the semantic scores and quaternions as ever, and the centre branch before
    its last convolution, whose dense map is forward's centre map (cropped like it for padded inputs)."""
    from posecnn.network import CenterFeatures

    torch.manual_seed(7)
    model = PoseCNN(tiny_config(num_classes=5)).eval()
    images = torch.randn(2, 3, 40, 56)
    b, boxes, cls = torch.tensor([0, 1]), torch.tensor([[2.0, 3.0, 30.0, 20.0], [5.0, 5.0, 40.0, 35.0]]), torch.tensor([1, 3])
    with torch.no_grad():
        plain = model(images, b, boxes, cls)
        split = model(images, b, boxes, cls, center_features=True)
    assert isinstance(split["center"], CenterFeatures) and split["center"].features.shape[-2:] == (40, 56)
    assert torch.equal(split["semantic"], plain["semantic"]) and torch.equal(split["quaternion"], plain["quaternion"])
    assert torch.allclose(split["center"].dense(), plain["center"], rtol=1e-5, atol=1e-6)


def test_channels_last_inference_gives_the_dense_outputs():
    """run_network's layout (channels-last images, no gradient; the 1x1 convolutions through oneDNN):
    the dense outputs of the plain forward within float32 rounding, the labels the same, and so a 1x1
    convolution's; with gradients the plain convolution (and its gradient)."""
    torch.manual_seed(3)
    model = PoseCNN(tiny_config(num_classes=6)).eval()
    images = torch.randn(2, 3, 48, 64)
    with torch.no_grad():
        plain = model.dense(images)
        fast = model.dense(images.contiguous(memory_format=torch.channels_last))
    for a, b in zip(plain, fast):
        assert a.shape == b.shape and torch.allclose(a, b, rtol=1e-4, atol=1e-5)
    assert torch.equal(plain[0].argmax(1), fast[0].argmax(1))
    conv = torch.nn.Conv2d(8, 5, 1)
    x = torch.randn(2, 8, 12, 16).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        assert torch.allclose(pointwise(conv, x), conv(x), rtol=1e-5, atol=1e-6)
    x.requires_grad_(True)
    pointwise(conv, x).sum().backward()
    assert x.grad is not None and conv.weight.grad is not None


def test_normalize_image():
    rgb = torch.full((3, 2, 2), 255, dtype=torch.uint8)
    x = normalize_image(rgb)
    assert torch.allclose(x[:, 0, 0], torch.tensor([(1 - 0.485) / 0.229, (1 - 0.456) / 0.224, (1 - 0.406) / 0.225]))


def test_config_round_trip_and_bad_values():
    cfg = NetworkConfig.cpu()
    assert NetworkConfig.from_dict(cfg.to_dict()) == cfg
    assert NetworkConfig.named("paper") == NetworkConfig.paper()
    with pytest.raises(BadInputError, match="fc_width"):
        NetworkConfig(fc_width=0)
    with pytest.raises(BadInputError, match="unknown configuration"):
        NetworkConfig.named("big")
    with pytest.raises(BadInputError, match="unknown fields"):
        NetworkConfig.from_dict({"widths": 3})


# ----------------------------------------------------------------------------- RoI-align


def brute_roi_align(features, b, box, scale, P, S):
    """Per-sample loops: bilinear interpolation written out, zero more than a pixel outside."""
    C, h, w = features.shape[1:]
    out = torch.zeros(C, P, P, dtype=torch.float64)
    x_lo, x_hi = box[0] * scale, (box[2] + 1) * scale
    y_lo, y_hi = box[1] * scale, (box[3] + 1) * scale
    for i in range(P):
        for j in range(P):
            acc = torch.zeros(C, dtype=torch.float64)
            for si in range(S):
                for sj in range(S):
                    y = y_lo + (i + (si + 0.5) / S) * (y_hi - y_lo) / P - 0.5
                    x = x_lo + (j + (sj + 0.5) / S) * (x_hi - x_lo) / P - 0.5
                    if y < -1 or y > h or x < -1 or x > w:
                        continue
                    y, x = min(max(y, 0.0), h - 1), min(max(x, 0.0), w - 1)
                    y0, x0 = int(math.floor(y)), int(math.floor(x))
                    y1, x1 = min(y0 + 1, h - 1), min(x0 + 1, w - 1)
                    ly, lx = y - y0, x - x0
                    f = features[b].double()
                    acc += ((1 - ly) * (1 - lx) * f[:, y0, x0] + (1 - ly) * lx * f[:, y0, x1]
                            + ly * (1 - lx) * f[:, y1, x0] + ly * lx * f[:, y1, x1])
            out[:, i, j] = acc / S**2
    return out


def test_roi_align_linear_features_hand_worked():
    # f(x, y) = x + 10 y at feature pixel centres; bilinear sampling of a linear map is exact, so a bin
    # averages to f at its centre (samples away from the border, where clamping would bend it).
    # Box (8, 8)-(23, 23) at 1/8 spans feature edges [1, 3] x [1, 3]: 2 x 2 bins centred at edge
    # coordinates 1.5, 2.5, i.e. feature pixel centres 1, 2 in x and in y.
    h, w = 4, 5
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    feat = (xs + 10 * ys)[None, None]
    out = roi_align(feat, torch.tensor([0]), torch.tensor([[8.0, 8.0, 23.0, 23.0]]), 1 / 8, output_size=2, sampling=2)
    assert torch.allclose(out[0, 0], torch.tensor([[11.0, 12.0], [21.0, 22.0]]), atol=1e-6)


def test_roi_align_matches_brute_force_and_passes_gradients():
    torch.manual_seed(1)
    feat = torch.randn(2, 3, 6, 7, requires_grad=True)
    boxes = torch.tensor([[5.0, 3.0, 40.0, 30.0], [-20.0, -10.0, 60.0, 70.0], [13.3, 7.1, 14.2, 9.9]])
    bidx = torch.tensor([1, 0, 1])
    out = roi_align(feat, bidx, boxes, 1 / 8, output_size=3, sampling=2)
    for r in range(3):
        ref = brute_roi_align(feat.detach(), int(bidx[r]), boxes[r].tolist(), 1 / 8, 3, 2)
        assert torch.allclose(out[r].double(), ref, atol=1e-5)
    out.sum().backward()
    assert feat.grad[0].abs().sum() > 0 and feat.grad[1].abs().sum() > 0
    assert roi_align(feat, torch.zeros(0, dtype=torch.long), torch.zeros(0, 4), 1 / 8).shape == (0, 3, 7, 7)


# ----------------------------------------------------------------------------- ImageNet weights


def test_load_vgg16_weights_in_torchvision_naming(tmp_path):
    cfg = tiny_config()
    net = PoseCNN(cfg)
    torch.manual_seed(2)
    state = {}
    for i, m in zip(VGG16_CONV_INDICES, [m for m in net.features if isinstance(m, torch.nn.Conv2d)]):
        state[f"features.{i}.weight"] = torch.randn_like(m.weight)
        state[f"features.{i}.bias"] = torch.randn_like(m.bias)
    for src, layer in (("classifier.0", net.rotation.fc6), ("classifier.3", net.rotation.fc7)):
        state[f"{src}.weight"] = torch.randn_like(layer.weight)
        state[f"{src}.bias"] = torch.randn_like(layer.bias)
    state["classifier.6.weight"] = torch.randn(1000, cfg.fc_width)  # ImageNet classes: ignored
    path = tmp_path / "vgg16.pth"
    torch.save(state, path)
    loaded = load_vgg16_weights(net, path)
    assert len(loaded) == 2 * 13 + 4
    assert torch.equal(net.features[28].weight, state["features.28.weight"])  # conv5_3
    assert torch.equal(net.features[0].bias, state["features.0.bias"])  # conv1_1
    assert torch.equal(net.rotation.fc7.weight, state["classifier.3.weight"])
    # nested under "state_dict", backbone only
    torch.save({"state_dict": {k: v for k, v in state.items() if k.startswith("features.")}}, path)
    assert len(load_vgg16_weights(PoseCNN(cfg), path, fc=False)) == 26


def test_load_vgg16_weights_errors(tmp_path):
    net = PoseCNN(tiny_config())
    with pytest.raises(MissingFileError):
        load_vgg16_weights(net, tmp_path / "absent.pth")
    path = tmp_path / "paper.pth"
    torch.save({"features.0.weight": torch.zeros(64, 3, 3, 3)}, path)  # full-width conv1_1
    with pytest.raises(BadInputError, match=r"features\.0\.weight has shape \(64, 3, 3, 3\)"):
        load_vgg16_weights(net, path)
    (tmp_path / "junk.pth").write_text("not torch")
    with pytest.raises(BadInputError, match="junk.pth"):
        load_vgg16_weights(net, tmp_path / "junk.pth")
