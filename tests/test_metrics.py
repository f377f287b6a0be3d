"""Tests for course_lib.metrics: exact rotated IoU, angle difference, the rectangle metric."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.checks import MAX_PIXELS
from course_lib.grasp import to_corners
from course_lib.metrics import (
    CURVE_ANGLE_THRESHOLDS_DEG,
    CURVE_IOU_THRESHOLDS,
    angle_diff,
    evaluate,
    format_curve,
    grasp_correct,
    intersection_area,
    iou,
    paired_iou,
    polygon_iou,
)
from course_lib.metrics import _clip, _shoelace  # the plain reference's pieces, for the winding test

FEW = settings(max_examples=60, deadline=None)
SOME = settings(max_examples=150, deadline=None)

# centres in a small field and sizes up to twice its width, so most pairs overlap
coord = st.floats(-20.0, 80.0, allow_nan=False)
size = st.floats(0.5, 120.0, allow_nan=False)
angle = st.floats(-4.0, 4.0, allow_nan=False)
grasp = st.tuples(coord, coord, size, size, angle).map(np.array)


def grasp_arrays(min_size=1, max_size=5):
    return st.lists(grasp, min_size=min_size, max_size=max_size).map(np.array)


def shapely_iou(a, b):
    """Reference IoU from shapely polygons, every a with every b.

    The overlay uses grid_size=1e-9 (snap rounding): plain
    ``shapely.intersection`` (GEOS 3.13) returns a MULTIPOINT of area 0 for
    some pairs of nearly identical rectangles, see
    test_near_identical_regression.  Snapping to 1e-9 px moves an area by at
    most about perimeter * 1e-9, far below the 1e-6 tolerance for boxes of
    0.5 px and up.
    """
    pa = shapely.polygons(to_corners(a))[:, None]
    pb = shapely.polygons(to_corners(b))[None, :]
    inter = shapely.area(shapely.intersection(pa, pb, grid_size=1e-9))
    union = shapely.area(pa) + shapely.area(pb) - inter
    return inter / union


def rotate_about(g, point, phi):
    """Rotate grasps by phi (counter-clockwise on screen) about point: centres move, theta += phi.

    On screen (y down) a counter-clockwise turn maps the opening direction
    (cos t, -sin t) to (cos(t + phi), -sin(t + phi)), i.e. the linear map
    [[cos, sin], [-sin, cos]].
    """
    g = g.copy()
    dx, dy = g[:, 0] - point[0], g[:, 1] - point[1]
    g[:, 0] = point[0] + np.cos(phi) * dx + np.sin(phi) * dy
    g[:, 1] = point[1] - np.sin(phi) * dx + np.cos(phi) * dy
    g[:, 4] += phi
    return g


# --------------------------------------------------------------------------- iou: properties


@SOME
@given(grasp_arrays(), grasp_arrays())
def test_iou_matches_shapely(a, b):
    ours = iou(a, b)
    assert ours.shape == (len(a), len(b)) and ours.dtype == np.float64
    np.testing.assert_allclose(ours, shapely_iou(a, b), rtol=0, atol=1e-6)


@SOME
@given(grasp_arrays(), st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-0.3, 0.3)), min_size=5, max_size=5))
def test_iou_matches_shapely_heavy_overlap(a, deltas):
    """b is a moved by a few pixels and a few degrees: IoU mostly well above 0.5."""
    b = a + np.array(deltas)[: len(a)]
    b[:, 2:4] = np.abs(b[:, 2:4])
    np.testing.assert_allclose(iou(a, b), shapely_iou(a, b), rtol=0, atol=1e-6)


@SOME
@given(grasp_arrays(), st.integers(3, 14), st.lists(st.tuples(*[st.floats(-1, 1)] * 5), min_size=5, max_size=5), st.lists(st.booleans(), min_size=5, max_size=5))
def test_iou_matches_shapely_near_identical(a, k, deltas, mask):
    """b is a with some of its five numbers moved by at most 10**-k: near-coincident edges."""
    b = a + np.array(deltas)[: len(a)] * np.array(mask) * 10.0**-k
    b[:, 2:4] = np.abs(b[:, 2:4])
    np.testing.assert_allclose(iou(a, b), shapely_iou(a, b), rtol=0, atol=1e-6)


@SOME
@given(grasp, grasp, st.tuples(*[st.floats(-1, 1)] * 5), st.one_of(st.none(), st.integers(0, 12)))
def test_iou_matches_the_plain_polygon_clipping(a, b, delta, near):
    """The vectorised IoU equals polygon_iou, the one-pair Sutherland-Hodgman written plainly.

    With ``near`` = k, b is a moved by ``delta`` scaled by 10^-k (heavy overlap down to
    near-identical boxes); with None, b is drawn on its own.
    """
    if near is not None:
        b = a + np.array(delta) * [1.0, 1.0, 1.0, 1.0, 0.2] * 10.0 ** -near
        b[2:4] = np.abs(b[2:4])
    ref = polygon_iou(a, b)
    assert 0.0 <= ref <= 1.0
    assert iou(a, b)[0, 0] == pytest.approx(ref, rel=0, abs=1e-9)
    inter = intersection_area(a, b)[0, 0]
    union = a[2] * a[3] + b[2] * b[3] - inter
    assert inter / union == pytest.approx(ref, rel=0, abs=1e-9)


def test_polygon_iou_golden_and_errors():
    """The hand-computed cases below, by the plain clipping: 1/3, 1/4, 1/sqrt(2), 0 apart, 0 for no area."""
    assert polygon_iou([0, 0, 10, 4, 0], [5, 0, 10, 4, 0]) == pytest.approx(1 / 3, abs=1e-12)
    assert polygon_iou([3, 7, 10, 4, 0], [3, 7, 10, 4, np.pi / 2]) == pytest.approx(0.25, abs=1e-12)
    assert polygon_iou([0, 0, 2, 2, 0], [0, 0, 2, 2, np.pi / 4]) == pytest.approx(1 / np.sqrt(2), abs=1e-12)
    assert polygon_iou([0, 0, 10, 4, 0], [30, 0, 10, 4, 0]) == 0.0
    assert polygon_iou([0, 0, 0, 4, 0], [0, 0, 0, 4, 0]) == 0.0
    # winding does not matter: the same box from corners given clockwise and counter-clockwise
    assert polygon_iou([0, 0, 10, 4, 0.3], [0, 0, 10, 4, 0.3 + np.pi]) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="^g, h: expected one rectangle each"):
        polygon_iou(np.zeros((2, 5)), [0, 0, 1, 1, 0])
    with pytest.raises(ValueError, match="^h:"):
        polygon_iou([0, 0, 1, 1, 0], [0, 0, -1, 1, 0])


@SOME
@given(grasp_arrays(), grasp_arrays())
def test_iou_symmetric_and_bounded(a, b):
    ab = iou(a, b)
    assert np.all((ab >= 0) & (ab <= 1))
    np.testing.assert_allclose(ab, iou(b, a).T, rtol=0, atol=1e-9)


@SOME
@given(grasp_arrays())
def test_iou_with_itself_is_one(a):
    np.testing.assert_allclose(np.diag(iou(a, a)), 1.0, rtol=0, atol=1e-9)


@SOME
@given(grasp_arrays(), grasp_arrays(), st.integers(-3, 3))
def test_iou_unchanged_by_half_turn(a, b, k):
    turned = a.copy()
    turned[:, 4] += k * np.pi
    np.testing.assert_allclose(iou(turned, b), iou(a, b), rtol=0, atol=1e-9)


@SOME
@given(grasp_arrays(), grasp_arrays(), st.floats(-500, 500), st.floats(-500, 500))
def test_iou_unchanged_by_common_translation(a, b, tx, ty):
    shift = np.array([tx, ty, 0, 0, 0])
    np.testing.assert_allclose(iou(a + shift, b + shift), iou(a, b), rtol=0, atol=1e-9)


@SOME
@given(grasp_arrays(), grasp_arrays(), st.tuples(coord, coord), st.floats(-np.pi, np.pi))
def test_iou_unchanged_by_common_rotation(a, b, point, phi):
    """A rigid turn of the whole scene: centres rotate about a point and phi adds to every theta.

    This also checks that IoU reads theta in the course convention: with the
    wrong sense, the centres and the rectangles would turn opposite ways.
    """
    np.testing.assert_allclose(iou(rotate_about(a, point, phi), rotate_about(b, point, phi)), iou(a, b), rtol=0, atol=1e-9)


@FEW
@given(grasp_arrays(), grasp_arrays())
def test_iou_ignores_extra_columns(a, b):
    scored = np.column_stack([a, np.linspace(1, 0, len(a))])
    np.testing.assert_array_equal(iou(scored, b), iou(a, b))


def test_iou_many_pairs_in_chunks_match_shapely():
    """More pairs than one chunk (16384): chunk boundaries and the disjoint-pair shortcut."""
    rng = np.random.default_rng(7)
    n, m = 300, 80
    a = np.column_stack([rng.uniform(0, 200, n), rng.uniform(0, 200, n), rng.uniform(1, 60, n), rng.uniform(1, 40, n), rng.uniform(-2, 2, n)])
    b = np.column_stack([rng.uniform(0, 200, m), rng.uniform(0, 200, m), rng.uniform(1, 60, m), rng.uniform(1, 40, m), rng.uniform(-2, 2, m)])
    ours, ref = iou(a, b), shapely_iou(a, b)
    assert 0.05 < np.mean(ref > 0) < 0.95  # both overlapping and disjoint pairs occur
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- iou: hand-computed cases


def test_iou_golden_shifted_boxes():
    """Two axis-aligned 10 x 4 boxes, one shifted by 5 px in x.

    They share a 5 x 4 = 20 px^2 strip; the union is 40 + 40 - 20 = 60, so
    IoU = 20 / 60 = 1/3.  Shifted by 2 px in y instead, they share a 10 x 2
    strip: again 20 / 60.
    """
    a = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    np.testing.assert_allclose(iou(a, [[5, 0, 10, 4, 0]]), [[1 / 3]], atol=1e-12)
    np.testing.assert_allclose(iou(a, [[0, 2, 10, 4, 0]]), [[1 / 3]], atol=1e-12)
    np.testing.assert_allclose(intersection_area(a, [[5, 0, 10, 4, 0]]), [[20.0]], atol=1e-12)


def test_iou_golden_crossed_boxes():
    """A 10 x 4 box and the same box turned by 90 degrees about its centre.

    They cross in a 4 x 4 = 16 px^2 square; the union is 40 + 40 - 16 = 64,
    so IoU = 16 / 64 = 1/4.
    """
    np.testing.assert_allclose(iou([[3, 7, 10, 4, 0]], [[3, 7, 10, 4, np.pi / 2]]), [[0.25]], atol=1e-12)


def test_iou_golden_square_and_diamond():
    """A 2 x 2 square and the same square turned by 45 degrees about its centre.

    The diamond |x| + |y| <= sqrt(2) cuts a right triangle with legs 2 - sqrt(2)
    off each corner of the square, so the octagon has area
    4 - 4 (2 - sqrt 2)^2 / 2 = 8 sqrt(2) - 8; the union is 8 - (8 sqrt 2 - 8),
    so IoU = (sqrt 2 - 1) / (2 - sqrt 2) = 1 / sqrt(2).
    """
    np.testing.assert_allclose(iou([[0, 0, 2, 2, 0]], [[0, 0, 2, 2, np.pi / 4]]), [[1 / np.sqrt(2)]], atol=1e-12)
    np.testing.assert_allclose(intersection_area([[0, 0, 2, 2, 0]], [[0, 0, 2, 2, np.pi / 4]]), [[8 * np.sqrt(2) - 8]], atol=1e-12)


def test_iou_nested_is_area_ratio():
    """A 5 x 2 box inside a 10 x 4 box (any position and angle that fit): IoU = 10 / 40."""
    outer = np.array([[50.0, 50.0, 10.0, 4.0, 0.3]])
    inner = np.array([[50.0, 50.0, 5.0, 2.0, 0.3], [50 + 2 * np.cos(0.3), 50 - 2 * np.sin(0.3), 5.0, 2.0, 0.3]])
    np.testing.assert_allclose(iou(outer, inner), [[0.25, 0.25]], atol=1e-12)
    np.testing.assert_allclose(intersection_area(inner, outer), [[10.0], [10.0]], atol=1e-12)


def test_iou_identical_is_one():
    g = np.array([[120.5, 80.25, 33.0, 12.0, -1.2], [0, 0, 1, 1, 0]])
    np.testing.assert_allclose(np.diag(iou(g, g)), 1.0, atol=1e-12)


def test_iou_degenerate_boxes_are_zero_without_nan():
    """A box with w = 0 or h = 0 has no area: IoU 0 with anything, itself included."""
    box = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    flat = np.array([[0.0, 0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 10.0, 0.0, 0.7], [0.0, 0.0, 0.0, 0.0, 0.0]])
    out = iou(flat, np.vstack([box, flat]))
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out, 0.0)
    np.testing.assert_array_equal(intersection_area(flat, box), 0.0)


def test_iou_touching_boxes_are_zero_or_tiny():
    """Boxes that share an edge or a corner meet in no area; overlapping by 1e-9 px gives a tiny IoU.

    Overlap by e in x of two 10 x 4 boxes: 4 e / (80 - 4 e), about 5e-11 for e = 1e-9.
    """
    a = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    touching = np.array([[10, 0, 10, 4, 0], [0, 4, 10, 4, 0], [10, 4, 10, 4, 0], [-10, -4, 10, 4, 0], [0, 0 + 2 + np.sqrt(2), 2, 2, np.pi / 4]])
    np.testing.assert_allclose(iou(a, touching), 0.0, atol=1e-12)
    e = 1e-9
    np.testing.assert_allclose(iou(a, [[10 - e, 0, 10, 4, 0]]), [[4 * e / (80 - 4 * e)]], rtol=1e-3, atol=0)
    np.testing.assert_array_equal(iou(a, [[10 + 1e-7, 0, 10, 4, 0]]), 0.0)


def test_near_identical_regression():
    """Same box but w differs by 1.2e-9 px: nested, so IoU = w_small / w_big, within 1e-15 of 1.

    Plain shapely.intersection (GEOS 3.13) gives a MULTIPOINT of area 0 for this pair.
    """
    a = np.array([[9.117174212433953, 53.21151248987604, 54.11776796509252, 26.640616287382006, -2.860007376016359]])
    b = a.copy()
    b[0, 2] = 54.1177679639142
    np.testing.assert_allclose(iou(a, b), [[b[0, 2] / a[0, 2]]], rtol=0, atol=1e-9)


def test_iou_empty_inputs():
    g = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]] * 3)
    assert iou(np.zeros((0, 5)), g).shape == (0, 3)
    assert iou(g, np.zeros((0, 6))).shape == (3, 0)
    assert intersection_area(np.zeros((0, 5)), np.zeros((0, 5))).shape == (0, 0)


def test_iou_of_huge_rectangles():
    """Sizes up to checks.MAX_PIXELS (1e6 px) work: a box with itself has IoU 1, shifted by half its
    width 1/3.  Beyond it (a 1e200 px box, whose area overflows to inf and whose IoU with itself came
    out 0), and centres beyond it, are a ValueError naming the argument and the limit (the grasp rule
    of course_lib.checks.check_grasps)."""
    big = np.array([[0.0, 0.0, MAX_PIXELS, MAX_PIXELS, 0.3]])
    assert iou(big, big)[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert polygon_iou(big[0], big[0]) == pytest.approx(1.0, abs=1e-12)
    half = big + [MAX_PIXELS / 2 * np.cos(0.3), -MAX_PIXELS / 2 * np.sin(0.3), 0, 0, 0]
    assert iou(big, half)[0, 0] == pytest.approx(1 / 3, abs=1e-9)
    huge = [[0.0, 0.0, 1e200, 1e200, 0.0]]
    for fn in (iou, intersection_area):
        with pytest.raises(ValueError, match=r"^a: row 0 .*MAX_PIXELS.*1e\+200"):
            fn(huge, huge)
        with pytest.raises(ValueError, match=r"^b: row 1 .*MAX_PIXELS"):
            fn(big, [[0, 0, 1.0, 1.0, 0], [0, 0, 1.0, 2 * MAX_PIXELS, 0]])
        with pytest.raises(ValueError, match=r"^b: row 0 .*MAX_PIXELS"):
            fn(big, [[-2 * MAX_PIXELS, 0, 1.0, 1.0, 0]])
    with pytest.raises(ValueError, match=r"^predictions\[0\]: .*MAX_PIXELS"):
        evaluate([huge], [big])


def test_iou_single_grasp_vectors():
    np.testing.assert_allclose(iou([0, 0, 10, 4, 0], [5, 0, 10, 4, 0]), [[1 / 3]], atol=1e-12)


def test_plain_clipping_works_for_either_winding():
    """_clip keeps the part of the subject inside the clip polygon whatever the clip's winding.

    Square [0, 2]^2 clipped by square [1, 3]^2 leaves [1, 2]^2, area 1, with the clip's
    corners counter-clockwise (shoelace +4) or clockwise (shoelace -4).  to_corners always
    gives one winding, so polygon_iou alone never meets the other.
    """
    subject = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    ccw = [(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)]
    cw = ccw[::-1]
    assert (_shoelace(ccw), _shoelace(cw)) == (4.0, -4.0)
    for clip in (ccw, cw):
        out = _clip(subject, clip)
        assert abs(_shoelace(out)) == pytest.approx(1.0, abs=1e-12)
        assert sorted(set(out)) == [(1.0, 1.0), (1.0, 2.0), (2.0, 1.0), (2.0, 2.0)]


@pytest.mark.parametrize(
    "a, b, word",
    [
        (np.zeros((3, 4)), np.zeros((1, 5)), "a"),
        (np.zeros((1, 5)), np.zeros((2, 3, 5)), "b"),
        ([[0, 0, np.nan, 4, 0]], np.zeros((1, 5)), "a"),
        (np.zeros((1, 5)), [[0, 0, -1, 4, 0]], "b"),
        ([[0, 0, 1, -4, 0]], np.zeros((1, 5)), "a"),
    ],
)
def test_iou_bad_input_names_argument(a, b, word):
    with pytest.raises(ValueError, match=rf"^{word}:"):
        iou(a, b)
    with pytest.raises(ValueError, match=rf"^{word}:"):
        intersection_area(a, b)


# --------------------------------------------------------------------------- angle_diff


@SOME
@given(grasp_arrays(), grasp_arrays())
def test_angle_diff_symmetric_and_bounded(a, b):
    d = angle_diff(a, b)
    assert d.shape == (len(a), len(b))
    assert np.all((d >= 0) & (d <= np.pi / 2))
    np.testing.assert_allclose(d, angle_diff(b, a).T, rtol=0, atol=1e-12)


@SOME
@given(grasp_arrays(), grasp_arrays(), st.integers(-3, 3), st.floats(-np.pi, np.pi))
def test_angle_diff_modulo_pi_and_rotation(a, b, k, phi):
    """Adding k pi to one side changes nothing; adding phi to both sides changes nothing."""
    d = angle_diff(a, b)
    ak = a.copy()
    ak[:, 4] += k * np.pi
    np.testing.assert_allclose(angle_diff(ak, b), d, rtol=0, atol=1e-9)
    np.testing.assert_allclose(angle_diff(a + [0, 0, 0, 0, phi], b + [0, 0, 0, 0, phi]), d, rtol=0, atol=1e-9)


def test_angle_diff_golden():
    """89 deg and -89 deg are 2 deg apart modulo 180; 0 and 90 deg are 90 apart; 10 and 200 are 10 apart."""
    a = np.deg2rad(np.array([89.0, 0.0, 10.0]))
    b = np.deg2rad(np.array([-89.0, 90.0, 200.0]))
    ga = np.column_stack([np.zeros((3, 4)), a])
    gb = np.column_stack([np.zeros((3, 4)), b])
    np.testing.assert_allclose(np.rad2deg(np.diag(angle_diff(ga, gb))), [2.0, 90.0, 10.0], atol=1e-9)


# --------------------------------------------------------------------------- grasp_correct


GT = np.array([[0.0, 0.0, 10.0, 4.0, np.deg2rad(89)]])


def test_grasp_correct_angle_wraps():
    """Same rectangle, theta 89 deg vs -89 deg: 2 deg apart, IoU ~1 -> correct; 40 deg apart -> not."""
    pred = np.array([[0, 0, 10, 4, np.deg2rad(-89), 0.9], [0, 0, 10, 4, np.deg2rad(89 - 40), 0.8]])
    np.testing.assert_array_equal(grasp_correct(pred, GT), [True, False])
    np.testing.assert_array_equal(grasp_correct(pred, GT, criterion="gt_overlap"), [True, False])


def test_grasp_correct_angle_threshold_is_strict_and_in_degrees():
    """20 deg apart (and IoU high) is correct with angle_thr_deg=30, wrong with 20 and 15."""
    pred = GT + [0, 0, 0, 0, np.deg2rad(20)]
    assert grasp_correct(pred, GT, angle_thr_deg=30)[0]
    assert not grasp_correct(pred, GT, angle_thr_deg=20 - 1e-9)[0]
    assert not grasp_correct(pred, GT, angle_thr_deg=15)[0]


def test_grasp_correct_jaccard_threshold():
    """10 x 4 boxes at theta 0 shifted by dx along x: IoU = 4 (10 - dx) / (80 - 4 (10 - dx)).

    dx = 5: 20 / 60 = 0.333 > 0.25 -> correct; dx = 6.5: 14 / 66 = 0.212 -> wrong,
    but correct with iou_thr=0.2.
    """
    gt = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    pred = np.array([[5.0, 0, 10, 4, 0], [6.5, 0, 10, 4, 0]])
    np.testing.assert_array_equal(grasp_correct(pred, gt), [True, False])
    np.testing.assert_array_equal(grasp_correct(pred, gt, iou_thr=0.2), [True, True])


def test_grasp_correct_gt_overlap_default_is_030():
    """gt 10 x 4 at theta 0; pred the same shifted by dx: intersection / gt area = (10 - dx) / 10.

    dx = 6.8: 0.32 > 0.30 -> correct by gt_overlap, but IoU = 12.8 / 67.2 = 0.19 -> wrong by jaccard.
    dx = 7.2: 0.28 -> wrong by gt_overlap at its default 0.30 (it would pass 0.25).
    A pred that covers the gt (40 x 40 around it): overlap 1.0 but IoU 40 / 1600.
    """
    gt = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    pred = np.array([[6.8, 0, 10, 4, 0], [7.2, 0, 10, 4, 0], [0, 0, 40, 40, 0.1]])
    np.testing.assert_array_equal(grasp_correct(pred, gt, criterion="gt_overlap"), [True, False, True])
    np.testing.assert_array_equal(grasp_correct(pred, gt, criterion="gt_overlap", iou_thr=0.25), [True, True, True])
    np.testing.assert_array_equal(grasp_correct(pred, gt), [False, False, False])


def test_grasp_correct_any_ground_truth():
    """A prediction matching the second of two ground truths is correct."""
    gts = np.array([[100.0, 100.0, 10.0, 4.0, 0.0], [0.0, 0.0, 10.0, 4.0, 0.0]])
    np.testing.assert_array_equal(grasp_correct([[1, 0, 10, 4, 0.05]], gts), [True])


def test_grasp_correct_empty():
    """No predictions or no ground truth: a bool array of len(pred), all False (not 0.0 floats)."""
    none = grasp_correct(np.zeros((0, 6)), GT)
    assert none.shape == (0,) and none.dtype == bool
    no_gt = grasp_correct(GT, np.zeros((0, 5)))
    assert no_gt.dtype == bool and no_gt.tolist() == [False]


def test_grasp_correct_iou_exactly_at_threshold_is_wrong():
    """The overlap test is strict (>), checked where the overlap is exactly the threshold.

    gt 10 x 4 at theta 0 spans x in [-5, 5]; the same box centred at dx spans
    [dx - 5, dx + 5] and meets it in a (10 - dx) x 4 strip.
    jaccard: dx = 6 gives 16 / (40 + 40 - 16) = 16 / 64 = 0.25 exactly -> wrong at the
    default 0.25; dx = 5.9 gives 16.4 / 63.6 = 0.258 -> correct.
    gt_overlap: dx = 7 gives 12 / 40 = 0.30 exactly -> wrong at its default 0.30;
    dx = 6.9 gives 12.4 / 40 = 0.31 -> correct.
    """
    gt = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    assert iou([[6.0, 0, 10, 4, 0]], gt)[0, 0] == 0.25  # exact in floating point: the edges are integers
    np.testing.assert_array_equal(grasp_correct([[6.0, 0, 10, 4, 0], [5.9, 0, 10, 4, 0]], gt), [False, True])
    np.testing.assert_array_equal(grasp_correct([[6.0, 0, 10, 4, 0]], gt, iou_thr=0.25), [False])
    assert intersection_area([[7.0, 0, 10, 4, 0]], gt)[0, 0] / 40 == 0.30
    np.testing.assert_array_equal(grasp_correct([[7.0, 0, 10, 4, 0], [6.9, 0, 10, 4, 0]], gt, criterion="gt_overlap"), [False, True])
    preds, samples = [np.array([[6.0, 0, 10, 4, 0, 0.9]]), np.array([[7.0, 0, 10, 4, 0, 0.9]])], [gt, gt]
    np.testing.assert_array_equal(evaluate(preds, samples)["per_image"], [False, False])
    np.testing.assert_array_equal(evaluate(preds, samples, criterion="gt_overlap")["per_image"], [True, False])


def test_grasp_correct_angle_exactly_30_deg_is_wrong_by_default():
    """The same box turned by exactly 30 deg (gt theta 0, pred theta deg2rad(30): angle_diff gives
    deg2rad(30) bit for bit) is wrong at the default angle_thr_deg=30, since the test is strict (<);
    29.5 deg is correct, and 30 deg is correct with angle_thr_deg=30.5.  IoU is high (~0.5 for a
    10 x 4 box turned 30 deg about its centre), so only the angle decides."""
    gt = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    pred = np.array([[0.0, 0.0, 10.0, 4.0, np.deg2rad(30.0)], [0.0, 0.0, 10.0, 4.0, np.deg2rad(29.5)]])
    assert angle_diff(pred[:1], gt)[0, 0] == np.deg2rad(30.0)
    assert iou(pred, gt).min() > 0.4
    np.testing.assert_array_equal(grasp_correct(pred, gt), [False, True])
    np.testing.assert_array_equal(grasp_correct(pred, gt, angle_thr_deg=30.5), [True, True])
    np.testing.assert_array_equal(evaluate([pred[:1]], [gt])["per_image"], [False])


def test_grasp_correct_bad_arguments():
    with pytest.raises(ValueError, match="criterion"):
        grasp_correct(GT, GT, criterion="dice")
    with pytest.raises(ValueError, match="iou_thr"):
        grasp_correct(GT, GT, iou_thr=1.5)
    for bad in (float("nan"), np.inf, -1.0, -1e-9, 1j, "30", None, {}, True):
        # NaN or a negative threshold made every prediction wrong (accuracy 0) without a word
        with pytest.raises(ValueError, match="^angle_thr_deg: "):
            grasp_correct(GT, GT, angle_thr_deg=bad)
        with pytest.raises(ValueError, match="^angle_thr_deg: "):
            evaluate([GT], [GT], angle_thr_deg=bad)
    for bad in (float("nan"), 1j, {}, "0.25"):
        with pytest.raises(ValueError, match="^iou_thr: "):
            grasp_correct(GT, GT, iou_thr=bad)
    assert grasp_correct(GT, GT, angle_thr_deg=0.0).tolist() == [False]  # 0 is allowed: nothing is < 0 deg
    with pytest.raises(ValueError, match="^pred:"):
        grasp_correct(np.zeros((2, 3)), GT)
    with pytest.raises(ValueError, match="^gts:"):
        grasp_correct(GT, np.zeros((2, 3)))


# --------------------------------------------------------------------------- evaluate


def _scene():
    """Three images.

    0: the best prediction is right -> correct at top-1.
    1: the best is 90 deg off, the third is right -> wrong at top-1, correct at top-5.
    2: no predictions -> wrong.
    """
    gt = np.array([[50.0, 50.0, 40.0, 20.0, 0.0]])
    right = [51.0, 50.0, 40.0, 20.0, 0.05]
    wrong = [50.0, 50.0, 40.0, 20.0, np.pi / 2]
    preds = [
        np.array([right + [0.9], wrong + [0.5]]),
        np.array([wrong + [0.9], wrong + [0.8], right + [0.7]]),
        np.zeros((0, 6)),
    ]
    samples = [{"grasps": gt, "rgb": None}, {"grasps": gt}, gt]
    return preds, samples


def test_evaluate_top_k():
    preds, samples = _scene()
    r1 = evaluate(preds, samples, top_k=1)
    r5 = evaluate(preds, samples, top_k=5)
    np.testing.assert_array_equal(r1["per_image"], [True, False, False])
    np.testing.assert_array_equal(r5["per_image"], [True, True, False])
    assert (r1["n_correct"], r1["n_images"], r1["top_k"]) == (1, 3, 1)
    assert r1["accuracy"] == pytest.approx(1 / 3)
    assert r5["accuracy"] == pytest.approx(2 / 3)
    assert r1["criterion"] == "jaccard" and r1["iou_thr"] == 0.25
    assert evaluate(preds, samples, criterion="gt_overlap")["iou_thr"] == 0.30


def test_evaluate_accepts_unscored_and_empty_lists():
    preds, samples = _scene()
    unscored = [p[:, :5] for p in preds[:2]] + [[]]
    np.testing.assert_array_equal(evaluate(unscored, samples, top_k=5)["per_image"], [True, True, False])
    np.testing.assert_array_equal(evaluate([preds[0], None], samples[:2])["per_image"], [True, False])


def test_evaluate_curve_shape_and_default_cell():
    preds, samples = _scene()
    r = evaluate(preds, samples, top_k=5)
    curve = r["curve"]
    np.testing.assert_allclose(curve["iou_thresholds"], [0.20, 0.25, 0.30, 0.35])
    np.testing.assert_array_equal(curve["angle_thresholds_deg"], [10, 15, 20, 25, 30])
    assert curve["accuracy"].shape == (4, 5)
    # the (0.25, 30 deg) cell is the headline accuracy
    assert curve["accuracy"][1, 4] == pytest.approx(r["accuracy"])
    # right is 0.05 rad = 2.9 deg off, IoU ~0.95: correct in every cell
    np.testing.assert_allclose(curve["accuracy"], 2 / 3)


@FEW
@given(st.integers(0, 2**32 - 1), st.sampled_from(["jaccard", "gt_overlap"]), st.integers(1, 4),
       st.integers(0, len(CURVE_IOU_THRESHOLDS) - 1), st.integers(0, len(CURVE_ANGLE_THRESHOLDS_DEG) - 1))
def test_evaluate_curve_monotone(seed, criterion, top_k, i, j):
    """Accuracy can only fall as the overlap threshold rises and only grow as the angle threshold rises.

    Every cell agrees with the rectangle metric at its pair of thresholds,
    computed here from the pieces: the overlaps (iou, or intersection_area
    over the ground-truth area) and angle_diff of every image's top_k
    predictions with its ground truth, taken once; a cell counts the images
    where some pair has overlap > thr and angle < ang.  One cell
    (i, j), drawn with the example, is also checked against evaluate run at
    that pair of thresholds, so over the examples evaluate's own
    thresholded path meets every cell.  (Before, each example ran evaluate
    21 times, 60 x 21 full evaluations; now it runs it twice.)
    """
    rng = np.random.default_rng(seed)
    n_img = 12
    samples, preds = [], []
    for _ in range(n_img):
        gt = np.column_stack([rng.uniform(40, 60, 2), rng.uniform(40, 60, 2), rng.uniform(20, 40, 2), rng.uniform(8, 20, 2), rng.uniform(-1.5, 1.5, 2)])
        n = int(rng.integers(0, 5))
        p = gt[rng.integers(0, 2, n)] + rng.normal(0, [6, 6, 6, 4, 0.5], (n, 5))
        p[:, 2:4] = np.abs(p[:, 2:4])
        preds.append(np.column_stack([p, np.sort(rng.uniform(0, 1, n))[::-1]]))
        samples.append({"grasps": gt})
    r = evaluate(preds, samples, top_k=top_k, criterion=criterion)
    acc = r["curve"]["accuracy"]
    assert np.all(np.diff(acc, axis=0) <= 1e-12)
    assert np.all(np.diff(acc, axis=1) >= -1e-12)
    # the pieces: every top-k prediction against every ground truth in one call each, then per image its block
    tops = [p[:top_k] for p in preds]
    gts = [s["grasps"] for s in samples]
    all_top, all_gt = np.concatenate(tops), np.concatenate(gts)
    if criterion == "jaccard":
        ov_all = iou(all_top, all_gt)
    else:
        ov_all = intersection_area(all_top, all_gt) / (all_gt[:, 2] * all_gt[:, 3])[None, :]
    ad_all = np.rad2deg(angle_diff(all_top, all_gt))
    r0, c0 = np.cumsum([0] + [len(t) for t in tops]), np.cumsum([0] + [len(g) for g in gts])
    pieces = [(ov_all[r0[k]:r0[k + 1], c0[k]:c0[k + 1]], ad_all[r0[k]:r0[k + 1], c0[k]:c0[k + 1]]) for k in range(n_img)]
    for a, thr in enumerate(CURVE_IOU_THRESHOLDS):
        for b, ang in enumerate(CURVE_ANGLE_THRESHOLDS_DEG):
            hits = [bool(np.any((ov > thr) & (ad < ang))) for ov, ad in pieces]
            assert acc[a, b] == pytest.approx(np.mean(hits), abs=1e-12), (thr, ang)
    # the headline accuracy is the cell of the criterion's default threshold and 30 deg
    assert r["accuracy"] == pytest.approx(acc[list(CURVE_IOU_THRESHOLDS).index(r["iou_thr"]), 4])
    cell = evaluate(preds, samples, top_k=top_k, iou_thr=CURVE_IOU_THRESHOLDS[i],
                    angle_thr_deg=CURVE_ANGLE_THRESHOLDS_DEG[j], criterion=criterion)
    assert acc[i, j] == pytest.approx(cell["accuracy"])


def test_evaluate_bad_arguments():
    preds, samples = _scene()
    with pytest.raises(ValueError, match="lengths differ"):
        evaluate(preds, samples[:2])
    with pytest.raises(ValueError, match="criterion"):
        evaluate(preds, samples, criterion="iou")
    with pytest.raises(ValueError, match="top_k"):
        evaluate(preds, samples, top_k=0)
    with pytest.raises(ValueError, match="empty"):
        evaluate([], [])
    with pytest.raises(ValueError, match=r"samples\[1\].*'grasps'"):
        evaluate(preds, [samples[0], {"rgb": None}, samples[2]])
    unsorted = [p[::-1] for p in preds]
    with pytest.raises(ValueError, match=r"predictions\[0\].*sorted"):
        evaluate(unsorted, samples)
    with pytest.raises(ValueError, match=r"predictions\[1\]"):
        evaluate([preds[0], np.zeros((2, 3))], samples[:2])


def test_evaluate_refuses_nan_scores_and_entries_that_are_not_numbers():
    """A NaN score compares False and slipped through the 'sorted best first' check (here it hides
    that 0.5 comes before 0.9); complex, dict and ragged entries raised TypeError or numpy's errors."""
    preds, samples = _scene()
    nan_score = preds[1].copy()
    nan_score[1, 5] = np.nan
    with pytest.raises(ValueError, match=r"^predictions\[1\]: scores \(column 5\) must be finite"):
        evaluate([preds[0], nan_score, preds[2]], samples)
    lone_nan = preds[0][:1].copy()
    lone_nan[0, 5] = np.nan
    with pytest.raises(ValueError, match=r"^predictions\[0\]: scores"):
        evaluate([lone_nan], samples[:1])
    for bad in ([[50, 50, 40, 20, 1j, 0.9]], np.array([[50, 50, 40, 20, 0, 0.9]], complex), {"grasps": 1},
                [[50, 50, 40, 20, {}]], [[50, 50, 40, 20, 0], [1, 2]]):
        with pytest.raises(ValueError, match=r"^predictions\[0\]: "):
            evaluate([bad], samples[:1])
        with pytest.raises(ValueError, match=r"^samples\[0\]: "):
            evaluate(preds[:1], [bad])
        with pytest.raises(ValueError, match=r"^pred: "):
            grasp_correct(bad, GT)
    for bad in (None, 3, {"a": 1}):
        with pytest.raises(ValueError, match="^predictions: expected a list"):
            evaluate(bad, samples)


