"""Tests for course_lib.lenz.patches: the Lenz/Wang channels and the rectangle-to-patch warp."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.lenz.patches import (
    channel_layout,
    extract_patches,
    lenz_channels,
    modality_names,
    prepare_patch_source,
    wang_channels,
)
from course_lib.segmentation.geometry import backproject

K = np.array([[300.0, 0.0, 40.0], [0.0, 300.0, 30.0], [0.0, 0.0, 1.0]])


def _ramps(h=60, w=80):
    """Channel 0 = x (the column), channel 1 = y (the row): bilinear sampling is exact on them."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    return np.stack([u, v], axis=-1)


def _smooth(h=70, w=90, seed=0, sigma=3.0, c=3):
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.random((h, w, c)).astype(np.float32), (0, 0), sigma)


def _naive(img, grasp, size):
    """Reference: one cv2.warpAffine per rectangle, patch pixel (j, i) -> image
    centre + f (j + 0.5 - S/2) d + f (i + 0.5 - S/2) n, d = (cos t, -sin t), n = (sin t, cos t)."""
    x, y, w, h, t = grasp
    f = max(w, h) / size
    c, s = np.cos(t), np.sin(t)
    o = size / 2 - 0.5
    A = np.array([[f * c, f * s, x - f * c * o - f * s * o], [-f * s, f * c, y + f * s * o - f * c * o]])
    out = cv2.warpAffine(img, A, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT)
    return out.reshape(size, size, -1).transpose(2, 0, 1)


# --------------------------------------------------------------------------
# channels


def test_channel_layout_and_modalities():
    """Lenz: depth 0, Y U V 1, normals 2; Wang: RGB 0, XYZ 1, normals 2."""
    names, groups = channel_layout("lenz")
    assert names == ("depth", "Y", "U", "V", "Nx", "Ny", "Nz")
    assert groups.dtype == np.int64 and groups.tolist() == [0, 1, 1, 1, 2, 2, 2]
    names, groups = channel_layout("wang")
    assert names == ("R", "G", "B", "X", "Y", "Z", "Nx", "Ny", "Nz")
    assert groups.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert modality_names("lenz")[0] == "depth" and modality_names("wang")[1] == "depth XYZ"
    with pytest.raises(ValueError, match="kind"):
        channel_layout("rgbd")


def test_lenz_channels_yuv_golden_and_validity():
    """BT.601 on 0..1, U = 0.436 (B - Y) / 0.886, V = 0.615 (R - Y) / 0.701: pure red is Y = 0.299,
    U = -0.436 * 0.299 / 0.886 = -0.14714, V = 0.615; white is (1, 0, 0).  Missing depth (0) invalidates
    depth and the normals there, never YUV."""
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[:, :15, 0] = 255
    rgb[:, 15:] = 255
    depth = np.full((20, 30), 0.6, np.float32)
    depth[5, 20] = 0.0
    ch, ok = lenz_channels(rgb, depth, K)
    assert ch.shape == (20, 30, 7) and ch.dtype == np.float32 and ok.dtype == bool
    np.testing.assert_allclose(ch[10, 5, 1:4], [0.299, -0.14714, 0.615], atol=1e-5)
    np.testing.assert_allclose(ch[10, 25, 1:4], [1.0, 0.0, 0.0], atol=1e-5)
    assert ok[..., 1:4].all()
    assert not ok[5, 20, 0] and not ok[5, 20, 4:].any() and ch[5, 20, 0] == 0.0
    assert ok[10, 10, 0] and ok[10, 10, 4:].all()
    np.testing.assert_allclose(ch[10, 10, 4:], [0, 0, -1], atol=1e-5)  # a wall facing the camera
    assert np.all(np.isfinite(ch))


def test_wang_channels_are_rgb_points_normals():
    """X Y Z equal backproject's points; RGB on 0..1; missing depth invalidates XYZ and the normals."""
    s = render_scene(3)
    ch, ok = wang_channels(s["rgb"], s["depth"], s["K"])
    assert ch.shape == s["rgb"].shape[:2] + (9,)
    np.testing.assert_allclose(ch[..., :3], s["rgb"] / 255.0, atol=1e-6)
    P = backproject(s["depth"], s["K"])
    have = s["depth"] > 0
    np.testing.assert_allclose(ch[have][:, 3:6], P[have], rtol=1e-6)
    assert not ok[~have][:, 3:].any() and ok[have][:, 3:6].all() and ok[..., :3].all()


