"""Tests for the metric explorer widget and the pure functions behind it (course_lib.views.metric).

The widget is driven the way a student drives it: by setting a slider's
``.value``; the test reads ``.report.value`` (HTML) and ``.image.value`` (PNG
bytes), never an Output widget.
"""

from __future__ import annotations

import io

import ipywidgets as W
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from course_lib.views import metric as mv
from course_lib import metrics
from course_lib.widgets import MetricExplorer, metric_explorer

GT = np.array([[60.0, 40.0, 40.0, 16.0, 0.0], [20.0, 60.0, 20.0, 10.0, 1.0]])


def _sample():
    rgb = np.zeros((80, 120, 3), np.uint8)
    rgb[:, :, 1] = np.arange(120, dtype=np.uint8)[None, :]
    return {"rgb": rgb, "grasps": GT.copy()}


def _verdict(html: str) -> str:
    has_pass, has_fail = "PASS" in html, "FAIL" in html
    assert has_pass != has_fail, html
    return "PASS" if has_pass else "FAIL"


# ----------------------------------------------------------------------------- widget


def test_explorer_structure_and_initial_state():
    app = metric_explorer(_sample())
    assert isinstance(app, MetricExplorer) and isinstance(app, W.VBox)
    for s in (app.x, app.y, app.theta, app.w):
        assert isinstance(s, W.FloatSlider)
    assert isinstance(app.image, W.Image) and isinstance(app.report, W.HTML)
    assert (app.theta.min, app.theta.max) == (-90.0, 90.0)
    # starts at gt 0 offset by the default (3 px, 2 px, 5 deg)
    assert app.x.value == pytest.approx(63.0) and app.y.value == pytest.approx(42.0)
    assert app.theta.value == pytest.approx(5.0) and app.w.value == pytest.approx(40.0)
    assert _verdict(app.report.value) == "PASS"
    img = np.asarray(Image.open(io.BytesIO(app.image.value)).convert("RGB"))
    assert img.shape == (80, 120, 3)


def test_explorer_fails_once_angle_passes_30_degrees():
    """gt 0 has theta 0; the prediction sits on its centre, so only the angle decides.

    Same centre, same size, turned by 25 deg: IoU of two 40x16 boxes is well
    above 0.25 (0.60 at 25 deg, still 0.50 at 35 deg), so 25 deg passes and 35 deg
    fails on the angle alone.
    """
    app = metric_explorer(_sample())
    app.x.value, app.y.value = 60.0, 40.0
    app.theta.value = 25.0
    assert _verdict(app.report.value) == "PASS"
    before = app.image.value
    app.theta.value = 35.0
    assert _verdict(app.report.value) == "FAIL"
    assert app.image.value != before
    app.theta.value = -25.0  # the sign does not matter
    assert _verdict(app.report.value) == "PASS"


def test_explorer_fails_once_iou_drops_below_quarter():
    """Shift along x by dx at theta 0: IoU = (40 - dx) / (40 + dx), > 0.25 iff dx < 24 px."""
    app = metric_explorer(_sample())
    app.theta.value = 0.0
    app.y.value = 40.0
    app.x.value = 60.0 + 20.0  # IoU 20 / 60 = 0.33
    assert _verdict(app.report.value) == "PASS"
    assert "0.333" in app.report.value
    before = app.image.value
    app.x.value = 60.0 + 28.0  # IoU 12 / 68 = 0.18
    assert _verdict(app.report.value) == "FAIL"
    assert "0.176" in app.report.value
    assert app.image.value != before


def test_explorer_width_slider_changes_report():
    """Centre and angle match gt 0 (40x16); w = 8 gives IoU 8*16 / 40*16 = 0.2: FAIL."""
    app = metric_explorer(_sample())
    app.x.value, app.y.value, app.theta.value = 60.0, 40.0, 0.0
    assert _verdict(app.report.value) == "PASS"
    app.w.value = 8.0
    assert _verdict(app.report.value) == "FAIL"
    assert "0.200" in app.report.value


def test_explorer_wraps_theta_and_picks_gt_index():
    """gt 1 has theta 1 rad = 57.3 deg; offset +5 deg gives 62.3 deg; starting at gt 1 passes."""
    app = metric_explorer(_sample(), gt_index=1)
    assert app.x.value == pytest.approx(23.0)
    assert app.theta.value == pytest.approx(np.degrees(1.0) + 5.0)
    assert _verdict(app.report.value) == "PASS"
    assert "gt 1" in app.report.value
    wrap = metric_explorer({"rgb": np.zeros((50, 50, 3), np.uint8), "grasps": [[25, 25, 20, 8, np.radians(88)]]})
    assert wrap.theta.value == pytest.approx(-87.0)  # 93 deg is the same grasp as -87 deg
    assert _verdict(wrap.report.value) == "PASS"


@pytest.mark.parametrize(
    "sample, kwargs, word",
    [
        ({"rgb": np.zeros((5, 5, 3), np.uint8)}, {}, "sample"),
        ({"rgb": np.zeros((5, 5), np.uint8), "grasps": GT}, {}, "sample"),
        ({"rgb": np.zeros((5, 5, 3), np.uint8), "grasps": np.zeros((0, 5))}, {}, "sample"),
        ({"rgb": np.zeros((5, 5, 3), np.uint8), "grasps": GT}, {"gt_index": 2}, "gt_index"),
        ({"rgb": np.zeros((5, 5, 3), np.uint8), "grasps": GT}, {"offset": (1, 2)}, "offset"),
    ],
)
def test_explorer_bad_input(sample, kwargs, word):
    with pytest.raises(ValueError, match=word):
        metric_explorer(sample, **kwargs)