def test_format_curve_shows_grid():
    preds, samples = _scene()
    text = format_curve(evaluate(preds, samples, top_k=5, criterion="gt_overlap"))
    lines = text.splitlines()
    assert len(lines) == 6
    assert "top-5" in lines[0] and "gt_overlap" in lines[0] and "3 images" in lines[0]
    assert lines[1].split() == ["<", "10", "deg", "<", "15", "deg", "<", "20", "deg", "<", "25", "deg", "<", "30", "deg"]
    assert lines[2].split()[-6:] == ["0.20"] + ["66.7"] * 5


def test_format_curve_golden_table():
    """The whole table, character for character, for both criteria and for a bare result.

    _scene at top-5: images 0 and 1 correct in every cell (2 / 3 = 66.7 %), image 2 has no
    predictions.  Each row label is left-aligned in 10 characters, each cell right-aligned in
    10; a result holding only 'curve' reads as top-1 over '?' images by 'jaccard'.
    """
    preds, samples = _scene()
    header = " " * 10 + "  < 10 deg  < 15 deg  < 20 deg  < 25 deg  < 30 deg"
    row = "      66.7" * 5
    jac = format_curve(evaluate(preds, samples, top_k=5))
    assert jac == "\n".join(["top-5 accuracy (%) over 3 images, criterion 'jaccard'", header]
                            + [f"IoU > {t}" + row for t in ("0.20", "0.25", "0.30", "0.35")])
    ov = format_curve(evaluate(preds, samples, top_k=2, criterion="gt_overlap"))
    assert ov.splitlines()[0] == "top-2 accuracy (%) over 3 images, criterion 'gt_overlap'"
    assert ov.splitlines()[1] == header
    assert ov.splitlines()[2:] == [f"ov. > {t}" + "      33.3" * 5 for t in ("0.20", "0.25", "0.30", "0.35")]
    bare = {"curve": {"iou_thresholds": CURVE_IOU_THRESHOLDS, "angle_thresholds_deg": CURVE_ANGLE_THRESHOLDS_DEG,
                      "accuracy": np.eye(4, 5)}}
    lines = format_curve(bare).splitlines()
    assert lines[0] == "top-1 accuracy (%) over ? images, criterion 'jaccard'"
    assert lines[2] == "IoU > 0.20     100.0       0.0       0.0       0.0       0.0"