def test_channels_bad_input():
    rgb = np.zeros((4, 5, 3), np.uint8)
    depth = np.ones((4, 5), np.float32)
    with pytest.raises(ValueError, match="rgb"):
        lenz_channels(rgb[..., :2], depth, K)
    with pytest.raises(ValueError, match="rgb"):
        lenz_channels(rgb.astype(np.float32) + 2.0, depth, K)   # floats must be on 0..1
    with pytest.raises(ValueError, match="depth"):
        lenz_channels(rgb, depth[:3], K)
    with pytest.raises(ValueError, match="normals"):
        wang_channels(rgb, depth, K, normals=np.zeros((4, 5, 2)))


# --------------------------------------------------------------------------
# geometry


def test_axis_aligned_rectangle_on_ramps():
    """theta = 0, w = 24, h = 12, size 24: one patch pixel is one image pixel (f = 24/24).  Column j samples
    x = 40 + (j + 0.5 - 12), so the x ramp reads 28.5 + j left to right (the opening is horizontal and the
    plates are the left and right edges); row i samples y = 30 + (i + 0.5 - 12) = 18.5 + i, and the 12-row
    rectangle fills rows 6..17, the 6 rows above and below are padding (masked, 0)."""
    P, M = extract_patches(_ramps(), [[40.0, 30.0, 24.0, 12.0, 0.0]], size=24, kind="generic")
    assert P.shape == (1, 2, 24, 24) and M.shape == P.shape and P.dtype == np.float32
    j = np.arange(24)
    np.testing.assert_allclose(P[0, 0, 6:18], np.broadcast_to(28.5 + j, (12, 24)), atol=1e-3)
    np.testing.assert_allclose(P[0, 1, 6:18], np.broadcast_to((18.5 + j[6:18])[:, None], (12, 24)), atol=1e-3)
    assert M[0, :, 6:18].all() and not M[0, :, :6].any() and not M[0, :, 18:].any()
    assert np.all(P[0, :, :6] == 0) and np.all(P[0, :, 18:] == 0)


def test_opening_up_when_theta_is_half_pi():
    """theta = pi/2: the opening d = (0, -1) points up the screen and the jaw n = (1, 0) to the right, so the
    patch columns run up the image (y = 30 - (j - 11.5)) and the rows to the right (x = 40 + (i - 11.5))."""
    P, M = extract_patches(_ramps(), [[40.0, 30.0, 24.0, 24.0, np.pi / 2]], size=24, kind="generic")
    j = np.arange(24)
    np.testing.assert_allclose(P[0, 1], np.broadcast_to(30 - (j - 11.5), (24, 24)), atol=1e-3)
    np.testing.assert_allclose(P[0, 0], np.broadcast_to((40 + (j - 11.5))[:, None], (24, 24)), atol=1e-3)
    assert M.all()


def test_step_edge_lands_between_the_plates():
    """A left-dark / right-bright step under a theta = 0 rectangle is dark at the left plate and bright at
    the right; at theta = pi the same rectangle gives the patch turned by 180 degrees."""
    ch = np.zeros((40, 60, 1), np.float32)
    ch[:, 30:] = 1.0
    g = np.array([[29.5, 20.0, 20.0, 10.0, 0.0], [29.5, 20.0, 20.0, 10.0, np.pi]])
    P, M = extract_patches(ch, g, size=20, kind="generic")
    row = P[0, 0, 10]
    assert np.all(row[:10] == 0) and np.all(row[10:] == 1)
    np.testing.assert_allclose(P[1], P[0][:, ::-1, ::-1], atol=1e-5)
    np.testing.assert_array_equal(M[1], M[0][:, ::-1, ::-1])


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(30, 60), y=st.floats(25, 45), w=st.floats(6, 40), h=st.floats(6, 40),
    theta=st.floats(-np.pi, np.pi),
)
def test_theta_plus_pi_is_the_patch_turned_180(x, y, w, h, theta):
    """theta + pi negates d and n, so patch pixel (i, j) samples where (S-1-i, S-1-j) did: a 180-degree turn
    (np.flip over both axes); the mask turns with it."""
    img = _smooth()
    g = np.array([[x, y, w, h, theta], [x, y, w, h, theta + np.pi]])
    P, M = extract_patches(img, g, size=16, kind="generic")
    np.testing.assert_array_equal(M[1], M[0][:, ::-1, ::-1])
    np.testing.assert_allclose(P[1], P[0][:, ::-1, ::-1], atol=2e-3)


