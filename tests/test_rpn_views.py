"""Tests for course_lib.views.rpn (the pictures of notebook 06).

Pictures are checked where a colour means something (an anchor scale's
colour shows in the close-up exactly when that scale is in the set; the
depth panel's grey is ``rpn.depth_to_255``); the numbers behind them against
the library functions they show (``oriented_anchors``' layout,
``assign_targets``' positives).  Every view must change when an argument
that it draws changes, and leave its inputs alone.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import metrics
from course_lib.detection.anchors import ANGLES, SCALES, anchors_per_location, feature_size, oriented_anchors
from course_lib.detection.matching import assign_targets
from course_lib.views import rpn as V
from course_lib.views.metric import GT_JAW_COLOR

FEW = settings(max_examples=25, deadline=None)
H, W = 64, 80  # an 8 x 10 map of stride-8 cells


def _rgb(h: int = H, w: int = W) -> np.ndarray:
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:, :, 1] = np.linspace(0, 90, w, dtype=np.uint8)[None, :]
    return rgb


def _has_colour(img: np.ndarray, colour) -> bool:
    return bool(np.all(img == np.array(colour, np.uint8), axis=2).any())


def _num(html: str, cls: str) -> str:
    m = re.search(rf'class="{cls}">([^<]*)<', html)
    assert m, (cls, html)
    return m.group(1)


# ----------------------------------------------------------------------------- anchors


def test_scale_colours_are_fixed_per_scale_distinct_and_not_the_ground_truths():
    four = V.scale_colours(SCALES)
    assert four.shape == (4, 3) and four.dtype == np.uint8 and len({tuple(c) for c in four}) == 4
    assert np.array_equal(V.scale_colours((8, 16, 32)), four[1:])
    assert not any(tuple(c) == GT_JAW_COLOR for c in four)
    odd = V.scale_colours((4, 6.0))
    assert np.array_equal(odd[0], four[0]) and tuple(odd[1]) not in {tuple(c) for c in four}


@FEW
@given(col=st.integers(0, 43), row=st.integers(0, 32), scales=st.sampled_from(list(V.SCALE_SETS.values())),
       angles=st.sampled_from(list(V.ANGLE_SETS.values())))
def test_cell_anchors_are_the_rows_oriented_anchors_gives_that_cell(col, row, scales, angles):
    """The index rule of SPEC: cell (row, col)'s anchors are rows (row * Wf + col) * A ... + A - 1."""
    hw = (33, 44)
    every = oriented_anchors(hw, 8, scales=scales, angles=angles).numpy()
    a = anchors_per_location(scales, angles=angles)
    got = V.cell_anchors(hw, (col, row), scales, angles)
    assert got.shape == (a, 5) and got.dtype == np.float64
    np.testing.assert_allclose(got, every[(row * hw[1] + col) * a:(row * hw[1] + col + 1) * a], atol=1e-4)
    np.testing.assert_allclose(got[:, :2], [[(col + 0.5) * 8, (row + 0.5) * 8]] * a)


@FEW
@given(x=st.floats(0, W - 1e-6), y=st.floats(0, H - 1e-6))
def test_cell_of_picks_the_cell_whose_anchor_centre_is_within_half_a_stride(x, y):
    col, row = V.cell_of((x, y))
    centre = V.cell_anchors(feature_size((H, W), 8), (col, row), (8,), (0.0,))[0, :2]
    assert abs(centre[0] - x) <= 4 and abs(centre[1] - y) <= 4


def test_cell_anchors_bad_position():
    with pytest.raises(ValueError, match="position"):
        V.cell_anchors((8, 10), (10, 0))
    with pytest.raises(ValueError, match="position"):
        V.cell_anchors((8, 10), (0, -1))


def test_anchor_view_shape_input_and_scale_colours():
    """The close-up shows scale 32's colour exactly when 32 is in the set (the scale-4 colour likewise)."""
    rgb = _rgb()
    img = V.anchor_view(rgb, (5, 4))
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > H
    assert int(rgb[:, :, [0, 2]].max()) == 0  # the input is left alone
    assert _has_colour(img, V.SCALE_COLOURS[32]) and _has_colour(img, V.SCALE_COLOURS[4])
    small = V.anchor_view(rgb, (5, 4), scales=(4, 8, 16))
    assert not _has_colour(small, V.SCALE_COLOURS[32]) and _has_colour(small, V.SCALE_COLOURS[16])
    large = V.anchor_view(rgb, (5, 4), scales=(8, 16, 32))
    assert not _has_colour(large, V.SCALE_COLOURS[4]) and _has_colour(large, V.SCALE_COLOURS[8])


