"""Tests for course_lib.segmentation.ransac: fit_plane_ransac (numpy and Open3D), ransac_iterations, and the readable
step-by-step RANSAC (ransac_trace and its steps), held to the fast fit: the same draws for the same seed, so the
trace's best hypothesis refitted is fit_plane_ransac's plane, and the same inliers for a given hypothesis."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.segmentation.geometry import backproject
from course_lib.segmentation.ransac import (RansacStep, _refit, fit_plane_ransac, least_squares_plane, plane_angle_deg,
                                            plane_from_points, ransac_iterations, ransac_trace, refit_plane,
                                            signed_distance)


def _angle_deg(a, b):
    """Angle between the normals of planes a and b (either sign), degrees."""
    a, b = np.asarray(a[:3], float), np.asarray(b[:3], float)
    return float(np.degrees(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), 0, 1))))


def _frame(normal):
    """Two unit vectors spanning the plane at right angles to ``normal``."""
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)


def _cloud(normal, d, n_plane, n_out, noise_m, rng, lo=0.03, hi=0.15):
    """n_plane points on n . X + d = 0 (Gaussian noise noise_m along the normal) in a 0.6 m square
    around the foot of the camera's perpendicular, and n_out outliers in three boxes lo..hi above it
    (on the camera's side).  Returns (points (N, 3), is_plane (N,) bool)."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    foot = -d * normal
    e1, e2 = _frame(normal)
    s = rng.uniform(-0.3, 0.3, (n_plane, 2))
    plane = foot + s[:, :1] * e1 + s[:, 1:] * e2 + rng.normal(0, noise_m, (n_plane, 1)) * normal
    centres = rng.uniform(-0.2, 0.2, (3, 2))
    box = rng.integers(0, 3, n_out)
    t = centres[box] + rng.uniform(-0.08, 0.08, (n_out, 2))
    up = rng.uniform(lo, hi, (n_out, 1))
    clutter = foot + t[:, :1] * e1 + t[:, 1:] * e2 + up * normal
    pts = np.r_[plane, clutter]
    return pts, np.r_[np.ones(n_plane, bool), np.zeros(n_out, bool)]


def _scene(seed, tilt):
    s = render_scene(seed, tilt_deg=tilt, n_objects=(2, 4), families=["box", "can", "book", "tape"],
                     shape=(130, 173))
    return backproject(s["depth"], s["K"]), np.array(s["meta"]["table_plane"]), s


# --------------------------------------------------------------------------
# accuracy


@pytest.mark.parametrize("seed, tilt", [(0, 0.0), (1, 3.0), (2, 6.0), (3, 10.0), (4, 10.0)])
def test_table_of_render_scene(seed, tilt):
    """On noisy render_scene depth, camera tilted 0-10 deg, the fitted plane is meta['table_plane']:
    normal within 0.5 deg, offset within 3 mm, normal toward the camera (d > 0, same sign as the
    truth), and the inliers are (99%) table pixels."""
    P, truth, s = _scene(seed, tilt)
    plane, inliers = fit_plane_ransac(P)
    assert plane.shape == (4,) and plane.dtype == np.float64
    assert _angle_deg(plane, truth) < 0.5
    assert plane[:3] @ truth[:3] > 0 and plane[3] > 0
    assert abs(plane[3] - truth[3]) < 0.003
    assert np.isclose(np.linalg.norm(plane[:3]), 1.0)
    assert inliers.shape == P.shape[:2]
    assert np.mean(s["instances"][inliers] == 0) > 0.99


@pytest.mark.parametrize("backend", ["numpy", "open3d"])
def test_more_than_half_outliers(backend):
    """A tilted plane holding 40% of the points, 60% scattered in boxes 3-15 cm above it: the fit
    finds the plane (normal within 0.5 deg) and its inliers are the plane points (recall 99%,
    precision 99%)."""
    rng = np.random.default_rng(11)
    normal = np.array([0.15, -0.2, -1.0])
    normal /= np.linalg.norm(normal)
    pts, on = _cloud(normal, 0.7, 8000, 12000, 0.002, rng)
    plane, inliers = fit_plane_ransac(pts, backend=backend)
    assert _angle_deg(plane, normal) < 0.5
    assert abs(plane[3] - 0.7) < 0.002
    assert np.mean(inliers[on]) > 0.99 and np.mean(on[inliers]) > 0.99


def test_render_scene_with_sixty_percent_clutter():
    """render_scene's table points plus as many again and a half of clutter points above it (60% of
    the cloud off the plane): the table is still found within 0.5 deg."""
    P, truth, _ = _scene(5, 8.0)
    pts = P.reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 2])]
    rng = np.random.default_rng(5)
    clutter, _ = _cloud(truth[:3], truth[3], 0, int(1.5 * len(pts)), 0.0, rng)
    plane, inliers = fit_plane_ransac(np.r_[pts, clutter])
    assert _angle_deg(plane, truth) < 0.5
    assert inliers[len(pts):].mean() < 0.01


def test_missing_depth_never_gives_nan():
    """A depth image with 40% of readings 0.0 (missing), and a point map with a block of NaN points
    besides: a finite plane, the inlier mask (H, W) with False at every missing pixel.  (NaN *depth*
    is refused by backproject, checks.check_depth's rule; a point map may carry NaN points.)  A point
    map with only two valid points: ValueError naming points."""
    s = render_scene(6, tilt_deg=5.0, n_objects=2, shape=(130, 173))
    depth = s["depth"].copy()
    depth[np.random.default_rng(0).random(depth.shape) < 0.4] = 0.0
    P = backproject(depth, s["K"])
    P[10:40, 20:60] = np.nan
    plane, inliers = fit_plane_ransac(P)
    assert np.all(np.isfinite(plane))
    assert not inliers[~np.isfinite(P[..., 2])].any()
    assert _angle_deg(plane, s["meta"]["table_plane"]) < 0.5
    few = np.full((5, 5, 3), np.nan)
    few[0, 0], few[1, 1] = [0, 0, 1], [0, 1, 1]
    with pytest.raises(ValueError, match="points.*at least 3"):
        fit_plane_ransac(few)


