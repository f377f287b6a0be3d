"""Tests for course_lib.viz: shapes, no mutation, and pixels where the drawing says they are."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from course_lib import viz

RED = (255, 0, 0)
BLUE = (0, 0, 255)


def _blank(h=60, w=80, value=0):
    return np.full((h, w, 3), value, dtype=np.uint8)


# ----------------------------------------------------------------------------- draw_grasps


def test_draw_grasps_shape_dtype_and_input_untouched():
    img = _blank(value=30)
    before = img.copy()
    out = viz.draw_grasps(img, [[40, 30, 30, 12, 0.3], [20, 20, 10, 6, -1.0]])
    assert out.shape == img.shape and out.dtype == np.uint8
    assert np.array_equal(img, before)
    assert not np.shares_memory(out, img)
    assert np.any(out != img)


def test_draw_grasps_jaw_and_opening_pixels_on_their_edges():
    """Axis-aligned rectangle [40, 30, 40, 20, 0]: corners p0=(20,20), p1=(60,20), p2=(60,40), p3=(20,40).

    Jaw edges p1->p2 and p3->p0 are the vertical lines x=60 and x=20 (y 20..40);
    opening edges p0->p1 and p2->p3 are the horizontal lines y=20 and y=40.
    Midpoints of each edge, far from the corners and the centre dot, must carry
    their own colour only; the pixel between (x=40, y=25) is untouched.
    """
    out = viz.draw_grasps(_blank(), [[40, 30, 40, 20, 0.0]], jaw_color=RED, opening_color=BLUE, thickness=1)
    for x in (20, 60):
        for y in (25, 30, 35):
            r, g, b = out[y, x]
            assert r > 200 and g == 0 and b == 0, (x, y, out[y, x])
    for y in (20, 40):
        for x in (28, 40, 52):
            r, g, b = out[y, x]
            assert b > 200 and r == 0 and g == 0, (x, y, out[y, x])
    assert out[25, 40].tolist() == [0, 0, 0]
    # centre dot in the jaw colour
    assert out[30, 40, 0] > 200


def test_draw_grasps_rotated_90_swaps_which_edges_are_jaws():
    """theta = pi/2 turns the opening vertical: jaws become the horizontal edges y = 30 -+ 20."""
    out = viz.draw_grasps(_blank(), [[40, 30, 40, 20, np.pi / 2]], jaw_color=RED, opening_color=BLUE, thickness=1)
    assert out[10, 40, 0] > 200 and out[10, 40, 2] == 0  # top edge: jaw
    assert out[30, 30, 2] > 200 and out[30, 30, 0] == 0  # left edge x=30: opening


def test_draw_grasps_accepts_scored_input_and_labels_change_pixels():
    g6 = np.array([[40, 30, 40, 20, 0.0, 0.9]])
    with_labels = viz.draw_grasps(_blank(), g6)
    without = viz.draw_grasps(_blank(), g6, labels=False)
    plain = viz.draw_grasps(_blank(), g6[:, :5])
    assert np.array_equal(without, plain)
    assert np.any(with_labels != without)


def test_draw_grasps_empty_and_grey_input():
    img = np.zeros((10, 12), np.uint8)
    out = viz.draw_grasps(img, np.zeros((0, 5)))
    assert out.shape == (10, 12, 3) and not out.any()


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"rgb": np.zeros((5, 5, 3), np.float32)}, "rgb"),
        ({"rgb": np.zeros((5, 5, 4), np.uint8)}, "rgb"),
        ({"grasps": np.zeros((2, 4))}, "grasps"),
        ({"grasps": [[1, 1, 1, 1, np.nan]]}, "grasps"),
        ({"scores": [0.1, 0.2]}, "scores"),
        ({"thickness": 0}, "thickness"),
        ({"jaw_color": (300, 0, 0)}, "jaw_color"),
    ],
)
def test_draw_grasps_bad_input_names_argument(kwargs, word):
    args = {"rgb": _blank(), "grasps": [[10, 10, 4, 2, 0.0]]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        viz.draw_grasps(**args)


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(20, 60), y=st.floats(20, 40), w=st.floats(4, 30), h=st.floats(2, 20),
    theta=st.floats(-np.pi / 2, np.pi / 2),
)
def test_draw_grasps_stays_near_the_rectangle(x, y, w, h, theta):
    """Every clearly drawn pixel (any channel > 16) lies within 3 px of the outline or 4 px of the centre.

    Thickness 1 plus anti-aliasing reaches about 1.5 px from an edge; the
    centre dot has radius thickness + 1 = 2 px, plus its anti-aliased rim (up to about 1.6 px, seen at half-pixel centres).
    """
    import cv2

    from course_lib.grasp import to_corners

    out = viz.draw_grasps(_blank(), [[x, y, w, h, theta]], thickness=1, labels=False)
    ys, xs = np.nonzero(out.max(axis=2) > 16)
    assert xs.size > 0
    poly = to_corners([[x, y, w, h, theta]])[0].astype(np.float32)
    dist = np.array([abs(cv2.pointPolygonTest(poly, (float(a), float(b)), True)) for a, b in zip(xs, ys)])
    near_centre = np.hypot(xs - x, ys - y) <= 4.0
    assert np.all((dist <= 3.0) | near_centre)


# ----------------------------------------------------------------------------- draw_corners


def test_draw_corners_marks_p0_top_left_for_theta_zero():
    """[40, 30, 40, 20, 0]: p0 = (20, 20) top-left, p2 = (60, 40) bottom-right."""
    img = _blank()
    out = viz.draw_corners(img, [[40, 30, 40, 20, 0.0]], color=(0, 255, 0), labels=False)
    assert out[20, 20].tolist() == [0, 255, 0] and out[40, 60].tolist() == [0, 255, 0]
    assert out[30, 40].tolist() == [0, 0, 0]
    assert not img.any()
    labelled = viz.draw_corners(img, [[40, 30, 40, 20, 0.0]], labels=True)
    assert (labelled != 0).sum() > (out != 0).sum()


# ----------------------------------------------------------------------------- draw_masks


def test_draw_masks_changes_only_masked_pixels():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=(30, 40, 3), dtype=np.uint8)
    before = img.copy()
    m1 = np.zeros((30, 40), bool)
    m1[5:15, 5:20] = True
    m2 = np.zeros((30, 40), bool)
    m2[18:25, 22:35] = True
    out = viz.draw_masks(img, np.stack([m1, m2]), alpha=0.5)
    assert np.array_equal(img, before)
    changed = np.any(out != img, axis=2)
    assert not np.any(changed & ~(m1 | m2))
    assert changed[m1].mean() > 0.9 and changed[m2].mean() > 0.9


def test_draw_masks_blend_value_and_distinct_colours():
    """alpha=0.25 over black: pixel = round(0.25 * colour).  Two objects get different colours."""
    img = _blank(10, 10)
    m = np.zeros((2, 10, 10), bool)
    m[0, :5] = True
    m[1, 5:] = True
    cols = np.array([[200, 40, 0], [0, 100, 80]])
    out = viz.draw_masks(img, m, alpha=0.25, colors=cols)
    assert out[2, 2].tolist() == [50, 10, 0]
    assert out[7, 7].tolist() == [0, 25, 20]
    pal = viz.draw_masks(img, m, alpha=1.0)
    assert pal[2, 2].tolist() != pal[7, 7].tolist()
    assert np.array_equal(pal[2, 2], viz.palette(2)[0])


def test_draw_masks_objects_list_with_labels():
    img = _blank(40, 60)
    mask = np.zeros((40, 60), bool)
    mask[10:30, 10:50] = True
    objects = [{"id": 1, "class": "mug", "mask": mask}]
    quiet = viz.draw_masks(img, objects, labels=False)
    loud = viz.draw_masks(img, objects, labels=True)
    assert np.array_equal(quiet, viz.draw_masks(img, mask))
    assert np.any(loud != quiet)
    assert np.array_equal(viz.draw_masks(img, []), img)


def test_draw_masks_bad_input():
    img = _blank(10, 10)
    with pytest.raises(ValueError, match="masks"):
        viz.draw_masks(img, np.zeros((1, 5, 5), bool))
    with pytest.raises(ValueError, match="alpha"):
        viz.draw_masks(img, np.zeros((10, 10), bool), alpha=2)
    with pytest.raises(ValueError, match="colors"):
        viz.draw_masks(img, np.zeros((2, 10, 10), bool), colors=[[1, 2, 3]])
    with pytest.raises(ValueError, match="mask"):
        viz.draw_masks(img, [{"id": 1, "class": "x"}])


def test_palette_deterministic_and_distinct():
    p = viz.palette(12)
    assert p.shape == (12, 3) and p.dtype == np.uint8
    assert np.array_equal(p, viz.palette(12))
    assert len({tuple(c) for c in p}) == 12


# ----------------------------------------------------------------------------- depth


def test_depth_to_rgb_black_where_missing_and_colour_elsewhere():
    d = np.linspace(0.4, 1.2, 20 * 30, dtype=np.float32).reshape(20, 30)
    d[3:7, 4:9] = 0.0
    d[10, 10] = np.nan
    out = viz.depth_to_rgb(d)
    assert out.shape == (20, 30, 3) and out.dtype == np.uint8
    missing = (d == 0) | np.isnan(d)
    assert not out[missing].any()
    assert np.all(out[~missing].sum(axis=1) > 0)  # viridis never reaches black
    assert not np.array_equal(out[0, 0], out[-1, -1])


def test_depth_to_rgb_gray_scaling_and_clipping():
    """vmin=1, vmax=2: 1.5 m -> round(0.5 * 255) = 128; 3 m is clipped to 255; 0.5 m to 0."""
    d = np.array([[1.5, 3.0, 0.5]])
    out = viz.depth_to_rgb(d, vmin=1.0, vmax=2.0, cmap="gray")
    assert out[0, :, 0].tolist() == [128, 255, 0]


def test_depth_to_rgb_bad_input():
    with pytest.raises(ValueError, match="depth"):
        viz.depth_to_rgb(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="cmap"):
        viz.depth_to_rgb(np.ones((2, 2)), cmap="nope")
    with pytest.raises(ValueError, match="vmin"):
        viz.depth_to_rgb(np.ones((2, 2)), vmin=2.0, vmax=1.0)
    assert not viz.depth_to_rgb(np.zeros((3, 3))).any()


# ----------------------------------------------------------------------------- output


def test_to_png_round_trip():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, size=(7, 9, 3), dtype=np.uint8)
    data = viz.to_png(img)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    back = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert np.array_equal(back, img)  # RGB order kept
    assert viz.to_png(img) == data
    with pytest.raises(ValueError, match="img"):
        viz.to_png(img.astype(np.float32))


def test_side_by_side_layout():
    a = np.full((4, 3, 3), 10, np.uint8)
    b = np.full((2, 5), 20, np.uint8)
    out = viz.side_by_side(a, b, pad=2, pad_value=255)
    assert out.shape == (4, 3 + 2 + 5, 3)
    assert np.all(out[:, :3] == 10)
    assert np.all(out[:, 3:5] == 255)
    assert np.all(out[:2, 5:] == 20) and np.all(out[2:, 5:] == 255)
    with pytest.raises(ValueError, match="imgs"):
        viz.side_by_side()


def test_show_returns_figure_with_titles():
    fig = viz.show([_blank(), np.zeros((5, 5))], titles=["rgb", "grey"])
    try:
        assert [ax.get_title() for ax in fig.axes] == ["rgb", "grey"]
    finally:
        plt.close(fig)
    fig = viz.show([_blank()] * 5, cols=2)
    try:
        assert len(fig.axes) == 5
    finally:
        plt.close(fig)
    with pytest.raises(ValueError, match="titles"):
        viz.show([_blank()], titles=["a", "b"])


# ----------------------------------------------------------------------------- labels and the display gain


def test_put_label_outline_follows_the_letters():
    """The dark outline surrounds the white letters from the first to the last, one pixel wide: its extent is
    the letters' extent +- 2 px.  (The old outline, a thicker stroke of the same text, did not line up with the
    thin letters: on grey it showed as dark ghost glyphs beside them, only over the last letters.)"""
    img = np.full((30, 400, 3), 128, np.uint8)
    viz.put_label(img, "mmmmmmmmmm 0.8306", (5, 20), scale=0.35)
    white = np.nonzero(np.any(img > 150, axis=(0, 2)))[0]
    dark = np.nonzero(np.any(img < 40, axis=(0, 2)))[0]
    assert white.size and dark.size
    assert abs(int(dark.min()) - int(white.min())) <= 2 and abs(int(dark.max()) - int(white.max())) <= 2


def test_put_label_default_is_at_least_eleven_pixels_tall():
    """In-image text of at least ~11 px: from the top of the 'l' to the tail of the 'p' (the white letters)."""
    img = np.zeros((40, 120, 3), np.uint8)
    viz.put_label(img, "plate 0.83", (5, 30))
    rows = np.nonzero(np.any(img > 100, axis=(1, 2)))[0]
    assert rows.max() - rows.min() + 1 >= 11


def test_display_gain_brightens_dark_images_only_and_says_by_how_much():
    dark = np.zeros((10, 10, 3), np.uint8)
    dark[:5] = 20
    dark[5:] = 40
    out, gain = viz.display_gain(dark)
    assert gain == pytest.approx(5.0) and out[0, 0, 0] == 100 and out[9, 9, 0] == 200
    assert dark.max() == 40  # the input is left alone
    lit = np.full((4, 4, 3), 230, np.uint8)
    out, gain = viz.display_gain(lit)
    assert gain == 1.0 and np.array_equal(out, lit)
    black = np.zeros((4, 4), np.uint8)
    out, gain = viz.display_gain(black, max_gain=3.0)
    assert gain == 3.0 and out.shape == (4, 4, 3) and not out.any()
