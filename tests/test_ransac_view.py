"""Tests for course_lib.views.ransac: the pictures and reports of notebook 04.

The readable RANSAC they draw (ransac_trace and its steps) is tested with the fast fit in tests/test_ransac.py.
Pictures are checked pixel by pixel on small hand-made point maps.
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from course_lib.segmentation.ransac import RansacStep, plane_angle_deg, ransac_trace
from course_lib.views import ransac as rv
from course_lib.datasets import synthetic
from course_lib.optional import open3d_problem
from course_lib.segmentation import backproject, fit_plane_ransac, ransac_iterations

Z1 = [0.0, 0.0, -1.0, 1.0]  # the plane Z = 1, normal toward the camera


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _span(html: str, cls: str) -> str:
    m = re.search(rf'class="{cls}">([^<]*)<', html)
    assert m, (cls, html)
    return m.group(1)


@pytest.fixture(scope="module")
def scene():
    """A designed scene: a box too wide for the 8 cm gripper and a graspable one (camera 0.6 m, no tilt)."""
    return synthetic.render_scene(3, camera_height_m=0.6, tilt_deg=0.0, layout=[
        dict(family="box", pose=(-0.08, 0.0, 0.0), size_m=(0.14, 0.12), height_m=0.05),
        dict(family="box", pose=(0.10, 0.0, 0.5), size_m=(0.06, 0.04), height_m=0.04)])


# ----------------------------------------------------------------------------- the step picture


def _two_level_map():
    """A 6 x 8 point map: the left 4 columns on Z = 1, the right 4 on Z = 1.5."""
    P = np.dstack([*np.meshgrid(np.arange(8.0), np.arange(6.0)), np.ones((6, 8))])
    P[:, 4:, 2] = 1.5
    return P


def test_step_image_tints_hypothesis_best_and_both():
    """Hypothesis Z = 1 (left half), best so far Z = 1.5 (right half): with alpha = 1 the left
    half is orange, the right blue; the three samples are red.  Then a step whose hypothesis is
    the best: all its inliers are green."""
    P = _two_level_map()
    rgb = np.zeros((6, 8, 3), np.uint8)
    step = RansacStep(iteration=2, sample=np.array([0, 9, 18]), plane=np.array(Z1), n_inliers=24,
                         best_plane=np.array([0, 0, -1, 1.5]), best_inliers=24, best_iteration=1, needed=5.0,
                         n_points=48)
    img = rv.ransac_step_image(rgb, P, step, 0.01, alpha=1.0, radius=0)
    assert img[5, 0].tolist() == list(rv.STEP_COLORS["hypothesis"])
    assert img[5, 7].tolist() == list(rv.STEP_COLORS["best"])
    for flat in (0, 9, 18):
        assert img[flat // 8, flat % 8].tolist() == [255, 0, 0]
    same = RansacStep(2, np.array([40, 41, 42]), np.array(Z1), 24, np.array(Z1), 24, 2, 5.0, 48)
    img2 = rv.ransac_step_image(rgb, P, same, 0.01, alpha=1.0, radius=0)
    assert img2[0, 0].tolist() == list(rv.STEP_COLORS["both"]) and img2[0, 7].tolist() == [0, 0, 0]
    assert not rgb.any()  # the input is left alone


def test_step_image_of_a_real_trace_and_errors():
    P = _two_level_map()
    rgb = np.full((6, 8, 3), 100, np.uint8)
    step = ransac_trace(P, 0.01, 3, seed=0)[-1]
    img = rv.ransac_step_image(rgb, P, step, 0.01)
    assert img.shape == rgb.shape and img.dtype == np.uint8 and np.any(img != rgb)
    with pytest.raises(ValueError, match="points"):
        rv.ransac_step_image(rgb, P[:5], step, 0.01)
    with pytest.raises(ValueError, match="step"):
        rv.ransac_step_image(rgb, P, {"plane": Z1}, 0.01)
    with pytest.raises(ValueError, match="threshold_m"):
        rv.ransac_step_image(rgb, P, step, -1)


# ----------------------------------------------------------------------------- a sample's table


def test_fit_table_plane_scores_against_the_truth(scene):
    fit = rv.fit_table_plane(scene, threshold_m=0.01)
    assert fit["inliers"].shape == scene["depth"].shape and fit["inliers"].dtype == bool
    assert fit["angle_error_deg"] < 0.5 and fit["offset_error_m"] < 0.002
    assert fit["precision"] > 0.98 and fit["recall"] > 0.98
    assert fit["n_inliers"] == int(fit["inliers"].sum())
    assert fit["inlier_fraction"] == pytest.approx(fit["n_inliers"] / fit["n_valid"])
    # the box tops (4-5 cm up) are outliers
    assert fit["inliers"][scene["objects"][0]["mask"]].mean() <= 0.05


def test_fit_table_plane_without_truth_or_masks(scene):
    bare = {"depth": scene["depth"], "K": scene["K"]}
    fit = rv.fit_table_plane(bare)
    assert fit["angle_error_deg"] is None and fit["precision"] is None and fit["recall"] is None
    with pytest.raises(ValueError, match="sample"):
        rv.fit_table_plane({"depth": scene["depth"]})


def test_ransac_view_report_and_picture(scene):
    png, html = rv.ransac_view(scene, threshold_m=0.01)
    img = _png(png)
    assert img.shape == scene["rgb"].shape
    assert float(_span(html, "angle-error").split()[0]) < 0.5
    assert _span(html, "threshold") == "10.0 mm"
    n_small = int(_span(rv.ransac_view(scene, threshold_m=0.002)[1], "n-inliers").split()[0])
    n_large = int(_span(html, "n-inliers").split()[0])
    assert n_large > n_small
    # the inliers are tinted, the boxes are not
    inl = rv.fit_table_plane(scene)["inliers"]
    box = scene["objects"][0]["mask"]
    assert np.any(img[inl] != scene["rgb"][inl]) and np.array_equal(img[box & ~inl], scene["rgb"][box & ~inl])


def test_ransac_view_unknown_truth():
    s = synthetic.render_scene(1)
    bare = {"rgb": s["rgb"], "depth": s["depth"], "K": s["K"]}
    _, html = rv.ransac_view(bare)
    assert _span(html, "angle-error") == "unknown" and _span(html, "precision") == "unknown"


def test_one_iteration_report():
    s = synthetic.render_scene(1)
    _, html = rv.ransac_view(s, iterations=1)
    assert _span(html, "iterations") == "1 (at most 1)"


# ----------------------------------------------------------------------------- objects


def test_height_above_plane_golden():
    """fx = fy = 100, cx = cy = 1: pixel (1, 0) at depth 0.75 is the point (0, -0.0075, 0.75);
    above the plane Z = 0.8 by 0.8 - 0.75 = 0.05 m."""
    K = np.array([[100.0, 0, 1], [0, 100.0, 1], [0, 0, 1]])
    depth = np.array([[0.0, 0.75, 0.8]], np.float32)
    h = rv.height_above_plane(depth, K, Z1[:3] + [0.8])
    assert np.isnan(h[0, 0]) and np.allclose(h[0, 1:], [0.05, 0.0], atol=1e-6) and h.dtype == np.float32


def test_height_above_plane_of_a_scene_matches_the_object_heights(scene):
    h = rv.height_above_plane(scene["depth"], scene["K"], scene["meta"]["table_plane"])
    for obj in scene["objects"]:
        top = np.nanpercentile(h[obj["mask"]], 90)
        assert abs(top - obj["height_m"]) < 0.005, (top, obj["height_m"])


def test_segmentation_view_flags_the_wide_box(scene):
    png, html = rv.segmentation_view(scene, plane=scene["meta"]["table_plane"])
    rows = re.findall(r'<tr class="segment">(.*?)</tr>', html)
    assert len(rows) == 2 and _span(html, "n-segments") == "2" and _span(html, "n-graspable") == "1"
    verdicts = re.findall(r'class="graspable">(yes|no)<', html)
    reasons = re.findall(r'class="reason">([^<]*)<', html)
    assert verdicts == ["no", "yes"]  # largest first: the wide box
    assert "max opening" in reasons[0] and reasons[1] == ""
    img = _png(png)
    h, w = scene["depth"].shape
    assert img.shape == (h, 2 * w + 4, 3)


def test_segmentation_view_fits_the_plane_itself(scene):
    _, html = rv.segmentation_view(scene)
    assert _span(html, "n-segments") == "2"


# ----------------------------------------------------------------------------- numpy against Open3D


def test_compare_backends_agree_or_say_why(scene):
    P = backproject(scene["depth"], scene["K"])
    problem = open3d_problem()
    if problem:
        with pytest.raises(ImportError):
            rv.compare_backends(P)
        return
    cmp = rv.compare_backends(P, threshold_m=0.01, seed=0)
    assert cmp["angle_deg"] < 0.5 and cmp["offset_m"] < 0.002
    assert cmp["agreement"] > 0.99 and cmp["inlier_iou"] > 0.98
    assert np.array_equal(cmp["numpy"][1], fit_plane_ransac(P, threshold_m=0.01, seed=0)[1])


# ----------------------------------------------------------------------------- the explorer's settings and numbers


def test_explorer_settings_check_their_arguments(scene):
    s = rv.explorer_settings(scene, threshold_mm=5.0, iterations=20, seed=3)
    assert (s["threshold_mm"], s["iterations"], s["seed"], s["sample"]) == (5.0, 20, 3, scene)
    for kwargs, name in [({"threshold_mm": 0.1}, "threshold_mm"), ({"iterations": 7}, "iterations"),
                         ({"iterations": True}, "iterations"), ({"seed": -1}, "seed"),
                         ({"probability": 1.0}, "probability")]:
        with pytest.raises(ValueError, match=f"^{name}"):
            rv.explorer_settings(scene, **kwargs)
    with pytest.raises(ValueError, match="^sample"):
        rv.explorer_settings({"rgb": scene["rgb"]})


def test_ransac_explorer_fit_is_the_report_in_numbers(scene):
    from course_lib import widgets

    app = widgets.ransac_explorer(scene)
    for threshold, iterations in [(10.0, 1000), (3.0, 1000), (20.0, 1)]:
        app.threshold.value, app.iterations.value = threshold, iterations
        fit = app.fit
        assert fit["threshold_m"] == pytest.approx(threshold / 1000)
        assert int(_span(app.report.value, "n-inliers").split()[0]) == fit["n_inliers"]
        assert _span(app.report.value, "iterations").startswith(f"{fit['iterations']} ")
        again = rv.fit_table_plane(scene, **app.settings)
        assert np.array_equal(fit["plane"], again["plane"]) and np.array_equal(fit["inliers"], again["inliers"])


def test_open3d_quietly_turns_off_the_web_visualizer_before_the_import():
    """Run in a fresh interpreter: Open3D reads the variable when it is first imported."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPEN3D_DISABLE_WEB_VISUALIZER"}
    code = ("import os; from course_lib.views.ransac import open3d_quietly; p = open3d_quietly(); "
            "print(os.environ['OPEN3D_DISABLE_WEB_VISUALIZER'], p is None or isinstance(p, str))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["true", "True"]
