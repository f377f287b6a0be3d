"""Tests for course_lib.grasp: the [x, y, w, h, theta] form, its corners and the angle convention."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.grasp import as_grasps, from_corners, normalize_angle, to_corners

SOME = settings(max_examples=150, deadline=None)

coord = st.floats(-1000.0, 1000.0, allow_nan=False)
size = st.floats(0.1, 300.0, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)
grasps = st.lists(st.tuples(coord, coord, size, size, angle), min_size=1, max_size=6).map(np.array)


def wrapped(t):
    """Angle difference folded onto [-pi/2, pi/2): 0 when two angles are the same grasp angle."""
    return np.mod(np.asarray(t) + np.pi / 2, np.pi) - np.pi / 2


@SOME
@given(grasps)
def test_round_trip(g):
    """from_corners(to_corners(g)) gives g back, theta normalised to [-pi/2, pi/2)."""
    back = from_corners(to_corners(g))
    assert back.shape == g.shape
    np.testing.assert_allclose(back[:, :4], g[:, :4], rtol=1e-9, atol=1e-9)
    assert np.all((back[:, 4] >= -np.pi / 2) & (back[:, 4] < np.pi / 2))
    np.testing.assert_allclose(wrapped(back[:, 4] - normalize_angle(g[:, 4])), 0.0, atol=1e-9)


@SOME
@given(grasps)
def test_corners_follow_design_convention(g):
    """p0 -> p1 is the opening: length w, and theta = atan2(-(y1 - y0), x1 - x0) modulo pi.

    p1 -> p2 is the jaw edge: length h, perpendicular to the opening; the
    centre is the mean of the corners.
    """
    c = to_corners(g)
    e, f = c[:, 1] - c[:, 0], c[:, 2] - c[:, 1]
    np.testing.assert_allclose(np.hypot(e[:, 0], e[:, 1]), g[:, 2], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.hypot(f[:, 0], f[:, 1]), g[:, 3], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wrapped(np.arctan2(-e[:, 1], e[:, 0]) - g[:, 4]), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.sum(e * f, axis=1), 0.0, atol=1e-6)
    np.testing.assert_allclose(c.mean(axis=1), g[:, :2], rtol=1e-9, atol=1e-9)


def test_corners_golden_30_degrees():
    """theta = 30 deg counter-clockwise on screen, w = 2, h = 0 at the origin.

    The opening runs along (cos 30, -sin 30) = (sqrt(3)/2, -1/2): right and UP
    on screen (y down), so p0 = (-sqrt(3)/2, 1/2) and p1 = (sqrt(3)/2, -1/2).
    """
    c = to_corners([[0.0, 0.0, 2.0, 0.0, np.deg2rad(30)]])[0]
    r3 = np.sqrt(3) / 2
    np.testing.assert_allclose(c, [[-r3, 0.5], [r3, -0.5], [r3, -0.5], [-r3, 0.5]], atol=1e-12)


def test_corners_golden_axis_aligned():
    """theta = 0: p0 top-left, p1 top-right, p2 bottom-right, p3 bottom-left on screen (y down)."""
    c = to_corners([10.0, 20.0, 4.0, 2.0, 0.0])
    np.testing.assert_allclose(c, [[[8, 19], [12, 19], [12, 21], [8, 21]]])
    np.testing.assert_allclose(from_corners(c[0]), [[10, 20, 4, 2, 0]])


@SOME
@given(grasps, st.sampled_from([[1, 0, 3, 2], [3, 2, 1, 0], [2, 3, 0, 1]]))
def test_from_corners_either_winding_same_rectangle(g, order):
    """The rectangle's corners in another order that still starts on an opening edge.

    [p1, p0, p3, p2] and [p3, p2, p1, p0] run the other way round (reversed
    winding); [p2, p3, p0, p1] starts on the far opening edge.  All describe
    the same rectangle: same centre, w, h and theta modulo pi.
    """
    c = to_corners(g)
    back = from_corners(c[:, order])
    np.testing.assert_allclose(back[:, :4], g[:, :4], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wrapped(back[:, 4] - g[:, 4]), 0.0, atol=1e-9)


@SOME
@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=1, max_size=20))
def test_normalize_angle_range_and_value(theta):
    """The result is in [-pi/2, pi/2) and differs from the input by a multiple of pi."""
    theta = np.array(theta)
    out = normalize_angle(theta)
    assert out.shape == theta.shape and out.dtype == np.float64
    assert np.all((out >= -np.pi / 2) & (out < np.pi / 2))
    k = (theta - out) / np.pi
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


@SOME
@given(st.floats(-100, 100, allow_nan=False), st.integers(-50, 50))
def test_normalize_angle_pi_periodic(theta, k):
    a, b = normalize_angle(theta), normalize_angle(theta + k * np.pi)
    # equal, or on either side of the cut at -pi/2 where rounding may put them
    assert abs(wrapped(a - b)) < 1e-9


def test_normalize_angle_golden():
    """pi/2 and -pi/2 are the same grasp angle and map to -pi/2; 3pi/4 -> -pi/4; pi -> 0.

    The input a hair below -pi/2 lies just below the cut, so it maps near pi/2 (and strictly below it).
    """
    out = normalize_angle([np.pi / 2, -np.pi / 2, 3 * np.pi / 4, np.pi, 0.1, -np.pi / 2 - 1e-12])
    np.testing.assert_allclose(out[:5], [-np.pi / 2, -np.pi / 2, -np.pi / 4, 0.0, 0.1], atol=1e-12)
    assert np.pi / 2 - 1e-9 < out[5] < np.pi / 2
    assert float(normalize_angle(np.nextafter(np.pi, 0.0) - np.pi / 2)) < np.pi / 2
    assert float(normalize_angle(-1e-300)) == pytest.approx(0.0)


def test_normalize_angle_guard_at_the_cut():
    """The docstring's case: one ulp below -pi/2, theta + pi/2 = -2.2e-16 and np.mod(-2.2e-16, pi)
    rounds to exactly pi, so the plain formula gives pi/2, outside [-pi/2, pi/2).  The guard
    (``>= pi/2``) folds it onto -pi/2, the same grasp angle; ``> pi/2`` would leave pi/2."""
    theta = np.nextafter(-np.pi / 2, -np.inf)
    assert np.mod(theta + np.pi / 2, np.pi) - np.pi / 2 == np.pi / 2  # the case exists
    out = normalize_angle(theta)
    assert float(out) == -np.pi / 2
    below = np.nextafter(-np.pi / 2 * np.array([1, 3, 5, -1, -3]), -np.inf)  # a hair below odd multiples
    out = normalize_angle(below)
    assert np.all((out >= -np.pi / 2) & (out < np.pi / 2)), out


@pytest.mark.parametrize("shape", [(3, 3, 2), (4, 3), (3, 4, 3), (8,), (2, 4, 2, 1)])
def test_from_corners_bad_shape(shape):
    with pytest.raises(ValueError, match="^c:"):
        from_corners(np.zeros(shape))


def test_from_corners_nan():
    c = to_corners([[0, 0, 4, 2, 0.0]])
    c[0, 2, 1] = np.nan
    with pytest.raises(ValueError, match="^c:"):
        from_corners(c)


@pytest.mark.parametrize("bad", [np.zeros((3, 4)), np.zeros(4), np.zeros((2, 5, 1)), [[0, 0, np.inf, 1, 0]]])
def test_to_corners_bad_input(bad):
    with pytest.raises(ValueError, match="^g:"):
        to_corners(bad)


def test_as_grasps_names_argument_and_keeps_extra_columns():
    out = as_grasps([1, 2, 3, 4, 0.5, 0.9], "pred")
    assert out.shape == (1, 6) and out.dtype == np.float64
    assert as_grasps(np.zeros((0, 5))).shape == (0, 5)
    with pytest.raises(ValueError, match="^pred:"):
        as_grasps(np.zeros((2, 4)), "pred")
    with pytest.raises(ValueError, match="^pred:"):
        as_grasps([[0, 0, np.nan, 1, 0]], "pred")


@pytest.mark.parametrize("bad", [[[1j, 0, 1, 1, 0]], np.array([[0, 0, 1, 1, 0]], complex), [{"x": 1}] * 5,
                                 [[0, 0, 1, 1, {}]], [[0, 0, 1, 1, 0], [1, 2]], [[0, 0, 1, 1, "wide"]], None])
def test_as_grasps_rejects_entries_that_are_not_real_numbers(bad):
    """Complex numbers (whose imaginary part a float cast would drop), dicts, ragged rows, words:
    a ValueError naming the argument, never a TypeError."""
    with pytest.raises(ValueError, match="^pred:"):
        as_grasps(bad, "pred")


# ----------------------------------------------------------------------------- found by mutation testing
# (`make mutants MUTANTS=grasp`, H4): each test fails on a mutant the tests above let live.
def test_float32_input_comes_back_float64():
    """normalize_angle and from_corners compute in float64 whatever the input's precision."""
    assert normalize_angle(np.float32([3.0, -2.0])).dtype == np.float64
    c = to_corners(np.array([[1.0, 2.0, 3.0, 4.0, 0.5]])).astype(np.float32)
    assert from_corners(c).dtype == np.float64


def test_shape_and_value_errors_say_what_they_got():
    with pytest.raises(ValueError, match=r"^c: expected an \(N, 4, 2\) array of corners, got shape \(2, 5, 2\)$"):
        from_corners(np.zeros((2, 5, 2)))
    c = to_corners(np.array([[1.0, 2.0, 3.0, 4.0, 0.5]]))
    c[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="^c: corners contain NaN or inf$"):
        from_corners(c)
    with pytest.raises(ValueError, match=r"^g: expected an \(N, 5\) array of grasps \[x, y, w, h, theta\], "
                                         r"got shape \(2, 4\)$"):
        as_grasps(np.zeros((2, 4)))
