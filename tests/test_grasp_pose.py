"""Tests for course_lib.segmentation.pose: grasp_pose_3d and GraspPose."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.segmentation.geometry import surface_normals
from course_lib.segmentation.pose import GraspPose, grasp_pose_3d


def _angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _project(K, X):
    return np.array([K[0, 0] * X[0] / X[2] + K[0, 2], K[1, 1] * X[1] / X[2] + K[1, 2]])


def _image_angle(K, pose):
    """The on-screen angle (CCW, y down) of the closing axis: project position +- 1 mm of it."""
    a, b = _project(K, pose.position - 0.001 * pose.closing), _project(K, pose.position + 0.001 * pose.closing)
    return np.arctan2(-(b[1] - a[1]), b[0] - a[0])


def _mod_pi_deg(a, b):
    d = np.mod(a - b + np.pi / 2, np.pi) - np.pi / 2
    return abs(np.degrees(d))


def _box_scene(K):
    """A table at 0.60 m facing the camera, a 5 cm tall box (top at 0.55 m, rows 20-60, columns
    25-75) in the middle of an 81 x 101 image."""
    depth = np.full((81, 101), 0.60, np.float32)
    depth[20:61, 25:76] = 0.55
    return depth


K_SMALL = np.array([[300.0, 0, 50], [0, 300.0, 40], [0, 0, 1]])


def _check_frame(p: GraspPose):
    R = p.pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[:, 0], p.closing)
    np.testing.assert_allclose(R[:, 2], p.approach)
    np.testing.assert_allclose(R[:, 1], np.cross(p.approach, p.closing))
    np.testing.assert_allclose(p.pose[:3, 3], p.position)
    np.testing.assert_allclose(p.pose[3], [0, 0, 0, 1])


def test_golden_box_top():
    """Box top at Z = 0.55 m facing the camera; a rectangle at the principal point (50, 40), w = 30 px,
    theta = 0: the approach is +Z (into the box), the closing axis +X, the jaw axis approach x
    closing = Z x X = +Y; the grasp point (0, 0, 0.55); the opening 30 * 0.55 / 300 = 0.055 m; the
    pre-grasp 10 cm back along the approach at (0, 0, 0.45).  The region is the central third along
    the opening (w/3 = 10 px, so |s| <= 5) by the jaw h = 8 px (|j| <= 4): 11 x 9 = 99 pixels."""
    p = grasp_pose_3d([50, 40, 30, 8, 0.0], _box_scene(K_SMALL), K_SMALL)
    np.testing.assert_allclose(p.approach, [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(p.closing, [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(p.jaw, [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(p.position, [0, 0, 0.55], atol=1e-6)
    assert p.opening_m == pytest.approx(0.055, rel=1e-6)
    np.testing.assert_allclose(p.pregrasp[:3, 3], [0, 0, 0.45], atol=1e-6)
    np.testing.assert_allclose(p.pregrasp[:3, :3], p.pose[:3, :3])
    assert p.n_points == 99
    _check_frame(p)


@settings(max_examples=25, deadline=None)
@given(theta=st.floats(-np.pi / 2, np.pi / 2), x=st.floats(40, 60), y=st.floats(32, 48))
def test_closing_axis_follows_theta_on_a_flat_top(theta, x, y):
    """On a surface facing the camera (approach +Z) the closing axis is the image's opening direction
    itself, (cos t, -sin t, 0) in (X right, Y down), wherever the grasp point is, and it projects
    back to theta."""
    p = grasp_pose_3d([x, y, 24, 8, theta], _box_scene(K_SMALL), K_SMALL)
    np.testing.assert_allclose(p.closing, [np.cos(theta), -np.sin(theta), 0.0], atol=1e-6)
    assert _mod_pi_deg(_image_angle(K_SMALL, p), theta) < 1e-3
    _check_frame(p)


def test_table_points_are_left_out():
    """A rectangle straddling the box edge: the region's pixels on the table (0.60 m, the plane
    -Z + 0.6 = 0) are dropped, so the grasp point is on the box top (0.55 m) and n_points counts only
    the box pixels; with exclude_table=False the table pixels count too."""
    depth = _box_scene(K_SMALL)
    plane = np.array([0.0, 0.0, -1.0, 0.60])
    g = [50, 20, 30, 12, 0.0]  # centre on the top edge (row 20) of the box; jaw along y, |j| <= 6
    p = grasp_pose_3d(g, depth, K_SMALL, plane=plane)
    assert p.position[2] == pytest.approx(0.55)
    assert p.n_points == 11 * 7  # rows 20..26 of the 13 rows 14..26
    q = grasp_pose_3d(g, depth, K_SMALL, plane=plane, exclude_table=False)
    assert q.n_points == 11 * 13


def _render(seed, tilt):
    return render_scene(seed, families=["box", "book"], n_objects=1, tilt_deg=tilt)


@pytest.mark.parametrize("seed", [1, 5, 7])  # seeds whose one box or book has a positive grasp
def test_render_scene_box_top_straight_down(seed):
    """render_scene, camera straight down (tilt 0), one box or book: for its labelled grasps the
    approach is the camera's +Z axis within 5 deg (away from the camera, into the table: the
    opposite of the table normal), the grasp point's depth is the top's, camera height - object
    height (within 3 mm of noise), the opening is w Z / fx, the pre-grasp is 10 cm back (nearer the
    camera), and the closing axis projects to theta (mod pi) within 1 deg."""
    s = _render(seed, 0.0)
    table = np.array(s["meta"]["table_plane"])
    top = s["meta"]["camera_height_m"] - s["objects"][0]["height_m"]
    assert len(s["grasps"]) > 0
    for g in s["grasps"][:4]:
        p = grasp_pose_3d(g, s["depth"], s["K"], plane=table)
        assert _angle_deg(p.approach, np.array([0.0, 0.0, 1.0])) < 5
        assert _angle_deg(p.approach, -table[:3]) < 5
        assert p.position[2] == pytest.approx(top, abs=0.003)
        assert p.opening_m == pytest.approx(g[2] * p.position[2] / s["K"][0, 0], rel=1e-9)
        back = p.position - p.pregrasp[:3, 3]
        assert np.linalg.norm(back) == pytest.approx(0.10) and back[2] > 0.099
        assert _mod_pi_deg(_image_angle(s["K"], p), g[4]) < 1.0
        _check_frame(p)


@pytest.mark.parametrize("seed", [0, 1])
def test_render_scene_tilted_camera(seed):
    """Camera tilted 10 deg: the approach is still along minus the table normal within 5 deg (the
    table plane fitted by RANSAC when none is given), and the closing axis still projects to theta."""
    s = _render(seed, 10.0)
    table = np.array(s["meta"]["table_plane"])
    assert _angle_deg(np.array([0.0, 0.0, 1.0]), -table[:3]) > 9  # the camera is tilted
    for g in s["grasps"][:3]:
        p = grasp_pose_3d(g, s["depth"], s["K"])
        assert _angle_deg(p.approach, -table[:3]) < 5
        assert _mod_pi_deg(_image_angle(s["K"], p), g[4]) < 1.0


def test_given_normals_equal_computed_ones():
    """Passing surface_normals of the whole image gives the pose computed from the region's own
    normals (grasp_pose_3d computes them on a crop wide enough to be identical)."""
    s = _render(1, 6.0)
    table = np.array(s["meta"]["table_plane"])
    g = s["grasps"][0]
    a = grasp_pose_3d(g, s["depth"], s["K"], plane=table)
    b = grasp_pose_3d(g, s["depth"], s["K"], plane=table, normals=surface_normals(s["depth"], s["K"]))
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-6)


def test_thin_pen_still_gets_a_pose():
    """A pen (1-1.8 cm across, ~4-8 px from 0.7 m) is narrower than the default smoothing window's
    neighbours; the window narrows until the region has normals, and the approach is still within
    15 deg of straight down (the pen is round, its top faces the camera)."""
    s = render_scene(2, families=["pen"], n_objects=1, tilt_deg=0.0, camera_height_m=0.75)
    assert len(s["grasps"]) > 0
    p = grasp_pose_3d(s["grasps"][0], s["depth_true"], s["K"], plane=np.array(s["meta"]["table_plane"]))
    assert _angle_deg(p.approach, np.array([0.0, 0.0, 1.0])) < 15
    assert p.n_points > 0


def test_no_valid_points_raise():
    """All table, or all missing depth, in the region: ValueError saying there are no valid points."""
    depth = _box_scene(K_SMALL)
    plane = np.array([0.0, 0.0, -1.0, 0.60])
    with pytest.raises(ValueError, match="no valid depth"):
        grasp_pose_3d([10, 10, 12, 6, 0.0], depth, K_SMALL, plane=plane)  # on the table
    with pytest.raises(ValueError, match="no valid depth"):
        grasp_pose_3d([50, 40, 30, 8, 0.0], np.zeros_like(depth), K_SMALL, exclude_table=False)


@pytest.mark.parametrize("grasp, kwargs, name", [
    ([50, 40, 30, 8], {}, "grasp"),
    ([[50, 40, 30, 8, 0], [50, 40, 30, 8, 0]], {}, "grasp"),
    ([50, 40, 0, 8, 0], {}, "grasp"),
    ([500, 400, 30, 8, 0], {}, "grasp"),
    ([50, 40, 30, 8, 0], dict(plane=[0, 0, 0, 1]), "plane"),
    ([50, 40, 30, 8, 0], dict(normals=np.zeros((3, 3, 3))), "normals"),
    ([50, 40, 30, 8, 0], dict(pregrasp_m=np.inf), "pregrasp_m"),
    ([50, 40, 30, 8, 0], dict(table_margin_m=-0.01), "table_margin_m"),
    ([50, 40, 30, 8, 0], dict(smooth_px=0), "smooth_px"),
])
def test_bad_arguments_name_themselves(grasp, kwargs, name):
    with pytest.raises(ValueError, match=name):
        grasp_pose_3d(grasp, _box_scene(K_SMALL), K_SMALL, **kwargs)


@pytest.mark.parametrize("value", [np.nan, np.inf, -0.5, 11.0])
def test_depth_outside_the_rule_raises(value):
    """The one depth rule (course_lib.checks.check_depth): finite, 0 <= d <= 10 m; even a reading far
    from the rectangle is refused, since the table plane is fitted on the whole image."""
    depth = _box_scene(K_SMALL)
    depth[0, 0] = value
    with pytest.raises(ValueError, match=r"^depth: .*\(row 0, col 0\)"):
        grasp_pose_3d([50, 40, 30, 8, 0.0], depth, K_SMALL)


def test_a_score_column_is_ignored():
    """A scored prediction row [x, y, w, h, theta, score] gives the pose of its rectangle."""
    depth = _box_scene(K_SMALL)
    a = grasp_pose_3d([50, 40, 30, 8, 0.0], depth, K_SMALL)
    b = grasp_pose_3d([[50, 40, 30, 8, 0.0, 0.7]], depth, K_SMALL)
    np.testing.assert_array_equal(a.pose, b.pose)
