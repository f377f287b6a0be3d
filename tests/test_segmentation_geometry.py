"""Tests for course_lib.segmentation.geometry: backproject and surface_normals."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.segmentation.geometry import away_from_depth_edges, backproject, jump_gate_m, surface_normals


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
       smooth=st.integers(0, 5))
def test_normals_of_a_tilted_plane(tilt, azimuth, dist, smooth):
    """Every normal of an exact plane, tilted up to 40 deg from facing the camera, the border included
    (the window fit needs no neighbour beyond it), is the plane's own normal within 1 deg, unit length,
    and points toward the camera (n . P < 0)."""
    t, a = np.radians(tilt), azimuth
    normal = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), -np.cos(t)])  # faces the camera
    K = _K(120.0, 120.0, 20.0, 15.0)
    depth = _plane_depth(normal, dist, K, (31, 41))
    n = surface_normals(depth, K, smooth_px=smooth, max_jump_m=0.05)
    assert np.all(np.isfinite(n))
    assert np.max(_angle_deg(n, normal)) < 1.0
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    P = backproject(depth, K)
    assert np.all(np.sum(n * P, axis=-1) < 0)


def test_normals_fill_holes_from_their_neighbours():
    """A hole (depth 0) in a wall facing the camera: with the default fill every pixel, the hole's too,
    is (0, 0, -1); with fill_px=0 the hole alone has no normal (the fits beside it use the readings
    they have: issue 10, the old central differences lost 2 px around every hole)."""
    K = _K(100.0, 100.0, 20.0, 20.0)
    depth = np.full((41, 41), 0.5, np.float32)
    depth[18:23, 18:23] = 0.0
    n = surface_normals(depth, K, smooth_px=2)
    np.testing.assert_allclose(n.reshape(-1, 3), np.broadcast_to([0.0, 0.0, -1.0], (41 * 41, 3)), atol=1e-6)
    bare = surface_normals(depth, K, smooth_px=2, fill_px=0)
    hole = depth == 0
    assert np.all(np.isnan(bare[hole])) and np.all(np.isfinite(bare[~hole]))
    # a hole wider than twice fill_px keeps its middle unknown
    depth[10:31, 10:31] = 0.0
    n = surface_normals(depth, K, smooth_px=2, fill_px=4)
    assert np.all(np.isnan(n[17:24, 17:24])) and np.all(np.isfinite(n[depth > 0]))


def test_normals_each_side_of_a_depth_step_keep_their_own_surface():
    """A 5 cm step between two walls facing the camera: at max_jump_m = 1 cm each pixel's window uses
    only its own side, so every normal, right at the step too, is (0, 0, -1) within 0.5 deg; with
    max_jump_m = 10 cm the step counts as one surface and the normals at it tilt (> 10 deg)."""
    K = _K(100.0, 100.0, 20.0, 10.0)
    depth = np.full((21, 41), 0.50, np.float32)
    depth[:, 20:] = 0.55
    n = surface_normals(depth, K, smooth_px=2, max_jump_m=0.01)
    assert np.all(np.isfinite(n))
    assert np.max(_angle_deg(n, np.array([0.0, 0.0, -1.0]))) < 0.5
    wide = surface_normals(depth, K, smooth_px=2, max_jump_m=0.10)
    assert np.all(_angle_deg(wide[2:-2, 19], np.array([0.0, 0.0, -1.0])) > 10)


def test_jump_gate_grows_with_z_squared_beyond_a_metre():
    """The same-surface gate: max_jump_m up to 1 m, then max_jump_m Z^2 (1 cm at 0.5 m, 4 cm at 2 m)."""
    np.testing.assert_allclose(jump_gate_m(np.array([0.5, 1.0, 2.0], np.float32), 0.01), [0.01, 0.01, 0.04],
                               rtol=1e-6)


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


# --------------------------------------------------------------------------
# normals on object interiors (issue 10: >= 90 % of object pixels more than 3 px from a depth edge)


def _coverage(normals, masks, depth_true):
    """Pooled fraction of the masks' interior pixels (away_from_depth_edges) with a finite normal."""
    hit = total = 0
    for m in masks:
        inner = away_from_depth_edges(m, depth_true)
        hit += int(np.isfinite(normals[inner][:, 0]).sum())
        total += int(inner.sum())
    return hit / max(total, 1), total


