"""Backbones for the learned detectors: ResNet (basic and bottleneck blocks), VGG-16, and a feature pyramid.

Every backbone here maps an image batch ``x`` (B, C, H, W) float32 to a dict of
feature maps named by their stride, the same for all of them::

    'c2': stride 4     'c3': stride 8     'c4': stride 16     'c5': stride 32

so a head written for ``features['c3']`` works on any backbone.  A feature
map at stride s of an H x W image is ``ceil(H / s) x ceil(W / s)``
(``course_lib.detection.anchors.feature_size``): every down-sampling step
pads, so odd sizes lose nothing; 260 x 346 gives 65 x 87 at stride 4, 33 x 44
at 8, 17 x 22 at 16 and 9 x 11 at 32.  Each backbone has the attributes
``out_channels`` and ``strides``, dicts keyed by those names.

* :class:`ResNet` (He et al., "Deep residual learning for image recognition",
  CVPR 2016): a stem (7x7 conv at stride 2, 3x3 max-pool at stride 2), then
  four stages of residual blocks; the first block of stages 2-4 halves the
  resolution.  :class:`BasicBlock` (two 3x3 convs, ResNet-18/34) and
  :class:`Bottleneck` (1x1 down, 3x3, 1x1 up by ``expansion = 4``,
  ResNet-50/101).  :func:`resnet` picks the numbers: ``'course'`` is a narrow
  ResNet-18 (widths 16-128, a sixteenth of the parameters) that trains on a
  CPU; ``'paper'`` is ResNet-50, the backbone of Jiang et al. 2021.
* :class:`VGG16` (Simonyan & Zisserman 2015), the other backbone the paper
  names; it need only build and run here (about 15 M parameters).
* :class:`FPN` (Lin et al., "Feature pyramid networks for object detection",
  CVPR 2017): lateral 1x1 convs, a top-down pathway of nearest up-sampling to
  the exact size of the level below, and 3x3 smoothing convs; ``extra_levels``
  adds RetinaNet's P6 and P7 (Lin et al., "Focal loss for dense object
  detection", ICCV 2017).

No weights are pretrained (the course trains from scratch).  Initial weights
are drawn from ``seed`` (ours: a ``torch.Generator``, and construction runs in
a ``torch.random.fork_rng`` block), so building a network never moves
torch's global random state and the same seed gives the same network.  Two
streams of one detector (rgbd) should be built with different seeds.

Batch normalisation follows every conv of the ResNets, as in He et al.; in
``eval()`` mode it uses its running statistics.

>>> import torch
>>> net = resnet("course")
>>> feats = net(torch.zeros(1, 3, 260, 346))
>>> {k: tuple(v.shape[-2:]) for k, v in feats.items()}
{'c2': (65, 87), 'c3': (33, 44), 'c4': (17, 22), 'c5': (9, 11)}
>>> fpn = FPN({k: net.out_channels[k] for k in ("c3", "c4", "c5")}, out_channels=64, extra_levels=2)
>>> {k: tuple(v.shape[1:]) for k, v in fpn(feats).items()}
{'p3': (64, 33, 44), 'p4': (64, 17, 22), 'p5': (64, 9, 11), 'p6': (64, 5, 6), 'p7': (64, 3, 3)}
"""

from __future__ import annotations

import re
from typing import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from course_lib.checks import check_choice, check_int, check_seed

__all__ = ["BasicBlock", "Bottleneck", "ResNet", "resnet", "RESNET_CONFIGS", "VGG16", "FPN", "STRIDES",
           "init_weights"]

STRIDES = {"c2": 4, "c3": 8, "c4": 16, "c5": 32}
"""The stride (image pixels per feature cell) of each named backbone output."""

RESNET_CONFIGS = {
    # narrow ResNet-18: basic blocks, 2 per stage, a quarter of ResNet-18's widths (ours, to train on 2 CPU cores)
    "course": dict(block="basic", layers=(2, 2, 2, 2), widths=(16, 32, 64, 128)),
    # ResNet-50 (He et al. 2016, table 1): bottleneck blocks 3, 4, 6, 3; outputs 256, 512, 1024, 2048 channels
    "paper": dict(block="bottleneck", layers=(3, 4, 6, 3), widths=(64, 128, 256, 512)),
}
"""The numbers behind ``resnet(config)``."""


