"""Synthetic grasp labels (course_lib.datasets.synthetic.labels): no positive opens wider than the gripper.

Issue 10: the width limit was tested on the chord of the part, but the label
opens the chord plus a margin (5 mm) on each side, so 6.8 % of positives
opened wider than the 8 cm gripper (up to 8.96 cm).  Two views of the same
rule: the 3-D labels as ``grasps_3d`` makes them inside ``render_scene``
(before projection), and the projected pixel rectangles measured back on the
table in metres.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from course_lib.datasets.synthetic import labels, render_scene
from course_lib.datasets.synthetic import scene as scene_module


PRISMS = ["box", "book", "pen", "plate", "tape", "bracket", "t_tool", "scissors", "can", "wrench"]


class _Captured(Exception):
    """Raised by the wrapped grasps_3d to stop render_scene once the labels exist (no rendering needed)."""


def labels_3d(seed, **kw):
    """(positives, negatives) Grasps3D of render_scene(seed, **kw), as grasps_3d returned them."""
    got = {}

    def wrapped(*args, **kwargs):
        got["out"] = labels.grasps_3d(*args, **kwargs)
        raise _Captured

    with mock.patch.object(scene_module, "grasps_3d", wrapped):
        with pytest.raises(_Captured):
            render_scene(seed, **kw)
    return got["out"]


def metric_openings(sample, heights):
    """The opening (metres) of each positive pixel rectangle, its two ends cast back onto the plane of its top.

    heights: (M,) the table-frame height of each grasp's surface.  The ends
    are ``c +- w/2 (cos theta, -sin theta)`` (pixels, y down); each is cast
    along its ray from the camera (``meta['camera_R']`` table -> camera,
    ``meta['camera_C']`` in the table frame) to z = height.
    """
    g = sample["grasps"]
    Kinv = np.linalg.inv(sample["K"])
    R, C = np.asarray(sample["meta"]["camera_R"]), np.asarray(sample["meta"]["camera_C"])
    d = np.c_[np.cos(g[:, 4]), -np.sin(g[:, 4])] * (g[:, 2:3] / 2)
    ends = []
    for sign in (-1, 1):
        uv = g[:, :2] + sign * d
        rays = (R.T @ (Kinv @ np.c_[uv, np.ones(len(uv))].T)).T  # table frame
        t = (heights - C[2]) / rays[:, 2]
        ends.append(C + t[:, None] * rays)
    return np.linalg.norm(ends[1] - ends[0], axis=1)


def test_no_positive_opens_wider_than_the_gripper_over_many_seeds():
    """80 seeds of the default scenes: every positive's 3-D opening <= max_opening_m (0.08 m).

    Fails on the old rule (chord <= max opening): about 7 % of positives
    opened 8.0-9.0 cm.  Some positives must exist, and the 'too_wide'
    negatives must all be wider than the gripper (the rule sorts by the
    opening, so nothing is lost between the two).
    """
    widths, wide = [], []
    for seed in range(80):
        pos, neg = labels_3d(seed)
        widths.append(pos.width_m)
        wide.append(neg.width_m[neg.kind == "too_wide"])
    widths, wide = np.concatenate(widths), np.concatenate(wide)
    assert len(widths) > 500
    assert widths.max() <= 0.08 + 1e-12, f"{np.mean(widths > 0.08):.1%} of positives open wider, up to {widths.max()}"
    assert wide.min() > 0.08


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), max_opening_m=st.floats(0.04, 0.12), margin_m=st.floats(0.0, 0.01))
def test_positive_openings_within_max_opening_for_any_gripper(seed, max_opening_m, margin_m):
    """Any gripper (max opening 4-12 cm, margin 0-1 cm): positives open at most max_opening_m and at least
    twice the margin (the chord is never negative), 'too_wide' negatives more than max_opening_m."""
    pos, neg = labels_3d(seed, max_opening_m=max_opening_m, margin_m=margin_m)
    assert np.all(pos.width_m <= max_opening_m + 1e-12)
    assert np.all(pos.width_m >= 2 * margin_m - 1e-12)
    assert np.all(neg.width_m[neg.kind == "too_wide"] > max_opening_m)


def test_projected_positives_measure_at_most_max_opening_on_the_table():
    """The pixel labels too: cast back onto their top's plane, every positive opens <= 8 cm (+ 1 % for the
    perspective of a rectangle drawn about its projected centre).  Fails on the old rule (up to 8.96 cm).
    The flat-topped families only: their grasps sit on the top, at the object's height_m (a curved family's
    grasp may sit lower, on a bottle's neck)."""
    worst = []
    for seed in range(30):
        s = render_scene(seed, families=PRISMS)
        if not len(s["grasps"]):
            continue
        h = {o["id"]: o["height_m"] for o in s["objects"]}
        heights = np.array([h[i] for i in s["grasp_ids"]])
        worst.append(metric_openings(s, heights).max())
    assert len(worst) > 20
    assert max(worst) <= 0.08 * 1.01, max(worst)


def test_metric_openings_reads_a_straight_down_grasp_back():
    """The helper itself: a designed box 3 cm wide seen straight down from 0.6 m: its positives across the
    3 cm side open 3 + 2 x 0.5 cm = 4 cm, read back from pixels within 1 mm."""
    s = render_scene(0, camera_height_m=0.6, tilt_deg=0.0,
                     layout=[dict(family="box", pose=(0.0, 0.0, 0.0), size_m=(0.15, 0.03), height_m=0.04)])
    assert len(s["grasps"])
    w = metric_openings(s, np.full(len(s["grasps"]), 0.04))
    across = np.abs(np.abs(s["grasps"][:, 4]) - np.pi / 2) < np.radians(10)  # opening along the table's y
    assert across.any()
    np.testing.assert_allclose(w[across], 0.04, atol=1e-3)