def test_rot90_image_and_rectangle_give_the_same_patch():
    """np.rot90 turns the image 90 deg counter-clockwise on screen: pixel (x, y) moves to (y, W - 1 - x), and
    a rectangle's theta grows by pi/2.  Sampled at the same (moved) points, the patches agree (also their
    anti-aliasing blur, which is isotropic)."""
    img = _smooth(70, 90, seed=1)
    rot = np.ascontiguousarray(np.rot90(img))
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(30, 60, 20), rng.uniform(25, 45, 20), rng.uniform(6, 60, 20),
                         rng.uniform(6, 30, 20), rng.uniform(-np.pi / 2, np.pi / 2, 20)])
    g2 = np.column_stack([g[:, 1], 90 - 1 - g[:, 0], g[:, 2], g[:, 3], g[:, 4] + np.pi / 2])
    P1, M1 = extract_patches(img, g, size=16, kind="generic")
    P2, M2 = extract_patches(rot, g2, size=16, kind="generic")
    both = M1 & M2
    assert both.mean() > 0.3 and (M1 != M2).mean() < 0.01   # edge pixels may differ by a 1/32 px rounding
    np.testing.assert_allclose(P1[both], P2[both], atol=2e-3)


@settings(max_examples=20, deadline=None)
@given(alpha=st.floats(-np.pi, np.pi), theta=st.floats(-np.pi / 2, np.pi / 2))
def test_rotated_image_and_rectangle_give_the_same_patch(alpha, theta):
    """f(x, y) is a smooth analytic image; g = f turned by alpha counter-clockwise on screen about c, i.e.
    g(p) = f(R^-1 (p - c) + c).  A rectangle at q, theta on f and its image R (q - c) + c, theta + alpha
    on g sample the same scene points, so the patches agree within interpolation error."""
    h, w = 80, 80
    c = np.array([40.0, 40.0])

    def f(x, y):
        return np.sin(0.21 * x + 0.1 * y) + np.cos(0.17 * y - 0.05 * x)

    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    ca, sa = np.cos(alpha), np.sin(alpha)
    # R (CCW on screen, y down): (dx, dy) -> (dx cos a + dy sin a, -dx sin a + dy cos a); R^-1 its transpose
    du, dv = u - c[0], v - c[1]
    img1 = f(u, v)[..., None].astype(np.float32)
    img2 = f(du * ca - dv * sa + c[0], du * sa + dv * ca + c[1])[..., None].astype(np.float32)
    q = np.array([45.0, 36.0])
    dq = q - c
    q2 = c + [dq[0] * ca + dq[1] * sa, -dq[0] * sa + dq[1] * ca]
    P1, M1 = extract_patches(img1, [[*q, 20.0, 12.0, theta]], size=16, kind="generic")
    P2, M2 = extract_patches(img2, [[*q2, 20.0, 12.0, theta + alpha]], size=16, kind="generic")
    np.testing.assert_array_equal(M1, M2)
    np.testing.assert_allclose(P1[M1], P2[M2], atol=0.03)   # bilinear error on a ~0.2 rad/px wave


def test_aspect_kept_for_a_tall_rectangle():
    """w = 10, h = 20, size 24: the longer side (h, the rows) spans 24 patch pixels, so f = 20/24 and the
    opening spans 10 / f = 12 columns, 6..17; the rest is padding.  The x ramp steps by f per column."""
    P, M = extract_patches(_ramps(), [[40.0, 30.0, 10.0, 20.0, 0.0]], size=24, kind="generic")
    assert M[0, :, :, 6:18].all() and not M[0, :, :, :6].any() and not M[0, :, :, 18:].any()
    f = 20 / 24
    np.testing.assert_allclose(P[0, 0, 0, 6:18], 40 + (np.arange(6, 18) + 0.5 - 12) * f, atol=2e-3)