def test_evaluate_boundaries_defaults_and_names_from_the_mutation_run():
    """Cases the mutation run showed untested.

    * the curve is strict too: a box at IoU exactly 0.25 (dx = 6, 16 / 64) fails the 0.25, 0.30
      and 0.35 rows and passes the 0.20 row (IoU 0.25 > 0.20, angle 0 < every column);
      a box turned exactly 30 deg fails every cell (no column is above 30 deg);
    * the defaults: top_k 1, angle_thr_deg 30.0 reported back; per_image is bool;
    * tied scores are sorted (non-increasing), so they are accepted;
    * gt_overlap with a ground truth under 1 px^2 (0.5 x 1, area 0.5) inside the prediction: 1.0;
    * iou_thr below 0 is refused; errors start with the argument's name.
    """
    gt = np.array([[0.0, 0.0, 10.0, 4.0, 0.0]])
    at_025 = evaluate([np.array([[6.0, 0, 10, 4, 0, 0.9]])], [gt])["curve"]["accuracy"]
    np.testing.assert_array_equal(at_025, [[1.0] * 5, [0.0] * 5, [0.0] * 5, [0.0] * 5])
    turned = evaluate([np.array([[0.0, 0, 10, 4, np.deg2rad(30.0), 0.9]])], [gt])
    np.testing.assert_array_equal(turned["curve"]["accuracy"], np.zeros((4, 5)))
    preds, samples = _scene()
    r = evaluate(preds, samples)
    assert r["top_k"] == 1 and r["angle_thr_deg"] == 30.0 and r["per_image"].dtype == bool
    assert evaluate(preds, samples, angle_thr_deg=12)["angle_thr_deg"] == 12.0
    tied = np.array([[51.0, 50.0, 40.0, 20.0, 0.05, 0.5], [50.0, 50.0, 40.0, 20.0, 0.0, 0.5]])
    assert evaluate([tied], samples[:1])["per_image"].tolist() == [True]
    tiny_gt = np.array([[0.0, 0.0, 0.5, 1.0, 0.0]])
    assert grasp_correct([[0.0, 0.0, 10.0, 4.0, 0.0]], tiny_gt, criterion="gt_overlap").tolist() == [True]
    with pytest.raises(ValueError, match="^iou_thr: "):
        grasp_correct(GT, GT, iou_thr=-0.1)
    with pytest.raises(ValueError, match="^criterion"):
        evaluate(preds, samples, criterion="iou")
    with pytest.raises(ValueError, match="^top_k"):
        evaluate(preds, samples, top_k=0)
    with pytest.raises(ValueError, match="^predictions and samples: both empty"):
        evaluate([], [])
    with pytest.raises(ValueError, match="^samples: expected a list with one entry per image, got NoneType"):
        evaluate(preds, None)
    with pytest.raises(ValueError, match="^predictions: expected a list with one entry per image, got dict"):
        evaluate({"a": 1}, samples)
    with pytest.raises(ValueError, match="^predictions: expected a list with one entry per image, got int"):
        evaluate(3, samples)
    for word, args in (("a", (np.zeros((1, 3)), GT)), ("b", (GT, np.zeros((1, 3))))):
        with pytest.raises(ValueError, match=f"^{word}:"):
            angle_diff(*args)
    with pytest.raises(ValueError, match="^g:"):
        polygon_iou([0, 0, -1, 1, 0], [0, 0, 1, 1, 0])


