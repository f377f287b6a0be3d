"""Backbones: ResNet (course and paper configs), VGG-16 and the FPN; shapes, strides, parameters, seeds."""

import math

import pytest
import torch
import torch.nn.functional as F

from course_lib.backbones import FPN, RESNET_CONFIGS, STRIDES, VGG16, BasicBlock, Bottleneck, ResNet, resnet
from course_lib.detection.anchors import feature_size


def n_params(module):
    return sum(p.numel() for p in module.parameters())


@pytest.fixture(scope="module")
def course():
    return resnet("course").eval()


def test_course_shapes_and_strides_at_260x346(course):
    """260 x 346 -> 65 x 87 (stride 4), 33 x 44 (8), 17 x 22 (16), 9 x 11 (32): ceil(n / stride)."""
    with torch.no_grad():
        feats = course(torch.randn(2, 3, 260, 346, generator=torch.Generator().manual_seed(0)))
    assert list(feats) == ["c2", "c3", "c4", "c5"]
    assert {k: tuple(v.shape) for k, v in feats.items()} == {
        "c2": (2, 16, 65, 87), "c3": (2, 32, 33, 44), "c4": (2, 64, 17, 22), "c5": (2, 128, 9, 11)}
    assert course.strides == STRIDES == {"c2": 4, "c3": 8, "c4": 16, "c5": 32}
    for k, v in feats.items():
        assert v.shape[-2:] == (math.ceil(260 / STRIDES[k]), math.ceil(346 / STRIDES[k]))
        assert v.shape[1] == course.out_channels[k]


@pytest.mark.parametrize("in_channels", [1, 3, 6])
def test_course_in_channels(in_channels):
    net = resnet("course", in_channels=in_channels).eval()
    with torch.no_grad():
        feats = net(torch.zeros(1, in_channels, 64, 96))
    assert feats["c3"].shape == (1, 32, 8, 12)
    assert net.stem[0].weight.shape == (16, in_channels, 7, 7)
    with pytest.raises(ValueError, match=rf"^x: expected a \(B, {in_channels}, H, W\)"):
        net(torch.zeros(1, in_channels + 1, 64, 96))


def test_course_parameter_count(course):
    """The course ResNet by hand: 702,096 parameters.

    stem: 7*7*3*16 + 2*16 (bn) = 2,384.  A basic block c -> w: 9*c*w + 9*w*w + 4*w (two bn), plus a
    shortcut c*w + 2*w where the shape changes.  Stage 1 (16 -> 16, twice): 2 * (2304 + 2304 + 64) = 9,344;
    stage 2: (4608 + 9216 + 128 + 512 + 64) + (9216 + 9216 + 128) = 33,088; stage 3: 131,712; stage 4: 525,568.
    """
    def stage(c, w):
        first = 9 * c * w + 9 * w * w + 4 * w + ((c * w + 2 * w) if c != w else 0)
        return first + 9 * w * w + 9 * w * w + 4 * w
    expected = 2384 + stage(16, 16) + stage(16, 32) + stage(32, 64) + stage(64, 128)
    assert expected == 702_096
    assert n_params(course) == expected


def test_paper_resnet50():
    """ResNet-50 without its classifier has 23,508,032 parameters (25,557,032 less the 2048 x 1000 fc)."""
    net = resnet("paper").eval()
    assert n_params(net) == 23_508_032
    assert [len(s) for s in net.stages] == [3, 4, 6, 3]
    assert all(isinstance(b, Bottleneck) for s in net.stages for b in s)
    with torch.no_grad():
        feats = net(torch.zeros(1, 3, 64, 96))
    assert {k: tuple(v.shape[1:]) for k, v in feats.items()} == {
        "c2": (256, 16, 24), "c3": (512, 8, 12), "c4": (1024, 4, 6), "c5": (2048, 2, 3)}