def test_partial_pixels_inside_from_three_quarters():
    """w = 24, size 24, f = 1.  h = 13.6 spans rows 12 -+ 6.8 = [5.2, 18.8]: rows 5 and 18 are 80 % inside
    (>= 75 %, kept); h = 13 spans [5.5, 18.5]: rows 5 and 18 are half inside (padding)."""
    _, M = extract_patches(_ramps(), [[40.0, 30.0, 24.0, 13.6, 0.0], [40.0, 30.0, 24.0, 13.0, 0.0]], size=24,
                           kind="generic")
    rows = M[:, 0].any(axis=2)
    assert np.flatnonzero(rows[0]).tolist() == list(range(5, 19))
    assert np.flatnonzero(rows[1]).tolist() == list(range(6, 18))


def test_outside_the_image_is_masked():
    """A rectangle hanging over the left image border: the samples at x < 0 have no data (masked)."""
    P, M = extract_patches(_ramps(), [[4.0, 30.0, 24.0, 24.0, 0.0]], size=24, kind="generic")
    x_of_col = 4 + np.arange(24) + 0.5 - 12   # -7.5 .. 15.5
    assert not M[0, :, :, x_of_col < -0.5].any() and M[0, :, :, x_of_col >= 0].all()


def test_mask_rebinarised_at_three_quarters():
    """Image column 20 is invalid.  With f = 1 the samples sit at x = xc - 11.5 + j.  At offset 0.22 the
    sample x = 19.22 takes 0.22 of column 20 (remap's 1/32 grid: 7/32), so its validity is 0.78 >= 0.75:
    valid; at offset 0.28 (9/32) it is 0.72 < 0.75: masked.  The sample 20.22 / 20.28 is mostly column 20:
    masked in both."""
    ch = np.ones((40, 40, 1), np.float32)
    valid = np.ones(ch.shape, bool)
    valid[:, 20] = False
    for off, ok_19 in ((0.22, True), (0.28, False)):
        xc = 19 + off + 11.5 - 7    # column j = 7 samples x = 19 + off
        _, M = extract_patches(ch, [[xc, 20.0, 24.0, 24.0, 0.0]], size=24, valid=valid, kind="generic")
        assert bool(M[0, 0, 12, 7]) is ok_19
        assert not M[0, 0, 12, 8] and M[0, 0, 12, 6] and M[0, 0, 12, 9]


def test_missing_depth_under_half_the_rectangle():
    """Depth is missing for x < 40 (the left half of a theta = 0 rectangle centred at x = 40): the depth and
    normal entries of the left patch columns are masked, the right ones valid, YUV valid everywhere; the
    masked inside entries are filled with the patch's mean valid depth."""
    rgb = np.full((60, 80, 3), 128, np.uint8)
    depth = np.full((60, 80), 0.7, np.float32)
    depth[:, :40] = 0.0
    ch, ok = lenz_channels(rgb, depth, K)
    P, M = extract_patches(ch, [[39.5, 30.0, 24.0, 24.0, 0.0]], size=24, valid=ok, kind="lenz")
    # column j samples x = 28 + j: j < 12 has no depth; the normals also lack x = 40..42 (their baseline)
    assert not M[0, 0, :, :12].any() and M[0, 0, :, 12:].all()
    assert not M[0, 4:, :, :12].any() and M[0, 4:, :, 16:].all()
    assert M[0, 1:4].all()
    np.testing.assert_allclose(P[0, 0], 0.7, atol=1e-6)   # the valid depth is 0.7, the holes filled with it


