"""Configs of the IGEV-family stereo network (docs/stereo.md, the network): `tiny` for CPU training, `paper`
shaped like Selective-IGEV (13 M parameters)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: One MobileNetV2 stage group: (expansion ratio, output channels, blocks, stride of the first block).
Stage = tuple[int, int, int, int]


@dataclass(frozen=True)
class IGEVConfig:
    """Shape of an `IGEVStereo` network. All disparities are positive, left view, full-resolution pixels.

    The feature backbone has five stages at 1/2, 1/4, 1/8, 1/16 and 1/32 (each a tuple of `Stage` groups);
    a deconv decoder brings them back to 1/4. The context encoder is RAFT-Stereo's `MultiBasicEncoder`
    with per-layer widths `context_channels` (conv1, layer1 … layer5) and strides `context_strides`
    (conv1, layer1, layer2, layer3; layer4 and layer5 always halve)."""

    max_disp: int = 192
    backbone_stem: int = 32
    backbone: tuple[tuple[Stage, ...], ...] = (
        ((1, 16, 1, 1),), ((6, 24, 2, 2),), ((6, 32, 3, 2),), ((6, 64, 4, 2), (6, 96, 3, 1)), ((6, 160, 3, 2),))
    stem_channels: tuple[int, int] = (32, 48)
    gwc_groups: int = 8
    hourglass_channels: tuple[int, int, int] = (16, 32, 48)
    context_channels: tuple[int, int, int, int, int, int] = (64, 64, 96, 128, 128, 128)
    context_strides: tuple[int, int, int, int] = (1, 1, 2, 2)
    hidden_dim: int = 128
    gru_levels: Literal[1, 2, 3] = 3
    gru_type: Literal["conv", "selective"] = "selective"
    corr_radius: int = 4
    corr_levels: int = 2
    motion_channels: tuple[int, int, int] = (64, 64, 128)
    disp_head_hidden: int = 256
    spx_channels: int = 24
    train_iters: int = 22
    valid_iters: int = 32

    def __post_init__(self) -> None:
        if self.max_disp <= 0 or self.max_disp % 32:
            raise ValueError(f"max_disp {self.max_disp}: must be a positive multiple of 32 (the geometry volume "
                             "has max_disp/4 bins, halved three times in the hourglass)")
        if len(self.backbone) != 5:
            raise ValueError("backbone: expected 5 stages (1/2, 1/4, 1/8, 1/16, 1/32)")
        c1 = self.backbone[1][-1][1]
        if (2 * c1 + self.stem_channels[1]) % self.gwc_groups:
            raise ValueError(f"matching features ({2 * c1 + self.stem_channels[1]} channels) must split into "
                             f"{self.gwc_groups} groups")
        if self.gru_type == "selective" and self.hidden_dim % 16:
            raise ValueError("gru_type selective: hidden_dim must be a multiple of 16 (channel attention ratio)")
        if self.train_iters < 1 or self.valid_iters < 1:
            raise ValueError("train_iters and valid_iters must be ≥ 1")

    @property
    def feature_channels(self) -> tuple[int, int, int, int]:
        """Channels of the decoder's feature maps at 1/4, 1/8, 1/16, 1/32."""
        c = [stage[-1][1] for stage in self.backbone]
        return 2 * c[1], 2 * c[2], 2 * c[3], c[4]

    @property
    def match_channels(self) -> int:
        """Channels of the 1/4 matching features (decoder 1/4 + stem_4)."""
        return self.feature_channels[0] + self.stem_channels[1]

    @property
    def geo_channels(self) -> int:
        """Channels the motion encoder reads per iteration: levels × (2r+1) × (GEV 8 + 1 correlation)."""
        return self.corr_levels * (2 * self.corr_radius + 1) * (self.gwc_groups + 1)


#: `tiny`: CPU-trainable (2.08 M parameters): slim MobileNetV2-like backbone, 2-level ConvGRU of 48 channels with
#: context as biases (IGEV-Stereo's update), 4 / 8 iterations, max_disp 96 (our disparities are ≤ ~55 px at
#: 480 px width; a few close-up pixels reach ~120 and are left out of the loss like gt ≥ 192 upstream).
#: `paper`: shaped like Selective-IGEV (MobileNetV2-100 backbone, 3-level SRU with contextual spatial attention,
#: 128 channels, max_disp 192, 22 / 32 iterations).
STEREO_CONFIGS: dict[str, IGEVConfig] = {
    "tiny": IGEVConfig(
        max_disp=96, backbone_stem=16,
        backbone=(((1, 16, 1, 1),), ((4, 24, 2, 2),), ((4, 32, 2, 2),), ((4, 48, 2, 2),), ((4, 64, 1, 2),)),
        stem_channels=(16, 24), hourglass_channels=(16, 24, 32),
        context_channels=(32, 32, 48, 64, 64, 64), context_strides=(2, 1, 2, 1), hidden_dim=48, gru_levels=2,
        gru_type="conv", motion_channels=(48, 32, 48), disp_head_hidden=48, spx_channels=16,
        train_iters=4, valid_iters=8),
    "paper": IGEVConfig(),
}