def test_collinear_points_raise():
    """Points on one line define no plane: every sample is degenerate, ValueError naming points."""
    t = np.linspace(0, 1, 50)[:, None]
    with pytest.raises(ValueError, match="points.*collinear"):
        fit_plane_ransac(t * np.array([[1.0, 2.0, 3.0]]), iterations=50)


# --------------------------------------------------------------------------
# the two backends


@pytest.mark.requires_open3d
@pytest.mark.parametrize("seed, tilt", [(1, 2.0), (3, 10.0)])
def test_numpy_and_open3d_agree(seed, tilt):
    """Open3D's segment_plane, same threshold, cap and probability: normals within 0.5 deg of each
    other, the same label on 99% of the valid points, inlier sets with Jaccard index >= 0.99."""
    P, truth, _ = _scene(seed, tilt)
    ours, a = fit_plane_ransac(P, backend="numpy")
    theirs, b = fit_plane_ransac(P, backend="open3d")
    assert _angle_deg(ours, theirs) < 0.5
    assert ours[:3] @ theirs[:3] > 0 and theirs[3] > 0  # one orientation convention
    valid = np.isfinite(P[..., 2])
    assert b.shape == a.shape and not b[~valid].any()
    assert np.mean(a[valid] == b[valid]) >= 0.99
    assert (a & b).sum() / (a | b).sum() >= 0.99


@pytest.mark.parametrize("backend", ["numpy", "open3d"])
def test_same_seed_same_result(backend):
    """Two fits with one seed are identical, plane and inliers, for both backends."""
    rng = np.random.default_rng(3)
    pts, _ = _cloud([0.1, 0.05, -1.0], 0.6, 3000, 3000, 0.003, rng)
    p1, m1 = fit_plane_ransac(pts, seed=7, backend=backend)
    p2, m2 = fit_plane_ransac(pts, seed=7, backend=backend)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(m1, m2)


@pytest.mark.requires_open3d
def test_open3d_seed_holds_with_many_threads_and_keeps_the_callers_limit():
    """Open3D's workers share one generator, so with several threads one seed gave different
    planes on a busy machine; the backend runs segment_plane on one thread and puts the caller's
    thread limit back afterwards."""
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(3)
    pts, _ = _cloud([0.1, 0.05, -1.0], 0.6, 3000, 3000, 0.003, rng)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    before = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(8)  # as many workers as Open3D allows here: the draws interleave
    limit = o3d.utility.get_max_threads()  # Open3D caps the limit at the cores it sees
    try:
        planes = [fit_plane_ransac(pts, seed=7, backend="open3d")[0] for _ in range(20)]
        assert o3d.utility.get_max_threads() == limit
    finally:
        o3d.utility.set_max_threads(before)
        for proc in busy:  # two busy processes make the workers' turns uneven, as under CI's load
            proc.kill()
            proc.wait()
    for p in planes[1:]:
        np.testing.assert_array_equal(planes[0], p)


def test_seed_changes_the_samples_not_the_answer():
    """Different seeds draw different hypotheses (the numpy fits differ in the last digits) but find
    the same plane within 0.1 deg; a numpy Generator is accepted as the seed."""
    rng = np.random.default_rng(4)
    pts, _ = _cloud([0.0, 0.2, -1.0], 0.8, 3000, 2000, 0.003, rng)
    planes = [fit_plane_ransac(pts, seed=s)[0] for s in (0, 1, np.random.default_rng(2))]
    assert max(_angle_deg(planes[0], p) for p in planes[1:]) < 0.1


def test_invariant_to_point_order():
    """Shuffled points (same seed, so other samples): the same plane within 0.05 deg, and the same
    inliers, point for point, on 99.9% of the points."""
    rng = np.random.default_rng(5)
    pts, _ = _cloud([0.2, 0.0, -1.0], 0.5, 4000, 3000, 0.002, rng)
    perm = rng.permutation(len(pts))
    p1, m1 = fit_plane_ransac(pts)
    p2, m2 = fit_plane_ransac(pts[perm])
    assert _angle_deg(p1, p2) < 0.05
    assert np.mean(m1[perm] == m2) > 0.999


# --------------------------------------------------------------------------
# adaptive stopping


def test_stops_early_without_outliers():
    """All points on the plane: after the first batch (16 hypotheses) the best ratio is ~1, so the
    stopping rule needs ~1 sample and the search stops far below the cap of 10000."""
    rng = np.random.default_rng(6)
    pts, _ = _cloud([0.0, 0.0, -1.0], 0.6, 5000, 0, 0.001, rng)
    plane, inliers, info = fit_plane_ransac(pts, iterations=10_000, return_info=True)
    assert info["iterations"] == 16
    assert info["needed"] <= 2 and info["inlier_ratio"] > 0.999 and info["backend"] == "numpy"
    assert inliers.all()


def test_iterations_cap_and_the_rule():
    """40% of the points on the plane: with a cap of 20 exactly 20 hypotheses are drawn.  Without a
    cap the rule asks for about ransac_iterations(0.6, 0.999) = 105 (the best plane holds the 40%),
    and the search stops there: at least that many drawn, fewer than one more batch (256) past it."""
    rng = np.random.default_rng(7)
    pts, _ = _cloud([0.0, 0.1, -1.0], 0.6, 4000, 6000, 0.002, rng)
    _, _, capped = fit_plane_ransac(pts, iterations=20, return_info=True)
    assert capped["iterations"] == 20
    _, _, free = fit_plane_ransac(pts, iterations=100_000, probability=0.999, return_info=True)
    assert 100 <= free["needed"] <= 110
    assert free["needed"] <= free["iterations"] < free["needed"] + 256


def test_ransac_iterations_golden_values():
    """N = log(1 - p) / log(1 - (1 - e)^s), rounded up: e = 0.5, p = 0.99, s = 3:
    log(0.01) / log(7/8) = 34.49 -> 35; e = 0.6, p = 0.999: log(0.001) / log(1 - 0.064) = 104.5 -> 105;
    s = 1, e = 0.5, p = 0.75: log(0.25) / log(0.5) = 2 exactly; no outliers: 1; all outliers: inf."""
    assert ransac_iterations(0.5, 0.99) == 35
    assert ransac_iterations(0.6, 0.999) == 105
    assert ransac_iterations(0.5, 0.75, sample_size=1) == 2
    assert ransac_iterations(0.0) == 1 and ransac_iterations(1.0) == np.inf
    np.testing.assert_array_equal(ransac_iterations(np.array([0.5, 0.0]), 0.99), [35, 1])