def test_anchor_view_changes_with_each_argument():
    rgb = _rgb()
    base = V.anchor_view(rgb, (5, 4))
    for other in (V.anchor_view(rgb, (6, 4)), V.anchor_view(rgb, (5, 3)),
                  V.anchor_view(rgb, (5, 4), angles=(0.0,)), V.anchor_view(rgb, (5, 4), scales=(4, 8, 16)),
                  V.anchor_view(rgb, (5, 4), gts=[[44, 36, 20, 10, 0.3]])):
        assert other.shape != base.shape or not np.array_equal(other, base)


def test_anchor_report_counts_and_sizes():
    """24 = 4 scales x 1 ratio x 6 angles per cell, 24 x 33 x 44 = 34848 on a 260 x 346 image's map;
    scale 8: size 12 px at ratio 1.5, w = 12 sqrt(1.5) = 14.70, h = 12 / sqrt(1.5) = 9.80."""
    html = V.anchor_report_html((260, 346), (3, 2))
    assert _num(html, "per-location") == "24" and _num(html, "total") == "34848"
    assert _num(html, "centre") == "(28, 20)"
    assert _num(html, "size-8") == f"{12 * math.sqrt(1.5):.1f} x {12 / math.sqrt(1.5):.1f}"
    for scales in V.SCALE_SETS.values():
        for angles in V.ANGLE_SETS.values():
            h = V.anchor_report_html((260, 346), (0, 0), scales, angles)
            assert int(_num(h, "per-location")) == len(scales) * len(angles)
            assert int(_num(h, "total")) == len(scales) * len(angles) * 33 * 44


def test_angle_sets_are_the_papers_angles():
    six = next(iter(V.ANGLE_SETS.values()))
    assert six == tuple(ANGLES) and len(six) == 6
    for angles in V.ANGLE_SETS.values():
        assert set(angles) <= set(ANGLES)
    assert list(V.SCALE_SETS.values()) == [(8, 16, 32), (4, 8, 16), (4, 8, 16, 32)]


def test_anchor_explorer_settings_defaults_and_labels():
    sample = {"rgb": _rgb(), "grasps": np.array([[30.0, 20.0, 12.0, 8.0, 0.0]])}
    s = V.anchor_explorer_settings(sample)
    assert s["position"] == (3, 2) and s["feature_hw"] == (8, 10) and s["scales"] == SCALES
    assert s["gts"].shape == (1, 5)
    label = list(V.ANGLE_SETS)[1]
    s2 = V.anchor_explorer_settings(_rgb(), scales="(8, 16, 32)", angles=label)
    assert s2["scales"] == (8, 16, 32) and s2["angles"] == V.ANGLE_SETS[label] and s2["position"] == (5, 4)


@pytest.mark.parametrize("kwargs, word", [
    ({"scales": (3, 5)}, "scales"),
    ({"angles": (0.1,)}, "angles"),
    ({"position": (10, 0)}, "position"),
    ({"position": (1, 2, 3)}, "position"),
    ({"stride": 0}, "stride"),
])
def test_anchor_explorer_settings_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        V.anchor_explorer_settings(_rgb(), **kwargs)


def test_anchor_explorer_settings_bad_sample():
    with pytest.raises(ValueError, match="sample"):
        V.anchor_explorer_settings({"grasps": np.zeros((0, 5))})
    with pytest.raises(ValueError, match="sample"):
        V.anchor_explorer_settings(np.zeros((4, 4), np.float32))


def test_anchor_explorer_view_png_and_report():
    png, html = V.anchor_explorer_view(_rgb(), (2, 2), scales=(8, 16, 32))
    png2, _ = V.anchor_explorer_view(_rgb(), (2, 3), scales=(8, 16, 32))
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png != png2
    assert _num(html, "per-location") == "18"


# ----------------------------------------------------------------------------- assignment


def test_positives_of():
    lab = np.array([1, 1, 0, -1, 1])
    mat = np.array([0, 2, 2, 2, 2])
    assert V.positives_of(lab, mat, 2).tolist() == [1, 4]
    assert V.positives_of(lab, mat, 1).tolist() == []
    with pytest.raises(ValueError, match="labels, matched"):
        V.positives_of(lab, mat[:3], 0)


