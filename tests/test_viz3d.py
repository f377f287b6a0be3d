"""Tests for the 3-D drawing of course_lib.viz (height maps, normal maps, point clouds) and the RANSAC explorer.

The explorer is driven the way a student drives it: by setting a control's
``.value``; the tests read ``.image.value`` (PNG bytes) and ``.report.value``
(HTML), never an Output widget.
"""

from __future__ import annotations

import io
import re

import matplotlib

matplotlib.use("Agg")

import ipywidgets as W
import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from PIL import Image

from course_lib import viz, widgets
from course_lib.views import ransac as ransac_views
from course_lib.datasets import synthetic
from course_lib.segmentation import GraspPose


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _inliers(html: str) -> int:
    return int(re.search(r'class="n-inliers">(\d+) ', html).group(1))


# ----------------------------------------------------------------------------- draw_height_map


def test_height_map_grey_golden():
    """vmax 4 cm: 0 -> 0, 2 cm -> 127.5 -> 128, 4 cm and above -> 255, below the table -> 0, NaN -> black."""
    h = np.array([[0.0, 0.02, 0.04], [0.08, -0.01, np.nan]])
    out = viz.draw_height_map(h, vmax_m=0.04, cmap="gray")
    assert out.shape == (2, 3, 3) and out.dtype == np.uint8
    assert out[..., 0].tolist() == [[0, 128, 255], [255, 0, 0]]


def test_height_map_table_is_not_missing():
    """Unlike depth_to_rgb, 0.0 is the table, drawn in the colour map's low end; only NaN is black."""
    h = np.array([[0.0, np.nan, 0.05]])
    out = viz.draw_height_map(h)
    assert out[0, 1].tolist() == [0, 0, 0]
    assert out[0, 0].tolist() != [0, 0, 0] and out[0, 0].tolist() != out[0, 2].tolist()
    # the default top is the largest height: the same picture as vmax_m = 0.05
    assert np.array_equal(out, viz.draw_height_map(h, vmax_m=0.05))


def test_height_map_errors():
    with pytest.raises(ValueError, match="height_m"):
        viz.draw_height_map(np.zeros(4))
    with pytest.raises(ValueError, match="vmax_m"):
        viz.draw_height_map(np.zeros((2, 2)), vmax_m=0)
    with pytest.raises(ValueError, match="cmap"):
        viz.draw_height_map(np.zeros((2, 2)), cmap="nope")


# ----------------------------------------------------------------------------- normals_to_rgb


def test_normals_to_rgb_golden():
    """(1 + n_x)/2, (1 - n_y)/2, (1 - n_z)/2 times 255: facing the camera (0,0,-1) -> (127.5, 127.5, 255)
    -> (128, 128, 255); up in the image (0,-1,0) -> (128, 255, 128); NaN -> black."""
    n = np.array([[[0, 0, -1.0], [0, -1.0, 0], [np.nan] * 3]])
    assert viz.normals_to_rgb(n).tolist() == [[[128, 128, 255], [128, 255, 128], [0, 0, 0]]]


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_normals_to_rgb_inverts(v):
    n = np.asarray(v) / np.linalg.norm(v)
    rgb = viz.normals_to_rgb(n[None, None, :])[0, 0].astype(float)
    back = (2 * rgb / 255 - 1) * [1, -1, -1]
    assert np.allclose(back, n, atol=2 / 255 + 1e-9)


def test_normals_to_rgb_shape_error():
    with pytest.raises(ValueError, match="normals"):
        viz.normals_to_rgb(np.zeros((4, 3)))


# ----------------------------------------------------------------------------- draw_point_cloud


def _scatter_count(ax) -> int:
    return sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets")
               and not isinstance(c, (Poly3DCollection, Line3DCollection)))