@settings(max_examples=30, deadline=None)
@given(e1=st.floats(0, 0.95), e2=st.floats(0, 0.95), p=st.floats(0.5, 0.9999))
def test_ransac_iterations_grows_with_outliers(e1, e2, p):
    """More outliers never need fewer samples, and N samples do reach the probability p."""
    lo, hi = sorted((e1, e2))
    assert ransac_iterations(lo, p) <= ransac_iterations(hi, p)
    n = ransac_iterations(hi, p)
    assert 1 - (1 - (1 - hi) ** 3) ** n >= p - 1e-9


# --------------------------------------------------------------------------
# property: a random plane is recovered


@settings(max_examples=15, deadline=None)
@given(tilt=st.floats(0, 60), azimuth=st.floats(0, 2 * np.pi), d=st.floats(0.3, 2.0),
       outliers=st.floats(0, 0.5), noise=st.floats(0, 0.001), seed=st.integers(0, 2**31))
def test_recovers_random_planes(tilt, azimuth, d, outliers, noise, seed):
    """Random planes tilted up to 60 deg, 0.3-2 m away, noise <= threshold / 10 and up to 50%
    clutter: the normal within 0.3 deg, the offset within 1 mm, pointing toward the camera."""
    t = np.radians(tilt)
    normal = np.array([np.sin(t) * np.cos(azimuth), np.sin(t) * np.sin(azimuth), -np.cos(t)])
    n_out = int(3000 * outliers)
    pts, on = _cloud(normal, d, 3000 - n_out, n_out, noise, np.random.default_rng(seed))
    plane, inliers = fit_plane_ransac(pts, threshold_m=0.01, seed=seed % 1000)
    assert _angle_deg(plane, normal) < 0.3
    assert plane[:3] @ normal > 0 and abs(plane[3] - d) < 0.001
    assert inliers[on].all()


# --------------------------------------------------------------------------
# arguments


def test_point_list_and_point_map_shapes():
    """(N, 3) gives an (N,) mask; the same points as an (H, W, 3) map give (H, W); float32 works."""
    rng = np.random.default_rng(8)
    pts, _ = _cloud([0.0, 0.0, -1.0], 0.6, 600, 0, 0.001, rng)
    plane, m = fit_plane_ransac(pts.astype(np.float32))
    assert m.shape == (600,) and m.dtype == bool
    plane2, m2 = fit_plane_ransac(pts.reshape(20, 30, 3))
    assert m2.shape == (20, 30)
    assert _angle_deg(plane, plane2) < 0.01


@pytest.mark.parametrize("kwargs, name", [
    (dict(points=np.zeros((10, 2))), "points"),
    (dict(points=np.zeros((2, 2, 2, 3))), "points"),
    (dict(threshold_m=0.0), "threshold_m"),
    (dict(threshold_m=np.nan), "threshold_m"),
    (dict(iterations=0), "iterations"),
    (dict(iterations=2.5), "iterations"),
    (dict(probability=1.0), "probability"),
    (dict(batch=0), "batch"),
    (dict(backend="pcl"), "backend"),
    (dict(backend="open3d", seed=-1), "seed"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    pts = np.random.default_rng(0).normal(size=(50, 3))
    kwargs = {"points": pts, **kwargs}
    with pytest.raises(ValueError, match=name):
        fit_plane_ransac(**kwargs)


def test_ransac_iterations_bad_arguments():
    with pytest.raises(ValueError, match="outlier_ratio"):
        ransac_iterations(1.5)
    with pytest.raises(ValueError, match="probability"):
        ransac_iterations(0.5, 0.0)
    with pytest.raises(ValueError, match="sample_size"):
        ransac_iterations(0.5, 0.9, sample_size=0)


# ----------------------------------------------------------------------------- the readable RANSAC, step by step
# (segmentation.ransac's ransac_trace and its steps; the tests tie them to fit_plane_ransac)

Z1 = [0.0, 0.0, -1.0, 1.0]  # the plane Z = 1, normal toward the camera


def _trace_cloud(seed: int, n_table: int = 1500, n_clutter: int = 500, noise_m: float = 0.0):
    """A tilted table plane with uniform clutter above it; returns (points (N, 3), true plane)."""
    rng = np.random.default_rng(seed)
    tilt = rng.uniform(-0.2, 0.2, 2)
    normal = np.array([tilt[0], tilt[1], -1.0])
    normal /= np.linalg.norm(normal)
    d = rng.uniform(0.5, 1.0)
    xy = rng.uniform(-0.4, 0.4, (n_table, 2))
    z = -(normal[0] * xy[:, 0] + normal[1] * xy[:, 1] + d) / normal[2]
    table = np.c_[xy, z] + rng.normal(0, noise_m, (n_table, 3))
    clutter = np.c_[rng.uniform(-0.4, 0.4, (n_clutter, 2)), rng.uniform(0.2, d - 0.05, n_clutter)]
    pts = np.r_[table, clutter]
    return pts[rng.permutation(len(pts))], np.append(normal, d)



@pytest.fixture(scope="module")
def tiny_sample():
    from course_lib import datasets

    return datasets.load("tiny")[0]


# ----------------------------------------------------------------------------- the three steps


def test_plane_from_points_golden_and_orientation():
    """Points (0,0,1), (1,0,1), (0,1,1): edges (1,0,0) and (0,1,0), cross product (0,0,1), so the
    plane Z - 1 = 0; turned toward the camera (d > 0) it is [0, 0, -1, 1]."""
    assert np.allclose(plane_from_points([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0]]), Z1)
    # the order of the points flips the cross product, not the answer
    assert np.allclose(plane_from_points([[0, 1, 1.0], [1, 0, 1.0], [0, 0, 1.0]]), Z1)


def test_plane_from_points_degenerate_is_none_and_bad_shape_raises():
    assert plane_from_points([[0, 0, 1.0], [1, 1, 1.0], [2, 2, 1.0]]) is None  # collinear
    assert plane_from_points([[0, 0, 1.0], [0, 0, 1.0], [1, 0, 1.0]]) is None  # a repeated point
    with pytest.raises(ValueError, match="p:"):
        plane_from_points([[0, 0, 1.0], [1, 0, 1.0]])
    with pytest.raises(ValueError, match="p:"):
        plane_from_points([[0, 0, np.nan], [1, 0, 1.0], [0, 1, 1.0]])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=9, max_size=9), st.floats(0.3, 2.0))