def test_polygon_iou_unit_boxes():
    """Boxes of area exactly 1 (1 x 1, and 2 x 0.5): IoU 1 with themselves, 1/3 shifted by half a side."""
    assert polygon_iou([0, 0, 1, 1, 0], [0, 0, 1, 1, 0]) == pytest.approx(1.0, abs=1e-12)
    assert polygon_iou([0, 0, 2, 2, 0], [0, 0, 2, 0.5, 0]) == pytest.approx(0.25, abs=1e-12)
    assert polygon_iou([0, 0, 2, 0.5, 0], [1, 0, 2, 0.5, 0]) == pytest.approx(1 / 3, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 30))
def test_paired_iou_is_the_diagonal_of_iou(seed, n):
    """paired_iou(a, b)[k] == iou(a, b)[k, k] for random rectangles, touching or apart."""
    rng = np.random.default_rng(seed)
    a = np.c_[rng.uniform(0, 40, (n, 2)), rng.uniform(0, 20, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    b = np.c_[a[:, :2] + rng.normal(0, 6, (n, 2)), rng.uniform(0, 20, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    np.testing.assert_allclose(paired_iou(a, b), np.diag(iou(a, b)), atol=1e-12)


def test_paired_iou_refuses_unpaired_rows():
    with pytest.raises(ValueError, match="pairs"):
        paired_iou(np.zeros((2, 5)), np.zeros((3, 5)))