def test_point_cloud_stride_nan_and_max_points():
    """A 10 x 12 point map with stride 2 keeps 5 x 6 = 30 points, minus the one NaN among them."""
    P = np.dstack([*np.meshgrid(np.linspace(-0.1, 0.1, 12), np.linspace(-0.1, 0.1, 10)), np.full((10, 12), 0.7)])
    P[0, 0] = np.nan
    fig = ransac_views.draw_point_cloud(P, stride=2)
    ax = fig.axes[0]
    assert ax.name == "3d" and _scatter_count(ax) == 29
    fig2 = ransac_views.draw_point_cloud(P, stride=1, max_points=50)
    assert _scatter_count(fig2.axes[0]) == 50


def test_point_cloud_plane_arrows_poses_and_reversed_axes():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.2, 0.2, (300, 2)), np.full(300, 0.7)]
    pose = GraspPose(position=np.array([0, 0, 0.65]), approach=np.array([0, 0, 1.0]),
                     closing=np.array([1.0, 0, 0]), opening_m=0.05, pose=np.eye(4), pregrasp=np.eye(4), n_points=10)
    fig = ransac_views.draw_point_cloud(pts, colors=np.full((300, 3), 200, np.uint8), plane=[0, 0, -1, 0.7], poses=[pose],
                               arrows=[[[0.1, 0, 0.5], [0, 0, 0.1]]])
    ax = fig.axes[0]
    assert sum(isinstance(c, Poly3DCollection) for c in ax.collections) == 1  # the plane
    quivers = [c for c in ax.collections if isinstance(c, Line3DCollection)]
    assert len(quivers) == 1 and len(ax.lines) == 1  # two arrows in one quiver; one jaw bar
    # Y and Z reversed: the table (Z = 0.7) is drawn below the pose (Z = 0.65 - 0.08)
    y0, y1 = ax.get_ylim()
    z0, z1 = ax.get_zlim()
    assert y0 > y1 and z0 > z1 and z0 >= 0.7 and z1 <= 0.57


def test_point_cloud_plane_patch_lies_on_the_plane():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.3, 0.3, (200, 3)) + [0, 0, 0.8]
    plane = np.array([0.1, -0.2, -1.0, 0.9])
    corners = ransac_views._plane_patch(plane, pts)
    unit = plane / np.linalg.norm(plane[:3])
    assert corners.shape == (4, 3) and np.allclose(corners @ unit[:3] + unit[3], 0.0, atol=1e-12)


def test_point_cloud_into_a_given_axes():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    assert ransac_views.draw_point_cloud(np.zeros((3, 3)) + [0, 0, 1], ax=ax) is fig
    with pytest.raises(ValueError, match="ax"):
        ransac_views.draw_point_cloud(np.zeros((3, 3)), ax=plt.figure().add_subplot())


@pytest.mark.parametrize("kw, name", [
    (dict(colors=np.zeros((2, 3), np.uint8)), "colors"), (dict(stride=0), "stride"),
    (dict(plane=[0, 0, 0, 1]), "plane"),
    (dict(arrows=np.zeros((2, 3))), "arrows"), (dict(poses=[object()]), "poses"), (dict(arrow_m=-1), "arrow_m"),
])
def test_point_cloud_errors(kw, name):
    with pytest.raises(ValueError, match=name):
        ransac_views.draw_point_cloud(np.zeros((5, 3)) + [0, 0, 1], **kw)


def test_point_cloud_bad_points():
    with pytest.raises(ValueError, match="points"):
        ransac_views.draw_point_cloud(np.zeros((5, 2)))


# ----------------------------------------------------------------------------- the RANSAC explorer


@pytest.fixture(scope="module")
def scene():
    return synthetic.render_scene(3, camera_height_m=0.6, tilt_deg=0.0, layout=[
        dict(family="box", pose=(-0.08, 0.0, 0.0), size_m=(0.14, 0.12), height_m=0.05),
        dict(family="box", pose=(0.10, 0.0, 0.5), size_m=(0.06, 0.04), height_m=0.04)])