def test_vgg16():
    """VGG-16's 13 convs: 14,714,688 parameters; 'c3' is conv4_3 at stride 8, 'c4' conv5_3 at 16."""
    net = VGG16().eval()
    assert n_params(net) == 14_714_688
    assert sum(isinstance(m, torch.nn.Conv2d) for m in net.modules()) == 13
    with torch.no_grad():
        feats = net(torch.randn(1, 3, 64, 96, generator=torch.Generator().manual_seed(1)))
    assert {k: tuple(v.shape[1:]) for k, v in feats.items()} == {
        "c2": (256, 16, 24), "c3": (512, 8, 12), "c4": (512, 4, 6), "c5": (512, 2, 3)}
    assert torch.equal(feats["c5"], F.max_pool2d(feats["c4"], 2, ceil_mode=True))
    assert net.strides == STRIDES
    fpn = FPN({k: net.out_channels[k] for k in ("c3", "c4", "c5")}, out_channels=16)
    with torch.no_grad():
        assert fpn(feats)["p3"].shape == (1, 16, 8, 12)


@pytest.mark.parametrize("make", [lambda c: resnet("course", c), lambda c: ResNet("bottleneck", (1, 1, 1, 1),
                                                                                (4, 4, 8, 8), c),
                                  lambda c: VGG16(c, batch_norm=True)])
@pytest.mark.parametrize("hw", [(37, 53), (33, 33), (8, 9)])
def test_odd_sizes_give_ceil(make, hw):
    """Every backbone gives ceil(H / s) x ceil(W / s) at stride s, so the anchors' feature_size holds."""
    net = make(1).eval()
    with torch.no_grad():
        feats = net(torch.zeros(1, 1, *hw))
    for k, v in feats.items():
        assert v.shape[-2:] == tuple(math.ceil(n / STRIDES[k]) for n in hw), k
        assert tuple(v.shape[-2:]) == feature_size(hw, STRIDES[k]), k  # what the anchors are laid out on


def test_blocks_keep_or_halve_the_size():
    x = torch.zeros(1, 8, 9, 11)
    assert BasicBlock(8, 8)(x).shape == (1, 8, 9, 11)
    assert isinstance(BasicBlock(8, 8).shortcut, torch.nn.Identity)
    assert BasicBlock(8, 16, stride=2)(x).shape == (1, 16, 5, 6)
    assert Bottleneck(8, 4, stride=2)(x).shape == (1, 16, 5, 6)


def test_seed_fixes_the_weights_and_leaves_the_global_generator_alone():
    torch.manual_seed(123)
    before = torch.get_rng_state()
    a, b, c = resnet("course", seed=1), resnet("course", seed=1), resnet("course", seed=2)
    FPN({"c3": 32, "c4": 64}, seed=3)
    assert torch.equal(torch.get_rng_state(), before)
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not torch.equal(sa["stem.0.weight"], sc["stem.0.weight"])


def test_configs():
    assert RESNET_CONFIGS["course"] == dict(block="basic", layers=(2, 2, 2, 2), widths=(16, 32, 64, 128))
    with pytest.raises(ValueError, match=r"^config: "):
        resnet("resnet18")
    with pytest.raises(ValueError, match=r"^block: "):
        ResNet("wide")
    with pytest.raises(ValueError, match=r"^layers: "):
        ResNet(layers=(2, 2, 2))
    with pytest.raises(ValueError, match=r"^widths: "):
        ResNet(widths=(16, 32, 0, 128))
    with pytest.raises(ValueError, match=r"^in_channels: "):
        resnet("course", in_channels=0)


# --------------------------------------------------------------------------
# FPN
# --------------------------------------------------------------------------


def test_fpn_on_the_course_backbone_with_extra_levels(course):
    fpn = FPN({k: course.out_channels[k] for k in ("c3", "c4", "c5")}, out_channels=64, extra_levels=2)
    with torch.no_grad():
        out = fpn(course(torch.zeros(1, 3, 260, 346)))
    assert {k: tuple(v.shape) for k, v in out.items()} == {
        "p3": (1, 64, 33, 44), "p4": (1, 64, 17, 22), "p5": (1, 64, 9, 11), "p6": (1, 64, 5, 6), "p7": (1, 64, 3, 3)}
    assert fpn.strides == {"p3": 8, "p4": 16, "p5": 32, "p6": 64, "p7": 128}
    plain = FPN({k: course.out_channels[k] for k in ("c3", "c4", "c5")}, out_channels=64)
    assert list(plain(course(torch.zeros(1, 3, 64, 64)))) == ["p3", "p4", "p5"]


