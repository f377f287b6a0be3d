"""Tests for course_lib.detection.coding: eq. (4)-(5) of Jiang et al. 2021 and its inverse, across the +-90 deg wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.coding import (ANGLE_CODINGS, ANGLE_DIMS, as_box_tensor, decode, decode_angle, encode,
                                         encode_angle, wrap_angle)
from course_lib.grasp import normalize_angle

SOME = settings(max_examples=150, deadline=None)
HALF = math.pi / 2

coord = st.floats(-500.0, 1000.0, allow_nan=False)
side = st.floats(1.0, 60.0, allow_nan=False)  # ratios below 62.5 = exp(MAX_LOG): decode clamps beyond
# angles piled up on both sides of the +-90 deg cut, plus anywhere in a few turns
near_cut = st.sampled_from([-HALF, HALF]).flatmap(lambda c: st.floats(c - 1e-3, c + 1e-3))
angle = st.one_of(near_cut, st.floats(-10.0, 10.0, allow_nan=False),
                  st.sampled_from([-HALF, HALF, math.nextafter(-HALF, 0), math.nextafter(HALF, 0),
                                   math.nextafter(-HALF, -4), math.nextafter(HALF, 4)]))
box = st.tuples(coord, coord, side, side, angle)
pairs = st.lists(st.tuples(box, box), min_size=1, max_size=8)


def split(rows):
    g = torch.tensor([r[0] for r in rows], dtype=torch.float64)
    a = torch.tensor([r[1] for r in rows], dtype=torch.float64)
    return g, a


def same_angle(t, u):
    """Distance of two grasp angles modulo pi (0 when they are the same grasp angle)."""
    r = np.mod(np.asarray(t, np.float64) - np.asarray(u, np.float64), math.pi)
    return np.minimum(r, math.pi - r)


@SOME
@given(pairs)
def test_round_trip_across_the_wrap(rows):
    """decode(encode(g, a), a) == g, theta normalised, for gts and anchors on both sides of +-pi/2."""
    g, a = split(rows)
    back = decode(encode(g, a), a)
    assert back.dtype == torch.float64
    np.testing.assert_allclose(back[:, :4].numpy(), g[:, :4].numpy(), rtol=1e-9, atol=1e-9)
    t = back[:, 4].numpy()
    assert np.all((t >= -HALF) & (t < HALF))
    assert np.all(same_angle(t, g[:, 4].numpy()) < 1e-9)


@SOME
@given(pairs)
def test_angle_offset_is_the_short_way_round(rows):
    """eq. (5): v_theta = theta - theta_a + k pi lies in [-pi/2, pi/2): never more than a quarter-turn to learn."""
    g, a = split(rows)
    v = encode(g, a)[:, 4].numpy()
    assert np.all((v >= -HALF) & (v < HALF))
    assert np.all(same_angle(v, g[:, 4].numpy() - a[:, 4].numpy()) < 1e-9)


@SOME
@given(st.lists(box, min_size=1, max_size=8))
def test_anchor_encodes_to_zero(rows):
    """encode(a, a) == 0: an anchor is its own target; so is a's half-turn (theta + pi)."""
    a = torch.tensor(rows, dtype=torch.float64)
    np.testing.assert_allclose(encode(a, a).numpy(), 0.0, atol=1e-12)
    turned = a.clone()
    turned[:, 4] += math.pi
    np.testing.assert_allclose(np.abs(encode(turned, a).numpy()) % math.pi, 0.0, atol=1e-9)
    assert np.all(same_angle(encode(turned, a)[:, 4].numpy(), 0.0) < 1e-9)


@SOME
@given(pairs, st.lists(st.floats(0.1, 20.0), min_size=5, max_size=5))
def test_weights_scale_the_deltas(rows, weights):
    """encode with weights multiplies each column by its weight; decode with the same weights inverts it."""
    g, a = split(rows)
    plain = encode(g, a).numpy()
    weighted = encode(g, a, weights=weights)
    np.testing.assert_allclose(weighted.numpy(), plain * np.array(weights), rtol=1e-12, atol=1e-12)
    back = decode(weighted, a, weights=weights).numpy()
    np.testing.assert_allclose(back[:, :4], g[:, :4].numpy(), rtol=1e-9, atol=1e-9)


def test_golden_values():
    """Hand-computed: anchor (100, 50, 12, 8, pi/3), gt (103, 48, 24, 8, -pi/2).

    v_x = 3/12 = 0.25, v_y = -2/8 = -0.25, v_w = log(24/12) = log 2,
    v_h = log 1 = 0, v_theta = -pi/2 - pi/3 + pi = pi/6 (k = 1).
    """
    a = torch.tensor([[100.0, 50.0, 12.0, 8.0, math.pi / 3]], dtype=torch.float64)
    g = torch.tensor([[103.0, 48.0, 24.0, 8.0, -math.pi / 2]], dtype=torch.float64)
    v = encode(g, a)
    np.testing.assert_allclose(v.numpy(), [[0.25, -0.25, math.log(2), 0.0, math.pi / 6]], atol=1e-12)
    np.testing.assert_allclose(decode(v, a).numpy(), g.numpy(), atol=1e-12)


