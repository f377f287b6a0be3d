"""Tests for course_lib.segmentation.geometry: backproject and surface_normals."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.segmentation.geometry import backproject, surface_normals


def _K(fx=10.0, fy=20.0, cx=5.0, cy=4.0):
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _plane_depth(normal, d, K, shape):
    """Depth of the plane n . X + d = 0 seen through K: along the ray r = ((u-cx)/fx, (v-cy)/fy, 1)
    the point is Z r with n . (Z r) + d = 0, so Z = -d / (n . r)."""
    h, w = shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    r = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(shape)], axis=-1)
    return (-d / (r @ normal)).astype(np.float32)


def _angle_deg(a, b):
    cos = np.clip(np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1), -1, 1)
    return np.degrees(np.arccos(cos))


# --------------------------------------------------------------------------
# backproject


def test_backproject_golden_pixels():
    """fx = 10, fy = 20, cx = 5, cy = 4.  The principal point (u=5, v=4) at Z = 0.8 is (0, 0, 0.8);
    u = cx + fx = 15 at Z = 0.5 is X = (15 - 5) 0.5 / 10 = 0.5; v = cy + fy = 24 at Z = 2 is
    Y = (24 - 4) 2 / 20 = 2; (u=0, v=0) at Z = 1 is (-5/10, -4/20, 1) = (-0.5, -0.2, 1)."""
    depth = np.zeros((25, 16), np.float32)
    depth[4, 5], depth[4, 15], depth[24, 5], depth[0, 0] = 0.8, 0.5, 2.0, 1.0
    P = backproject(depth, _K())
    assert P.shape == (25, 16, 3) and P.dtype == np.float32
    np.testing.assert_allclose(P[4, 5], [0.0, 0.0, 0.8], atol=1e-7)
    np.testing.assert_allclose(P[4, 15], [0.5, 0.0, 0.5], rtol=1e-6)
    np.testing.assert_allclose(P[24, 5], [0.0, 2.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(P[0, 0], [-0.5, -0.2, 1.0], rtol=1e-6)


def test_backproject_missing_is_nan():
    """0.0 (and -0.0) readings are missing: every coordinate NaN there, the rest finite; the input is untouched."""
    depth = np.full((4, 5), 0.6, np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2] = 0.0, -0.0, 0.0
    before = depth.copy()
    P = backproject(depth, _K(cx=2, cy=2))
    bad = np.zeros((4, 5), bool)
    bad[[0, 1, 2], [0, 1, 2]] = True
    assert np.all(np.isnan(P[bad]))
    assert np.all(np.isfinite(P[~bad]))
    np.testing.assert_array_equal(np.isfinite(P[..., 2]), ~bad)
    np.testing.assert_array_equal(depth, before)  # the caller's array is untouched
    surface_normals(depth, _K(cx=2, cy=2), smooth_px=1)
    np.testing.assert_array_equal(depth, before)  # nor by the normals


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, -1.0, -1e-6, 10.5, 1e30])
@pytest.mark.parametrize("fn", [backproject, surface_normals])
def test_depth_outside_the_rule_raises_naming_depth_and_range(fn, value):
    """The one depth rule (course_lib.checks.check_depth): finite, 0 <= d <= 10 m.  NaN, inf,
    negative and implausibly large readings used to be quietly taken as missing here."""
    depth = np.full((6, 7), 0.6, np.float32)
    depth[2, 3] = value
    with pytest.raises(ValueError, match=r"^depth: .*\(row 2, col 3\).*0 <= d <= 10"):
        fn(depth, _K())
    depth[2, 3] = 10.0  # the end of the range is in it
    assert np.isfinite(backproject(depth, _K())[2, 3]).all()


@settings(max_examples=30, deadline=None)
@given(fx=st.floats(50, 800), fy=st.floats(50, 800), cx=st.floats(-10, 40), cy=st.floats(-10, 30),
       seed=st.integers(0, 2**31))
def test_backproject_reprojects_to_its_pixel(fx, fy, cx, cy, seed):
    """Projecting a back-projected point, u = fx X / Z + cx, v = fy Y / Z + cy, gives its own pixel."""
    depth = np.random.default_rng(seed).uniform(0.2, 3.0, (12, 17)).astype(np.float32)
    K = _K(fx, fy, cx, cy)
    P = backproject(depth, K).astype(np.float64)
    v, u = np.mgrid[0:12, 0:17]
    np.testing.assert_allclose(fx * P[..., 0] / P[..., 2] + cx, u, atol=1e-3)
    np.testing.assert_allclose(fy * P[..., 1] / P[..., 2] + cy, v, atol=1e-3)
    np.testing.assert_allclose(P[..., 2], depth)


@pytest.mark.parametrize("depth, K, name", [
    (np.zeros((4, 4, 1)), _K(), "depth"),
    (np.zeros(5), _K(), "depth"),
    (np.zeros((4, 4)), np.eye(2), "K"),
    (np.zeros((4, 4)), np.diag([0.0, 1.0, 1.0]), "K"),
    (np.zeros((4, 4)), np.full((3, 3), np.nan), "K"),
])
def test_backproject_bad_input_names_the_argument(depth, K, name):
    with pytest.raises(ValueError, match=name):
        backproject(depth, K)


# --------------------------------------------------------------------------
# surface_normals


@settings(max_examples=25, deadline=None)
@given(tilt=st.floats(0, 40), azimuth=st.floats(0, 2 * np.pi), dist=st.floats(0.3, 1.5),
       smooth=st.integers(0, 3))
def test_normals_of_a_tilted_plane(tilt, azimuth, dist, smooth):
    """Every interior normal of an exact plane, tilted up to 40 deg from facing the camera, is the
    plane's own normal within 1 deg, and points toward the camera (n . P < 0)."""
    t, a = np.radians(tilt), azimuth
    normal = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), -np.cos(t)])  # faces the camera
    K = _K(120.0, 120.0, 20.0, 15.0)
    depth = _plane_depth(normal, dist, K, (31, 41))
    n = surface_normals(depth, K, smooth_px=smooth, max_jump_m=0.05)
    step = max(smooth, 1)
    inner = n[step:-step, step:-step]
    assert np.all(np.isfinite(inner))
    assert np.max(_angle_deg(inner, normal)) < 1.0
    np.testing.assert_allclose(np.linalg.norm(inner, axis=-1), 1.0, atol=1e-5)
    P = backproject(depth, K)[step:-step, step:-step]
    assert np.all(np.sum(inner * P, axis=-1) < 0)
    # the border, where a central difference has no neighbour, has no normal
    assert np.all(np.isnan(n[:step])) and np.all(np.isnan(n[:, -step:]))