def test_plane_from_points_passes_through_its_points(coords, shift):
    p = np.array(coords).reshape(3, 3) + [0, 0, shift]
    plane = plane_from_points(p)
    e1, e2 = p[1] - p[0], p[2] - p[0]
    if np.linalg.norm(np.cross(e1, e2)) <= 1e-6 * np.linalg.norm(e1) * np.linalg.norm(e2):
        assert plane is None
        return
    assert plane is not None and np.isclose(np.linalg.norm(plane[:3]), 1.0) and plane[3] >= 0
    assert np.allclose(p @ plane[:3] + plane[3], 0.0, atol=1e-9)


def test_signed_distance_golden_nan_and_bad_plane():
    """Z = 0.7 is 0.3 m in front of the plane Z = 1 (the camera's side): +0.3; Z = 1.2 is behind: -0.2."""
    d = signed_distance([[0, 0, 0.7], [5, -3, 1.2], [np.nan, 0, 1]], [0, 0, -2.0, 2.0])  # any scale
    assert np.allclose(d[:2], [0.3, -0.2]) and np.isnan(d[2])
    with pytest.raises(ValueError, match="plane"):
        signed_distance([[0, 0, 1.0]], [0, 0, 0, 1.0])
    with pytest.raises(ValueError, match="points"):
        signed_distance([[0, 0]], Z1)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_least_squares_plane_recovers_an_exact_plane(seed):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    d = rng.uniform(0.2, 2.0)
    # points on the plane: the foot -d n plus in-plane offsets
    basis = np.linalg.svd(n[None, :])[2][1:]
    pts = -d * n + rng.uniform(-1, 1, (50, 2)) @ basis
    plane = least_squares_plane(pts)
    assert plane_angle_deg(plane, n) < 1e-6
    assert np.allclose(pts @ plane[:3] + plane[3], 0.0, atol=1e-9) and plane[3] > 0


def test_least_squares_plane_needs_three_points():
    with pytest.raises(ValueError, match="at least 3"):
        least_squares_plane([[0, 0, 1.0], [1, 0, 1.0], [np.nan, 0, 1.0]])


def test_refit_plane_beats_a_tilted_hypothesis_and_reselects():
    pts, truth = _trace_cloud(4, noise_m=0.002)
    c, s = np.cos(np.radians(1.0)), np.sin(np.radians(1.0))
    n = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ truth[:3]  # the normal turned by 1 deg about X
    tilted = np.append(n, truth[3] * (n @ truth[:3]))  # through the foot of the camera, -d n
    refit, inl = refit_plane(pts, tilted, 0.01)
    assert plane_angle_deg(refit, truth) < 0.2 < plane_angle_deg(tilted, truth)
    assert np.array_equal(inl, np.abs(signed_distance(pts, refit)) < 0.01)
    with pytest.raises(ValueError, match="a refit needs at least 3"):
        refit_plane(pts, [0, 0, -1, 5.0], 0.01)  # a plane far behind everything


def test_plane_angle_deg_ignores_sign_and_offset():
    assert plane_angle_deg([0, 0, 1, 5], [0, 0, -1, 0.1]) == pytest.approx(0.0, abs=1e-9)
    assert plane_angle_deg([1, 0, 0], [0, 3, 0]) == pytest.approx(90.0)
    assert plane_angle_deg([1, 1, 0], [1, 0, 0]) == pytest.approx(45.0)
    with pytest.raises(ValueError, match="b:"):
        plane_angle_deg([1, 0, 0], [0, 0, 0])


# ----------------------------------------------------------------------------- the trace


def test_trace_records_are_consistent():
    pts, _ = _trace_cloud(1, noise_m=0.001)
    trace = ransac_trace(pts, threshold_m=0.01, iterations=25, seed=3)
    assert [s.iteration for s in trace] == list(range(1, 26))
    n = len(pts)
    best = 0
    for s in trace:
        assert s.n_points == n and s.sample.shape == (3,)
        # the count is the hypothesis's inliers among all the points
        assert s.n_inliers == np.count_nonzero(np.abs(signed_distance(pts, s.plane)) < 0.01)
        best = max(best, s.n_inliers)
        assert s.best_inliers == best and 1 <= s.best_iteration <= s.iteration
        assert trace[s.best_iteration - 1].n_inliers == best
        assert np.array_equal(trace[s.best_iteration - 1].plane, s.best_plane)
        assert s.needed == ransac_iterations(1 - best / n, 0.999)


def test_trace_is_deterministic_and_depends_on_seed():
    pts, _ = _trace_cloud(2)
    a = ransac_trace(pts, 0.01, 10, seed=5)
    b = ransac_trace(pts, 0.01, 10, seed=np.random.default_rng(5))
    c = ransac_trace(pts, 0.01, 10, seed=6)
    assert all(np.array_equal(x.sample, y.sample) for x, y in zip(a, b))
    assert not all(np.array_equal(x.sample, y.sample) for x, y in zip(a, c))