def test_depth_cleaning_removes_a_four_sigma_spike():
    """A 0.7 m plane with a 2 x 2 spike at 1.2 m inside a 24 x 24 rectangle (f = 1, samples on the pixel
    grid): the 4 spike entries are 0.5 m from the mean of 576 entries whose std is about
    0.5 sqrt(4/576) = 0.042 m, so about 12 sigma: masked in the depth (and normal) channels, filled with the
    mean of the rest, 0.7.  With outlier_sigma=None they stay."""
    rgb = np.full((60, 80, 3), 90, np.uint8)
    depth = np.full((60, 80), 0.7, np.float32)
    depth[29:31, 39:41] = 1.2
    ch, ok = lenz_channels(rgb, depth, K, normals=np.zeros((60, 80, 3)) + [0, 0, -1.0])
    g = [[39.5, 29.5, 24.0, 24.0, 0.0]]   # column j samples x = 28 + j, row i samples y = 18 + i
    P, M = extract_patches(ch, g, size=24, valid=ok)
    spike = np.zeros((24, 24), bool)
    spike[11:13, 11:13] = True
    assert not M[0, 0][spike].any() and M[0, 0][~spike].all()
    assert not M[0, 4:][:, spike].any() and M[0, 1:4].all()
    np.testing.assert_allclose(P[0, 0], 0.7, atol=1e-6)
    P2, M2 = extract_patches(ch, g, size=24, valid=ok, outlier_sigma=None)
    assert M2[0].all() and np.allclose(P2[0, 0][spike], 1.2)


def test_depth_cleaning_makes_two_passes_as_lenz_code():
    """Lenz's released code cleans depth outliers twice. A 24 x 24 rectangle (f = 1, samples on the pixel
    grid) over a checkerboard of 0.69 / 0.71 m (287 of each), one far reading X = 3.0 m and one near
    outlier Y = 0.80 m (10 sigma of the board):

        pass 1, 576 entries: mean 0.704167, std 0.096352, 4 std = 0.3854;
                |X - mean| = 2.2958 > 0.3854: masked;  |Y - mean| = 0.0958: kept (X's spread hides it);
        pass 2, 575 entries: mean 0.700174, std 0.010825, 4 std = 0.0433;
                |Y - mean| = 0.0998 > 0.0433: masked.
        left: the board alone, mean 0.70, std 0.010 (nothing more beyond 4 std).

    Today's single pass (outlier_passes=1) keeps Y."""
    rgb = np.full((60, 80, 3), 90, np.uint8)
    yy, xx = np.mgrid[:60, :80]
    depth = np.where((yy + xx) % 2 == 0, 0.69, 0.71).astype(np.float32)
    depth[25, 30] = 3.0     # (y + x) odd: replaces a 0.71
    depth[30, 40] = 0.80    # (y + x) even: replaces a 0.69, so the board keeps 287 of each
    ch, ok = lenz_channels(rgb, depth, K, normals=np.zeros((60, 80, 3)) + [0, 0, -1.0])
    g = [[39.5, 29.5, 24.0, 24.0, 0.0]]   # column j samples x = 28 + j, row i samples y = 18 + i
    x_far, y_near = (25 - 18, 30 - 28), (30 - 18, 40 - 28)
    P, M = extract_patches(ch, g, size=24, valid=ok)
    assert not M[0, 0][x_far] and not M[0, 0][y_near]
    assert M[0, 0].sum() == 574 and not M[0, 4:, y_near[0], y_near[1]].any()  # normals masked with the depth
    assert P[0, 0][y_near] == pytest.approx(0.70, abs=1e-5)   # filled with the board's mean
    P1, M1 = extract_patches(ch, g, size=24, valid=ok, outlier_passes=1)
    assert not M1[0, 0][x_far] and M1[0, 0][y_near] and M1[0, 0].sum() == 575
    assert P1[0, 0][y_near] == pytest.approx(0.80, abs=1e-6)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="^outlier_passes: "):
            extract_patches(ch, g, size=24, valid=ok, outlier_passes=bad)