@pytest.fixture(scope="module")
def square_grasp():
    """A near-square 20 x 18 px gt centred on a cell centre, at 10 deg: scale-16 anchors (29.4 x 19.6) of
    every angle overlap it by IoU > 0.5 (the 1.5 ratio is nearly square), but only the 0-deg one is within 15."""
    anchors = oriented_anchors(feature_size((H, W), 8), 8)
    gts = np.array([[44.0, 36.0, 20.0, 18.0, math.radians(10)]])
    return anchors, gts


def test_assignment_view_shows_what_the_angle_gate_removes(square_grasp):
    anchors, gts = square_grasp
    rgb = _rgb()
    gated = V.positives_of(*assign_targets(anchors, gts)[:2], 0)
    ungated = V.positives_of(*assign_targets(anchors, gts, angle_gate_deg=90.0)[:2], 0)
    a = anchors.numpy()
    assert len(gated) >= 1 and len(ungated) > len(gated)
    assert np.all(np.degrees(metrics.angle_diff(a[gated], gts)) < 15)
    img15 = V.assignment_view(rgb, anchors, gts, 0)
    img90 = V.assignment_view(rgb, anchors, gts, 0, angle_gate_deg=90.0)
    assert img15.dtype == np.uint8 and img15.shape == img90.shape and not np.array_equal(img15, img90)
    assert int(rgb[:, :, [0, 2]].max()) == 0
    # a square of at least window_px image pixels, magnified zoom times, under a title strip
    assert img15.shape[1] >= 4 * 64 and img15.shape[0] > img15.shape[1] - 8


def test_assignment_view_bad_gt_index(square_grasp):
    anchors, gts = square_grasp
    with pytest.raises(ValueError, match="gt_index"):
        V.assignment_view(_rgb(), anchors, gts, 1)


# ----------------------------------------------------------------------------- stages


def _stages(n_rpn=30, n_nms=10, n_final=4, seed=0):
    rng = np.random.default_rng(seed)

    def rows(n):
        g = np.column_stack([rng.uniform(10, W - 10, n), rng.uniform(10, H - 10, n), rng.uniform(6, 20, n),
                             rng.uniform(4, 10, n), rng.uniform(-1.5, 1.5, n), np.sort(rng.uniform(0, 1, n))[::-1]])
        return g

    return {"rpn": rows(n_rpn), "nms": rows(n_nms), "final": rows(n_final), "anchors": np.zeros((0, 5))}


def test_stages_view_three_panels_and_changes():
    sample = {"rgb": _rgb(), "grasps": np.array([[40.0, 30.0, 14.0, 8.0, 0.0]])}
    st_ = _stages()
    img = V.stages_view(sample, st_)
    assert img.dtype == np.uint8 and img.shape[1] == 3 * W + 2 * 6 and img.shape[0] > H
    other = dict(st_, final=_stages(seed=1)["final"])
    assert not np.array_equal(V.stages_view(sample, other), img)
    assert not np.array_equal(V.stages_view(sample, st_, max_rpn=1), img)
    assert not np.array_equal(V.stages_view(sample, st_, gts=np.zeros((0, 5))), img)


def test_stages_view_bad_input():
    with pytest.raises(ValueError, match="final"):
        V.stages_view({"rgb": _rgb()}, {"rpn": np.zeros((0, 6)), "nms": np.zeros((0, 6))})
    with pytest.raises(ValueError, match="sample"):
        V.stages_view({}, _stages())
    with pytest.raises(ValueError, match="max_rpn"):
        V.stages_view({"rgb": _rgb()}, _stages(), max_rpn=0)


# ----------------------------------------------------------------------------- input modes


def _rgbd_sample():
    depth = np.full((H, W), 0.6, np.float32)
    depth[20:40, 30:50] = 0.5  # a box nearer the camera
    depth[0:5, 0:5] = 0.0  # missing readings
    rgb = _rgb()
    rgb[:, :, 0] = 200
    rgb[:, :, 2] = 50
    return {"rgb": rgb, "depth": depth, "grasps": np.array([[40.0, 30.0, 16.0, 8.0, 0.0]]), "objects": [
        {"id": 1, "class": "box", "mask": depth == 0.5}]}