def test_trace_samples_index_valid_pixels_of_a_point_map():
    """On a point map, samples are flat pixel indices; pixels without depth are never drawn."""
    P = np.dstack([*np.meshgrid(np.arange(8.0), np.arange(5.0)), np.ones((5, 8))])
    P[:, :4] = np.nan  # the left half has no depth
    trace = ransac_trace(P, 0.01, 30, seed=0)
    rows, cols = np.unravel_index(np.concatenate([s.sample for s in trace]), (5, 8))
    assert cols.min() >= 4 and trace[0].n_points == 20
    assert trace[-1].best_inliers == 20  # every valid point is on Z = 1


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.005, 0.01, 0.02]))
def test_trace_refit_agrees_with_fit_plane_ransac(seed, threshold):
    """With the same seed, the trace draws what fit_plane_ransac draws, so after as many hypotheses
    its best plane, refitted, is fit_plane_ransac's plane (up to float32 scoring ties: within 1 deg)."""
    pts, truth = _trace_cloud(seed, noise_m=0.002)
    plane, inl, info = fit_plane_ransac(pts, threshold_m=threshold, seed=seed, return_info=True)
    trace = ransac_trace(pts, threshold_m=threshold, iterations=info["iterations"], seed=seed)
    refit, refit_inl = refit_plane(pts, trace[-1].best_plane, threshold)
    assert plane_angle_deg(refit, plane) < 1.0
    assert plane_angle_deg(refit, truth) < 1.0
    assert all(a.best_inliers <= b.best_inliers for a, b in zip(trace, trace[1:]))


def test_trace_on_the_tiny_set_is_fit_plane_ransac_exactly(tiny_sample):
    P = backproject(tiny_sample["depth"], tiny_sample["K"])
    plane, inl, info = fit_plane_ransac(P, threshold_m=0.01, seed=0, return_info=True)
    trace = ransac_trace(P, threshold_m=0.01, iterations=info["iterations"], seed=0)
    refit, refit_inl = refit_plane(P, trace[-1].best_plane, 0.01)
    assert plane_angle_deg(refit, plane) < 1e-6 and np.array_equal(refit_inl, inl)


def test_trace_noise_free_finds_the_exact_plane():
    pts, truth = _trace_cloud(7, n_table=600, n_clutter=400)
    trace = ransac_trace(pts, 0.001, iterations=60, seed=0)
    assert trace[-1].best_inliers >= 600 and plane_angle_deg(trace[-1].best_plane, truth) < 1e-6
    assert abs(trace[-1].best_plane[3] - truth[3]) < 1e-9


def test_trace_stop_early_stops_at_the_stopping_rule():
    pts, _ = _trace_cloud(3)
    full = ransac_trace(pts, 0.01, 200, seed=1)
    early = ransac_trace(pts, 0.01, 200, seed=1, stop_early=True)
    stop = next(s.iteration for s in full if s.iteration >= s.needed)
    assert len(early) == stop < 200
    assert all(np.array_equal(a.sample, b.sample) for a, b in zip(early, full))


def test_trace_collinear_points_give_no_plane():
    line = np.c_[np.linspace(0, 1, 20), np.zeros(20), np.ones(20)]
    trace = ransac_trace(line, 0.01, 5)
    assert all(s.plane is None and s.best_plane is None and s.n_inliers == 0 for s in trace)
    assert trace[-1].needed == np.inf


@pytest.mark.parametrize("kw, name", [
    (dict(threshold_m=0.0), "threshold_m"), (dict(iterations=0), "iterations"), (dict(iterations=2.5), "iterations"),
    (dict(probability=1.0), "probability"),
])
def test_trace_bad_arguments(kw, name):
    pts, _ = _trace_cloud(0, 50, 10)
    args = dict(threshold_m=0.01, iterations=5) | kw
    with pytest.raises(ValueError, match=name):
        ransac_trace(pts, **args)


def test_trace_bad_points():
    with pytest.raises(ValueError, match="points"):
        ransac_trace(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="at least 3 valid"):
        ransac_trace(np.array([[0, 0, 1.0], [1, 0, 1.0], [np.nan, 0, 0]]))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), threshold=st.sampled_from([0.003, 0.01, 0.03]))
def test_readable_refit_selects_the_fast_fits_inliers_for_a_hypothesis(seed, threshold):
    """For one hypothesis, the readable refit (refit_plane) and the fast fit's last step (_refit) keep the same
    inliers and the same plane (up to the normal's sign, which fit_plane_ransac orients afterwards)."""
    pts, _ = _trace_cloud(seed, 400, 200, noise_m=0.003)
    hypothesis = plane_from_points(pts[:3])
    if hypothesis is None or np.count_nonzero(np.abs(signed_distance(pts, hypothesis)) < threshold) < 3:
        return
    plane, inliers = refit_plane(pts, hypothesis, threshold)
    fast_plane, fast_inliers = _refit(pts, hypothesis, threshold)
    fast_plane = -fast_plane if fast_plane[3] < 0 else fast_plane
    assert np.array_equal(inliers, fast_inliers)
    assert np.allclose(plane, fast_plane, atol=1e-9)


# ----------------------------------------------------------------------------- from the mutation run (issue 9, 4b)


def _grid_with_threshold_points():
    """25 points on Z = 1 (a 5 x 5 grid, x, y in {-2..2} m) and 2 points exactly 0.25 m off it, at
    (0.5, 0.5, 1.25) and (-0.5, -0.5, 0.75).  Every coordinate is a binary fraction, so the distances
    0.25 are exact in float64 and float32, and the centroid is exactly (0, 0, 1)."""
    g = np.arange(-2.0, 3.0)
    grid = np.c_[np.repeat(g, 5), np.tile(g, 5), np.ones(25)]
    return np.r_[grid, [[0.5, 0.5, 1.25], [-0.5, -0.5, 0.75]]]