@settings(max_examples=20, deadline=None)
@given(theta=st.floats(-np.pi, np.pi), tilt=st.floats(0.1, 0.8), azimuth=st.floats(-np.pi, np.pi))
def test_normals_turned_into_the_gripper_frame(theta, tilt, azimuth):
    """A plane with camera-frame normal (a cos phi, a sin phi, -b), seen through a rectangle at theta: the
    patch's first normal channel is the component along the opening d = (cos t, -sin t) (x, y on screen =
    camera X, Y), a cos(phi + t); the second along the jaw n = (sin t, cos t), a sin(phi + t); Nz stays -b."""
    a, b = np.sin(tilt), np.cos(tilt)
    n = np.array([a * np.cos(azimuth), a * np.sin(azimuth), -b])
    rgb = np.zeros((50, 60, 3), np.uint8)
    depth = np.full((50, 60), 0.7, np.float32)
    ch, ok = lenz_channels(rgb, depth, K, normals=np.broadcast_to(n, (50, 60, 3)))
    P, M = extract_patches(ch, [[30.0, 25.0, 20.0, 10.0, theta]], size=12, valid=ok)
    inside = M[0, 4]
    assert inside.any()
    want = [a * np.cos(azimuth + theta), a * np.sin(azimuth + theta), -b]
    for k in range(3):
        np.testing.assert_allclose(P[0, 4 + k][inside], want[k], atol=1e-5)


def test_a_normal_needs_both_in_plane_components():
    """Turning (Nx, Ny) needs both: where the caller marks only Ny invalid (the left half), the turned Nx and
    Ny are both masked there, filled with the valid mean, and Nz keeps its own mask."""
    n = np.array([0.6, 0.0, -0.8])
    ch, ok = lenz_channels(np.zeros((30, 40, 3), np.uint8), np.full((30, 40), 0.5, np.float32), K,
                           normals=np.broadcast_to(n, (30, 40, 3)))
    ok[:, :20, 5] = False
    P, M = extract_patches(ch, [[19.5, 15.0, 16.0, 16.0, 0.3]], size=16, valid=ok)
    np.testing.assert_array_equal(M[0, 4], M[0, 5])
    # theta = 0.3 tilts the boundary x = 19.5 across the patch: the outer quarters are surely left / right
    assert M[0, 6].all() and not M[0, 4, :, :4].any() and M[0, 4, :, 12:].all()
    np.testing.assert_allclose(P[0, 4], 0.6 * np.cos(0.3), atol=1e-5)   # valid and filled alike
    np.testing.assert_allclose(P[0, 5], 0.6 * np.sin(0.3), atol=1e-5)


def test_normals_of_a_tilted_plane_from_depth():
    """The same through surface_normals: a plane tilted about the camera Y axis, receding to the right (depth
    growing with x), faces the camera from the right: its normal has a positive X component.  Through a
    theta = 0 rectangle that is the opening component; through theta = pi/2 it moves to the jaw component
    (sin(pi/2) times X), and the opening one is near 0."""
    v, u = np.mgrid[0:60, 0:80].astype(np.float32)
    depth = (0.6 + 0.002 * u).astype(np.float32)
    ch, ok = lenz_channels(np.zeros((60, 80, 3), np.uint8), depth, K)
    nx = ch[30, 40, 4]
    assert nx > 0.2
    P, M = extract_patches(ch, [[40.0, 30.0, 16.0, 16.0, 0.0], [40.0, 30.0, 16.0, 16.0, np.pi / 2]], size=8,
                           valid=ok)
    assert M[:, 4:].all()
    np.testing.assert_allclose(P[0, 4], nx, atol=0.02)
    np.testing.assert_allclose(P[1, 5], nx, atol=0.02)
    np.testing.assert_allclose(P[1, 4], 0.0, atol=0.02)


def test_antialiasing_averages_fine_stripes():
    """Stripes of period 2 px under a rectangle 96 px wide, size 24 (f = 4): each patch pixel covers two
    periods, so the anti-aliased patch is nearly flat at the mean 0.5; plain bilinear sampling (every 4th
    pixel) keeps hitting the same phase and reads 0 or 1."""
    ch = np.zeros((60, 140, 1), np.float32)
    ch[:, 1::2] = 1.0
    g = [[70.0, 30.0, 96.0, 48.0, 0.0]]
    P, M = extract_patches(ch, g, size=24, kind="generic")
    Q, N = extract_patches(ch, g, size=24, kind="generic", antialias=False)
    inside = M[0, 0] & N[0, 0]
    assert np.abs(P[0, 0][inside] - 0.5).max() < 0.05
    assert np.abs(Q[0, 0][inside] - 0.5).min() > 0.4