def test_explorer_structure_and_initial_state(scene):
    app = widgets.ransac_explorer(scene)
    assert isinstance(app, widgets.RansacExplorer) and isinstance(app, W.VBox)
    assert isinstance(app.threshold, W.FloatSlider) and isinstance(app.iterations, W.SelectionSlider)
    assert isinstance(app.image, W.Image) and isinstance(app.report, W.HTML)
    assert app.threshold.value == 10.0 and app.iterations.value == 1000 and app.threshold_m == pytest.approx(0.01)
    assert _png(app.image.value).shape == scene["rgb"].shape
    assert app.report.value == ransac_views.ransac_view(scene, threshold_m=0.01, iterations=1000, seed=0)[1]


def test_explorer_larger_threshold_more_inliers(scene):
    """On this scene (a table, two boxes 4-5 cm tall) every threshold from 2 to 30 mm takes in more
    table pixels than the one before; checked here on the widget's report."""
    app = widgets.ransac_explorer(scene)
    counts = []
    for mm in (2.0, 5.0, 10.0, 30.0):
        app.threshold.value = mm
        counts.append(_inliers(app.report.value))
        assert f'class="threshold">{mm:.1f} mm<' in app.report.value
    assert counts == sorted(counts) and counts[0] < counts[-1]


def test_explorer_iterations_and_seed(scene):
    """With a cap of 1 the fit refits one hypothesis, so the seed shows in the fit.  On this easy
    scene (94 % table, structured-light depth a few tenths of a mm off the plane at 0.6 m) every
    table hypothesis refits to the same plane at the default 10 mm, so the seed is shown at the
    slider's tightest threshold, 0.5 mm, where single hypotheses keep different inlier sets.  With
    1000 the stopping rule ends the search (fit_plane_ransac's first batch is 16) and the table is
    found."""
    app = widgets.ransac_explorer(scene)
    app.iterations.value = 1
    assert 'class="iterations">1 (at most 1)<' in app.report.value
    app.threshold.value = app.threshold.min
    fits = set()
    for seed in (0, 1, 2):
        app.seed.value = seed
        fits.add((re.search(r'class="normal">([^<]*)<', app.report.value).group(1),
                  re.search(r'class="n-inliers">([^<]*)<', app.report.value).group(1)))
    assert len(fits) >= 2  # different single hypotheses, refitted, keep different inliers
    app.threshold.value = 10.0
    app.iterations.value = 1000
    drawn = int(re.search(r'class="iterations">(\d+) ', app.report.value).group(1))
    assert 1 < drawn < 1000
    angle = float(re.search(r'class="angle-error">([\d.]+)', app.report.value).group(1))
    assert angle < 0.5


def test_explorer_makes_one_call_per_change(scene, monkeypatch):
    calls = []
    real = ransac_views.ransac_view

    def counting(*args, **kw):
        calls.append(kw)
        return real(*args, **kw)

    monkeypatch.setattr(ransac_views, "ransac_view", counting)
    app = widgets.ransac_explorer(scene)
    app.threshold.value = 4.0
    app.seed.value = 3
    assert len(calls) == 3 and calls[-1]["threshold_m"] == pytest.approx(0.004) and calls[-1]["seed"] == 3


@pytest.mark.parametrize("kw, name", [
    (dict(threshold_mm=0.1), "threshold_mm"), (dict(iterations=7), "iterations"), (dict(seed=-1), "seed"),
    (dict(probability=1.0), "probability"),
])
def test_explorer_bad_arguments(scene, kw, name):
    with pytest.raises(ValueError, match=name):
        widgets.ransac_explorer(scene, **kw)


def test_explorer_bad_sample(scene):
    with pytest.raises(ValueError, match="sample"):
        widgets.ransac_explorer({"rgb": scene["rgb"]})
    with pytest.raises(ValueError, match="sample"):
        widgets.ransac_explorer({"rgb": scene["rgb"], "depth": scene["depth"][:10], "K": scene["K"]})
