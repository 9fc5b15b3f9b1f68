"""The PoseCNN network (Xiang et al., RSS 2018, Sec. III), in plain PyTorch (same code on CPU and CUDA).

- Backbone: VGG16's 13 convolutions and 4 max-poolings; features at 1/8 (conv4_3) and 1/16 (conv5_3).
  The layers sit at torchvision's indices (``features.0`` ... ``features.28``) so ImageNet weights in
  torchvision's state-dict naming load directly (``load_vgg16_weights``).
- Semantic branch: 1x1 convolutions to ``semantic_channels`` (64) on both feature maps, a x2
  deconvolution of the 1/16 one, sum, a x8 deconvolution to the input size, a 1x1 convolution to n class
  scores (n includes the background, class 0).
- Centre branch: the same with ``center_channels`` (128) and 3n outputs; channels ``3c, 3c+1, 3c+2``
  are class c's unit direction to the object centre (nx, ny) and the centre's depth Tz (metres).
- Rotation branch: RoI-align (7x7) on the 1/8 and 1/16 features of each box, summed, then FC 4096,
  FC 4096 and FC 4n; the quaternion (w, x, y, z) of a box is the 4 outputs of its class, normalised.
  Boxes come from Hough voting at inference (posecnn.hough; no gradient flows through it) and from
  the ground truth in training.

Images enter normalised with the ImageNet mean and standard deviation (``normalize_image``), RGB order.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import torch
from torch import nn

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.validate import check_known_fields

from .roi_align import roi_align
from .upsample import DepthwiseUpsample

#: ImageNet statistics torchvision's VGG16 weights were trained with (RGB, images in [0, 1]).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: VGG16 convolutions per block and where torchvision's ``features`` puts each layer.
VGG16_BLOCKS = (2, 2, 3, 3, 3)
VGG16_CHANNELS = (64, 128, 256, 512, 512)
#: Input sizes must be multiples of this (the 1/16 feature map); others are padded inside.
STRIDE = 16


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of a PoseCNN network.

    Attributes:
        num_classes: n, the number of semantic outputs: the object set's largest id + 1 (class 0 is the
            background; ids a set leaves unused keep their unused outputs). Training sets it from the
            dataset's set (``ObjectSet.num_classes``); the default, 22, is the YCB-Video set's.
        input_width, input_height: the image size the network is trained and run at (pixels).
        width_multiplier: scale of VGG16's channel widths (1.0 = the paper; 0.25 for a CPU).
        semantic_channels: embedding width of the semantic branch (paper: 64).
        center_channels: embedding width of the centre branch (paper: 128).
        fc_width: width of the two hidden FC layers of the rotation branch (paper: 4096).
        roi_size: RoI-align output bins per side (paper / Fast R-CNN: 7).
        roi_sampling: bilinear samples per bin per side.
        fc_dropout: dropout after each hidden FC layer in training (VGG16's classifier: 0.5).
        depthwise_deconv: upsample each channel on its own (grouped deconvolutions, bilinear at start)
            instead of the paper's full channel-mixing deconvolutions; 1/channels of their cost.
    """

    num_classes: int = 22
    input_width: int = 640
    input_height: int = 480
    width_multiplier: float = 1.0
    semantic_channels: int = 64
    center_channels: int = 128
    fc_width: int = 4096
    roi_size: int = 7
    roi_sampling: int = 2
    fc_dropout: float = 0.5
    depthwise_deconv: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "depthwise_deconv":
                if not isinstance(v, bool):
                    raise BadInputError(f"network config {f.name}", f"must be true or false, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or (f.name != "fc_dropout" and v <= 0):
                raise BadInputError(f"network config {f.name}", f"must be a positive number, got {v!r}")
        if self.num_classes < 2:
            raise BadInputError("network config num_classes", "needs the background and at least one class")
        if self.fc_dropout >= 1:
            raise BadInputError("network config fc_dropout", f"must be in [0, 1), got {self.fc_dropout}")

    @property
    def vgg_channels(self) -> tuple[int, ...]:
        """Output channels of the five VGG16 blocks at this width multiplier."""
        return tuple(max(1, int(round(c * self.width_multiplier))) for c in VGG16_CHANNELS)

    @classmethod
    def paper(cls, **overrides) -> "NetworkConfig":
        """The paper's network: full VGG16 widths, 64/128 embeddings, FC 4096, 640 x 480 input."""
        return cls(**overrides)

    @classmethod
    def cpu(cls, **overrides) -> "NetworkConfig":
        """A network sized for a CPU: 1/4 VGG16 widths, 16/32 embeddings, depthwise deconvolutions,
        FC 256, 320 x 240 input."""
        base = dict(input_width=320, input_height=240, width_multiplier=0.25, semantic_channels=16,
                    center_channels=32, fc_width=256, depthwise_deconv=True)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def named(cls, name: str, **overrides) -> "NetworkConfig":
        """``"paper"`` or ``"cpu"``."""
        makers = {"paper": cls.paper, "cpu": cls.cpu}
        if name not in makers:
            raise BadInputError("network config", f"unknown configuration {name!r} (known: paper, cpu)")
        return makers[name](**overrides)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "NetworkConfig":
        check_known_fields(cls, d, "network config")
        return cls(**d)


def normalize_image(rgb: torch.Tensor) -> torch.Tensor:
    """(..., 3, H, W) float image: uint8 RGB (0..255) or float in [0, 1] -> ImageNet-normalised float32."""
    x = rgb.float() / 255.0 if rgb.dtype == torch.uint8 else rgb.float()
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(3, 1, 1)
    return (x - mean) / std


def vgg16_features(channels: tuple[int, ...]) -> nn.Sequential:
    """VGG16's 13 3x3 convolutions (each + ReLU) and the 4 max-poolings before conv5 (pool5 left out).

    Module indices equal torchvision's ``vgg16().features`` (convolutions at 0, 2, 5, 7, 10, 12, 14, 17,
    19, 21, 24, 26, 28), so its state-dict keys match.
    """
    layers: list[nn.Module] = []
    c_in = 3
    for block, (n_conv, c_out) in enumerate(zip(VGG16_BLOCKS, channels)):
        for _ in range(n_conv):
            layers += [nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(inplace=True)]
            c_in = c_out
        if block < len(VGG16_BLOCKS) - 1:
            layers.append(nn.MaxPool2d(2, 2))
    return nn.Sequential(*layers)


#: Index (in ``features``) of the ReLU after conv4_3, whose output is the 1/8 feature map.
CONV4_3_OUT = 22


def bilinear_kernel(kernel: int) -> torch.Tensor:
    """(k, k) kernel with which a stride-k/2 deconvolution upsamples bilinearly (FCN initialisation)."""
    factor = (kernel + 1) // 2
    centre = factor - 1 if kernel % 2 == 1 else factor - 0.5
    r = torch.arange(kernel, dtype=torch.float32)
    k1 = 1.0 - (r - centre).abs() / factor
    return k1[:, None] * k1[None, :]


def _upsample(channels: int, factor: int, depthwise: bool) -> nn.ConvTranspose2d:
    """A x``factor`` deconvolution (kernel 2 factor, stride factor), initialised to bilinear upsampling of
    each channel (channel-mixing weights start at zero unless ``depthwise``, which has none; a depthwise
    one runs as :class:`posecnn.upsample.DepthwiseUpsample`, the same layer and weights)."""
    if depthwise and factor % 2 == 0:
        up = DepthwiseUpsample(channels, factor)
    else:
        up = nn.ConvTranspose2d(channels, channels, 2 * factor, stride=factor, padding=factor // 2,
                                groups=channels if depthwise else 1, bias=False)
    with torch.no_grad():
        up.weight.zero_()
        k = bilinear_kernel(2 * factor)
        idx = torch.arange(channels)
        if depthwise:
            up.weight[:, 0] = k
        else:
            up.weight[idx, idx] = k
    return up


class DenseBranch(nn.Module):
    """1x1 embeddings of the 1/8 and 1/16 features, x2 deconvolution of the 1/16, sum, x8 deconvolution,
    1x1 convolution to ``out_channels`` at the input resolution."""

    def __init__(self, c8: int, c16: int, channels: int, out_channels: int, depthwise: bool = False) -> None:
        super().__init__()
        self.embed8 = nn.Conv2d(c8, channels, 1)
        self.embed16 = nn.Conv2d(c16, channels, 1)
        self.up2 = _upsample(channels, 2, depthwise)
        self.up8 = _upsample(channels, 8, depthwise)
        self.score = nn.Conv2d(channels, out_channels, 1)

    def forward(self, f8: torch.Tensor, f16: torch.Tensor, outputs: torch.Tensor | None = None) -> torch.Tensor:
        """(B, out_channels, H, W) scores, or (B, k, H, W) those of the k channels ``outputs`` ((k,) int64
        indices, in that order) only."""
        return pointwise(self.score, self.features(f8, f16), outputs)

    def features(self, f8: torch.Tensor, f16: torch.Tensor) -> torch.Tensor:
        """(B, channels, H, W): the branch at the input resolution, before its last 1x1 convolution."""
        x = torch.relu(pointwise(self.embed8, f8)) + self.up2(torch.relu(pointwise(self.embed16, f16)))
        return self.up8(x)


@dataclass(frozen=True)
class CenterFeatures:
    """The centre branch before its last 1x1 convolution, in training: the loss computes the (nx, ny, Tz)
    of each labelled pixel's own class only (``at_pixels``) instead of all 3n channels everywhere.

    Attributes:
        features: (B, C, H, W) the branch's features at the input resolution (``DenseBranch.features``).
        weight: (3n, C) and bias: (3n,) or None: the last convolution's.
    """

    features: torch.Tensor
    weight: torch.Tensor
    bias: torch.Tensor | None

    def at_pixels(self, b: torch.Tensor, y: torch.Tensor, x: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
        """(P, 3) the channels 3c .. 3c + 2 of class ``classes[i]`` at pixel (``b``, ``y``, ``x``)[i] ((P,)
        int64 each): the dense map's values there, to float32 rounding."""
        f = self.features.permute(0, 2, 3, 1)[b, y, x]  # (P, C)
        every = torch.nn.functional.linear(f, self.weight, self.bias)  # (P, 3n): every class, at these pixels only
        pick = 3 * classes.long()[:, None] + torch.arange(3, device=f.device)
        return every.gather(1, pick)

    def dense(self) -> torch.Tensor:
        """(B, 3n, H, W) the whole map (the convolution itself)."""
        return nn.functional.conv2d(self.features, self.weight[:, :, None, None], self.bias)


def pointwise(conv: nn.Conv2d, x: torch.Tensor, outputs: torch.Tensor | None = None) -> torch.Tensor:
    """``conv(x)`` for a 1x1 convolution (stride 1, no padding, one group), or only its output channels
    ``outputs`` ((k,) int64, in that order). Inference on the CPU with channels-last float32 features
    (run_network's) goes to oneDNN's convolution directly: torch sends a 1x1 kernel to its im2col path,
    which took 13.7 ms for the centre branch's 32 -> 66 channels at 320 x 240 where oneDNN took 7.3 (one
    thread); the outputs are the same within float32 rounding."""
    weight, bias = conv.weight, conv.bias
    if outputs is not None:
        weight, bias = weight[outputs], None if bias is None else bias[outputs]
    if (x.device.type == "cpu" and x.dtype == torch.float32 and not torch.is_grad_enabled() and x.ndim == 4
            and torch.backends.mkldnn.is_available() and x.is_contiguous(memory_format=torch.channels_last)
            and not x.is_contiguous()):
        return torch.ops.aten.mkldnn_convolution(x, weight, bias, [0, 0], [1, 1], [1, 1], 1)
    return nn.functional.conv2d(x, weight, bias)


class RotationHead(nn.Module):
    """RoI-align on both feature maps, summed, FC, FC, FC to 4n quaternion outputs."""

    def __init__(self, config: NetworkConfig, channels: int) -> None:
        super().__init__()
        self.config = config
        n_in = channels * config.roi_size**2
        self.fc6 = nn.Linear(n_in, config.fc_width)
        self.fc7 = nn.Linear(config.fc_width, config.fc_width)
        self.fc_quat = nn.Linear(config.fc_width, 4 * config.num_classes)
        self.dropout = nn.Dropout(config.fc_dropout)

    def forward(self, f8: torch.Tensor, f16: torch.Tensor, batch_index: torch.Tensor, boxes: torch.Tensor,
                class_ids: torch.Tensor) -> torch.Tensor:
        """(R, 4) unit quaternions (w, x, y, z) of the R boxes, each from its class's outputs."""
        cfg = self.config
        pooled = roi_align(f8, batch_index, boxes, 1.0 / 8, cfg.roi_size, cfg.roi_sampling) + roi_align(
            f16, batch_index, boxes, 1.0 / 16, cfg.roi_size, cfg.roi_sampling)
        x = self.dropout(torch.relu(self.fc6(pooled.flatten(1))))
        x = self.dropout(torch.relu(self.fc7(x)))
        q = self.fc_quat(x).view(-1, cfg.num_classes, 4)
        q = q[torch.arange(q.shape[0], device=q.device), class_ids.long()]
        return q / q.norm(dim=1, keepdim=True).clamp_min(1e-8)


class PoseCNN(nn.Module):
    """PoseCNN: ``forward(images, batch_index, boxes, class_ids)`` gives every output the losses need.

    Outputs of ``forward`` (a dict):
        ``semantic``: (B, n, H, W) class scores (logits); ``center``: (B, 3n, H, W) per class
        (nx, ny, Tz), or with ``center_features`` the ``CenterFeatures`` it is computed from; ``quaternion``:
        (R, 4) unit quaternions of the boxes (empty when no boxes).
    """

    def __init__(self, config: NetworkConfig | None = None) -> None:
        super().__init__()
        self.config = config or NetworkConfig.paper()
        ch = self.config.vgg_channels
        n = self.config.num_classes
        self.features = vgg16_features(ch)
        dw = self.config.depthwise_deconv
        self.semantic = DenseBranch(ch[3], ch[4], self.config.semantic_channels, n, dw)
        self.center = DenseBranch(ch[3], ch[4], self.config.center_channels, 3 * n, dw)
        self.rotation = RotationHead(self.config, ch[4])  # conv4_3 and conv5_3 widths are equal: summed
        self._init_convolutions()

    def _init_convolutions(self) -> None:
        """He (fan-in) initialisation of every convolution, zero biases; the deconvolutions keep their
        bilinear start. With torch's default initialisation the activations of a plain 13-layer VGG
        shrink ~100x by conv5_3 and training from scratch hardly moves; ImageNet weights, where given,
        replace the backbone's."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
                nn.init.zeros_(m.bias)

    def backbone(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(f8, f16): conv4_3 (B, C4, H/8, W/8) and conv5_3 (B, C5, H/16, W/16) of padded images."""
        x = images
        f8 = None
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i == CONV4_3_OUT:
                f8 = x
        return f8, x

    def dense(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(semantic logits (B, n, H, W), centre (B, 3n, H, W), f8, f16) of (B, 3, H, W) normalised images.

        Images whose sides are not multiples of 16 are zero-padded at the bottom/right inside and the
        dense outputs cropped back to H x W.
        """
        f8, f16 = self.padded_backbone(images)
        H, W = images.shape[-2:]
        return self.semantic(f8, f16)[..., :H, :W], self.centers_of(f8, f16, None, (H, W)), f8, f16

    def padded_backbone(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(f8, f16) of (B, 3, H, W) normalised images, zero-padded at the bottom/right inside to sides that
        are multiples of 16 (``dense`` crops its outputs back)."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise BadInputError("images", f"expected B x 3 x H x W, got {tuple(images.shape)}")
        H, W = images.shape[-2:]
        pad_h, pad_w = (-H) % STRIDE, (-W) % STRIDE
        return self.backbone(nn.functional.pad(images, (0, pad_w, 0, pad_h)) if pad_h or pad_w else images)

    def centers_of(self, f8: torch.Tensor, f16: torch.Tensor, ids: list[int] | None,
                   size: tuple[int, int]) -> torch.Tensor:
        """The centre branch's (nx, ny, Tz) cropped to ``size`` (H, W): (B, 3n, H, W), or (B, 3k, H, W) for the
        k class ``ids`` only, 3 channels each in their order (the rest never computed: inference needs those
        of the labelled classes)."""
        outputs = None
        if ids is not None:
            n = self.config.num_classes
            if any(not 0 <= int(c) < n for c in ids):
                raise BadInputError("centre ids", f"must be class ids 0..{n - 1} of this network, got {list(ids)}")
            if not ids:  # nothing labelled: no channels (the branch is not run)
                return f8.new_zeros((f8.shape[0], 0, *size))
            ids_t = torch.as_tensor([int(c) for c in ids], dtype=torch.long, device=f8.device)
            outputs = (3 * ids_t[:, None] + torch.arange(3, device=f8.device)).reshape(-1)
        return self.center(f8, f16, outputs)[..., :size[0], :size[1]]

    def forward(self, images: torch.Tensor, batch_index: torch.Tensor | None = None,
                boxes: torch.Tensor | None = None, class_ids: torch.Tensor | None = None,
                center_features: bool = False) -> dict:
        """Dense outputs for ``images`` (B, 3, H, W) and quaternions for R boxes.

        Args:
            batch_index: (R,) int64 image of each box; boxes: (R, 4) (x1, y1, x2, y2) pixels (inclusive);
            class_ids: (R,) int64 class of each box (1..n-1). All three or none.
            center_features: ``center`` is the branch before its last convolution (``CenterFeatures``, which
                ``losses.center_loss`` takes; the trainer's form), not the (B, 3n, H, W) map.
        """
        f8, f16 = self.padded_backbone(images)
        H, W = images.shape[-2:]
        semantic = self.semantic(f8, f16)[..., :H, :W]
        if center_features:
            score = self.center.score
            center = CenterFeatures(self.center.features(f8, f16)[..., :H, :W], score.weight.flatten(1), score.bias)
        else:
            center = self.centers_of(f8, f16, None, (H, W))
        if boxes is None or boxes.shape[0] == 0:
            quat = semantic.new_zeros((0, 4))
        else:
            quat = self.rotation(f8, f16, batch_index, boxes, class_ids)
        return {"semantic": semantic, "center": center, "quaternion": quat}


# ----------------------------------------------------------------------------- ImageNet weights

#: torchvision VGG16 classifier layers that initialise the first two FC layers (paper, Sec. VI-C).
_FC_FROM_VGG = {"classifier.0": "rotation.fc6", "classifier.3": "rotation.fc7"}


def load_vgg16_weights(model: PoseCNN, path: str | Path, fc: bool = True) -> list[str]:
    """Copy ImageNet VGG16 weights from a local file (torchvision state-dict naming) into ``model``.

    Loads ``features.{0..28}.{weight,bias}`` into the backbone and, with ``fc``, ``classifier.0`` and
    ``classifier.3`` into the rotation branch's two hidden FC layers. Nothing is downloaded. The file may
    hold the state dict itself or a dict with it under ``"state_dict"``.

    Returns:
        the names of the model parameters that were loaded.
    Raises:
        MissingFileError; BadInputError naming the file and the first key that is missing or whose
        shape does not fit this network's configuration.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "VGG16 weights file does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for a bad file
        raise BadInputError(path, f"not a torch state dict ({type(e).__name__}: {e})") from None
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise BadInputError(path, f"expected a state dict, got {type(state).__name__}")
    own = model.state_dict()
    mapping = {k: k for k in own if k.startswith("features.")}
    if fc:
        for src, dst in _FC_FROM_VGG.items():
            mapping.update({f"{src}.{p}": f"{dst}.{p}" for p in ("weight", "bias")})
    loaded = []
    with torch.no_grad():
        for src, dst in mapping.items():
            if src not in state:
                raise BadInputError(path, f"no {src} in the VGG16 state dict (expected torchvision naming)")
            value = state[src]
            if not torch.is_tensor(value) or tuple(value.shape) != tuple(own[dst].shape):
                shape = tuple(value.shape) if torch.is_tensor(value) else type(value).__name__
                raise BadInputError(path, f"{src} has shape {shape} but this network needs "
                                          f"{tuple(own[dst].shape)} (width multiplier {model.config.width_multiplier}, "
                                          f"fc_width {model.config.fc_width})")
            model.get_parameter(dst).copy_(value)
            loaded.append(dst)
    return loaded


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module``."""
    return sum(math.prod(p.shape) for p in module.parameters())