def test_normals_nan_at_holes_and_not_beyond():
    """A hole (depth 0) in a wall facing the camera: NaN on the hole and within smooth_px (the
    central-difference span) of it, (0, 0, -1) everywhere else off the border."""
    K = _K(100.0, 100.0, 20.0, 20.0)
    depth = np.full((41, 41), 0.5, np.float32)
    depth[18:23, 18:23] = 0.0
    n = surface_normals(depth, K, smooth_px=2)
    near = np.zeros((41, 41), bool)
    near[16:25, 18:23] = near[18:23, 16:25] = True  # the hole and 2 px across its edges, along the axes
    assert np.all(np.isnan(n[near]))
    ok = ~near
    ok[:2], ok[-2:], ok[:, :2], ok[:, -2:] = False, False, False, False
    assert np.all(np.isfinite(n[ok]))
    np.testing.assert_allclose(n[ok], np.broadcast_to([0.0, 0.0, -1.0], n[ok].shape), atol=1e-6)


def test_normals_nan_across_a_depth_step_unless_allowed():
    """A 5 cm step between two walls: the pixels whose neighbour (2 px away) is across the step have
    no normal at max_jump_m = 1 cm; with max_jump_m = 10 cm the step counts as one surface, and its
    normals there tilt (they are no longer (0, 0, -1))."""
    K = _K(100.0, 100.0, 20.0, 10.0)
    depth = np.full((21, 41), 0.50, np.float32)
    depth[:, 20:] = 0.55
    n = surface_normals(depth, K, smooth_px=2, max_jump_m=0.01)
    rows = slice(2, -2)
    assert np.all(np.isnan(n[rows, 18:22]))
    assert np.all(np.isfinite(n[rows, 2:18])) and np.all(np.isfinite(n[rows, 22:-2]))
    wide = surface_normals(depth, K, smooth_px=2, max_jump_m=0.10)
    assert np.all(np.isfinite(wide[rows, 18:22]))
    assert np.all(_angle_deg(wide[rows, 19], np.array([0.0, 0.0, -1.0])) > 10)


def test_normals_of_render_scene_table_match_its_plane():
    """On render_scene's noise-free depth (tilted 8 deg), the table pixels' normals are the
    meta['table_plane'] normal: median within 0.1 deg, 90% within 1 deg; on the noisy depth the
    median is within 4 deg.  Most table pixels (85%) have a normal."""
    s = render_scene(7, tilt_deg=8.0, n_objects=3, families=["box", "can", "book"], shape=(130, 173))
    plane = np.array(s["meta"]["table_plane"])
    table = s["instances"] == 0
    n = surface_normals(s["depth_true"], s["K"])[table]
    has = np.isfinite(n[:, 0])
    assert has.mean() > 0.85
    err = _angle_deg(n[has], plane[:3])
    assert np.median(err) < 0.1 and np.percentile(err, 90) < 1.0
    noisy = surface_normals(s["depth"], s["K"])[table]
    err = _angle_deg(noisy[np.isfinite(noisy[:, 0])], plane[:3])
    assert np.median(err) < 4.0


def test_normals_bad_arguments():
    depth, K = np.full((8, 8), 0.5, np.float32), _K(cx=4, cy=4)
    with pytest.raises(ValueError, match="smooth_px"):
        surface_normals(depth, K, smooth_px=-1)
    with pytest.raises(ValueError, match="smooth_px"):
        surface_normals(depth, K, smooth_px=1.5)
    with pytest.raises(ValueError, match="max_jump_m"):
        surface_normals(depth, K, max_jump_m=0.0)
    with pytest.raises(ValueError, match="depth"):
        surface_normals(depth[None], K)