def init_weights(module: nn.Module, seed: int = 0) -> nn.Module:
    """Re-draw the weights of ``module`` from ``seed``, in place, and return it.

    Convs and linear layers: He-normal, ``std = sqrt(2 / fan_out)`` (He et al.
    2015, the ResNet paper's choice), biases 0.  Batch norms: scale 1, shift 0.
    The draws come from ``torch.Generator().manual_seed(seed)``, in the order
    of ``module.modules()``; the global generator is not used.

    >>> a = init_weights(nn.Conv2d(3, 4, 3), seed=1)
    >>> b = init_weights(nn.Conv2d(3, 4, 3), seed=1)
    >>> bool(torch.equal(a.weight, b.weight)), int(torch.count_nonzero(a.bias))
    (True, 0)
    """
    gen = torch.Generator().manual_seed(check_seed(seed))
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.Linear)):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu", generator=gen)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
    return module


def _conv_bn(c_in: int, c_out: int, kernel: int, stride: int = 1) -> list[nn.Module]:
    """A conv with 'same' padding (so a stride-2 conv gives ceil(n / 2)), no bias, then batch norm."""
    return [nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False), nn.BatchNorm2d(c_out)]


def _check_image(x, channels: int) -> torch.Tensor:
    if not isinstance(x, torch.Tensor) or x.ndim != 4 or x.shape[1] != channels or not x.is_floating_point():
        got = f"shape {tuple(x.shape)} dtype {x.dtype}" if isinstance(x, torch.Tensor) else f"a {type(x).__name__}"
        raise ValueError(f"x: expected a (B, {channels}, H, W) floating-point tensor, got {got}")
    return x


# --------------------------------------------------------------------------
# ResNet
# --------------------------------------------------------------------------