def test_matches_one_warp_affine_per_rectangle():
    """Without anti-aliasing the valid entries equal cv2.warpAffine's with the same patch-to-image map."""
    img = _smooth(seed=4)
    rng = np.random.default_rng(4)
    g = np.column_stack([rng.uniform(20, 70, 40), rng.uniform(20, 50, 40), rng.uniform(5, 50, 40),
                         rng.uniform(5, 30, 40), rng.uniform(-4, 4, 40)])
    P, M = extract_patches(img, g, size=16, kind="generic", antialias=False)
    for i in range(len(g)):
        ref = _naive(img, g[i], 16)
        np.testing.assert_allclose(P[i][M[i]], ref[M[i]], atol=2e-3)


# --------------------------------------------------------------------------
# properties and bad input


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40), size=st.sampled_from([4, 9, 24]))
def test_random_grasps_shapes_masks_and_batch_independence(seed, n, size):
    """On a real synthetic scene: shapes (N, 7, S, S), bool masks, finite values, every masked entry either 0
    (padding) or its channel's mean valid value in the patch (a filled hole), and each patch equals the
    patch extracted alone (nothing depends on the batch or its order)."""
    s = render_scene(seed % 7)
    ch, ok = lenz_channels(s["rgb"], s["depth"], s["K"])
    rng = np.random.default_rng(seed)
    H, W = s["depth"].shape
    g = np.column_stack([rng.uniform(0, W, n), rng.uniform(0, H, n), rng.uniform(2, 120, n),
                         rng.uniform(2, 60, n), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    P, M = extract_patches(ch, g, size=size, valid=ok, batch=7)
    assert P.shape == (n, 7, size, size) == M.shape and P.dtype == np.float32 and M.dtype == bool
    assert np.all(np.isfinite(P))
    count = M.sum(axis=(2, 3))
    mean = np.where(count > 0, (P * M).sum(axis=(2, 3)) / np.maximum(count, 1), 0.0)[:, :, None, None]
    hidden = np.broadcast_to(mean, P.shape)[~M]
    assert np.all((P[~M] == 0) | np.isclose(P[~M], hidden, rtol=1e-4, atol=1e-6))
    k = int(rng.integers(n))
    P1, M1 = extract_patches(ch, g[k], size=size, valid=ok)
    np.testing.assert_array_equal(M1[0], M[k])
    np.testing.assert_array_equal(P1[0], P[k])


def test_empty_grasps():
    P, M = extract_patches(_ramps(), np.zeros((0, 5)), size=8, kind="generic")
    assert P.shape == (0, 2, 8, 8) and M.shape == (0, 2, 8, 8)


def test_kind_auto_and_explicit():
    """7 channels default to Lenz (normals turned), 9 to Wang (normals kept); a kind that does not fit the
    channel count is an error."""
    n = np.array([0.6, 0.0, -0.8])
    ch, ok = lenz_channels(np.zeros((30, 30, 3), np.uint8), np.full((30, 30), 0.5, np.float32), K,
                           normals=np.broadcast_to(n, (30, 30, 3)))
    P, M = extract_patches(ch, [[15.0, 15.0, 10.0, 10.0, np.pi / 2]], size=8, valid=ok)
    np.testing.assert_allclose(P[0, 4:, 4, 4], [0.0, 0.6, -0.8], atol=1e-5)
    P, M = extract_patches(ch, [[15.0, 15.0, 10.0, 10.0, np.pi / 2]], size=8, valid=ok, kind="generic")
    np.testing.assert_allclose(P[0, 4:, 4, 4], n, atol=1e-5)
    with pytest.raises(ValueError, match="kind"):
        extract_patches(ch, [[15.0, 15.0, 10.0, 10.0, 0.0]], size=8, valid=ok, kind="wang")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(channels=np.zeros((10, 10))), "channels"),
        (dict(grasps=np.zeros((3, 4))), "grasps"),
        (dict(grasps=[[5.0, 5.0, 0.0, 4.0, 0.0]]), "grasps"),
        (dict(grasps=[[5.0, 5.0, np.nan, 4.0, 0.0]]), "grasps"),
        (dict(size=3), "size"),
        (dict(size=8.0), "size"),
        (dict(valid=np.ones((10, 10, 2), np.uint8)), "valid"),
        (dict(valid=np.ones((10, 9, 2), bool)), "valid"),
        (dict(normal_channels=(0, 1)), "normal_channels"),
        (dict(depth_channel=5), "depth_channel"),
        (dict(outlier_sigma=-1.0), "outlier_sigma"),
        (dict(batch=0), "batch"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    args = dict(channels=np.zeros((10, 10, 2), np.float32), grasps=[[5.0, 5.0, 4.0, 4.0, 0.0]], size=8)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        extract_patches(**args)


def test_channels_follow_the_one_depth_rule_and_name_the_argument():
    """course_lib.checks.check_depth: 0.0 is missing, NaN / negative / beyond 10 m is an error (it was read as missing)."""
    from course_lib.lenz.patches import sample_channels

    rgb = np.zeros((6, 8, 3), np.uint8)
    K = np.array([[100.0, 0, 4], [0, 100.0, 3], [0, 0, 1]])
    depth = np.full((6, 8), 0.5, np.float32)
    depth[0, 0] = 0.0
    ch, ok = lenz_channels(rgb, depth, K)
    assert not ok[0, 0, 0] and ok[1, 1, 0]
    for bad in (np.nan, -0.1, 1e30):
        d = depth.copy()
        d[2, 3] = bad
        with pytest.raises(ValueError, match="^depth: .*plausible range"):
            lenz_channels(rgb, d, K)
    with pytest.raises(ValueError, match="^K:"):
        wang_channels(rgb, depth, np.eye(2))
    with pytest.raises(ValueError, match="^rgb:"):
        lenz_channels(np.zeros((6, 8, 3), np.int32), depth, K)
    sample = {"rgb": rgb, "depth": depth, "K": K}
    for kind, fn in (("lenz", lenz_channels), ("wang", wang_channels)):
        a, b = sample_channels(sample, kind), fn(rgb, depth, K)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    with pytest.raises(ValueError, match="sample: has no 'K'"):
        sample_channels({"rgb": rgb, "depth": depth})
    with pytest.raises(ValueError, match="kind"):
        sample_channels(sample, "rgbd")
    with pytest.raises(ValueError, match="^batch:"):
        extract_patches(ch, [[4.0, 3.0, 4.0, 2.0, 0.0]], size=8, valid=ok, batch=0)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), kind=st.sampled_from(["lenz", "wang"]))