def test_types_dtypes_and_devices():
    """numpy / lists give float32 tensors; tensors keep the anchors' floating dtype; gradients flow through decode."""
    a = np.array([[10.0, 10.0, 6.0, 4.0, 0.3]])
    g = [[11.0, 9.0, 7.0, 5.0, -0.2]]
    assert encode(g, a).dtype == torch.float32
    assert encode(g, torch.tensor(a)).dtype == torch.float64
    deltas = torch.zeros(1, 5, requires_grad=True)
    decode(deltas, torch.tensor(a, dtype=torch.float32)).sum().backward()
    assert deltas.grad is not None and torch.all(torch.isfinite(deltas.grad))
    assert encode(np.zeros((0, 5)), np.zeros((0, 5))).shape == (0, 5)


def test_decode_clamps_the_log_sides():
    """v_w, v_h above max_log are clamped before exp: no inf, w at most w_a * exp(max_log)."""
    a = torch.tensor([[0.0, 0.0, 4.0, 2.0, 0.0]])
    out = decode(torch.tensor([[0.0, 0.0, 1e4, 1e4, 0.0]]), a, max_log=2.0)
    np.testing.assert_allclose(out[0, 2:4].numpy(), [4 * math.exp(2.0), 2 * math.exp(2.0)], rtol=1e-6)


def test_wrap_angle_kinds_and_periods():
    """Same kind out as in; [-period/2, period/2); pi goes through grasp.normalize_angle exactly."""
    assert isinstance(wrap_angle(3.0), float)
    assert wrap_angle(HALF) == -HALF
    t = np.linspace(-20, 20, 1001)
    np.testing.assert_array_equal(wrap_angle(t), normalize_angle(t))
    tt = wrap_angle(torch.tensor(t))
    np.testing.assert_allclose(tt.numpy(), normalize_angle(t), atol=1e-12)
    w = wrap_angle(t, period=math.pi / 2)
    assert np.all((w >= -math.pi / 4) & (w < math.pi / 4))
    np.testing.assert_allclose(np.mod(w - t + math.pi / 4, math.pi / 2) - math.pi / 4, 0.0, atol=1e-9)
    f32 = wrap_angle(torch.tensor([HALF, -HALF, 1e-8 - HALF], dtype=torch.float32))
    assert f32.dtype == torch.float32 and bool(torch.all(f32 < HALF))
    with pytest.raises(ValueError, match="^period:"):
        wrap_angle(1.0, period=0)


@pytest.mark.parametrize("which, value, name", [
    ("gt", np.zeros((2, 4)), "gt"),
    ("anchors", np.zeros((2, 5, 1)), "anchors"),
    ("anchors", [[0, 0, 0, 1, 0], [0, 0, 1, 1, 0]], "anchors"),  # w = 0: log and division undefined
    ("gt", [[0, 0, 1, -1, 0], [0, 0, 1, 1, 0]], "gt"),
    ("gt", [[0, 0, 1, 1, np.nan], [0, 0, 1, 1, 0]], "gt"),
    ("gt", "boxes", "gt"),
    ("gt", np.ones((3, 5)), "gt and anchors"),  # 3 rows against 2
])
def test_encode_bad_input_names_the_argument(which, value, name):
    args = {"gt": np.ones((2, 5)), "anchors": np.ones((2, 5))}
    args[which] = value
    with pytest.raises(ValueError, match="^" + name):
        encode(args["gt"], args["anchors"])


def test_decode_bad_input_names_the_argument():
    a = np.ones((2, 5))
    with pytest.raises(ValueError, match="^deltas"):
        decode(np.ones((2, 6)), a)
    with pytest.raises(ValueError, match="^deltas"):
        decode(torch.full((2, 5), float("inf")), a)
    with pytest.raises(ValueError, match=r"^weights\[2\]"):
        decode(np.ones((2, 5)), a, weights=(1, 1, 0, 1, 1))
    with pytest.raises(ValueError, match="^weights"):
        encode(a, a, weights=(1, 1, 1))
    with pytest.raises(ValueError, match="^angle"):
        decode(np.ones((2, 5)), a, angle="euler3")
    with pytest.raises(ValueError, match=r"^deltas: expected shape \(N, 6\)"):
        decode(np.ones((2, 5)), a, angle="euler2")  # an Euler coding regresses two angle terms
    with pytest.raises(ValueError, match="^max_log"):
        decode(np.ones((2, 5)), a, max_log=float("nan"))


def test_as_box_tensor_passes_a_tensor_through():
    x = torch.zeros(3, 5)
    assert as_box_tensor(x, "x") is x
    with pytest.raises(ValueError, match="^x: row 1"):
        as_box_tensor(torch.tensor([[0, 0, 1, 1, 0], [0, 0, 0, 1, 0]], dtype=torch.float32), "x", positive_sides=True)