# ----------------------------------------------------------------------------- pure functions


def test_compare_to_gts_prefers_a_matching_gt():
    """gt A overlaps more (IoU 1 at 40 deg off: fails on angle); gt B, shifted 10 px, matches.

    B: same angle as the prediction, shifted 10 px along the opening:
    IoU = 30 / 50 = 0.6, so the report should pick B although A has the higher IoU.
    """
    pred = np.array([50.0, 50.0, 40.0, 10.0, 0.0])
    a = [50.0, 50.0, 40.0, 10.0, np.radians(40)]
    b = [60.0, 50.0, 40.0, 10.0, 0.0]
    r = mv.compare_to_gts(pred, [a, b])
    assert r["passed"] and r["best"] == 1
    assert r["iou"][1] == pytest.approx(0.6)
    assert r["angle_deg"][0] == pytest.approx(40.0)
    r2 = mv.compare_to_gts(pred, [a])
    assert not r2["passed"] and r2["best"] == 0
    empty = mv.compare_to_gts(pred, np.zeros((0, 5)))
    assert empty["best"] == -1 and not empty["passed"]
    assert _verdict(mv.report_html(empty)) == "FAIL"


@settings(max_examples=30, deadline=None)
@given(
    dx=st.floats(-30, 30), dy=st.floats(-20, 20), dtheta=st.floats(-90, 90),
    dw=st.floats(-20, 20),
)
def test_metric_view_verdict_agrees_with_metrics(dx, dy, dtheta, dw):
    """The report's verdict is metrics.grasp_correct's, and its numbers are the matched gt's."""
    pred = np.array([[60.0 + dx, 40.0 + dy, 40.0 + dw, 16.0, np.radians(dtheta)]])
    png, html = mv.metric_view(_sample()["rgb"], pred, GT)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    expected = bool(metrics.grasp_correct(pred, GT)[0])
    assert _verdict(html) == ("PASS" if expected else "FAIL")
    r = mv.compare_to_gts(pred, GT)
    assert f"{r['iou'][r['best']]:.3f}" in html


def test_metric_view_draws_prediction_and_gts():
    rgb = np.zeros((80, 120, 3), np.uint8)
    png, _ = mv.metric_view(rgb, [60, 40, 40, 16, 0.0], GT[:1])
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    assert not rgb.any()
    # the prediction coincides with gt 0 and is drawn on top: its red jaw at x = 40
    assert img[40, 40].tolist()[0] > 200 and img[40, 40, 1] < 60
    png2, _ = mv.metric_view(rgb, [90, 60, 20, 10, 0.0], GT[:1])
    img2 = np.asarray(Image.open(io.BytesIO(png2)).convert("RGB"))
    # now gt 0's left jaw shows in green
    assert img2[40, 40, 1] > 150 and img2[40, 40, 0] < 60


def test_metric_view_bad_input():
    with pytest.raises(ValueError, match="pred"):
        mv.metric_view(np.zeros((5, 5, 3), np.uint8), np.zeros((2, 5)), GT)
    with pytest.raises(ValueError, match="gts"):
        mv.metric_view(np.zeros((5, 5, 3), np.uint8), GT[0], np.zeros((2, 3)))


def test_shift_and_rotation_sweeps():
    """Shift along the opening of a grasp at theta = 90 deg moves it up the screen (y decreases)."""
    g = np.array([10.0, 20.0, 8.0, 4.0, np.pi / 2])
    s = mv.shift_sweep(g, [0.0, 5.0])
    assert s.shape == (2, 5)
    np.testing.assert_allclose(s[1, :2], [10.0, 15.0], atol=1e-12)
    j = mv.shift_sweep(g, [5.0], direction="jaw")
    np.testing.assert_allclose(j[0, :2], [15.0, 20.0], atol=1e-12)
    r = mv.rotation_sweep(g, [0.0, 180.0, 10.0])
    np.testing.assert_allclose(metrics.iou(g, r)[0, :2], [1.0, 1.0])
    assert np.degrees(r[2, 4]) == pytest.approx(-80.0)
    with pytest.raises(ValueError, match="direction"):
        mv.shift_sweep(g, [1.0], direction="sideways")


@settings(max_examples=20, deadline=None)
@given(theta=st.floats(-np.pi / 2, np.pi / 2), d=st.floats(0, 50))
def test_iou_under_opening_shift_matches_formula(theta, d):
    """Sliding a w x h box along its own opening by d leaves IoU = (w - d) / (w + d) for d < w."""
    g = np.array([100.0, 100.0, 40.0, 10.0, theta])
    moved = mv.shift_sweep(g, [d])
    assert metrics.iou(g, moved)[0, 0] == pytest.approx((40 - d) / (40 + d) if d < 40 else 0.0, abs=1e-9)


def test_draw_comparison_layers_and_best():
    """Prediction drawn last (on top); best=i thickens gt i: thickness 2 reaches one more pixel column."""
    rgb = np.zeros((80, 120, 3), np.uint8)
    gt = GT[:1]  # 40x16 box at (60, 40): left jaw at x = 40, rows 32..48
    thin = mv.draw_comparison(rgb, np.zeros((0, 5)), gt)
    thick = mv.draw_comparison(rgb, np.zeros((0, 5)), gt, best=0)
    assert (thick[:, :, 1] > 100).sum() > (thin[:, :, 1] > 100).sum()
    on_top = mv.draw_comparison(rgb, gt, gt, best=0)
    assert on_top[40, 40, 0] > 200 and on_top[40, 40, 1] < 60
    assert not rgb.any()
    with pytest.raises(ValueError, match="best"):
        mv.draw_comparison(rgb, gt, gt, best=3)
