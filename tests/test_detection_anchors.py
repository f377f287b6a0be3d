"""Tests for course_lib.detection.anchors: the oriented anchor grid (count, order, centres, angles, sizes)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.anchors import (ANGLES, BASE_SIZE_PX, PAPER_ANGLES, RATIOS, SCALES, anchors_per_location,
                                          feature_size, oriented_anchors)
from course_lib.grasp import normalize_angle
from course_lib.metrics import iou


def test_angles_are_the_papers_six_normalised():
    """(-pi/6, 0, pi/6, pi/3, pi/2, 2pi/3) normalised: pi/2 -> -pi/2 and 2pi/3 -> -pi/3, order kept."""
    assert len(ANGLES) == 6
    np.testing.assert_allclose(ANGLES, [-math.pi / 6, 0, math.pi / 6, math.pi / 3, -math.pi / 2, -math.pi / 3],
                               atol=1e-15)
    assert all(-math.pi / 2 <= t < math.pi / 2 for t in ANGLES)
    # each is the paper's angle up to a half-turn
    np.testing.assert_allclose(normalize_angle(np.subtract(PAPER_ANGLES, ANGLES)), 0.0, atol=1e-12)
    # 30 degrees apart: they cover the half-turn evenly
    np.testing.assert_allclose(np.sort(np.rad2deg(ANGLES)), [-90, -60, -30, 0, 30, 60], atol=1e-12)


def test_count_and_dtype():
    """33 x 44 cells x 24 anchors = 34848 rows of float32; A is len(scales) * len(ratios) * len(angles)."""
    a = oriented_anchors((33, 44), 8)
    assert a.shape == (33 * 44 * 24, 5) and a.dtype == torch.float32
    assert anchors_per_location() == 24 == len(SCALES) * len(RATIOS) * len(ANGLES)
    b = oriented_anchors((2, 3), 16, scales=(8, 16, 32), ratios=(1.0, 2.0), angles=(0.0, 1.0))
    assert b.shape == (2 * 3 * 12, 5)
    assert anchors_per_location((8, 16, 32), (1.0, 2.0), (0.0, 1.0)) == 12


def test_order_and_centres():
    """Row (y * Wf + x) * A + a; a = (i_scale * n_ratio + i_ratio) * n_angle + i_angle; centre ((x+.5)s, (y+.5)s)."""
    scales, ratios, angles = (4, 8, 16), (1.0, 2.0), (0.1, -0.2, 0.3, 1.2)
    Hf, Wf, stride = 3, 5, 8
    a = oriented_anchors((Hf, Wf), stride, scales, ratios, angles, base_size=2.0).numpy()
    A = len(scales) * len(ratios) * len(angles)
    for y in range(Hf):
        for x in range(Wf):
            for i_s, s in enumerate(scales):
                for i_r, r in enumerate(ratios):
                    for i_t, t in enumerate(angles):
                        row = (y * Wf + x) * A + (i_s * len(ratios) + i_r) * len(angles) + i_t
                        size = 2.0 * s
                        expect = [(x + 0.5) * stride, (y + 0.5) * stride, size * math.sqrt(r), size / math.sqrt(r), t]
                        np.testing.assert_allclose(a[row], expect, rtol=1e-6, atol=1e-6)


def test_sizes_per_scale_match_the_labels():
    """sqrt(w h) = BASE_SIZE_PX * scale = 6, 12, 24, 48 px; w / h = 1.5; scale 4 holds the 5th-percentile grasp.

    The labels' 5th percentiles are w = 5, h = 4.5 px: a centred aligned grasp
    lies inside the scale-4 anchor (7.35 x 4.90), IoU 22.5 / 36 = 0.625.
    """
    a = oriented_anchors((1, 1), 8).numpy().astype(np.float64)
    sizes = np.sqrt(a[:, 2] * a[:, 3]).reshape(4, 6)
    np.testing.assert_allclose(sizes, np.repeat([[6.0], [12.0], [24.0], [48.0]], 6, axis=1), rtol=1e-6)
    np.testing.assert_allclose(a[:, 2] / a[:, 3], 1.5, rtol=1e-6)
    assert BASE_SIZE_PX * SCALES[0] == 6.0
    small = np.array([[4.0, 4.0, 5.0, 4.5, a[0, 4]]])
    assert iou(a[:1], small)[0, 0] == pytest.approx(0.625, abs=1e-5)


def test_angles_normalised_on_output():
    """Any finite angle comes out in [-pi/2, pi/2) (float32's -pi/2 and pi/2), the same grasp angle."""
    a = oriented_anchors((1, 1), 8, angles=(math.pi / 2, 2 * math.pi / 3, -7.0, 10.0))
    t = a[:, 4].numpy()
    assert np.all((t >= np.float32(-math.pi / 2)) & (t < np.float32(math.pi / 2)))
    np.testing.assert_allclose(t[:4], normalize_angle([math.pi / 2, 2 * math.pi / 3, -7.0, 10.0]), atol=1e-6)


def test_feature_size():
    """ceil(H / s), ceil(W / s): 260 x 346 at stride 8 is 33 x 44 (the c3 map), at 16 is 17 x 22, at 32 is 9 x 11."""
    assert feature_size((260, 346), 8) == (33, 44)
    assert feature_size((260, 346), 16) == (17, 22)
    assert feature_size((260, 346), 32) == (9, 11)
    assert feature_size((16, 16), 8) == (2, 2)


@pytest.mark.parametrize("kwargs, name", [
    ({"feature_hw": (0, 4)}, "feature_hw[0]"),
    ({"feature_hw": (3.5, 4)}, "feature_hw[0]"),
    ({"feature_hw": "33x44"}, "feature_hw"),
    ({"stride": 0}, "stride"),
    ({"scales": ()}, "scales"),
    ({"scales": (4, -8)}, "scales[1]"),
    ({"ratios": (float("nan"),)}, "ratios[0]"),
    ({"angles": (0.0, float("inf"))}, "angles[1]"),
    ({"base_size": 0.0}, "base_size"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    args = {"feature_hw": (2, 2), "stride": 8, **kwargs}
    with pytest.raises(ValueError, match="^" + re.escape(name) + ":"):
        oriented_anchors(**args)


def test_feature_size_bad_arguments():
    with pytest.raises(ValueError, match=r"^image_hw"):
        feature_size((260,), 8)
    with pytest.raises(ValueError, match=r"^stride"):
        feature_size((260, 346), 0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.sampled_from([4, 8, 16, 7.5]),
       st.lists(st.floats(0.5, 40.0), min_size=1, max_size=4), st.lists(st.floats(0.2, 5.0), min_size=1, max_size=3),
       st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=7), st.floats(0.5, 4.0))
def test_layout_for_any_configuration(Hf, Wf, stride, scales, ratios, angles, base):
    """Row (y * Wf + x) * A + a with a = (i_scale * n_ratio + i_ratio) * n_angle + i_angle, for any sizes."""
    a = oriented_anchors((Hf, Wf), stride, scales, ratios, angles, base_size=base).double().numpy()
    nS, nR, nT = len(scales), len(ratios), len(angles)
    A = nS * nR * nT
    assert a.shape == (Hf * Wf * A, 5) and anchors_per_location(scales, ratios, angles) == A
    grid = a.reshape(Hf, Wf, nS, nR, nT, 5)
    xs, ys = (np.arange(Wf) + 0.5) * stride, (np.arange(Hf) + 0.5) * stride
    np.testing.assert_allclose(grid[..., 0], np.broadcast_to(xs[None, :, None, None, None], grid.shape[:5]), rtol=1e-6)
    np.testing.assert_allclose(grid[..., 1], np.broadcast_to(ys[:, None, None, None, None], grid.shape[:5]), rtol=1e-6)
    size = base * np.array(scales)[:, None] * np.ones(nR)[None, :]
    w = size * np.sqrt(ratios)[None, :]
    h = size / np.sqrt(ratios)[None, :]
    np.testing.assert_allclose(grid[..., 2], np.broadcast_to(w[None, None, :, :, None], grid.shape[:5]), rtol=1e-6)
    np.testing.assert_allclose(grid[..., 3], np.broadcast_to(h[None, None, :, :, None], grid.shape[:5]), rtol=1e-6)
    t = normalize_angle(angles)
    np.testing.assert_allclose(normalize_angle(grid[..., 4] - t + 1e-3) - 1e-3, 0.0, atol=1e-6)