def test_fpn_parameter_count():
    """Laterals (32 + 64 + 128) * 64 + 3 * 64 = 14,528; smoothing 3 * (9 * 64 * 64 + 64) = 110,784;
    P6 9 * 128 * 64 + 64 = 73,792, P7 9 * 64 * 64 + 64 = 36,928."""
    c = {"c3": 32, "c4": 64, "c5": 128}
    assert n_params(FPN(c, 64)) == 14_528 + 110_784
    assert n_params(FPN(c, 64, extra_levels=2)) == 14_528 + 110_784 + 73_792 + 36_928


def test_fpn_top_down_by_hand():
    """With 1 channel, lateral = identity and smoothing = identity, p_l = c_l + nearest_up(p_(l+1)) (odd sizes)."""
    fpn = FPN({"c3": 1, "c4": 1, "c5": 1}, out_channels=1)
    with torch.no_grad():
        for conv in fpn.lateral.values():
            conv.weight.fill_(1.0)
        for conv in fpn.smooth.values():
            conv.weight.zero_()
            conv.weight[0, 0, 1, 1] = 1.0
    g = torch.Generator().manual_seed(2)
    c3, c4, c5 = (torch.randn(1, 1, *hw, generator=g) for hw in ((17, 22), (9, 11), (5, 6)))

    def up(x, hw):  # nearest: output cell i reads input floor(i * n_in / n_out)
        rows = [int(i * x.shape[-2] / hw[0]) for i in range(hw[0])]
        cols = [int(j * x.shape[-1] / hw[1]) for j in range(hw[1])]
        return x[..., rows, :][..., cols]

    m5 = c5
    m4 = c4 + up(m5, (9, 11))
    m3 = c3 + up(m4, (17, 22))
    with torch.no_grad():
        out = fpn({"c3": c3, "c4": c4, "c5": c5, "c2": torch.zeros(1, 7, 3, 3)})
    for name, want in (("p5", m5), ("p4", m4), ("p3", m3)):
        assert torch.allclose(out[name], want, atol=1e-6), name


def test_fpn_p3_sees_the_top_level():
    fpn = FPN({"c3": 4, "c4": 4, "c5": 4}, out_channels=4)
    c5 = torch.randn(1, 4, 3, 4, requires_grad=True)
    out = fpn({"c3": torch.randn(1, 4, 9, 13), "c4": torch.randn(1, 4, 5, 7), "c5": c5})
    out["p3"].sum().backward()
    assert c5.grad.abs().sum() > 0


@pytest.mark.parametrize("args, match", [
    (({"c3": 8, "c5": 8},), r"^in_channels: the levels must be consecutive"),
    (({"res3": 8},), r"^in_channels: names must be 'c<level>'"),
    (({},), r"^in_channels: "),
    (({"c3": 0},), r"^in_channels\['c3'\]: "),
    (({"c3": 8}, 0), r"^out_channels: "),
    (({"c3": 8}, 8, 3), r"^extra_levels: "),
])
def test_fpn_bad_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        FPN(*args)


def test_fpn_bad_features():
    fpn = FPN({"c3": 8, "c4": 16})
    with pytest.raises(ValueError, match=r"^features\['c4'\]: expected a \(B, 16, H, W\) tensor, got missing"):
        fpn({"c3": torch.zeros(1, 8, 4, 4)})
    with pytest.raises(ValueError, match=r"^features\['c3'\]: expected a \(B, 8, H, W\)"):
        fpn({"c3": torch.zeros(1, 9, 4, 4), "c4": torch.zeros(1, 16, 2, 2)})
    with pytest.raises(ValueError, match=r"^features\['c4'\]: batch size 2"):
        fpn({"c3": torch.zeros(1, 8, 4, 4), "c4": torch.zeros(2, 16, 2, 2)})
    with pytest.raises(ValueError, match=r"^features: "):
        fpn(torch.zeros(1, 8, 4, 4))
