"""The plane-aware network (paper Fig. 2): a RectNet-style encoder with
rectangular input filter banks, strided and dilated convolutions and ELUs, U-Net
skips, and two decoder branches (depth; normals + boundary), each predicting
at ½ and full scale with the ½-scale prediction fed into the full-scale one.

Convolutions pad columns by wrapping (the sphere's ±180° seam) and rows by
repeating the edge. Fully convolutional: any H divisible by STRIDE, W = 2H.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

STRIDE = 4
from popup_cli.contract import CHANNEL_SETS  # noqa: E402

# train --channels MODE -> number of input channels (DESIGN §4, popup_cli.contract)
CHANNEL_MODES = {mode: 3 + len(extra) for mode, extra in CHANNEL_SETS.items()}


def wrap_pad(x, ph, pw):
    """Pad columns circularly and rows by edge replication."""
    if pw:
        x = torch.cat([x[..., -pw:], x, x[..., :pw]], dim=-1)
    if ph:
        x = F.pad(x, (0, 0, ph, ph), mode="replicate")
    return x


class Conv(nn.Module):
    """Convolution with sphere-aware padding, then ELU (unless ``act`` is False)."""

    def __init__(self, cin, cout, k=(3, 3), stride=1, dilation=1, act=True):
        super().__init__()
        k = (k, k) if isinstance(k, int) else k
        self.pad = ((k[0] - 1) // 2 * dilation, (k[1] - 1) // 2 * dilation)
        self.conv = nn.Conv2d(cin, cout, k, stride=stride, dilation=dilation)
        self.act = act

    def forward(self, x):
        y = self.conv(wrap_pad(x, *self.pad))
        return F.elu(y) if self.act else y


class Bank(nn.Module):
    """Parallel rectangular filters, concatenated (RectNet's input blocks)."""

    def __init__(self, cin, cout_each, kernels):
        super().__init__()
        self.convs = nn.ModuleList(Conv(cin, cout_each, k) for k in kernels)

    def forward(self, x):
        return torch.cat([c(x) for c in self.convs], dim=1)


class Up(nn.Module):
    """×2 upsampling by a transposed convolution, then ELU."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1)

    def forward(self, x):
        return F.elu(self.conv(x))


class Branch(nn.Module):
    """One decoder: features at ¼ → ½ (+skip, head) → full (+skip, +½ pred, head)."""

    def __init__(self, c4, c2, c1, out):
        super().__init__()
        self.mid = Conv(c4, c4)
        self.up2 = Up(c4, c2)
        self.fuse2 = Conv(2 * c2, c2)
        self.head2 = Conv(c2, out, act=False)
        self.up1 = Up(c2, c1)
        self.fuse1 = Conv(2 * c1 + out, c1)
        self.head1 = Conv(c1, out, act=False)

    def forward(self, f4, s2, s1):
        x = self.fuse2(torch.cat([self.up2(self.mid(f4)), s2], 1))
        p2 = self.head2(x)
        up = F.interpolate(p2, scale_factor=2.0, mode="bilinear", align_corners=False)
        x = self.fuse1(torch.cat([self.up1(x), s1, up], 1))
        return p2, self.head1(x)


class PlaneAwareNet(nn.Module):
    """Depth, normals and the plane-boundary map from an RGB(+lat/lon) panorama.

    width : channel multiplier (1.0 ≈ 7.5M parameters; 0.5 ≈ 1.9M).
    channels : input channels, 5 (RGB + lat + lon), 4 (one of them) or 3.
    layout : also predict the room shell per column (``layout``, below).

    forward(x (N, C, H, W)) → dict of (N, *, H, W) tensors ``depth`` (> 0),
    ``normals`` (unnormalised), ``boundary`` (≥ 0), and ``*_half`` at ½ scale; with
    ``layout``, also ``layout`` (N, 2, W): per column the latitude (radians) where the
    room's walls meet the floor (row 0) and the ceiling (row 1), walls continued
    behind furniture (HorizonNet's representation): a soft argmax over the rows of
    two ½-scale maps from the encoder's deepest features and the ½-scale skip,
    interpolated to full width around the seam.
    """

    def __init__(self, width=0.5, channels=5, layout=False):
        super().__init__()
        c = lambda n: max(4, int(round(n * width)))  # noqa: E731
        self.width, self.channels, self.layout = width, channels, bool(layout)
        self.bank1 = Bank(channels, c(8), [(3, 9), (5, 11), (5, 7), (7, 7)])
        self.bank2 = Bank(4 * c(8), c(16), [(3, 9), (3, 7), (3, 5), (5, 5)])
        s1 = 4 * c(16)
        self.enc2 = nn.Sequential(Conv(s1, c(128), stride=2), Conv(c(128), c(128)))
        self.enc4 = nn.Sequential(Conv(c(128), c(256), stride=2),
                                  *[Conv(c(256), c(256), dilation=d) for d in (2, 4, 8, 16)])
        self.depth = Branch(c(256), c(128), s1, 1)
        self.surface = Branch(c(256), c(128), s1, 4)
        if self.layout:
            self.layout_up = Up(c(256), c(128))
            self.layout_head = nn.Sequential(Conv(2 * c(128), c(64), k=(7, 3)),
                                             Conv(c(64), c(64), k=(7, 3), dilation=2),
                                             Conv(c(64), 2, act=False))

    def forward(self, x):
        s1 = self.bank2(self.bank1(x))
        s2 = self.enc2(s1)
        f4 = self.enc4(s2)
        d2, d1 = self.depth(f4, s2, s1)
        n2, n1 = self.surface(f4, s2, s1)
        out = {"depth": F.softplus(d1) + 1e-3, "normals": n1[:, :3],
               "boundary": F.softplus(n1[:, 3:]), "depth_half": F.softplus(d2) + 1e-3,
               "normals_half": n2[:, :3], "boundary_half": F.softplus(n2[:, 3:])}
        if self.layout:
            logits = self.layout_head(torch.cat([self.layout_up(f4), s2], 1))
            out["layout"] = column_latitudes(logits)
        return out


def column_latitudes(logits):
    """(N, 2, h, w) row scores → (N, 2, 2w) latitudes: per column the expected
    latitude of the rows under a softmax (soft argmax), then linear interpolation to
    twice the width with the columns wrapping. Built from shape-free tensor ops only
    (a cumulative sum for the row index), so the ONNX graph keeps H and W dynamic."""
    p = torch.softmax(logits, dim=2)
    ones = torch.ones_like(logits[:, :1, :, :1])
    rows = torch.cumsum(ones, dim=2) - 0.5  # row centres 0.5, 1.5, ...
    lat_rows = math.pi / 2 - rows / ones.sum(dim=2, keepdim=True) * math.pi
    lat = (p * lat_rows).sum(dim=2)  # (N, 2, w)
    left, right = torch.roll(lat, 1, dims=-1), torch.roll(lat, -1, dims=-1)
    even, odd = 0.75 * lat + 0.25 * left, 0.75 * lat + 0.25 * right
    return torch.stack([even, odd], dim=-1).flatten(-2)  # columns 2i, 2i + 1


class Exported(nn.Module):
    """The full-scale outputs only, in the ONNX contract's order."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image):
        out = self.net(image)
        if self.net.layout:
            return out["depth"], out["normals"], out["boundary"], out["layout"]
        return out["depth"], out["normals"], out["boundary"]