def test_a_point_exactly_at_the_threshold_is_not_an_inlier():
    """Inlier means |distance| < threshold_m, strictly: with threshold_m = 0.25 the two points at
    exactly 0.25 m are out, in the search's count, the refit's selection and the final mask.  So the
    plane is exactly Z = 1 ([0, 0, -1, 1]; the 25 grid points refitted, not pulled 0.25/27 m by the
    two), the inliers are the 25 grid points, and the stopping rule saw the best ratio w = 25/27:
    needed = ceil(log(1 - 0.99) / log(1 - (25/27)^3)) = ceil(-4.6052 / log(0.20617)) = ceil(2.9164) = 3
    (probability 0.99 as passed, not the default 0.999, which would give ceil(4.3746) = 5)."""
    pts = _grid_with_threshold_points()
    plane, inl, info = fit_plane_ransac(pts, threshold_m=0.25, probability=0.99, return_info=True)
    np.testing.assert_allclose(plane, [0.0, 0.0, -1.0, 1.0], atol=1e-12)
    assert inl.tolist() == [True] * 25 + [False, False]
    assert info["needed"] == 3 and info["inlier_ratio"] == 25 / 27
    # the readable twin: the same strict test in the trace's count and in refit_plane
    trace = ransac_trace(pts, threshold_m=0.25, iterations=30, seed=0, probability=0.99)
    assert trace[-1].best_inliers == 25 and trace[-1].needed == 3
    # many hypotheses tie at 25 (every grid triple is Z = 1): the best is the first of them
    assert trace[-1].best_iteration == next(s.iteration for s in trace if s.n_inliers == 25)
    assert all(s.n_inliers == np.count_nonzero(np.abs(signed_distance(pts, s.plane)) < 0.25)
               for s in trace if s.plane is not None)
    refit, refit_inl = refit_plane(pts, Z1, 0.25)
    np.testing.assert_allclose(refit, Z1, atol=1e-12)
    assert refit_inl.tolist() == [True] * 25 + [False, False]


def test_exactly_three_points_are_enough():
    """Three valid points define one plane: (0,0,1), (1,0,1), (0,1,1) give Z = 1, [0, 0, -1, 1], all
    three inliers, from both the fast fit and the trace (a NaN row beside them is left out)."""
    three = np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0], [np.nan, 0, 1.0]])
    plane, inl = fit_plane_ransac(three)
    np.testing.assert_allclose(plane, Z1, atol=1e-12)
    assert inl.tolist() == [True, True, True, False]
    trace = ransac_trace(three, iterations=20)
    assert trace[-1].n_points == 3 and trace[-1].best_inliers == 3
    np.testing.assert_allclose(trace[-1].best_plane, Z1, atol=1e-12)
    np.testing.assert_allclose(least_squares_plane(three), Z1, atol=1e-12)
    refit, refit_inl = refit_plane(three, Z1, 0.01)  # a hypothesis with exactly 3 inliers can be refitted
    np.testing.assert_allclose(refit, Z1, atol=1e-12)
    assert refit_inl.dtype == bool and refit_inl.tolist() == [True, True, True, False]


def test_one_is_a_valid_count_for_iterations_batch_and_score_points():
    """iterations, batch and score_points must be >= 1, and 1 is allowed: one hypothesis, scored on
    one point (which is on it), so the fit is the plane through the one sample, refitted."""
    pts, _ = _trace_cloud(0, 50, 0)
    _, _, info = fit_plane_ransac(pts, iterations=1, batch=1, score_points=1, return_info=True)
    assert info["iterations"] == 1


def test_repeated_points_are_skipped_not_the_end_of_the_search():
    """60 copies of one point and 4 other points, all on Z = 1: most samples repeat a point and define
    no plane (a whole first batch of 16 can be degenerate); the search skips them and goes on until a
    sample of 3 distinct points gives Z = 1."""
    pts = np.r_[np.tile([[0.0, 0.0, 1.0]], (60, 1)), [[1, 0, 1.0], [0, 1, 1.0], [1, 1, 1.0], [-1, 0, 1.0]]]
    for seed in range(4):
        plane, inl = fit_plane_ransac(pts, seed=seed)
        np.testing.assert_allclose(plane, Z1, atol=1e-12)
        assert inl.all()


def test_scoring_on_a_subsample():
    """With more points than score_points, hypotheses are scored on score_points points drawn without
    replacement by np.random.default_rng(seed).choice(n, score_points, replace=False), first of all
    draws.  On a noise-free plane holding the first 300 of 500 points, the best hypothesis is the
    plane itself, so its score is the number of plane points in that subsample, and needed is
    ransac_iterations(1 - that / score_points)."""
    rng = np.random.default_rng(9)
    table = np.c_[rng.uniform(-1, 1, (300, 2)), np.full(300, 0.8)]
    clutter = rng.uniform([-1, -1, 0.3], [1, 1, 0.7], (200, 3))
    pts = np.r_[table, clutter]
    sub = np.random.default_rng(0).choice(500, size=100, replace=False)
    assert len(np.unique(sub)) == 100
    on_plane = int(np.count_nonzero(sub < 300))
    plane, inl, info = fit_plane_ransac(pts, threshold_m=0.001, score_points=100, seed=0, return_info=True)
    np.testing.assert_allclose(plane, [0, 0, -1, 0.8], atol=1e-9)
    assert inl.tolist() == [True] * 300 + [False] * 200
    assert info["needed"] == ransac_iterations(1 - on_plane / 100, 0.999)


def test_trace_matches_the_fast_fit_up_to_score_points_points():
    """Scoring every point draws no subsample, so with exactly score_points points the trace draws the
    fast fit's samples and its refitted best is the fast fit's answer, to the last digit."""
    pts, _ = _trace_cloud(5, 400, 200, noise_m=0.002)
    plane, inl, info = fit_plane_ransac(pts, seed=2, score_points=len(pts), return_info=True)
    trace = ransac_trace(pts, threshold_m=0.01, iterations=info["iterations"], seed=2)
    refit, refit_inl = refit_plane(pts, trace[-1].best_plane, 0.01)
    np.testing.assert_allclose(refit, plane, rtol=0, atol=1e-12)
    assert np.array_equal(refit_inl, inl)


def test_the_defaults():
    """The documented defaults: threshold_m 0.01, iterations 1000, seed 0, batch 256, score_points
    100 000: a noisy cloud of 100 001 points, 6% on the plane (the rule asks for far more than 1000
    hypotheses, so the cap binds), gives the same plane and mask as with every default spelled out."""
    rng = np.random.default_rng(10)
    pts, _ = _cloud([0.05, 0.1, -1.0], 0.7, 6001, 94_000, 0.002, rng, lo=0.02, hi=0.6)
    plane, inl, info = fit_plane_ransac(pts, return_info=True)
    assert info["iterations"] == 1000 and info["needed"] > 1000
    p2, inl2 = fit_plane_ransac(pts, threshold_m=0.01, iterations=1000, probability=0.999, seed=0,
                                batch=256, score_points=100_000)
    np.testing.assert_array_equal(plane, p2)
    np.testing.assert_array_equal(inl, inl2)


