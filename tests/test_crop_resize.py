"""Tests of course_lib.datasets.crop_resize: one pixel map for images, grasps, masks and K."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import metrics
from course_lib.datasets import crop_resize as cr
from course_lib.grasp import to_corners


def _same_rectangle_corners(a, b, atol):
    """Two (4, 2) corner sets describe the same rectangle (p0 -> p1 may be flipped by theta + pi)."""
    return np.allclose(a, b, atol=atol) or np.allclose(a, np.roll(b, 2, axis=0), atol=atol)


grasp_rows = st.tuples(st.floats(0, 200), st.floats(0, 150), st.floats(2, 60), st.floats(1, 30),
                       st.floats(-np.pi / 2, np.pi / 2 - 1e-6))


@settings(max_examples=60, deadline=None)
@given(g=grasp_rows, x0=st.integers(0, 40), y0=st.integers(0, 40), k=st.sampled_from([0.25, 0.5, 2.0, 3.0]),
       bw=st.sampled_from([40, 80, 120]), bh=st.sampled_from([40, 60, 80]))
def test_isotropic_corners_map_like_image_points(g, x0, y0, k, bw, bh):
    """With sx == sy (box and output of one aspect) every corner of a mapped grasp is the mapped corner."""
    A = cr.pixel_map((x0, y0, bw, bh), (int(bh * k), int(bw * k)))
    assert A[0, 0] == A[1, 1] == k
    g = np.array([g])
    mapped = cr.map_grasps(g, A)
    assert _same_rectangle_corners(to_corners(mapped)[0], cr.map_points(A, to_corners(g))[0], atol=1e-7 * max(1, k) * 200)
    np.testing.assert_allclose(mapped[0, 2:4], g[0, 2:4] * k, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(g=grasp_rows, sx=st.floats(0.2, 3.0), sy=st.floats(0.2, 3.0))
def test_anisotropic_opening_edge_centre_and_area_map_exactly(g, sx, sy):
    """sx != sy: the opening edge p0 -> p1 maps as a vector (so w' and theta' are exact), the centre maps as a
    point, and the area scales by sx * sy (h' is the distance between the mapped jaw edges)."""
    A = np.array([[sx, 0, 3.0], [0, sy, -2.0], [0, 0, 1]])
    g = np.array([g])
    mapped = cr.map_grasps(g, A)
    c = to_corners(g)[0]
    edge = (c[1] - c[0]) * [sx, sy]
    assert mapped[0, 2] == pytest.approx(np.hypot(*edge), rel=1e-9)
    d = abs((mapped[0, 4] - np.arctan2(-edge[1], edge[0]) + np.pi / 2) % np.pi - np.pi / 2)
    assert d < 1e-9
    np.testing.assert_allclose(mapped[0, :2], cr.map_points(A, g[0, :2]), atol=1e-9)
    assert mapped[0, 2] * mapped[0, 3] == pytest.approx(sx * sy * g[0, 2] * g[0, 3], rel=1e-9)
    assert -np.pi / 2 <= mapped[0, 4] < np.pi / 2


def test_anisotropic_theta_by_hand():
    """A 45 deg grasp under y x 2: the opening (1, -1)/sqrt2 * w becomes (1, -2)/sqrt2 * w, theta atan2(2, 1)."""
    A = cr.pixel_map((0, 0, 10, 10), (20, 10))
    out = cr.map_grasps(np.array([[4.5, 4.5, 2.0, 1.0, np.pi / 4, 0.7]]), A)
    np.testing.assert_allclose(out[0], [4.5, 9.5, np.sqrt(10), 4 / np.sqrt(10), np.arctan2(2, 1), 0.7])


@settings(max_examples=40, deadline=None)
@given(a=grasp_rows, b=grasp_rows, k=st.sampled_from([0.3, 0.5, 1.0, 2.5]), tx=st.floats(-50, 50),
       ty=st.floats(-50, 50))
def test_iou_is_preserved_under_isotropic_scale(a, b, k, tx, ty):
    A = np.array([[k, 0, tx], [0, k, ty], [0, 0, 1]])
    a, b = np.array([a]), np.array([b])
    before = metrics.iou(a, b)[0, 0]
    after = metrics.iou(cr.map_grasps(a, A), cr.map_grasps(b, A))[0, 0]
    assert after == pytest.approx(before, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(x0=st.integers(0, 100), y0=st.integers(0, 100), bw=st.integers(20, 300), bh=st.integers(20, 300),
       oh=st.integers(10, 300), ow=st.integers(10, 300), seed=st.integers(0, 2**31))
def test_K_stays_consistent_with_the_pixel_map(x0, y0, bw, bh, oh, ow, seed):
    """A 3-D point projected through K' = A K lands where its pixel under K lands after the pixel map."""
    K = np.array([[570.3, 0.0, 319.5], [0.0, 565.0, 239.5], [0.0, 0.0, 1.0]])
    A = cr.pixel_map((x0, y0, bw, bh), (oh, ow))
    X = np.random.default_rng(seed).uniform([-0.3, -0.3, 0.5], [0.3, 0.3, 1.5], (20, 3))
    uv = (X @ K.T)[:, :2] / X[:, 2:]
    uv2 = (X @ (A @ K).T)[:, :2] / X[:, 2:]
    np.testing.assert_allclose(uv2, cr.map_points(A, uv), atol=1e-9)


def _sample(shape=(120, 160), seed=0):
    rng = np.random.default_rng(seed)
    H, W = shape
    depth = np.full(shape, 1.0, np.float32)
    holes = rng.random(shape) < 0.3
    depth[holes] = 0.0
    mask = np.zeros(shape, bool)
    mask[40:80, 60:100] = True
    return {
        "rgb": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        "depth": depth,
        "K": np.array([[200.0, 0, (W - 1) / 2], [0, 200.0, (H - 1) / 2], [0, 0, 1]]),
        "grasps": np.array([[80.0, 60.0, 30.0, 10.0, 0.3], [2.0, 2.0, 4.0, 2.0, 0.0]]),
        "neg_grasps": np.array([[70.0, 50.0, 20.0, 8.0, -0.3]]),
        "objects": [{"id": 1, "class": "box", "mask": mask}],
        "meta": {"source": "test", "K_source": "default"},
    }


def test_masked_depth_resize_never_blends_missing_zeros():
    """A flat 1 m depth with 30 % holes: every output reading is exactly 1 m or missing; a plain area resize
    of the same image would produce readings between 0 and 1 m (the holes blended in)."""
    import cv2

    s = _sample()
    for how in ("masked", "nearest"):
        out = cr.crop_resize_sample(s, (10, 0, 150, 120), (43, 61), depth_interp=how)
        d = out["depth"]
        assert d.dtype == np.float32 and d.shape == (43, 61)
        assert set(np.unique(d)) <= {0.0, 1.0}
        assert np.count_nonzero(d) > 0.5 * d.size
    plain = cv2.resize(s["depth"][:, 10:], (61, 43), interpolation=cv2.INTER_AREA)
    assert np.any((plain > 0.05) & (plain < 0.95))


def test_crop_resize_sample_maps_every_part():
    s = _sample()
    box, out_shape = (20, 10, 120, 90), (60, 80)  # sx = sy = 2/3
    out = cr.crop_resize_sample(s, box, out_shape)
    A = cr.pixel_map(box, out_shape)
    assert out["rgb"].shape == (60, 80, 3) and out["rgb"].dtype == np.uint8
    np.testing.assert_allclose(out["K"], A @ s["K"])
    np.testing.assert_allclose(out["K"][0, 0], 200 * 2 / 3)
    # the grasp at (2, 2) leaves the crop; the other maps
    assert len(out["grasps"]) == 1 and out["meta"]["crop_resize"]["grasps_dropped"] == 1
    np.testing.assert_allclose(out["grasps"][0], cr.map_grasps(s["grasps"][:1], A)[0])
    assert len(out["neg_grasps"]) == 1
    m = out["objects"][0]["mask"]
    assert m.dtype == np.bool_ and m.shape == (60, 80)
    ys, xs = np.nonzero(m)
    np.testing.assert_allclose([xs.mean(), ys.mean()], cr.map_points(A, [79.5, 59.5]), atol=0.6)
    meta = out["meta"]
    assert meta["source"] == "test" and meta["K_source"] == "default"
    assert meta["crop_resize"]["box"] == list(box) and meta["crop_resize"]["from_shape"] == [120, 160]
    assert meta["crop_resize"]["K_before"] == s["K"].tolist()
    assert s["rgb"].shape == (120, 160, 3)  # the input is not changed


@settings(max_examples=50, deadline=None)
@given(H=st.integers(10, 1100), W=st.integers(10, 1100), h=st.integers(10, 400), w=st.integers(10, 400),
       cx=st.none() | st.floats(-50, 1200), cy=st.floats(-50, 1200))
def test_fit_box_is_the_largest_box_of_the_aspect_inside(H, W, h, w, cx, cy):
    x0, y0, bw, bh = cr.fit_box((H, W), (h, w), None if cx is None else (cx, cy))
    assert 0 <= x0 and 0 <= y0 and x0 + bw <= W and y0 + bh <= H
    assert bw == W or bh == H  # as large as the image allows
    assert abs(bw / bh - w / h) <= (w / h) * (1.0 / min(bw, bh)) + 1e-9  # the aspect, to a pixel's rounding


def test_to_geometry_of_jacquard_and_cornell_frames():
    """Jacquard 1024 x 1024 -> a 1024 x 769 box at y0 = 127; Cornell 480 x 640 -> 639 x 480 at x0 = 0."""
    assert cr.fit_box((1024, 1024), (260, 346)) == (0, 127, 1024, 769)
    assert cr.fit_box((480, 640), (260, 346)) == (0, 0, 639, 480)
    s = _sample((240, 320))
    same = cr.to_geometry(s, (240, 320))
    np.testing.assert_allclose(same["K"], s["K"])
    np.testing.assert_allclose(same["grasps"], s["grasps"])


def test_model_geometry_reads_the_detector_then_its_checkpoint_then_the_default():
    class WithInfo:
        info = {"input_shape": [120, 160], "K": [[100.0, 0, 79.5], [0, 100.0, 59.5], [0, 0, 1]]}

    class WithGeometry(WithInfo):
        input_geometry = {"shape": (60, 80), "K": np.diag([50.0, 50.0, 1.0])}

    shape, K, src = cr.model_geometry(object())
    assert shape == (260, 346) and src == "synthetic_default"
    np.testing.assert_allclose(K, [[300, 0, 172.5], [0, 300, 129.5], [0, 0, 1]])
    assert cr.model_geometry(WithInfo())[::2] == ((120, 160), "checkpoint")

    class Unrecorded:
        info = {"input_shape": None, "K": None}  # a checkpoint trained before the geometry was recorded

    assert cr.model_geometry(Unrecorded())[2] == "synthetic_default"
    assert cr.model_geometry(WithGeometry())[::2] == ((60, 80), "detector")


def test_bad_input_names_the_argument():
    s = _sample()
    with pytest.raises(ValueError, match="box"):
        cr.crop_resize_sample(s, (100, 0, 100, 50), (10, 10))
    with pytest.raises(ValueError, match="out_shape"):
        cr.crop_resize_sample(s, (0, 0, 10, 10), (0, 10))
    with pytest.raises(ValueError, match="depth_interp"):
        cr.crop_resize_sample(s, (0, 0, 10, 10), (5, 5), depth_interp="cubic")
    with pytest.raises(ValueError, match="events"):
        cr.crop_resize_sample({**s, "events": np.zeros(0)}, (0, 0, 10, 10), (5, 5))
    with pytest.raises(ValueError, match="g: expected"):
        cr.map_grasps(np.zeros((2, 4)), np.eye(3))
