"""Tests for course_lib.detection.nms: OpenCV's rotated NMS against the plain greedy loop, and its angle convention."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from course_lib.detection.nms import rotated_nms, rotated_nms_reference, to_cv_rotated_rects
from course_lib.metrics import intersection_area, iou

SOME = settings(max_examples=100, deadline=None)


def test_angle_convention_overlap_only_if_the_sign_is_right():
    """Two 80 x 4 bars at theta = +45 deg (opening up-right on screen), centres 28 px apart up-right.

    With our convention they lie on one line and overlap (IoU about 1/3 > 0.2),
    so the second is suppressed.  Read with the sign flipped (OpenCV's angle
    as our theta), each would run down-right: parallel lines 28 px apart,
    no overlap, both kept.  The same boxes at -45 deg do not overlap.
    """
    t = math.pi / 4
    boxes = np.array([[0.0, 0.0, 80.0, 4.0, t], [20.0, -20.0, 80.0, 4.0, t]])
    assert iou(boxes[:1], boxes[1:])[0, 0] > 0.3
    assert rotated_nms(boxes, [0.9, 0.8], 0.2).tolist() == [0]
    assert rotated_nms_reference(boxes, [0.9, 0.8], 0.2).tolist() == [0]
    flipped = boxes.copy()
    flipped[:, 4] = -t
    assert iou(flipped[:1], flipped[1:])[0, 0] == 0.0
    assert rotated_nms(flipped, [0.9, 0.8], 0.2).tolist() == [0, 1]


def test_cv_rect_angle_is_clockwise_degrees():
    """OpenCV's corners of the converted rect are ours (grasp.to_corners), as a set."""
    import cv2

    from course_lib.grasp import to_corners

    g = np.array([[10.0, 20.0, 8.0, 4.0, math.radians(30)]])
    cv_corners = cv2.boxPoints(to_cv_rotated_rects(g)[0])
    ours = to_corners(g)[0]
    d = np.linalg.norm(cv_corners[:, None, :] - ours[None, :, :], axis=2)
    assert np.all(d.min(axis=1) < 1e-4) and np.all(d.min(axis=0) < 1e-4)


coord = st.floats(0.0, 60.0)
side = st.floats(2.0, 30.0)
angle = st.floats(-math.pi / 2, math.pi / 2)
box_sets = st.lists(st.tuples(coord, coord, side, side, angle), min_size=1, max_size=15).map(np.array)


def clearly_inside_or_not(p, q) -> bool:
    """False when the smaller of two boxes is nearly but not clearly inside the other (0.01 px either way)."""
    small, big = (p, q) if p[2] * p[3] <= q[2] * q[3] else (q, p)
    cover = intersection_area(small, big)[0, 0] / (small[2] * small[3])
    if cover < 1 - 1e-3:
        return True
    grown = small.copy()
    grown[2:4] += 0.02
    return bool(intersection_area(grown, big)[0, 0] >= grown[2] * grown[3] * (1 - 1e-9))


@settings(max_examples=80, deadline=None)
@given(box_sets, st.integers(0, 2**32 - 1), st.sampled_from([0.1, 0.3, 0.5, 0.7]))
def test_opencv_equals_reference(boxes, seed, thr):
    """The same kept indices in the same order, on random boxes whose pairwise IoUs are 0.02 from the threshold.

    Pairs where the smaller box is within a hair of lying wholly inside the
    other, or inside but touching its edge, are left out too: OpenCV decides
    containment in float32 and counts a touching box as not inside.
    """
    off = ~np.eye(len(boxes), dtype=bool)
    assume(np.all(np.abs(iou(boxes, boxes)[off] - thr) > 0.02))
    assume(all(clearly_inside_or_not(boxes[i], boxes[j]) for i in range(len(boxes)) for j in range(i)))
    scores = np.random.default_rng(seed).permutation(len(boxes)).astype(np.float64)  # distinct
    fast = rotated_nms(boxes, scores, thr)
    ref = rotated_nms_reference(boxes, scores, thr)
    assert fast.dtype == ref.dtype == torch.int64
    assert fast.tolist() == ref.tolist()


@SOME
@given(box_sets, st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.1, 0.3, 0.5, 0.7, 1.0]),
       st.none() | st.integers(0, 20))
def test_exact_path_equals_reference(boxes, seed, thr, max_output):
    """drop_contained=False: the numpy path and the plain loop agree exactly (the same metrics IoU), ties included."""
    scores = np.random.default_rng(seed).integers(0, 4, len(boxes)).astype(np.float64)  # many ties
    fast = rotated_nms(boxes, scores, thr, max_output, drop_contained=False)
    ref = rotated_nms_reference(boxes, scores, thr, max_output, drop_contained=False)
    assert fast.tolist() == ref.tolist()