def test_the_search_stops_at_the_hypothesis_the_rule_asks_for():
    """A batch is cut short at the rule's count: 40% on the plane, the rule asks for ~105 hypotheses
    and exactly ceil(needed) are drawn, not the rest of the 16 + 32 + 64 = 112 the batches would hold."""
    rng = np.random.default_rng(7)
    pts, _ = _cloud([0.0, 0.1, -1.0], 0.6, 4000, 6000, 0.002, rng)
    _, _, info = fit_plane_ransac(pts, iterations=100_000, return_info=True)
    assert info["iterations"] == info["needed"] and 100 <= info["needed"] <= 110


@pytest.mark.parametrize("kwargs, name", [
    (dict(threshold_m=0.0), "threshold_m"), (dict(iterations=0), "iterations"), (dict(batch=0), "batch"),
    (dict(score_points=0), "score_points"), (dict(probability=0.0), "probability"),
    (dict(probability=1.0), "probability"), (dict(probability=1.5), "probability"),
])
def test_a_bad_parameter_is_named_first_even_before_the_search(kwargs, name):
    """The message starts with the argument's name, and parameters are checked before any sampling:
    on collinear points (where the search would fail with 'points: ... collinear') a bad parameter
    is still what is reported."""
    line = np.linspace(0, 1, 30)[:, None] * np.array([[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match=f"^{name}: "):
        fit_plane_ransac(line, **kwargs)


def test_bad_points_messages_name_points():
    """Points that are not numbers, or not (N, 3): the message starts with 'points' (fast fit, trace,
    signed_distance); a bad threshold for the trace starts with 'threshold_m'."""
    words = np.array([["a", "b", "c"]] * 5)
    with pytest.raises(ValueError, match="^points: expected numbers"):
        fit_plane_ransac(words)
    for call in (lambda: ransac_trace(words), lambda: signed_distance(words, Z1),
                 lambda: signed_distance([[0, 0]], Z1), lambda: ransac_trace(np.zeros((10, 2)))):
        with pytest.raises(ValueError, match="^points: "):
            call()
    for bad in (np.nan, np.inf, True):
        with pytest.raises(ValueError, match="^threshold_m"):
            ransac_trace(_grid_with_threshold_points(), threshold_m=bad)


def test_nearly_collinear_is_relative_to_both_edges_from_the_first_point():
    """(0,0,1), (1,0,1), (2,h,1): edges e1 = (1,0,0), e2 = (2,h,0) from the first point, |e1 x e2| = h,
    |e1| |e2| ~ 2, so the sample is degenerate for h <= 2e-6: h = 1.5e-6 gives None, h = 3e-6 a plane
    (Z = 1).  (Measured from the second point, the edge would be ~1 long and 1.5e-6 would pass.)"""
    assert plane_from_points([[0, 0, 1.0], [1, 0, 1.0], [2, 1.5e-6, 1.0]]) is None
    np.testing.assert_allclose(plane_from_points([[0, 0, 1.0], [1, 0, 1.0], [2, 3e-6, 1.0]]), Z1, atol=1e-12)


def test_plane_angle_deg_shapes_and_messages():
    """A (1, 4) row is a plane too (flattened); a 5-vector, a zero normal with a non-zero offset, or
    a zero vector is refused with a message starting with the argument's name, a or b."""
    assert plane_angle_deg(np.array([[0, 0, 1.0, 5]]), np.array([[0, 1.0, 0]])) == pytest.approx(90.0)
    for bad in ([1.0, 0, 0, 0, 0], [0, 0, 0, 1.0], [0, 0, 0]):
        with pytest.raises(ValueError, match="^a: "):
            plane_angle_deg(bad, Z1)
        with pytest.raises(ValueError, match="^b: "):
            plane_angle_deg(Z1, bad)


def test_trace_defaults_and_its_own_argument_checks():
    """ransac_trace's defaults are threshold_m 0.01, 20 iterations, seed 0, probability 0.999; one
    iteration is allowed.  On collinear points the search itself never fails (no step has a plane,
    best_iteration stays 0), so a bad probability or iterations is reported for what it is, and the
    message starts with the name."""
    pts, _ = _trace_cloud(6, 300, 100, noise_m=0.004)
    default = ransac_trace(pts)
    spelled = ransac_trace(pts, threshold_m=0.01, iterations=20, seed=0, probability=0.999)
    assert len(default) == 20
    assert all(np.array_equal(a.sample, b.sample) and a.n_inliers == b.n_inliers and a.needed == b.needed
               for a, b in zip(default, spelled))
    assert len(ransac_trace(pts, iterations=1)) == 1
    line = np.c_[np.linspace(0, 1, 20), np.zeros(20), np.ones(20)]
    assert [s.best_iteration for s in ransac_trace(line, 0.01, 3)] == [0, 0, 0]
    for kw, name in ((dict(probability=0.0), "probability"), (dict(probability=1.0), "probability"),
                     (dict(probability=1.5), "probability"), (dict(iterations=0), "iterations")):
        with pytest.raises(ValueError, match=f"^{name}"):
            ransac_trace(line, **kw)


def test_ties_keep_the_first_best_hypothesis_in_draw_order():
    """Two exact planes, Z = 1 and Z = 2, 12 points each: hypotheses on either tie at 12 inliers, and
    the fast fit keeps the first one drawn (as the trace does, whose best_iteration is the first
    with 12), across its batches of 16 and 32, so it returns the trace's first best, refitted."""
    g = np.c_[np.repeat(np.arange(3.0), 4), np.tile(np.arange(4.0), 3)]
    pts = np.r_[np.c_[g, np.ones(12)], np.c_[g + 0.5, np.full(12, 2.0)]]
    for seed in range(6):
        plane, _, info = fit_plane_ransac(pts, threshold_m=0.01, seed=seed, return_info=True)
        trace = ransac_trace(pts, threshold_m=0.01, iterations=info["iterations"], seed=seed)
        assert trace[-1].best_inliers == 12 and info["iterations"] > 16
        np.testing.assert_allclose(plane, refit_plane(pts, trace[-1].best_plane, 0.01)[0], atol=1e-12)


def test_ransac_iterations_refuses_what_is_not_a_ratio_probability_or_size():
    """NaN or negative outlier ratios, probability 1 (which would need infinitely many samples), a
    non-integer or boolean sample size: ValueError whose message starts with the argument's name.
    A scalar ratio gives a float, an array an array."""
    for bad in (np.nan, -0.1, [0.5, -0.1]):
        with pytest.raises(ValueError, match="^outlier_ratio: "):
            ransac_iterations(bad)
    for bad in (1.0, 1.5):
        with pytest.raises(ValueError, match="^probability: "):
            ransac_iterations(0.5, bad)
    for bad in (2.5, True):
        with pytest.raises(ValueError, match="^sample_size: "):
            ransac_iterations(0.5, 0.9, sample_size=bad)
    assert isinstance(ransac_iterations(0.5, 0.99), float) and np.ndim(ransac_iterations(0.5)) == 0
    assert ransac_iterations([0.5], 0.99).shape == (1,)


@pytest.mark.requires_open3d
def test_open3d_info_says_what_it_does_not_know():
    """Open3D does not report its hypothesis count, so info holds iterations None and needed None,
    with the inlier ratio and the backend."""
    rng = np.random.default_rng(12)
    pts, _ = _cloud([0.0, 0.0, -1.0], 0.6, 2000, 0, 0.001, rng)
    _, inl, info = fit_plane_ransac(pts, backend="open3d", return_info=True)
    assert info == dict(iterations=None, needed=None, inlier_ratio=float(inl.mean()), backend="open3d")
    assert info["inlier_ratio"] > 0.99


def test_degeneracy_is_judged_per_sample_in_a_batch():
    """Three points (0,0,1), (1,0,1), (2,3e-6,1): |e1 x e2| = 3e-6 > 1e-6 |e1| |e2| (at most 2e-6 for
    any order), so each sample of the three distinct points is a plane, judged on its own edges
    (not on the norms of the whole batch's edges, which would call every sample degenerate).  The
    fit is the plane through them, within 1e-5 of Z = 1."""
    plane, inl = fit_plane_ransac([[0, 0, 1.0], [1, 0, 1.0], [2, 3e-6, 1.0]])
    np.testing.assert_allclose(plane, Z1, atol=1e-5)
    assert inl.all()


def test_open3d_seed_and_plane_from_points_messages():
    """backend='open3d' takes a non-negative integer seed: True and 1.5 are refused by name before
    Open3D is imported.  plane_from_points' message gives the shape it got."""
    pts = np.random.default_rng(0).normal(size=(50, 3))
    for bad in (True, 1.5, -1):
        with pytest.raises(ValueError, match="^seed: "):
            fit_plane_ransac(pts, backend="open3d", seed=bad)
    with pytest.raises(ValueError, match=r"^p: .*got shape \(2, 3\)"):
        plane_from_points([[0, 0, 1.0], [1, 0, 1.0]])


# ----------------------------------------------------------------------------- mutants these tests leave alive
# mutmut 3.10 on segmentation/ransac.py (issue 9, 4b): why the survivors below are equivalent or out of reach.
# - dtype spelled out or not: astype(None) / dtype=None / no dtype where the input is already float64 or numpy
#   converts the same way (_check_points 22, _point_array 20, plane_from_points 3 5, plane_angle_deg 4 6 12 14,
#   ransac_iterations 5 7, _open3d_ransac 33 35); float64 instead of float32 scoring or float counts change no
#   count on these clouds (_count_inliers 2 5 9 11, _numpy_ransac 9 18); full_matrices=None is falsy like False
#   (_refit 13, least_squares_plane 25); replace=None is falsy like False (_numpy_ransac 12).
# - numpy reads any negative reshape size as "infer" (-2 == -1): _check_points 28, _valid_points 12,
#   least_squares_plane 8, plane_angle_deg 8 16.
# - rng.integers(n, size) draws what rng.integers(0, n, size) draws: _hypotheses 5, ransac_trace 49.
# - values nobody reads: the 4th return of _numpy_ransac (95), the trace's leading shape (_valid_points 3 4 5),
#   a fifth NaN column in the hypotheses (_hypotheses 48), isfinite of column 1 instead of 0 (a degenerate row is
#   NaN throughout; _numpy_ransac 55), float("INF") == float("inf") (ransac_trace 37).
# - starting counts: every non-degenerate hypothesis has its own 3 points as inliers, so best_count starting at
#   -2 or 1 instead of -1 or 0 changes nothing (_numpy_ransac 21, ransac_trace 33).
# - ransac_iterations' edge branches give the same numbers another way: with no outliers the formula's
#   log1p(-p) / -inf = -0 is lifted to 1 by the maximum (43 49 50 61); with all outliers log1p(-p) / -0.0 is
#   +inf anyway (63 69); np.maximum already returns a numpy scalar for a scalar input (80 81).
# - chunk sizes and batch growth only regroup the same hypotheses and points (_count_inliers 17 23,
#   _numpy_ransac 87, fit_plane_ransac 7: batch 257 by default); the rule's cut (tested) hides the difference.
# - _orient 5 (d <= 0 instead of d < 0) differs only for a plane through the camera, where "toward the camera"
#   names no side; plane_from_points 44 takes d from the second point instead of the first (the same plane up
#   to rounding: all three lie on it).
# - Open3D internals not observable from outside: its thread count (15, caught only by the threading test under
#   load), its default probability and ransac_n (24 26), the reshape/normalisation of a plane it already returns
#   as a unit (4,) float64 (31 53), the "no plane" guard segment_plane never reaches on a valid cloud (40-43,
#   48-51), and <= at the threshold (58: its refitted plane is not exact enough to put a point at 0.25 m).
# - open: _hypotheses 34 36 (the norm of e1 over the whole batch, not per sample) raise the collinearity
#   tolerance; test_degeneracy_is_judged_per_sample_in_a_batch kills the e2 versions (39 41) but not these.