def test_normals_cover_synthetic_object_interiors():
    """render_scene's noisy depth, 12 scenes of small objects: >= 90 % of the object pixels more than 3 px
    from a depth edge have a normal, pooled, and >= 80 % on every object with 20 such pixels or more.
    The old central differences had NaN on most of a small, shiny object (1 % on the worst one)."""
    hit = total = 0
    worst = 1.0
    for seed in range(12):
        s = render_scene(seed)
        n = surface_normals(s["depth"], s["K"])
        for o in s["objects"]:
            frac, count = _coverage(n, [o["mask"]], s["depth_true"])
            hit, total = hit + frac * count, total + count
            if count >= 20:
                worst = min(worst, frac)
    assert total > 1000
    assert hit / total >= 0.90
    assert worst >= 0.80


def _jacquard_like(seed, shape=(384, 384)):
    """A Jacquard-like view: one larger object (an elliptic dome 14 x 10 cm, 6 cm tall, on a box 20 x 6 cm,
    3 cm tall) on a plane 0.8 m away tilted 15 deg, seen through Jacquard's 60 deg field of view; depth as a
    stereo / structured-light sensor gives it: disparity quantised to 1/8 px (f b = 332.6 px x 7.5 cm),
    spatially correlated noise (sigma 1.5 mm Z^2, blurred over ~3 px), a shadow band 5 px wide left of the
    object's edges, and blobs of missing readings on ~10 % of the object.  Returns (depth, depth_true, K,
    mask)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    f = 0.5 * w / np.tan(np.radians(30.0))
    K = _K(f, f, (w - 1) / 2, (h - 1) / 2)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    ru, rv = (u - K[0, 2]) / f, (v - K[1, 2]) / f
    t = np.radians(15.0)
    normal = np.array([0.0, np.sin(t), -np.cos(t)])  # the table, facing the camera
    dist = rng.uniform(0.7, 0.9)
    z_table = dist / -(normal[0] * ru + normal[1] * rv + normal[2])
    # the object, on the table around the principal ray: heights above the table by table-plane position
    X, Y = ru * z_table, rv * z_table
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(normal, e1)
    c = -dist * normal
    p1 = (X - c[0]) * e1[0] + (Y - c[1]) * e1[1] + (z_table - c[2]) * e1[2]
    p2 = (X - c[0]) * e2[0] + (Y - c[1]) * e2[1] + (z_table - c[2]) * e2[2]
    dome = 0.06 * np.sqrt(np.clip(1 - (p1 / 0.07) ** 2 - (p2 / 0.05) ** 2, 0, None))
    box = np.where((np.abs(p1) < 0.10) & (np.abs(p2 - 0.06) < 0.03), 0.03, 0.0)
    height = np.maximum(dome, box)
    # a point at height hgt above the table, on (nearly) the same ray: Z shrinks by hgt / cos(angle to normal)
    z_true = (z_table - height / -(normal[0] * ru + normal[1] * rv + normal[2]) * 1.0).astype(np.float32)
    mask = height > 0
    fb = f * 0.075
    noise = cv2.GaussianBlur(rng.normal(size=shape), (0, 0), 3.0)
    noise /= noise.std()
    z = z_true + 1.5e-3 * z_true ** 2 * noise
    disp = np.round(fb / z * 8) / 8  # quantised disparity
    depth = (fb / disp).astype(np.float32)
    shadow = mask & ~np.roll(mask, 5, axis=1)  # the projector's shadow left of each raised edge
    shadow = np.roll(shadow, -5, axis=1) & ~mask
    blobs = cv2.GaussianBlur(rng.normal(size=shape), (0, 0), 4.0)
    holes = mask & (blobs > np.quantile(blobs[mask], 0.9))
    depth[shadow | holes] = 0.0
    return depth, z_true, K, mask


@pytest.mark.parametrize("seed", [0, 1])
def test_normals_cover_a_jacquard_like_object(seed):
    """The Jacquard-like view (quantised disparity, correlated noise, shadow and blob holes): >= 90 % of the
    object's interior pixels get a normal, and their median error against the noise-free depth's normals
    is under 10 deg (the dome's normals vary across its surface).  Fails on the old central differences."""
    depth, z_true, K, mask = _jacquard_like(seed)
    n = surface_normals(depth, K)
    frac, count = _coverage(n, [mask], z_true)
    assert count > 2000
    assert frac >= 0.90, frac
    ref = surface_normals(z_true, K)
    inner = away_from_depth_edges(mask, z_true) & np.isfinite(n[..., 0]) & np.isfinite(ref[..., 0])
    assert np.median(_angle_deg(n[inner], ref[inner])) < 10.0