@SOME
@given(box_sets, st.sampled_from([0.1, 0.3, 0.5]))
def test_reference_properties(boxes, thr):
    """Kept boxes are best first and pairwise IoU <= threshold; every dropped box overlaps a better kept one."""
    scores = np.arange(len(boxes), 0, -1.0)[np.random.default_rng(len(boxes)).permutation(len(boxes))]
    kept = rotated_nms_reference(boxes, scores, thr, drop_contained=False).numpy()
    assert np.all(np.diff(scores[kept]) < 0)
    ov = iou(boxes, boxes)
    k = ov[np.ix_(kept, kept)]
    assert np.all(k[~np.eye(len(kept), dtype=bool)] <= thr)
    for i in set(range(len(boxes))) - set(kept.tolist()):
        assert any(ov[i, j] > thr and scores[j] > scores[i] for j in kept)


def test_nested_boxes_opencv_rule():
    """A 2 x 2 box inside a 4 x 4 one: IoU 4 / 16 = 0.25, yet OpenCV drops the nested one (its containment rule).

    The reference does the same by default and keeps both with drop_contained=False.
    """
    boxes = np.array([[0.0, 0.0, 2.0, 2.0, 0.7], [0.0, 0.0, 4.0, 4.0, 0.0]])
    assert iou(boxes[:1], boxes[1:])[0, 0] == pytest.approx(0.25)
    assert rotated_nms(boxes, [0.1, 0.9], 0.5).tolist() == [1]
    assert rotated_nms_reference(boxes, [0.1, 0.9], 0.5).tolist() == [1]
    assert rotated_nms_reference(boxes, [0.1, 0.9], 0.5, drop_contained=False).tolist() == [1, 0]
    assert rotated_nms(boxes, [0.1, 0.9], 0.5, drop_contained=False).tolist() == [1, 0]
    assert rotated_nms(boxes, [0.9, 0.1], 0.5).tolist() == [0]  # the better nested one drops its holder too


def test_exact_path_at_the_area_ratio_bound():
    """Nested aligned boxes 10 x 6 in 10 x 10: IoU = area ratio = 0.6, the largest IoU that ratio allows.

    Above a threshold of 0.5 the worse is dropped, below 0.65 both are kept:
    the exact path's area-ratio prefilter must not skip a pair at its bound.
    """
    boxes = np.array([[0.0, 0, 10, 6, 0.0], [0.0, 0, 10, 10, 0.0], [0.0, 0, 10, 5.8, 0.0]])
    assert iou(boxes[:1], boxes[1:2])[0, 0] == pytest.approx(0.6)
    assert rotated_nms(boxes[:2], [0.9, 0.8], 0.5, drop_contained=False).tolist() == [0]
    assert rotated_nms(boxes[:2], [0.8, 0.9], 0.59, drop_contained=False).tolist() == [1]
    assert rotated_nms(boxes[:2], [0.9, 0.8], 0.65, drop_contained=False).tolist() == [0, 1]
    assert rotated_nms(boxes[1:], [0.9, 0.8], 0.59, drop_contained=False).tolist() == [0, 1]  # IoU 0.58: kept


def test_empty_and_max_output():
    assert rotated_nms(np.zeros((0, 5)), np.zeros(0)).tolist() == []
    assert rotated_nms_reference(np.zeros((0, 5)), []).tolist() == []
    boxes = np.array([[x * 30.0, 0, 10, 5, 0.1 * x] for x in range(6)])  # far apart: all kept
    scores = np.array([0.1, 0.6, 0.3, 0.9, 0.5, 0.2])
    assert rotated_nms(boxes, scores).tolist() == [3, 1, 4, 2, 5, 0]
    assert rotated_nms(boxes, scores, max_output=2).tolist() == [3, 1]
    assert rotated_nms_reference(boxes, scores, max_output=2).tolist() == [3, 1]
    assert rotated_nms(boxes, scores, max_output=0).tolist() == []


def test_ties_keep_input_order_and_torch_in():
    """Equal scores: the earlier box wins, in both; torch tensors are accepted and the result is a tensor."""
    boxes = torch.tensor([[50.0, 50, 20, 8, 0.0], [51.0, 50, 20, 8, 0.0], [90.0, 50, 20, 8, 0.0]])
    scores = torch.tensor([0.5, 0.5, 0.5])
    assert rotated_nms(boxes, scores).tolist() == [0, 2]
    assert rotated_nms_reference(boxes, scores).tolist() == [0, 2]


def test_half_turn_is_the_same_box():
    """theta and theta + pi are the same rectangle: suppressed at IoU 1."""
    boxes = np.array([[50.0, 50, 20, 8, 0.3], [50.0, 50, 20, 8, 0.3 + math.pi]])
    assert rotated_nms(boxes, [0.9, 0.8]).tolist() == [0]


@pytest.mark.parametrize("kwargs, name", [
    ({"boxes": np.zeros((2, 4))}, "boxes"),
    ({"scores": [0.5]}, "scores"),
    ({"scores": [0.5, float("nan")]}, "scores"),
    ({"iou_threshold": 1.2}, "iou_threshold"),
    ({"max_output": -1}, "max_output"),
])
@pytest.mark.parametrize("fn", [rotated_nms, rotated_nms_reference])
def test_bad_arguments_name_themselves(fn, kwargs, name):
    args = {"boxes": np.ones((2, 5)), "scores": [0.5, 0.4], **kwargs}
    with pytest.raises(ValueError, match="^" + name):
        fn(**args)
