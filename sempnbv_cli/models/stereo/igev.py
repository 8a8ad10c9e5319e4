"""IGEV-Stereo / Selective-IGEV in plain PyTorch (docs/stereo.md): no timm, no downloads, no CUDA
extensions.

Pipeline: a MobileNetV2-like feature net with a deconv decoder to 1/4 (plus an instance-norm stem) gives
matching features; a group-wise correlation volume over max_disp/4 bins, a 3-D stem and a light 3-D hourglass
(guided by the image features) give the geometry encoding volume (GEV); soft-argmax of its classifier is the
initial disparity d0 at 1/4. Each iteration samples the combined geo-encoding volume (GEV + an all-pairs
correlation, each with a 2-level pyramid along disparity) at d ± r by linear interpolation, and a multi-level
ConvGRU (IGEV: context as biases) or Selective Recurrent Unit (Selective-IGEV: small- and large-kernel GRUs
mixed by contextual spatial attention) predicts Δd; d is detached between iterations. A learned convex
("context") upsampling brings every iterate ×4 to full resolution.

Inputs are normalised images 2·(img/255) − 1 (`normalize`), (B,3,H,W) float with H and W multiples of 32
(`InputPadder`). Outputs are positive left-view disparities in full-resolution pixels.

The `paper` config reproduces Selective-IGEV's module structure and size (13,140,916 parameters, upstream's
count) but not the official state-dict layout (timm key names, `module.` prefixes), so the official SceneFlow
`.pth` files do not load bit-exactly; checkpoints written by `sempnbv train-stereo` load with `--init-from` /
`load_stereo_predictor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from sempnbv_cli.models.stereo.config import STEREO_CONFIGS, IGEVConfig


def normalize(img: torch.Tensor) -> torch.Tensor:
    """Image values 0..255 (any float/uint8 tensor) → 2·(img/255) − 1, float32, as upstream."""
    return 2.0 * (img.float() / 255.0) - 1.0


@dataclass
class StereoOutput:
    """Training-mode output: `init_disparity` (B,1,H,W) d0 convex-upsampled, and `disparities`, one (B,1,H,W)
    per iteration (last = final), full-resolution pixels."""

    init_disparity: torch.Tensor
    disparities: list[torch.Tensor]


def _norm(kind: str | None, channels: int, is_3d: bool) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm3d(channels) if is_3d else nn.BatchNorm2d(channels)
    if kind == "instance":
        return nn.InstanceNorm3d(channels) if is_3d else nn.InstanceNorm2d(channels)
    return nn.Identity()


class Conv3d(nn.Conv3d):
    """nn.Conv3d that calls oneDNN directly on CPU: for batch 1 PyTorch's heuristic picks `slow_conv3d`,
    ≈ 10× slower on our volumes (same values and gradients)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.device.type == "cpu" and x.dtype == torch.float32 and torch.backends.mkldnn.is_available() \
                and self.padding_mode == "zeros" and isinstance(self.padding, tuple):
            return torch.ops.aten.mkldnn_convolution(x.contiguous(), self.weight, self.bias, list(self.padding),
                                                     list(self.stride), list(self.dilation), self.groups)
        return super().forward(x)


class BasicConv(nn.Module):
    """Conv (2-D/3-D, optionally transposed, no bias) → norm → LeakyReLU, upstream `BasicConv` / `BasicConv_IN`."""

    def __init__(self, cin: int, cout: int, kernel_size, stride=1, padding=0, norm: str | None = "batch",
                 act: bool = True, is_3d: bool = False, deconv: bool = False):
        super().__init__()
        conv = {(False, False): nn.Conv2d, (False, True): nn.ConvTranspose2d,
                (True, False): Conv3d, (True, True): nn.ConvTranspose3d}[(is_3d, deconv)]
        self.conv = conv(cin, cout, kernel_size, stride=stride, padding=padding, bias=False)
        self.norm = _norm(norm, cout, is_3d)
        self.act = nn.LeakyReLU() if act else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.norm(self.conv(x)))