def test_prepared_source_gives_byte_identical_patches(seed, kind):
    """prepare_patch_source does the per-image work once; extract_patches on it equals extract_patches on
    the arrays, call after call (its blurred levels are cached between calls), for any rectangles and
    settings, including depth holes and the two outlier passes."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (60, 80, 3)).astype(np.uint8)
    depth = (0.7 + 0.05 * rng.random((60, 80))).astype(np.float32)
    depth[rng.random((60, 80)) < 0.1] = 0.0
    depth[rng.integers(0, 60, 5), rng.integers(0, 80, 5)] = 2.5
    fn = lenz_channels if kind == "lenz" else wang_channels
    ch, ok = fn(rgb, depth, K, normals=np.zeros((60, 80, 3)) + [0.1, 0.0, -0.99])
    src = prepare_patch_source(ch, ok)
    for call in range(3):
        g = np.column_stack([rng.uniform(0, 80, 20), rng.uniform(0, 60, 20), rng.uniform(4, 70, 20),
                             rng.uniform(3, 35, 20), rng.uniform(-np.pi, np.pi, 20)])
        kw = dict(size=int(rng.choice([8, 24])), antialias=bool(call != 1), outlier_passes=int(rng.choice([1, 2])))
        P, M = extract_patches(ch, g, valid=ok, **kw)
        Q, N = extract_patches(src, g, **kw)
        assert np.array_equal(P, Q) and np.array_equal(M, N)
    with pytest.raises(ValueError, match="^valid: a PatchSource"):
        extract_patches(src, g, valid=ok)