class BasicBlock(nn.Module):
    """ResNet's basic block: ``relu(x' + F(x))``, F = conv3x3-bn-relu-conv3x3-bn (ResNet-18/34).

    ``stride=2`` halves the resolution (in the first conv); where the shape
    changes, the shortcut ``x'`` is a strided 1x1 conv with batch norm (He et
    al.'s option B), else ``x`` itself.  Output channels: ``width``.

    >>> BasicBlock(8, 16, stride=2)(torch.zeros(1, 8, 9, 11)).shape
    torch.Size([1, 16, 5, 6])
    """

    expansion = 1

    def __init__(self, in_channels: int, width: int, stride: int = 1):
        super().__init__()
        out = width * self.expansion
        self.residual = nn.Sequential(*_conv_bn(in_channels, width, 3, stride), nn.ReLU(inplace=True),
                                      *_conv_bn(width, out, 3))
        self.shortcut = (nn.Identity() if stride == 1 and in_channels == out
                         else nn.Sequential(*_conv_bn(in_channels, out, 1, stride)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.shortcut(x) + self.residual(x))


class Bottleneck(nn.Module):
    """ResNet's bottleneck block: F = conv1x1-bn-relu, conv3x3-bn-relu, conv1x1-bn (ResNet-50/101/152).

    The 1x1 convs narrow to ``width`` and widen again to ``4 * width``
    (``expansion``); ``stride=2`` sits on the 3x3 conv (the "ResNet v1.5"
    placement; He et al. 2016 put it on the first 1x1, which skips three
    quarters of the input: ours).  Shortcut as in :class:`BasicBlock`.

    >>> Bottleneck(64, 16)(torch.zeros(1, 64, 5, 5)).shape
    torch.Size([1, 64, 5, 5])
    """

    expansion = 4

    def __init__(self, in_channels: int, width: int, stride: int = 1):
        super().__init__()
        out = width * self.expansion
        self.residual = nn.Sequential(*_conv_bn(in_channels, width, 1), nn.ReLU(inplace=True),
                                      *_conv_bn(width, width, 3, stride), nn.ReLU(inplace=True),
                                      *_conv_bn(width, out, 1))
        self.shortcut = (nn.Identity() if stride == 1 and in_channels == out
                         else nn.Sequential(*_conv_bn(in_channels, out, 1, stride)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.shortcut(x) + self.residual(x))


class ResNet(nn.Module):
    """A ResNet trunk (no pooling head, no classifier) giving features at strides 4, 8, 16 and 32.

    block: ``'basic'`` (:class:`BasicBlock`) or ``'bottleneck'`` (:class:`Bottleneck`).
    layers: blocks per stage, four ints >= 1 (ResNet-18: 2, 2, 2, 2; ResNet-50: 3, 4, 6, 3).
    widths: the blocks' inner width per stage, four ints >= 1; a stage gives
        ``width * block.expansion`` channels.
    in_channels: image channels (3 rgb, 1 depth, 6 rgb + depth, ...).
    stem_width: channels of the stem's 7x7 conv (default ``widths[0]``; ResNet-50: 64).
    seed: the initial weights (:func:`init_weights`).

    ``forward(x)``: x (B, in_channels, H, W) float -> ``{'c2', 'c3', 'c4',
    'c5'}``, each (B, out_channels[name], ceil(H / s), ceil(W / s)) for its
    stride s in ``strides``.  Stem: conv7x7/2 + bn + relu, maxpool3x3/2
    (stride 4, 'c2' is the first stage's output); stages 2-4 each start with a
    stride-2 block ('c3', 'c4', 'c5').  Raises ValueError for a bad argument
    or input, naming it.

    >>> net = ResNet("basic", layers=(1, 1, 1, 1), widths=(4, 8, 8, 8), in_channels=1)
    >>> net.out_channels, net.strides
    ({'c2': 4, 'c3': 8, 'c4': 8, 'c5': 8}, {'c2': 4, 'c3': 8, 'c4': 16, 'c5': 32})
    >>> [tuple(f.shape) for f in net(torch.zeros(2, 1, 33, 40)).values()]
    [(2, 4, 9, 10), (2, 8, 5, 5), (2, 8, 3, 3), (2, 8, 2, 2)]
    """

    def __init__(self, block: str = "basic", layers: Sequence[int] = (2, 2, 2, 2),
                 widths: Sequence[int] = (16, 32, 64, 128), in_channels: int = 3, stem_width: int | None = None,
                 *, seed: int = 0):
        super().__init__()
        block_cls = {"basic": BasicBlock, "bottleneck": Bottleneck}[check_choice(block, "block",
                                                                                 ("basic", "bottleneck"))]
        layers = _four_ints(layers, "layers")
        widths = _four_ints(widths, "widths")
        self.in_channels = check_int(in_channels, "in_channels", low=1)
        stem_width = widths[0] if stem_width is None else check_int(stem_width, "stem_width", low=1)
        self.block = block
        with torch.random.fork_rng(devices=[]):  # the default inits below draw; keep the caller's state
            self.stem = nn.Sequential(*_conv_bn(self.in_channels, stem_width, 7, stride=2), nn.ReLU(inplace=True),
                                      nn.MaxPool2d(3, stride=2, padding=1))
            stages, c = [], stem_width
            for i, (n_blocks, width) in enumerate(zip(layers, widths)):
                blocks = []
                for k in range(n_blocks):
                    blocks.append(block_cls(c, width, stride=2 if (k == 0 and i > 0) else 1))
                    c = width * block_cls.expansion
                stages.append(nn.Sequential(*blocks))
            self.stages = nn.ModuleList(stages)
        self.out_channels = {f"c{i + 2}": w * block_cls.expansion for i, w in enumerate(widths)}
        self.strides = dict(STRIDES)
        init_weights(self, seed)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        x = self.stem(_check_image(x, self.in_channels))
        features = {}
        for i, stage in enumerate(self.stages):
            x = stage(x)
            features[f"c{i + 2}"] = x
        return features


def _four_ints(v, name: str) -> tuple[int, ...]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 4:
        raise ValueError(f"{name}: expected four integers (one per stage), got {v!r:.60}")
    return tuple(check_int(n, name, low=1) for n in v)


def resnet(config: str = "course", in_channels: int = 3, *, seed: int = 0) -> ResNet:
    """The ResNet of a named config (``RESNET_CONFIGS``): ``'course'`` or ``'paper'``.

    ``'course'``: basic blocks, 2, 2, 2, 2, widths 16, 32, 64, 128 (a narrow
    ResNet-18, ours: about 0.7 M parameters, it trains on a CPU).
    ``'paper'``: ResNet-50, bottleneck blocks 3, 4, 6, 3, widths 64 ... 512
    (outputs 256 ... 2048 channels), about 23.5 M parameters: the backbone
    Jiang et al. 2021 name; here without pretrained weights, from ``seed``.

    >>> net = resnet("paper")
    >>> net.out_channels
    {'c2': 256, 'c3': 512, 'c4': 1024, 'c5': 2048}
    >>> resnet("resnet18")
    Traceback (most recent call last):
    ...
    ValueError: config: expected one of ('course', 'paper'), got 'resnet18'
    """
    check_choice(config, "config", tuple(RESNET_CONFIGS))
    return ResNet(**RESNET_CONFIGS[config], in_channels=in_channels, seed=seed)


# --------------------------------------------------------------------------
# VGG-16
# --------------------------------------------------------------------------


class VGG16(nn.Module):
    """VGG-16's 13 conv layers (configuration D of Simonyan & Zisserman 2015), with the ResNets' dict interface.

    Five blocks of 3x3 convs (64, 64 | 128, 128 | 256 x 3 | 512 x 3 | 512 x 3),
    each but the last followed by a 2x2 max-pool.  The pools use
    ``ceil_mode=True`` (ours), so the sizes match the ResNets' (260 x 346 ->
    33 x 44 at stride 8).  Faster R-CNN's VGG-16 stops at conv5_3, stride 16.
    The outputs are named by stride, not by VGG's block numbers::

        'c2' = conv3_3 (stride 4, 256 channels)
        'c3' = conv4_3 (stride 8, 512)
        'c4' = conv5_3 (stride 16, 512)
        'c5' = pool5 of conv5_3 (stride 32, 512; a max-pool, no weights of its own: ours)

    in_channels: image channels.  batch_norm: add batch norm after each conv
    (the original has none; with it, VGG-16 can train from scratch).  seed:
    the initial weights (:func:`init_weights`).  About 14.7 M parameters.

    >>> net = VGG16(in_channels=1)
    >>> {k: tuple(v.shape[1:]) for k, v in net(torch.zeros(1, 1, 64, 96)).items()}
    {'c2': (256, 16, 24), 'c3': (512, 8, 12), 'c4': (512, 4, 6), 'c5': (512, 2, 3)}
    """

    BLOCKS = ((64, 64), (128, 128), (256, 256, 256), (512, 512, 512), (512, 512, 512))
    """Conv widths of the five blocks (configuration D)."""

    def __init__(self, in_channels: int = 3, *, batch_norm: bool = False, seed: int = 0):
        super().__init__()
        self.in_channels = check_int(in_channels, "in_channels", low=1)
        with torch.random.fork_rng(devices=[]):
            blocks, c = [], self.in_channels
            for i, widths in enumerate(self.BLOCKS):
                layers = [nn.MaxPool2d(2, stride=2, ceil_mode=True)] if i > 0 else []
                for w in widths:
                    layers.append(nn.Conv2d(c, w, 3, padding=1, bias=not batch_norm))
                    layers += [nn.BatchNorm2d(w)] if batch_norm else []
                    layers.append(nn.ReLU(inplace=True))
                    c = w
                blocks.append(nn.Sequential(*layers))
            self.blocks = nn.ModuleList(blocks)
        self.out_channels = {"c2": 256, "c3": 512, "c4": 512, "c5": 512}
        self.strides = dict(STRIDES)
        init_weights(self, seed)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        x = _check_image(x, self.in_channels)
        outs = []
        for block in self.blocks:
            x = block(x)
            outs.append(x)
        # outs: conv1_2 (/1), conv2_2 (/2), conv3_3 (/4), conv4_3 (/8), conv5_3 (/16)
        pool5 = F.max_pool2d(outs[4], 2, stride=2, ceil_mode=True)
        return {"c2": outs[2], "c3": outs[3], "c4": outs[4], "c5": pool5}


# --------------------------------------------------------------------------
# Feature pyramid
# --------------------------------------------------------------------------


class FPN(nn.Module):
    """A feature pyramid: backbone maps ``{'cN'}`` -> ``{'pN'}``, each with ``out_channels`` channels.

    in_channels: ``{name: channels}`` of the backbone maps to use, names
        ``'c<level>'`` (level = log2 of the stride), e.g. ``{'c3': 32, 'c4':
        64, 'c5': 128}``; the levels must be consecutive.
    out_channels: the channels of every output level.
    extra_levels: 0, 1 or 2 more levels above the top one, each at twice the
        stride: RetinaNet's P6 = conv3x3/2 of the top input (C5, as in Lin et
        al. 2017b) and P7 = conv3x3/2 of relu(P6).
    seed: the initial weights: every conv He-uniform with a = 1 (bound
        sqrt(3 / fan_in): these convs have no relu after them), biases 0
        (ours); drawn from a generator as in :func:`init_weights`.

    ``forward(features)``: the dict a backbone gives (names not in
    ``in_channels`` are ignored) -> ``{'p3', 'p4', 'p5'}`` (for c3-c5), plus
    ``'p6'``, ``'p7'`` with ``extra_levels=2``.  Top-down (Lin et al. 2017a,
    fig. 3)::

        m_top = lateral(c_top)
        m_l   = lateral(c_l) + nearest_upsample(m_(l+1), to the size of c_l)
        p_l   = smooth3x3(m_l)

    Up-sampling goes to the exact size of the level below, not by a fixed
    factor 2, so odd sizes (17 x 22 under 9 x 11) line up.  P_l has the size
    of C_l.  Raises ValueError naming ``in_channels``, ``out_channels``,
    ``extra_levels`` or ``features`` when one is wrong.

    >>> fpn = FPN({"c3": 8, "c4": 16}, out_channels=4)
    >>> out = fpn({"c3": torch.zeros(1, 8, 17, 22), "c4": torch.zeros(1, 16, 9, 11)})
    >>> {k: tuple(v.shape) for k, v in out.items()}
    {'p3': (1, 4, 17, 22), 'p4': (1, 4, 9, 11)}
    """

    def __init__(self, in_channels: Mapping[str, int], out_channels: int = 64, extra_levels: int = 0, *,
                 seed: int = 0):
        super().__init__()
        if not isinstance(in_channels, Mapping) or not in_channels:
            raise ValueError(f"in_channels: expected a dict {{'c3': channels, ...}}, got {in_channels!r:.60}")
        levels = {}
        for name, c in in_channels.items():
            match = re.fullmatch(r"c(\d)", str(name))
            if match is None:
                raise ValueError(f"in_channels: names must be 'c<level>' such as 'c3', got {name!r:.30}")
            levels[int(match.group(1))] = check_int(c, f"in_channels['{name}']", low=1)
        self.levels = sorted(levels)
        if self.levels != list(range(self.levels[0], self.levels[-1] + 1)):
            raise ValueError(f"in_channels: the levels must be consecutive, got {sorted(in_channels)}")
        self.out_channels = check_int(out_channels, "out_channels", low=1)
        self.extra_levels = check_int(extra_levels, "extra_levels", low=0, high=2)
        self.in_channels = {f"c{lv}": levels[lv] for lv in self.levels}
        with torch.random.fork_rng(devices=[]):
            self.lateral = nn.ModuleDict({f"c{lv}": nn.Conv2d(levels[lv], self.out_channels, 1)
                                          for lv in self.levels})
            self.smooth = nn.ModuleDict({f"p{lv}": nn.Conv2d(self.out_channels, self.out_channels, 3, padding=1)
                                         for lv in self.levels})
            top = self.levels[-1]
            extra, c = [], levels[top]
            for k in range(self.extra_levels):
                extra.append(nn.Conv2d(c, self.out_channels, 3, stride=2, padding=1))
                c = self.out_channels
            self.extra = nn.ModuleList(extra)
        names = [f"p{lv}" for lv in self.levels] + [f"p{top + k + 1}" for k in range(self.extra_levels)]
        self.strides = {name: 2 ** int(name[1:]) for name in names}
        gen = torch.Generator().manual_seed(check_seed(seed))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_uniform_(m.weight, a=1, generator=gen)
                nn.init.zeros_(m.bias)

    def forward(self, features: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        self._check(features)
        out = {}
        merged = None
        for lv in reversed(self.levels):  # top-down
            lateral = self.lateral[f"c{lv}"](features[f"c{lv}"])
            if merged is not None:
                lateral = lateral + F.interpolate(merged, size=lateral.shape[-2:], mode="nearest")
            merged = lateral
            out[f"p{lv}"] = self.smooth[f"p{lv}"](merged)
        out = {k: out[k] for k in sorted(out, key=lambda k: int(k[1:]))}
        x, lv = features[f"c{self.levels[-1]}"], self.levels[-1]
        for k, conv in enumerate(self.extra):
            x = conv(F.relu(x) if k > 0 else x)
            lv += 1
            out[f"p{lv}"] = x
        return out

    def _check(self, features) -> None:
        if not isinstance(features, Mapping):
            raise ValueError(f"features: expected a dict of feature maps {{'c3': tensor, ...}}, "
                             f"got a {type(features).__name__}")
        batch = None
        for name, c in self.in_channels.items():
            f = features.get(name)
            if not isinstance(f, torch.Tensor) or f.ndim != 4 or f.shape[1] != c:
                got = f"shape {tuple(f.shape)}" if isinstance(f, torch.Tensor) else ("missing" if f is None else
                                                                                      type(f).__name__)
                raise ValueError(f"features['{name}']: expected a (B, {c}, H, W) tensor, got {got}")
            if batch is not None and f.shape[0] != batch:
                raise ValueError(f"features['{name}']: batch size {f.shape[0]}, the level below has {batch}")
            batch = f.shape[0]