class Conv2x(nn.Module):
    """Upsample (deconv ×2) or downsample x, concatenate the skip `rem`, fuse: out 2·cout channels."""

    def __init__(self, cin: int, cout: int, deconv: bool = True, norm: str = "batch"):
        super().__init__()
        self.conv1 = BasicConv(cin, cout, 4 if deconv else 3, 2, 1, norm=norm, deconv=deconv)
        self.conv2 = BasicConv(2 * cout, 2 * cout, 3, 1, 1, norm=norm)

    def forward(self, x: torch.Tensor, rem: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x)
        if x.shape[-2:] != rem.shape[-2:]:
            x = F.interpolate(x, size=rem.shape[-2:], mode="nearest")
        return self.conv2(torch.cat((x, rem), 1))


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1×1 expand (skipped for ratio 1) → 3×3 depthwise → 1×1 project, BatchNorm, ReLU6."""

    def __init__(self, cin: int, cout: int, stride: int, expansion: int):
        super().__init__()
        hidden = cin * expansion
        layers: list[nn.Module] = []
        if expansion != 1:
            layers += [nn.Conv2d(cin, hidden, 1, bias=False), nn.BatchNorm2d(hidden), nn.ReLU6()]
        layers += [nn.Conv2d(hidden, hidden, 3, stride, 1, groups=hidden, bias=False), nn.BatchNorm2d(hidden),
                   nn.ReLU6(), nn.Conv2d(hidden, cout, 1, bias=False), nn.BatchNorm2d(cout)]
        self.conv = nn.Sequential(*layers)
        self.residual = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x)
        return x + y if self.residual else y


class FeatureNet(nn.Module):
    """Backbone (stages at 1/2 … 1/32) and deconv decoder: features at 1/4, 1/8, 1/16, 1/32 (upstream `Feature`)."""

    def __init__(self, cfg: IGEVConfig):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, cfg.backbone_stem, 3, 2, 1, bias=False),
                                  nn.BatchNorm2d(cfg.backbone_stem), nn.ReLU6())
        cin = cfg.backbone_stem
        self.stages = nn.ModuleList()
        for stage in cfg.backbone:
            blocks = []
            for t, c, n, s in stage:
                for i in range(n):
                    blocks.append(InvertedResidual(cin, c, s if i == 0 else 1, t))
                    cin = c
            self.stages.append(nn.Sequential(*blocks))
        c = [stage[-1][1] for stage in cfg.backbone]
        self.up32_16 = Conv2x(c[4], c[3], norm="instance")
        self.up16_8 = Conv2x(2 * c[3], c[2], norm="instance")
        self.up8_4 = Conv2x(2 * c[2], c[1], norm="instance")
        self.conv4 = BasicConv(2 * c[1], 2 * c[1], 3, 1, 1, norm="instance")

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x2 = self.stages[0](self.stem(x))
        x4 = self.stages[1](x2)
        x8 = self.stages[2](x4)
        x16 = self.stages[3](x8)
        x32 = self.stages[4](x16)
        x16 = self.up32_16(x32, x16)
        x8 = self.up16_8(x16, x8)
        x4 = self.conv4(self.up8_4(x8, x4))
        return [x4, x8, x16, x32]


class FeatureAtt(nn.Module):
    """Feature-guided excitation of a cost volume: cv (B,C,D,H,W) · sigmoid(conv(feat (B,F,H,W)))."""

    def __init__(self, cv_channels: int, feat_channels: int):
        super().__init__()
        self.att = nn.Sequential(BasicConv(feat_channels, feat_channels // 2, 1, 1, 0),
                                 nn.Conv2d(feat_channels // 2, cv_channels, 1))

    def forward(self, cv: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.att(feat)).unsqueeze(2) * cv


class Hourglass(nn.Module):
    """Light 3-D hourglass over (D/4, H/4, W/4) → /8 → /16 → /32 and back, FeatureAtt-guided at every scale."""

    def __init__(self, channels: int, widths: tuple[int, int, int], feat: tuple[int, int, int, int]):
        super().__init__()
        a, b, c = widths

        def c3(i: int, o: int, k: int = 3, s: int = 1, p: int = 1) -> BasicConv:
            return BasicConv(i, o, k, s, p, is_3d=True)

        self.conv1 = nn.Sequential(c3(channels, a, s=2), c3(a, a))
        self.conv2 = nn.Sequential(c3(a, b, s=2), c3(b, b))
        self.conv3 = nn.Sequential(c3(b, c, s=2), c3(c, c))
        self.conv3_up = BasicConv(c, b, 4, 2, 1, is_3d=True, deconv=True)
        self.conv2_up = BasicConv(b, a, 4, 2, 1, is_3d=True, deconv=True)
        self.conv1_up = BasicConv(a, channels, 4, 2, 1, norm=None, act=False, is_3d=True, deconv=True)
        self.agg_0 = nn.Sequential(c3(2 * b, b, 1, 1, 0), c3(b, b), c3(b, b))
        self.agg_1 = nn.Sequential(c3(2 * a, a, 1, 1, 0), c3(a, a), c3(a, a))
        self.att_8, self.att_16, self.att_32 = FeatureAtt(a, feat[1]), FeatureAtt(b, feat[2]), FeatureAtt(c, feat[3])
        self.att_up_16, self.att_up_8 = FeatureAtt(b, feat[2]), FeatureAtt(a, feat[1])

    def forward(self, x: torch.Tensor, feats: list[torch.Tensor]) -> torch.Tensor:
        c1 = self.att_8(self.conv1(x), feats[1])
        c2 = self.att_16(self.conv2(c1), feats[2])
        c3 = self.att_32(self.conv3(c2), feats[3])
        c2 = self.att_up_16(self.agg_0(torch.cat((self.conv3_up(c3), c2), 1)), feats[2])
        c1 = self.att_up_8(self.agg_1(torch.cat((self.conv2_up(c2), c1), 1)), feats[1])
        return self.conv1_up(c1)


def build_gwc_volume(left: torch.Tensor, right: torch.Tensor, bins: int, groups: int) -> torch.Tensor:
    """Group-wise correlation (B,G,bins,H,W): bin d holds mean_c over each group of left(x)·right(x − d)
    (0 where x − d falls off the image)."""
    b, c, h, w = left.shape
    vol = left.new_zeros((b, groups, bins, h, w))
    for d in range(bins):
        if d >= w:
            break
        prod = left[..., d:] * right[..., : w - d]
        vol[:, :, d, :, d:] = prod.view(b, groups, c // groups, h, w - d).mean(2)
    return vol


def sample_linear(vol: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """vol (B,C,D,H,W) sampled along D at positions x (B,K,H,W) by linear interpolation, zero outside
    [0, D−1] (grid_sample with align_corners=True and zero padding) → (B, C·K, H, W)."""
    b, c, d = vol.shape[:3]
    x0 = torch.floor(x)
    w1 = (x - x0).unsqueeze(1)
    i0 = x0.long()
    out = None
    for idx, weight in ((i0, 1.0 - w1), (i0 + 1, w1)):
        inside = ((idx >= 0) & (idx < d)).unsqueeze(1).to(vol.dtype)
        g = vol.gather(2, idx.clamp(0, d - 1).unsqueeze(1).expand(-1, c, -1, -1, -1))
        term = g * (weight * inside)
        out = term if out is None else out + term
    return out.reshape(b, c * x.shape[1], *x.shape[2:])


class GeoEncoding:
    """Combined geo-encoding volume: the GEV (B,G,D,H,W) and the all-pairs correlation of the matching features
    (mean over channels), each with `levels` levels average-pooled ×2 along disparity; `lookup(d)` samples
    every level at d/2^i + [−r … r] (GEV) and at (x − d)/2^i + [−r … r] (correlation, along the right image's
    columns) → (B, levels·(2r+1)·(G+1), H, W), d in 1/4-resolution pixels."""

    def __init__(self, match_left: torch.Tensor, match_right: torch.Tensor, gev: torch.Tensor, radius: int,
                 levels: int):
        self.radius, self.levels = radius, levels
        c = match_left.shape[1]
        corr = torch.einsum("bchw,bchv->bvhw", match_left, match_right).unsqueeze(1) / c   # (B,1,W2,H,W1)
        self.gev, self.corr = [gev], [corr]
        for _ in range(levels - 1):
            self.gev.append(F.avg_pool3d(self.gev[-1], (2, 1, 1), (2, 1, 1)))
            self.corr.append(F.avg_pool3d(self.corr[-1], (2, 1, 1), (2, 1, 1)))
        w = match_left.shape[-1]
        self.coords = torch.arange(w, dtype=match_left.dtype, device=match_left.device).view(1, 1, 1, w)
        self.dx = torch.arange(-radius, radius + 1, dtype=match_left.dtype, device=match_left.device).view(1, -1, 1, 1)

    def lookup(self, disp: torch.Tensor) -> torch.Tensor:
        out = []
        for i in range(self.levels):
            s = 2.0 ** i
            out.append(sample_linear(self.gev[i], disp / s + self.dx))
            out.append(sample_linear(self.corr[i], (self.coords - disp) / s + self.dx))
        return torch.cat(out, 1)


class ResidualBlock(nn.Module):
    """RAFT-Stereo residual block (two 3×3 convs, BatchNorm, ReLU; 1×1 projection when the shape changes)."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1)
        self.norm1, self.norm2 = nn.BatchNorm2d(cout), nn.BatchNorm2d(cout)
        self.downsample = None if stride == 1 and cin == cout else nn.Sequential(
            nn.Conv2d(cin, cout, 1, stride), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.norm1(self.conv1(x)))
        y = F.relu(self.norm2(self.conv2(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return F.relu(x + y)


class ContextNet(nn.Module):
    """RAFT-Stereo `MultiBasicEncoder` on the left image: (hidden, context) pairs at 1/4 [, 1/8 [, 1/16]]."""

    def __init__(self, cfg: IGEVConfig):
        super().__init__()
        ch, st = cfg.context_channels, cfg.context_strides
        self.conv1 = nn.Sequential(nn.Conv2d(3, ch[0], 7, st[0], 3), nn.BatchNorm2d(ch[0]), nn.ReLU())

        def layer(cin: int, cout: int, stride: int) -> nn.Sequential:
            return nn.Sequential(ResidualBlock(cin, cout, stride), ResidualBlock(cout, cout))

        self.layer1 = layer(ch[0], ch[1], st[1])
        self.layer2 = layer(ch[1], ch[2], st[2])
        self.layer3 = layer(ch[2], ch[3], st[3])
        self.levels = cfg.gru_levels
        hd = cfg.hidden_dim
        self.out04 = nn.ModuleList(nn.Sequential(ResidualBlock(ch[3], ch[3]), nn.Conv2d(ch[3], hd, 3, 1, 1))
                                   for _ in range(2))
        if self.levels > 1:
            self.layer4 = layer(ch[3], ch[4], 2)
            self.out08 = nn.ModuleList(nn.Sequential(ResidualBlock(ch[4], ch[4]), nn.Conv2d(ch[4], hd, 3, 1, 1))
                                       for _ in range(2))
        if self.levels > 2:
            self.layer5 = layer(ch[4], ch[5], 2)
            self.out16 = nn.ModuleList(nn.Conv2d(ch[5], hd, 3, 1, 1) for _ in range(2))

    def forward(self, x: torch.Tensor) -> list[list[torch.Tensor]]:
        x = self.layer3(self.layer2(self.layer1(self.conv1(x))))
        outs = [[f(x) for f in self.out04]]
        if self.levels > 1:
            y = self.layer4(x)
            outs.append([f(y) for f in self.out08])
            if self.levels > 2:
                outs.append([f(self.layer5(y)) for f in self.out16])
        return outs


class MotionEncoder(nn.Module):
    """Geo features (B,G',H,W) and disparity (B,1,H,W) → motion features (B, out, H, W), the disparity appended."""

    def __init__(self, geo_channels: int, channels: tuple[int, int, int]):
        super().__init__()
        c, d, o = channels
        self.convc1, self.convc2 = nn.Conv2d(geo_channels, c, 1), nn.Conv2d(c, c, 3, 1, 1)
        self.convd1, self.convd2 = nn.Conv2d(1, d, 7, 1, 3), nn.Conv2d(d, d, 3, 1, 1)
        self.conv = nn.Conv2d(c + d, o - 1, 3, 1, 1)

    def forward(self, disp: torch.Tensor, geo: torch.Tensor) -> torch.Tensor:
        cor = F.relu(self.convc2(F.relu(self.convc1(geo))))
        dsp = F.relu(self.convd2(F.relu(self.convd1(disp))))
        return torch.cat([F.relu(self.conv(torch.cat([cor, dsp], 1))), disp], 1)


class ConvGRU(nn.Module):
    """IGEV ConvGRU: gates from [h, x] plus the context biases (cz, cr, cq)."""

    def __init__(self, hidden: int, inp: int, kernel: int = 3):
        super().__init__()
        self.convz = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)
        self.convr = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)
        self.convq = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)

    def forward(self, h: torch.Tensor, context: list[torch.Tensor], *xs: torch.Tensor) -> torch.Tensor:
        cz, cr, cq = context
        x = torch.cat(xs, 1)
        hx = torch.cat([h, x], 1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], 1)) + cq)
        return (1 - z) * h + z * q