def test_input_view_per_modality():
    from course_lib.rpn import MODALITIES, depth_to_255

    s = _rgbd_sample()
    d = np.rint(depth_to_255(s["depth"])).astype(np.uint8)
    views = {m: V.input_view(s, m) for m in MODALITIES}
    for img in views.values():
        assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert np.array_equal(views["rgb"], s["rgb"])
    assert np.array_equal(views["depth"][:, :, 0], d) and np.array_equal(views["depth"][:, :, 2], d)
    assert views["depth"][2, 2, 0] == 0  # missing reading: black
    assert np.array_equal(views["rgd"][:, :, :2], s["rgb"][:, :, :2]) and np.array_equal(views["rgd"][:, :, 2], d)
    # rgbd: the colour stream above, the depth stream below (each at half size)
    assert views["rgbd"][H // 4, W // 2, 0] > 150 and views["rgbd"][3 * H // 4, W // 2, 0] < 150
    with pytest.raises(ValueError, match="modality"):
        V.input_view(s, "rgbx")
    with pytest.raises(ValueError, match="sample"):
        V.input_view({"rgb": s["rgb"]}, "depth")


def test_modalities_view_two_rows_and_changes():
    s = _rgbd_sample()
    good = np.array([[40.0, 30.0, 16.0, 8.0, 0.0, 0.9]])
    bad = np.array([[10.0, 10.0, 16.0, 8.0, 1.2, 0.4]])
    img = V.modalities_view(s, {"rgb": good, "depth": bad})
    assert img.dtype == np.uint8 and img.shape[1] == 2 * W + 6 and img.shape[0] > 2 * H
    assert not np.array_equal(V.modalities_view(s, {"rgb": bad, "depth": bad}), img)
    assert V.modalities_view(s, {"rgb": np.zeros((0, 6))}).shape[1] == W
    with pytest.raises(ValueError, match="predictions"):
        V.modalities_view(s, {})


# ----------------------------------------------------------------------------- the output


def test_best_per_object_view():
    s = _rgbd_sample()
    pred = np.array([[40.0, 30.0, 16.0, 8.0, 0.0, 0.95], [38.0, 28.0, 16.0, 8.0, 0.2, 0.8],
                     [10.0, 50.0, 16.0, 8.0, 0.0, 0.6]])
    chosen = pred[:1]
    img = V.best_per_object_view(s, pred, chosen)
    assert img.dtype == np.uint8 and img.shape[1] == 2 * W + 6
    assert not np.array_equal(V.best_per_object_view(s, pred, chosen, threshold=0.5), img)
    assert not np.array_equal(V.best_per_object_view(s, pred, pred[1:2]), img)
    with pytest.raises(ValueError, match="threshold"):
        V.best_per_object_view(s, pred, chosen, threshold=1.5)


# ----------------------------------------------------------------------------- the pipeline


def test_roi_grid_points_follow_the_roi_align_convention():
    """At theta = 90 deg the opening u = (cos t, -sin t) points up the screen: bin columns climb, rows go right."""
    pts = V.roi_grid_points([50.0, 40.0, 14.0, 7.0, math.pi / 2])
    assert pts.shape == (7, 7, 2)
    np.testing.assert_allclose(pts.mean(axis=(0, 1)), [50.0, 40.0], atol=1e-9)
    np.testing.assert_allclose(pts[0, 1] - pts[0, 0], [0.0, -2.0], atol=1e-9)  # w / 7 = 2 px along the opening
    np.testing.assert_allclose(pts[1, 0] - pts[0, 0], [1.0, 0.0], atol=1e-9)  # h / 7 = 1 px along the jaw
    assert V.roi_grid_points([0, 0, 4, 2, 0.0], output_size=3).shape == (3, 3, 2)


def test_pipeline_view_runs_the_detector_and_restores_its_mode():
    from course_lib.rpn import TwoStageGraspDetector

    det = TwoStageGraspDetector("rgb", seed=0).train()
    s = _rgbd_sample()
    img = V.pipeline_view(det, s)
    assert det.training and img.dtype == np.uint8 and img.ndim == 3
    assert img.shape[1] >= 3 * W and img.shape[0] > 2 * H
    stages = det.stages(s)
    fewer = dict(stages, final=stages["final"][:1])
    assert not np.array_equal(V.pipeline_view(det.eval(), s, stages=fewer, top_final=5),
                              V.pipeline_view(det, s, stages=stages, top_final=5))
    with pytest.raises(ValueError, match="top_final"):
        V.pipeline_view(det, s, stages=stages, top_final=0)
