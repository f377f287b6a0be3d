"""Tests for course_lib.detection.matching: the anchor labels (positive, negative, ignored) against ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.anchors import oriented_anchors
from course_lib.detection.matching import assign_targets, assign_targets_reference
from course_lib.metrics import angle_diff, iou

SOME = settings(max_examples=120, deadline=None)
GRID = oriented_anchors((4, 5), 8, scales=(2, 4, 8), ratios=(1.0, 1.5)).double().numpy()  # 720 anchors, 36 a cell


def brute_force(anchors, gts, pos_iou=0.5, neg_iou=0.3, gate_deg=15.0, neg_deg=30.0, best_per_gt=True):
    """The rules spelt out once more, anchor by anchor, on the full metrics.iou / metrics.angle_diff matrices."""
    n, m = len(anchors), len(gts)
    if m == 0:
        return np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.float32)
    ov, ad = iou(anchors, gts), np.rad2deg(angle_diff(anchors, gts))
    gated = np.where(ad < gate_deg, ov, 0.0)
    top = gated.max(axis=0)
    labels, matched, best = np.full(n, -1, np.int64), np.zeros(n, np.int64), np.zeros(n, np.float32)
    for i in range(n):
        j = int(np.argmax(gated[i]))
        best[i] = gated[i, j]
        rescued = best_per_gt and any(gated[i, k] > 0 and gated[i, k] >= top[k] - 1e-9 for k in range(m))
        if gated[i, j] > pos_iou or rescued:
            labels[i], matched[i] = 1, j
        elif not any(ov[i, k] >= neg_iou and ad[i, k] < neg_deg for k in range(m)):
            labels[i] = 0
    return labels, matched, best


coord = st.floats(0.0, 45.0)
side = st.floats(1.0, 40.0)
angle = st.floats(-math.pi, math.pi)
free_box = st.tuples(coord, coord, side, side, angle).map(list)
# gts copied from the grid (exact matches, ties) or nudged off it, or anywhere
on_grid = st.integers(0, len(GRID) - 1).map(lambda i: GRID[i].tolist())
nudged = st.tuples(on_grid, st.floats(-3, 3), st.floats(-3, 3), st.floats(0.5, 2.0), st.floats(-0.4, 0.4)).map(
    lambda t: [t[0][0] + t[1], t[0][1] + t[2], t[0][2] * t[3], t[0][3], t[0][4] + t[4]])
gt_lists = st.lists(st.one_of(on_grid, nudged, free_box), min_size=0, max_size=6)
# angle gates in degrees: no subnormal floats (5e-324 deg rounds to 0 rad in the fast path's radians but is
# > 0 in degrees, a threshold no caller means)
thresholds = st.tuples(st.floats(0.05, 0.95), st.floats(0.0, 1.0), st.floats(0.0, 90.0, allow_subnormal=False),
                       st.floats(0.0, 90.0, allow_subnormal=False), st.booleans())


@SOME
@given(gt_lists, st.lists(free_box, max_size=30), thresholds)
def test_fast_equals_brute_force(gts, extra, th):
    """assign_targets == the anchor-by-anchor rules on full metrics matrices, for random gts, anchors and thresholds."""
    pos, frac, gate, neg_deg, best_per_gt = th
    neg = max(pos * frac, 1e-3)
    anchors = np.concatenate([GRID, np.array(extra).reshape(-1, 5)])
    gts = np.array(gts).reshape(-1, 5)
    kw = dict(pos_iou=pos, neg_iou=neg, angle_gate_deg=gate, neg_angle_deg=neg_deg, best_per_gt=best_per_gt)
    fast = assign_targets(anchors, gts, **kw)
    ref = assign_targets_reference(anchors, gts, **kw)
    slow = brute_force(anchors, gts, pos, neg, gate, neg_deg, best_per_gt)
    for f, r, s in zip(fast, ref, slow):
        np.testing.assert_array_equal(f.numpy(), r.numpy())
        np.testing.assert_array_equal(f.numpy(), s)


def test_defaults_on_a_full_scene_equal_brute_force():
    """The real grid (33 x 44 x 24 anchors) against 20 random label-sized gts: the prefilters drop nothing."""
    rng = np.random.default_rng(3)
    m = 20
    gts = np.column_stack([rng.uniform(10, 340, m), rng.uniform(10, 250, m), rng.uniform(4, 60, m),
                           rng.uniform(3, 25, m), rng.uniform(-math.pi / 2, math.pi / 2, m)])
    anchors = oriented_anchors((33, 44), 8)
    fast = assign_targets(anchors, gts)
    ref = assign_targets_reference(anchors, gts)
    for f, r in zip(fast, ref):
        assert torch.equal(f, r)
    assert int((fast[0] == 1).sum()) >= m  # every gt has an anchor (rule 2)


def test_gt_equal_to_an_anchor_is_positive():
    """A gt that is an anchor: IoU 1, angle 0 -> label 1, matched to it, best_iou 1."""
    anchors = oriented_anchors((3, 3), 8)
    gts = anchors[[100, 7]].clone()
    labels, matched, best = assign_targets(anchors, gts)
    assert labels[100] == 1 and matched[100] == 0 and best[100] == pytest.approx(1.0)
    assert labels[7] == 1 and matched[7] == 1 and best[7] == pytest.approx(1.0)


def test_right_angle_with_high_iou_is_negative():
    """A 10 x 10 square turned 90 degrees covers the same pixels (IoU 1) but is 90 degrees off: background.

    It is not ignored either: no gt is within neg_angle_deg = 30 of it.  The
    gt has no gated anchor, so rule 2 rescues nothing.
    """
    anchors = np.array([[20.0, 20, 10, 10, math.pi / 2]])
    gts = np.array([[20.0, 20, 10, 10, 0.0]])
    assert iou(anchors, gts)[0, 0] == pytest.approx(1.0)
    labels, matched, best = assign_targets(anchors, gts)
    assert labels.tolist() == [0] and matched.tolist() == [0] and best.tolist() == [0.0]


def test_no_gts_all_negative():
    anchors = oriented_anchors((2, 2), 8)
    for gts in (np.zeros((0, 5)), [], torch.zeros(0, 5)):
        labels, matched, best = assign_targets(anchors, gts)
        assert labels.dtype == torch.int64 and matched.dtype == torch.int64 and best.dtype == torch.float32
        assert torch.all(labels == 0) and torch.all(matched == 0) and torch.all(best == 0)


def test_best_per_gt_rescues_a_small_gt():
    """gt 4 x 3 px centred in the 7.35 x 4.90 scale-4 anchor: IoU 12 / 36 = 1/3.

    Below pos_iou = 0.5, so rule 1 leaves it; rule 2 makes it positive (the gt's
    best gated anchor).  Without rule 2 it is ignored: IoU 1/3 >= neg_iou = 0.3
    within 30 degrees.  The anchor beside it (IoU 0) stays negative.
    """
    anchors = oriented_anchors((1, 2), 8, scales=(4,), angles=(0.0,))  # centres (4, 4) and (12, 4)
    gts = np.array([[4.0, 4.0, 4.0, 3.0, 0.0]])
    assert iou(anchors.double().numpy(), gts)[0, 0] == pytest.approx(1 / 3)
    labels, matched, best = assign_targets(anchors, gts)
    assert labels.tolist() == [1, 0] and best[0] == pytest.approx(1 / 3)
    labels, _, _ = assign_targets(anchors, gts, best_per_gt=False)
    assert labels.tolist() == [-1, 0]


def test_best_per_gt_rescues_no_zero_iou():
    """A gt whose best gated IoU is tiny (about 1e-12, below the tie tolerance) rescues that anchor, not the IoU-0 ones."""
    anchors = np.array([[0.0, 0, 10, 10, 0.0], [100.0, 0, 10, 10, 0.0]])
    gts = np.array([[10.0 - 1e-12, 0.0, 10.0, 10.0, 0.0]])  # overlaps the first by a sliver
    labels, _, best = assign_targets(anchors, gts)
    assert 0 < best[0] < 1e-9 and labels.tolist() == [1, 0]


def test_best_per_gt_keeps_ties():
    """A gt midway between two equal anchors: both have its highest IoU, both are rescued."""
    anchors = np.array([[0.0, 0, 8, 4, 0.0], [8.0, 0, 8, 4, 0.0], [30.0, 0, 8, 4, 0.0]])
    gts = np.array([[4.0, 0.0, 4.0, 4.0, 0.0]])  # overlaps each of the first two by 2 x 4: IoU 8 / 40 = 0.2
    labels, _, best = assign_targets(anchors, gts)
    assert labels.tolist() == [1, 1, 0]
    np.testing.assert_allclose(best.numpy(), [0.2, 0.2, 0.0], rtol=1e-6)


def test_bands_of_the_rules():
    """Hand-made pairs against gt (0, 0, 12, 8, 0):

    * same box shifted 2 px along w: IoU 80 / 112 = 0.714, angle 0 -> positive;
    * shifted 6 px: IoU 48 / 144 = 1/3, in [0.3, 0.5] -> ignored (no rescue: the 2 px one is the gt's best);
    * the gt turned 20 degrees: IoU > 0.5 but outside the 15-degree gate, inside 30 -> ignored;
    * the gt turned 40 degrees: outside both gates -> negative, whatever the IoU.
    """
    gts = np.array([[0.0, 0, 12, 8, 0.0]])
    anchors = np.array([[2.0, 0, 12, 8, 0.0], [6.0, 0, 12, 8, 0.0], [0.0, 0, 12, 8, math.radians(20)],
                        [0.0, 0, 12, 8, math.radians(40)]])
    ov = iou(anchors, gts)[:, 0]
    np.testing.assert_allclose(ov[:2], [80 / 112, 48 / 144])
    assert ov[2] > 0.5 and ov[3] > 0.3
    labels, matched, best = assign_targets(anchors, gts)
    assert labels.tolist() == [1, -1, -1, 0]
    np.testing.assert_allclose(best.numpy(), [80 / 112, 1 / 3, 0, 0], rtol=1e-6)


def test_matched_is_the_best_gated_gt():
    """An anchor between two gts regresses toward the one of higher gated IoU; a better but ungated gt does not count."""
    anchors = np.array([[0.0, 0, 12, 8, 0.0]])
    gts = np.array([[0.0, 0, 12, 8, math.radians(20)],   # IoU high, but 20 deg off: not gated
                    [3.0, 0, 12, 8, 0.0],                # IoU 72 / 120 = 0.6
                    [1.0, 0, 12, 8, math.radians(5)]])   # gated, IoU higher still
    labels, matched, best = assign_targets(anchors, gts)
    expect = iou(anchors, gts)[0, 2]
    assert labels.tolist() == [1] and matched.tolist() == [2] and best[0] == pytest.approx(expect, rel=1e-6)


def test_half_turn_and_wrap_are_the_same_angle():
    """Angles differ modulo pi: a gt at 89 deg matches an anchor at -89 deg (2 deg apart) and one at 269 deg."""
    anchors = np.array([[0.0, 0, 12, 8, math.radians(-89)], [40.0, 0, 12, 8, math.radians(269)]])
    gts = np.array([[0.0, 0, 12, 8, math.radians(89)], [40.0, 0, 12, 8, math.radians(89)]])
    labels, matched, _ = assign_targets(anchors, gts)
    assert labels.tolist() == [1, 1] and matched.tolist() == [0, 1]


def test_tensor_in_tensor_out():
    anchors = oriented_anchors((2, 2), 8)
    out = assign_targets(anchors, anchors[:1])
    assert all(isinstance(t, torch.Tensor) and t.device == anchors.device for t in out)
    assert out[0].shape == out[1].shape == out[2].shape == (len(anchors),)


@pytest.mark.parametrize("kwargs, name", [
    ({"anchors": np.zeros((3, 4))}, "anchors"),
    ({"gts": [[0, 0, 0, 1, 0]]}, "gts"),
    ({"pos_iou": 1.5}, "pos_iou"),
    ({"neg_iou": 0.0}, "neg_iou"),
    ({"neg_iou": 0.6}, "neg_iou"),  # above pos_iou
    ({"angle_gate_deg": -1}, "angle_gate_deg"),
    ({"neg_angle_deg": 91}, "neg_angle_deg"),
    ({"neg_angle_deg": float("nan")}, "neg_angle_deg"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    args = {"anchors": np.ones((3, 5)), "gts": np.ones((1, 5)), **kwargs}
    with pytest.raises(ValueError, match="^" + name):
        assign_targets(**args)


def test_matched_gts_encode_to_targets_that_decode_back():
    """The training path: anchors -> assign_targets -> encode(gts[matched]) -> decode gives the positives' gts."""
    from course_lib.detection.coding import decode, encode

    anchors = oriented_anchors((6, 8), 8)
    gts = torch.tensor([[20.0, 17.0, 11.0, 7.0, 0.1], [40.0, 30.0, 26.0, 15.0, -1.5]])
    labels, matched, _ = assign_targets(anchors, gts)
    pos = labels == 1
    assert int(pos.sum()) >= 2 and set(matched[pos].tolist()) == {0, 1}
    targets = encode(gts[matched], anchors)
    back = decode(targets[pos], anchors[pos])
    torch.testing.assert_close(back[:, :4], gts[matched[pos]][:, :4], rtol=1e-5, atol=1e-4)


@settings(max_examples=60, deadline=None)
@given(gt_lists, st.integers(-3, 3))
def test_labels_ignore_half_turns_of_the_gts(gts, k):
    """A gt and its turn by k * pi are the same grasp: the labels and IoUs do not change.

    (The IoUs change by rounding, about 1e-15; rule 2's tie tolerance keeps a
    symmetric tie a tie.)
    """
    gts = np.array(gts).reshape(-1, 5)
    turned = gts.copy()
    turned[:, 4] += k * math.pi
    a = assign_targets(GRID, gts)
    b = assign_targets(GRID, turned)
    np.testing.assert_array_equal(a[0].numpy(), b[0].numpy())
    np.testing.assert_allclose(a[2].numpy(), b[2].numpy(), atol=1e-6)