class RaftGRU(nn.Module):
    """The plain ConvGRU inside the SRU (no context biases)."""

    def __init__(self, hidden: int, inp: int, kernel: int):
        super().__init__()
        self.convz = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)
        self.convr = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)
        self.convq = nn.Conv2d(hidden + inp, hidden, kernel, padding=kernel // 2)

    def forward(self, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        hx = torch.cat([h, x], 1)
        z = torch.sigmoid(self.convz(hx))
        r = torch.sigmoid(self.convr(hx))
        q = torch.tanh(self.convq(torch.cat([r * h, x], 1)))
        return (1 - z) * h + z * q


class SelectiveGRU(nn.Module):
    """Selective Recurrent Unit: h = att·GRU_1×1 + (1 − att)·GRU_3×3 (small kernel for detail, large for smooth
    regions); the context is part of the input x."""

    def __init__(self, hidden: int, inp: int, small: int = 1, large: int = 3):
        super().__init__()
        self.small_gru = RaftGRU(hidden, inp, small)
        self.large_gru = RaftGRU(hidden, inp, large)

    def forward(self, att: torch.Tensor, h: torch.Tensor, *xs: torch.Tensor) -> torch.Tensor:
        x = torch.cat(xs, 1)
        return self.small_gru(h, x) * att + self.large_gru(h, x) * (1 - att)


class ChannelAttention(nn.Module):
    """CAM of the CSA: sigmoid(MLP(avgpool) + MLP(maxpool)), ratio 16 → (B,C,1,1)."""

    def __init__(self, channels: int, ratio: int = 16):
        super().__init__()
        self.fc = nn.Sequential(nn.Conv2d(channels, channels // ratio, 1, bias=False), nn.ReLU(),
                                nn.Conv2d(channels // ratio, channels, 1, bias=False))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.fc(F.adaptive_avg_pool2d(x, 1)) + self.fc(F.adaptive_max_pool2d(x, 1)))


class SpatialAttention(nn.Module):
    """SAM of the CSA: sigmoid(conv7×7([mean_c, max_c])) → (B,1,H,W)."""

    def __init__(self, kernel: int = 7):
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel, padding=kernel // 2, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.conv(torch.cat([x.mean(1, keepdim=True), x.amax(1, keepdim=True)], 1)))


def pool2x(x: torch.Tensor) -> torch.Tensor:
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def interp(x: torch.Tensor, dest: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, dest.shape[2:], mode="bilinear", align_corners=True)


class UpdateBlock(nn.Module):
    """Multi-level update (1/16 → 1/8 → 1/4): GRUs, the disparity head Δd and the upsampling mask features."""

    def __init__(self, cfg: IGEVConfig):
        super().__init__()
        hd, lv = cfg.hidden_dim, cfg.gru_levels
        self.levels, self.selective = lv, cfg.gru_type == "selective"
        self.encoder = MotionEncoder(cfg.geo_channels, cfg.motion_channels)
        ctx = hd if self.selective else 0
        gru = SelectiveGRU if self.selective else ConvGRU
        self.gru04 = gru(hd, ctx + cfg.motion_channels[2] + hd * (lv > 1))
        if lv > 1:
            self.gru08 = gru(hd, ctx + hd + hd * (lv > 2))
        if lv > 2:
            self.gru16 = gru(hd, ctx + hd)
        self.disp_head = nn.Sequential(nn.Conv2d(hd, cfg.disp_head_hidden, 3, 1, 1), nn.ReLU(),
                                       nn.Conv2d(cfg.disp_head_hidden, 1, 3, 1, 1))
        self.mask_feat_4 = nn.Sequential(nn.Conv2d(hd, cfg.stem_channels[0], 3, 1, 1), nn.ReLU())

    def _gru(self, level: int, net: list, inp: list, att: list | None, *xs: torch.Tensor) -> torch.Tensor:
        cell = (self.gru04, self.gru08 if self.levels > 1 else None, self.gru16 if self.levels > 2 else None)[level]
        if self.selective:
            return cell(att[level], net[level], inp[level], *xs)
        return cell(net[level], inp[level], *xs)

    def forward(self, net: list[torch.Tensor], inp: list, geo: torch.Tensor, disp: torch.Tensor,
                att: list | None) -> tuple[list[torch.Tensor], torch.Tensor, torch.Tensor]:
        net = list(net)
        if self.levels > 2:
            net[2] = self._gru(2, net, inp, att, pool2x(net[1]))
        if self.levels > 1:
            extra = (interp(net[2], net[1]),) if self.levels > 2 else ()
            net[1] = self._gru(1, net, inp, att, pool2x(net[0]), *extra)
        motion = self.encoder(disp, geo)
        extra = (interp(net[1], net[0]),) if self.levels > 1 else ()
        net[0] = self._gru(0, net, inp, att, motion, *extra)
        # Selective-IGEV scales the mask features by 1/4 "to balance gradients"
        mask_feat = self.mask_feat_4(net[0])
        return net, 0.25 * mask_feat if self.selective else mask_feat, self.disp_head(net[0])


def context_upsample(disp_low: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Convex ×4 upsampling: disp_low (B,1,h,w) and softmax weights (B,9,4h,4w) over each pixel's 3×3
    low-resolution neighbourhood → (B,1,4h,4w)."""
    b, _, h, w = disp_low.shape
    nb = F.unfold(disp_low, 3, 1, 1).reshape(b, 9, h, w)
    nb = F.interpolate(nb, (4 * h, 4 * w), mode="nearest")
    return (nb * weights).sum(1, keepdim=True)


class IGEVStereo(nn.Module):
    """The stereo network of `cfg` (see the module docstring). `forward(left, right, iters, test_mode)`."""

    def __init__(self, cfg: IGEVConfig):
        super().__init__()
        self.cfg = cfg
        s2, s4 = cfg.stem_channels
        fc, mc, g = cfg.feature_channels, cfg.match_channels, cfg.gwc_groups
        self.feature = FeatureNet(cfg)
        self.stem_2 = nn.Sequential(BasicConv(3, s2, 3, 2, 1, norm="instance"), nn.Conv2d(s2, s2, 3, 1, 1, bias=False),
                                    nn.InstanceNorm2d(s2), nn.ReLU())
        self.stem_4 = nn.Sequential(BasicConv(s2, s4, 3, 2, 1, norm="instance"), nn.Conv2d(s4, s4, 3, 1, 1, bias=False),
                                    nn.InstanceNorm2d(s4), nn.ReLU())
        self.conv = BasicConv(mc, mc, 3, 1, 1, norm="instance")
        self.desc = nn.Conv2d(mc, mc, 1)
        self.corr_stem = BasicConv(g, g, 3, 1, 1, is_3d=True)
        self.corr_feature_att = FeatureAtt(g, mc)
        self.cost_agg = Hourglass(g, cfg.hourglass_channels, (mc, *fc[1:]))
        self.classifier = Conv3d(g, 1, 3, 1, 1, bias=False)
        self.cnet = ContextNet(cfg)
        if cfg.gru_type == "selective":
            self.cam = ChannelAttention(cfg.hidden_dim)
            self.sam = SpatialAttention()
        else:
            self.context_zqr = nn.ModuleList(nn.Conv2d(cfg.hidden_dim, 3 * cfg.hidden_dim, 3, 1, 1)
                                             for _ in range(cfg.gru_levels))
        self.update = UpdateBlock(cfg)
        sp = cfg.spx_channels
        self.spx_4 = nn.Sequential(BasicConv(mc, sp, 3, 1, 1, norm="instance"), nn.Conv2d(sp, sp, 3, 1, 1, bias=False),
                                   nn.InstanceNorm2d(sp), nn.ReLU())
        self.spx_2 = Conv2x(sp, s2, norm="instance")
        self.spx = nn.ConvTranspose2d(2 * s2, 9, 4, 2, 1)
        self.spx_2_gru = Conv2x(s2, s2)
        self.spx_gru = nn.ConvTranspose2d(2 * s2, 9, 4, 2, 1)

    def freeze_bn(self) -> None:
        """Put every BatchNorm2d in eval mode, as upstream training does (the 3-D BatchNorms of the cost volume
        keep training); call after `train()`."""
        for m in self.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.eval()

    def _upsample(self, disp: torch.Tensor, mask_feat: torch.Tensor, stem_2x: torch.Tensor) -> torch.Tensor:
        weights = F.softmax(self.spx_gru(self.spx_2_gru(mask_feat, stem_2x)), 1)
        return context_upsample(disp * 4.0, weights)

    def forward(self, left: torch.Tensor, right: torch.Tensor, iters: int | None = None,
                test_mode: bool = False, with_spread: bool = False
                ) -> StereoOutput | torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """left/right (B,3,H,W) normalised (`normalize`), H, W multiples of 32. `iters`: GRU iterations
        (default: train_iters in training mode, valid_iters in eval mode). test_mode: only the final disparity
        (B,1,H,W); otherwise a StereoOutput with d0 and every iterate, full-resolution px. test_mode with
        with_spread: (disparity, spread) where spread (B,1,H,W) is the standard deviation of the geometry
        volume's disparity distribution (full-resolution px, nearest-upsampled): a cheap per-pixel confidence."""
        b, _, h, w = left.shape
        if h % 32 or w % 32:
            raise ValueError(f"IGEVStereo: input {h}×{w} is not a multiple of 32 (pad with InputPadder)")
        if iters is None:
            iters = self.cfg.train_iters if self.training else self.cfg.valid_iters
        bins = self.cfg.max_disp // 4
        both = torch.cat([left, right], 0)
        feats = self.feature(both)
        stem_2 = self.stem_2(both)
        f0 = torch.cat([feats[0], self.stem_4(stem_2)], 1)
        match = self.desc(self.conv(f0))
        match_l, match_r = match[:b], match[b:]
        feats_l = [f0[:b]] + [f[:b] for f in feats[1:]]
        stem_2x = stem_2[:b]

        gwc = build_gwc_volume(match_l, match_r, bins, self.cfg.gwc_groups)
        gwc = self.corr_feature_att(self.corr_stem(gwc), feats_l[0])
        gev = self.cost_agg(gwc, feats_l)
        prob = F.softmax(self.classifier(gev).squeeze(1), 1)
        levels = torch.arange(bins, dtype=prob.dtype, device=prob.device).view(1, bins, 1, 1)
        init_disp = (prob * levels).sum(1, keepdim=True)
        spread = None
        if test_mode and with_spread:
            var = (prob * (levels - init_disp) ** 2).sum(1, keepdim=True)
            spread = F.interpolate(4.0 * var.clamp_min(0).sqrt(), scale_factor=4, mode="nearest")
        del prob, gwc

        ctx = self.cnet(left)
        net = [torch.tanh(x[0]) for x in ctx]
        inp = [torch.relu(x[1]) for x in ctx]
        att = None
        if self.cfg.gru_type == "selective":
            inp = [self.cam(x) * x for x in inp]
            att = [self.sam(x) for x in inp]
        else:
            inp = [list(conv(x).chunk(3, 1)) for x, conv in zip(inp, self.context_zqr)]

        geo = GeoEncoding(match_l, match_r, gev, self.cfg.corr_radius, self.cfg.corr_levels)
        disp = init_disp
        preds: list[torch.Tensor] = []
        for it in range(iters):
            disp = disp.detach()
            net, mask_feat, delta = self.update(net, inp, geo.lookup(disp), disp, att)
            disp = disp + delta
            if test_mode and it < iters - 1:
                continue
            preds.append(self._upsample(disp, mask_feat, stem_2x))
        if test_mode:
            return (preds[-1], spread) if with_spread else preds[-1]
        weights = F.softmax(self.spx(self.spx_2(self.spx_4(feats_l[0]), stem_2x)), 1)
        return StereoOutput(context_upsample(init_disp * 4.0, weights), preds)


def build_stereo_model(config: str | IGEVConfig) -> IGEVStereo:
    """IGEVStereo of a STEREO_CONFIGS name or an IGEVConfig (random initialisation from torch's global RNG;
    the training code seeds it inside `torch.random.fork_rng`)."""
    if isinstance(config, str):
        if config not in STEREO_CONFIGS:
            raise ValueError(f"unknown stereo model {config!r}: expected one of {', '.join(STEREO_CONFIGS)}")
        config = STEREO_CONFIGS[config]
    return IGEVStereo(config)