@SOME
@given(pairs)
def test_round_trip_in_float32(rows):
    """The model's path: float32 anchors and gts; the round trip holds to float32 precision, theta in float32's range."""
    g, a = (t.to(torch.float32) for t in split(rows))
    back = decode(encode(g, a), a)
    assert back.dtype == torch.float32
    np.testing.assert_allclose(back[:, :4].numpy(), g[:, :4].numpy(), rtol=1e-5, atol=2e-4)
    t = back[:, 4].numpy()
    assert np.all((t >= np.float32(-HALF)) & (t < np.float32(HALF)))
    assert np.all(same_angle(t, g[:, 4].numpy()) < 1e-5)


# --------------------------------------------------------------------------- the Euler angle codings (RetinaNet's ERRN)

_ANGLES = st.floats(-math.pi / 2, math.pi / 2, exclude_max=True, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(st.lists(_ANGLES, min_size=1, max_size=20), st.sampled_from(ANGLE_CODINGS))
def test_angle_coding_round_trip(thetas, coding):
    """decode_angle(encode_angle(theta)) == theta for every coding, theta in the grasp period."""
    t = torch.tensor(thetas, dtype=torch.float64)
    back = decode_angle(encode_angle(t, coding), coding)
    d = torch.remainder(back - t + math.pi / 2, math.pi) - math.pi / 2  # the difference modulo pi
    assert d.abs().max() < 1e-9
    assert encode_angle(t, coding).shape == (len(thetas), ANGLE_DIMS[coding])


@settings(max_examples=60, deadline=None)
@given(_ANGLES, st.floats(0.05, 20.0))
def test_atan2_decoding_ignores_the_vector_length(theta, scale):
    """A head's (t_Im, t_Re) need not lie on the unit circle: only its direction is read."""
    for coding in ("euler", "euler2"):
        t = encode_angle(torch.tensor([theta], dtype=torch.float64), coding)
        assert torch.allclose(decode_angle(t * scale, coding), decode_angle(t, coding), atol=1e-9)


def test_euler2_is_continuous_across_the_wrap_and_euler_is_not():
    """89 and -89 deg are nearly the same grasp: their euler2 targets are 4 deg of the circle apart, euler's 178."""
    t = torch.tensor([math.radians(89.0), math.radians(-89.0)], dtype=torch.float64)
    e2, e1 = encode_angle(t, "euler2"), encode_angle(t, "euler")
    # chord lengths: 2 sin(half the angle between the points)
    assert torch.dist(e2[0], e2[1]) == pytest.approx(2 * math.sin(math.radians(2.0)), abs=1e-12)
    assert torch.dist(e1[0], e1[1]) == pytest.approx(2 * math.sin(math.radians(89.0)), abs=1e-12)
    # a grasp and the same grasp turned by pi: one euler2 target, opposite euler targets
    h = torch.tensor([0.3, 0.3 - math.pi], dtype=torch.float64)
    assert torch.allclose(encode_angle(h[:1], "euler2"), encode_angle(h[1:], "euler2"), atol=1e-12)
    assert torch.allclose(encode_angle(h[:1], "euler"), -encode_angle(h[1:], "euler"), atol=1e-12)


def test_euler_box_coding_round_trip_ignores_the_anchor_angle():
    """encode(angle='euler2') is (N, 6): eq. (4)'s four offsets and the absolute angle's two terms."""
    a = torch.tensor([[100.0, 50.0, 12.0, 8.0, 0.0], [100.0, 50.0, 12.0, 8.0, 1.0]], dtype=torch.float64)
    g = torch.tensor([[103.0, 48.0, 24.0, 8.0, -1.5], [103.0, 48.0, 24.0, 8.0, -1.5]], dtype=torch.float64)
    for coding in ("euler", "euler2"):
        v = encode(g, a, angle=coding)
        assert v.shape == (2, 6)
        assert torch.allclose(v[0], v[1])  # the anchors differ only in angle, which the Euler codings do not read
        assert torch.allclose(v[0, :4], encode(g, a)[0, :4])
        assert torch.allclose(decode(v, a, angle=coding), g, atol=1e-9)
    w = (1.0, 1.0, 1.0, 1.0, 10.0)
    assert torch.allclose(encode(g, a, weights=w, angle="euler2")[:, 4:], 10 * encode_angle(g[:, 4], "euler2"))
    assert torch.allclose(decode(encode(g, a, weights=w, angle="euler2"), a, weights=w, angle="euler2"), g, atol=1e-9)


def test_angle_coding_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="^angle"):
        encode_angle(torch.zeros(3), "complex")
    with pytest.raises(ValueError, match="^theta"):
        encode_angle(torch.zeros(3, 1), "euler")
    with pytest.raises(ValueError, match=r"^t: expected shape \(N, 2\)"):
        decode_angle(torch.zeros(3, 1), "euler2")
