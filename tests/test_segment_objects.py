"""Tests of the table-top object segmentation (course_lib.segmentation.objects).

The scenes come from the synthetic generator, whose ground truth is known:
each object's visible mask, family and height, and the table plane.  Designed
cases use ``render_scene(layout=...)``, which puts given objects (family, size,
height) at given poses on the table.

How masks are compared: the generator's visible mask of an object includes
the pixels whose depth reading is missing (dark and shiny parts, depth
edges).  No depth method can place those pixels with certainty (the
segmentation fills them from their neighbourhood), so the IoU is taken over
the pixels that have a reading: ``|S & G & V| / |(S | G) & V|`` for segment
S, ground truth G and valid readings V.  Each object is matched to the
segment of best IoU.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets import synthetic as sy
from course_lib.segmentation import Segment, segment_objects

RELIABLE = ["box", "book", "plate", "tape", "bracket"]  # flat tops, parts wider than 4 px


def _iou_valid(mask, gt, valid) -> float:
    union = np.count_nonzero((mask | gt) & valid)
    return np.count_nonzero(mask & gt & valid) / union if union else 0.0


def _best_iou(segments, obj, depth) -> float:
    valid = depth > 0
    return max((_iou_valid(s.mask, obj["mask"], valid) for s in segments), default=0.0)


def _segment(sample, **kw):
    return segment_objects(sample["rgb"], sample["depth"], sample["K"], **kw)


def _scene(seed, layout, camera_height_m=0.5, tilt_deg=0.0, **kw):
    return sy.render_scene(seed, camera_height_m=camera_height_m, tilt_deg=tilt_deg, layout=layout, **kw)


# designed layouts (metres, radians; table origin below the camera, x image right, y image up)
TWO_BOXES = [dict(family="box", pose=(0.0, -0.025, 0.3), size_m=(0.12, 0.05), height_m=0.06),
             dict(family="box", pose=(0.0, 0.03, 0.3), size_m=(0.10, 0.06), height_m=0.03)]
PEN_AGAINST_BOOK = [dict(family="book", pose=(0.0, 0.0, 0.0), size_m=(0.16, 0.10), height_m=0.03),
                    dict(family="pen", pose=(0.0, 0.056, 0.0), size_m=(0.13, 0.012))]  # pen axis 6 mm off the edge
WIDE_FLAT_PEN = [dict(family="box", pose=(-0.08, 0.0, 0.2), size_m=(0.15, 0.12), height_m=0.05),
                 dict(family="book", pose=(0.08, 0.04, 0.0), size_m=(0.09, 0.05), height_m=0.004),
                 dict(family="pen", pose=(0.08, -0.05, 0.0), size_m=(0.12, 0.01))]


# --------------------------------------------------------------------------
# masks against the generator's


@pytest.mark.parametrize("seed", range(8))
def test_separated_objects_match_the_generator_masks(seed):
    """Objects 6 mm or more apart, of the families with flat tops and wide parts: IoU >= 0.9 each.

    Over 100 random scenes of all families the per-object IoU averages
    0.96-0.99 for these families (worst 0.91, a bracket that lost 58 % of
    its readings).  The plane is fitted (RANSAC, seed 0), not given.
    """
    s = sy.render_scene(seed, touching=False, families=RELIABLE)
    segs = _segment(s)
    assert len(segs) == len(s["objects"])
    for obj in s["objects"]:
        assert _best_iou(segs, obj, s["depth"]) >= 0.9, obj["class"]


CURVED = ("bottle", "marker", "bowl", "mug")  # the generator's curved families (issue 10)


def test_all_families_mostly_match_the_generator_masks():
    """Every family, 20 scenes of the default framing mix (top-down, oblique and close views, projector
    shadows): at least 85 % of the flat-topped objects reach IoU 0.9 and their median is above 0.95; the
    curved ones (a lying bottle's sides, a mug's handle, a bowl's rim) reach 0.5 each and 0.8 in the median
    (a mug's or bowl's inside, seen from above, lies a few millimetres above the table: table, by height).

    The misses are thin parts 2-3 pixels wide (scissors loops, wrench
    handles), shiny metal that lost most of its depth, and the curved
    families' sides, which slope down to the table within the noise.
    """
    flat, curved = [], []
    for seed in range(20):
        s = sy.render_scene(seed, touching=False)
        segs = _segment(s)
        for o in s["objects"]:
            if o["mask"].any():
                (curved if o["class"] in CURVED else flat).append(_best_iou(segs, o, s["depth"]))
    flat = np.array(flat)
    assert len(flat) > 30
    assert np.mean(flat >= 0.9) >= 0.85
    assert np.median(flat) > 0.95
    assert len(curved) > 5 and min(curved) >= 0.5 and np.median(curved) >= 0.8


@pytest.mark.parametrize("seed", range(4))
def test_tilted_cameras(seed):
    """A camera tilted 6-8 deg from straight down: the fitted plane follows it and the masks still match."""
    s = sy.render_scene(seed, touching=False, tilt_deg=(6.0, 8.0), families=RELIABLE + ["can", "t_tool"])
    assert s["meta"]["tilt_deg"] >= 6.0
    segs = _segment(s)
    for obj in s["objects"]:
        assert _best_iou(segs, obj, s["depth"]) >= 0.9, obj["class"]


def test_cornell_size_images():
    """480 x 640 images (f = 553.8 px) segment as well as 260 x 346 ones."""
    s = sy.render_scene(1, size="cornell", touching=False, families=RELIABLE)
    segs = _segment(s)
    assert len(segs) == len(s["objects"])
    for obj in s["objects"]:
        assert _best_iou(segs, obj, s["depth"]) >= 0.9


# --------------------------------------------------------------------------
# touching objects


@pytest.mark.parametrize("seed,camera_height_m,tilt_deg", [(0, 0.5, 0.0), (1, 0.5, 0.0), (2, 0.7, 6.0),
                                                           (3, 0.7, 6.0)])
def test_touching_boxes_of_different_heights_are_split(seed, camera_height_m, tilt_deg):
    """Boxes 6 cm and 3 cm tall side by side, sharing an edge: two segments, each its box.

    Without splitting they are one connected component, which shows the
    split is what separates them.
    """
    s = _scene(seed, TWO_BOXES, camera_height_m, tilt_deg)
    assert s["meta"]["touching"]
    segs = _segment(s)
    assert len(segs) == 2
    for obj in s["objects"]:
        assert _best_iou(segs, obj, s["depth"]) >= 0.9
    tall = max(segs, key=lambda g: g.height_m)
    assert abs(tall.height_m - 0.06) < 0.004 and abs(min(g.height_m for g in segs) - 0.03) < 0.004
    assert len(_segment(s, split_touching=False)) == 1


@pytest.mark.parametrize("seed,camera_height_m,tilt_deg", [(0, 0.5, 0.0), (1, 0.5, 0.0), (2, 0.5, 0.0),
                                                           (1, 0.7, 6.0), (2, 0.7, 6.0)])
def test_pen_against_a_book_is_split(seed, camera_height_m, tilt_deg):
    """A 12 mm pen lying against a 3 cm book: the pen is its own, graspable segment; the book is too wide."""
    s = _scene(seed, PEN_AGAINST_BOOK, camera_height_m, tilt_deg)
    assert s["meta"]["touching"]
    segs = _segment(s)
    assert len(segs) == 2
    book, pen = s["objects"]
    assert _best_iou(segs, book, s["depth"]) >= 0.9
    assert _best_iou(segs, pen, s["depth"]) >= 0.9
    seg_pen = max(segs, key=lambda g: _iou_valid(g.mask, pen["mask"], s["depth"] > 0))
    seg_book = max(segs, key=lambda g: _iou_valid(g.mask, book["mask"], s["depth"] > 0))
    assert seg_pen.graspable and seg_pen.reason == ""
    assert not seg_book.graspable and re.fullmatch(r"narrowest span 0\.(09|1)\d* m > max opening 0\.08 m", seg_book.reason)
    assert len(_segment(s, split_touching=False)) == 1


# --------------------------------------------------------------------------
# graspability


@pytest.mark.parametrize("seed,camera_height_m,tilt_deg", [(0, 0.5, 0.0), (1, 0.5, 0.0), (2, 0.6, 4.0)])
def test_graspability_of_a_wide_box_a_flat_book_and_a_pen(seed, camera_height_m, tilt_deg):
    """A 15 x 12 cm box, a 4 mm thick book and a 10 mm pen, apart, with the default gripper (8 cm, 1 cm).

    The box's short side is 12 cm > 8 cm; the book is found (detected from
    3 mm) and reported as too flat; the pen is graspable.  Golden reasons:
    "narrowest span 0.12x m > max opening 0.08 m" and "height 0.x cm < 1 cm".
    """
    s = _scene(seed, WIDE_FLAT_PEN, camera_height_m, tilt_deg)
    segs = _segment(s)
    assert len(segs) == 3
    box, book, pen = (max(segs, key=lambda g: _iou_valid(g.mask, o["mask"], s["depth"] > 0)) for o in s["objects"])
    assert len({id(box), id(book), id(pen)}) == 3

    assert not box.graspable
    assert re.fullmatch(r"narrowest span 0\.1[12]\d? m > max opening 0\.08 m", box.reason), box.reason
    assert abs(box.short_side_m - 0.12) < 0.006 and abs(box.long_side_m - 0.15) < 0.006

    assert not book.graspable
    assert re.fullmatch(r"height 0\.\d cm < 1 cm", book.reason), book.reason
    assert abs(book.height_m - 0.004) < 0.003

    assert pen.graspable and pen.reason == ""
    assert abs(pen.short_side_m - 0.01) < 0.004


def test_gripper_limits_are_arguments_and_reasons_add_up():
    """The same pen with a 5 mm gripper is too wide; with a 2 cm minimum height it is too flat as well."""
    s = _scene(0, WIDE_FLAT_PEN)
    pen = [g for g in _segment(s, max_opening_m=0.005, min_height_m=0.02) if g.height_m > 0.008][1]
    assert not pen.graspable
    parts = pen.reason.split("; ")
    assert len(parts) == 2
    assert re.fullmatch(r"narrowest span 0\.0(09|1)\d* m > max opening 0\.005 m", parts[0]), parts[0]
    assert re.fullmatch(r"height 1\.\d cm < 2 cm", parts[1]), parts[1]


def test_graspability_limits_are_exact():
    """Each limit decides at its own value: a limit set to either side of the measured size flips the verdict.

    One 12 x 6 cm box, 4 cm tall (the plane given, so every call sees the same segment):
    max_opening_m = 0.95 x its narrowest span -> too wide, 1.05 x -> graspable (a limit
    loosened to 1.2 x max_opening_m would call it graspable both times); min_opening_m at
    0.95 x -> graspable, at 1.25 x -> too narrow (a grasp leaning up to about 20 deg from
    across the box still has faces to hold, and spans 1/cos(20 deg) = 1.064 x as much, plus
    the jaw's 1.8 cm times tan(20 deg) for the lean across the strip);
    min_height_m at 0.95 / 1.05 x.
    """
    s = _scene(0, [dict(family="box", pose=(0.0, 0.0, 0.3), size_m=(0.12, 0.06), height_m=0.04)])
    plane = s["meta"]["table_plane"]
    (seg,) = _segment(s, plane=plane)
    assert seg.graspable and abs(seg.short_side_m - 0.06) < 0.006 and abs(seg.height_m - 0.04) < 0.004
    assert abs(seg.span_m - seg.short_side_m) < 0.004
    span, height = seg.span_m, seg.height_m
    cases = [("max_opening_m", span, "max opening", (0.95, 1.05), 0.95),
             ("min_opening_m", span, "min opening", (0.95, 1.25), 1.25),
             ("min_height_m", height, "height", (0.95, 1.05), 1.05)]
    for arg, size, words, factors, bad in cases:
        for factor in factors:
            (g,) = _segment(s, plane=plane, **{arg: size * factor})
            assert np.array_equal(g.mask, seg.mask) and g.short_side_m == seg.short_side_m and g.height_m == height
            assert g.graspable == (factor != bad), (arg, factor, g.reason)
            assert (words in g.reason) == (factor == bad), (arg, factor, g.reason)


@settings(max_examples=8, deadline=None)
@given(length=st.floats(0.06, 0.16), width=st.floats(0.03, 0.10), yaw=st.floats(-np.pi, np.pi),
       height=st.floats(0.015, 0.07), x=st.floats(-0.06, 0.06), y=st.floats(-0.04, 0.04))
def test_footprint_rectangle_of_one_box(length, width, yaw, height, x, y):
    """The minimum-area rectangle of a lone box matches its size (6 mm), height (4 mm) and yaw (4 deg).

    The camera looks straight down from 0.5 m, so the table-plane frame's
    axes are image right and image down and an on-screen counter-clockwise
    angle equals the table yaw (table y is image up).  The box's long side
    is along its length, so ``min_rect``'s angle is the yaw modulo pi.
    """
    length, width = max(length, width), min(length, width)
    s = _scene(3, [dict(family="box", pose=(x, y, yaw), size_m=(length, width), height_m=height)])
    (seg,) = _segment(s)
    (cx, cy), (long_m, short_m), angle = seg.min_rect
    assert abs(long_m - length) < 0.006 and abs(short_m - width) < 0.006
    assert abs(seg.height_m - height) < 0.004
    assert abs(cx - x) < 0.004 and abs(cy + y) < 0.004  # e2 is image down, table y image up
    if length - width > 0.01:  # a near-square box has no well-defined long side
        gap = abs((angle - yaw + np.pi / 2) % np.pi - np.pi / 2)
        assert gap < np.radians(4)


# --------------------------------------------------------------------------
# the Segment fields


def test_segment_fields_are_consistent():
    """bbox holds the mask, the centroid is its mean, n_pixels its count, labels follow the order."""
    s = sy.render_scene(4, touching=False)
    segs = _segment(s)
    assert segs and all(isinstance(g, Segment) for g in segs)
    for j, g in enumerate(segs):
        assert g.label == j + 1
        assert g.mask.shape == s["depth"].shape and g.mask.dtype == bool
        x0, y0, x1, y1 = g.bbox
        assert g.mask[y0:y1, x0:x1].sum() == g.mask.sum() == g.n_pixels
        ys, xs = np.nonzero(g.mask)
        assert (x0, y0, x1, y1) == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        assert np.allclose(g.centroid_px, (xs.mean(), ys.mean()))
        assert g.n_valid == np.count_nonzero(g.mask & (s["depth"] > 0))
        assert g.long_side_m >= g.short_side_m > 0
        assert -np.pi / 2 <= g.min_rect[2] < np.pi / 2
        assert g.rect_corners_px.shape == (4, 2)
        assert (g.reason == "") == g.graspable
    assert [g.n_pixels for g in segs] == sorted((g.n_pixels for g in segs), reverse=True)
    masks = np.stack([g.mask for g in segs])
    assert masks.sum(axis=0).max() == 1  # no pixel in two segments


def test_rect_corners_outline_the_top_in_the_image():
    """The rectangle's corners, lifted to the top's height and projected, frame the box's pixels."""
    import cv2

    s = _scene(0, [dict(family="box", pose=(0.03, 0.02, 0.4), size_m=(0.12, 0.07), height_m=0.04)], tilt_deg=3.0)
    (g,) = _segment(s)
    poly = np.zeros(s["depth"].shape, np.uint8)
    cv2.fillPoly(poly, [np.rint(g.rect_corners_px).astype(np.int32)], 1)
    inside = np.count_nonzero(poly.astype(bool) & g.mask) / g.n_pixels
    assert inside > 0.9
    assert np.count_nonzero(poly) < 1.3 * g.n_pixels


# --------------------------------------------------------------------------
# missing depth, determinism, bad input


def _all_finite(seg: Segment) -> bool:
    nums = [*seg.bbox, *seg.min_rect[0], *seg.min_rect[1], seg.min_rect[2], seg.height_m, *seg.centroid_px,
            *seg.rect_corners_px.ravel()]
    return bool(np.all(np.isfinite(nums)))


def test_random_missing_depth_gives_no_nan_and_keeps_the_objects():
    """30 % of the readings set to 0.0 at random (seeded): same objects, finite numbers, masks still close.

    Over 12 such scenes the IoU averages 0.94 (worst 0.73, a grey bracket on a grey table, whose outline
    grows ragged where missing table pixels take its height).
    """
    s = sy.render_scene(2, touching=False, families=RELIABLE)
    depth = s["depth"].copy()
    depth[np.random.default_rng(0).random(depth.shape) < 0.3] = 0.0
    segs = segment_objects(s["rgb"], depth, s["K"])
    assert len(segs) == len(s["objects"])
    assert all(_all_finite(g) for g in segs)
    for obj in s["objects"]:
        assert _best_iou(segs, obj, depth) >= 0.7


def test_an_object_with_no_depth_at_all_is_not_invented():
    """Every reading of one object removed: the others are found, that one is not, nothing is NaN."""
    s = sy.render_scene(2, touching=False, families=RELIABLE)
    lost = s["objects"][0]["mask"]
    depth = s["depth"].copy()
    depth[lost] = 0.0
    segs = segment_objects(s["rgb"], depth, s["K"])
    assert all(_all_finite(g) for g in segs)
    assert len(segs) == len(s["objects"]) - 1
    for g in segs:
        assert np.count_nonzero(g.mask & lost) < 0.1 * g.n_pixels


@pytest.mark.parametrize("value", [np.nan, np.inf, -1.0, 12.0, 1e30])
def test_depth_outside_the_rule_raises(value):
    """The one depth rule (course_lib.checks.check_depth): finite and 0 <= d <= 10 m, 0.0 missing.
    NaN and negative readings used to be taken as missing here without a word."""
    depth = np.full((20, 24), 0.6, np.float32)
    depth[7, 5] = value
    K = np.array([[300.0, 0, 12], [0, 300.0, 10], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"^depth: .*\(row 7, col 5\).*0 <= d <= 10"):
        segment_objects(np.zeros((20, 24, 3), np.uint8), depth, K)


def test_the_course_data_passes_the_depth_rule_and_segments():
    """data/tiny, as the loader gives it: every depth meets the rule, and the first scenes segment."""
    from course_lib.checks import check_depth
    from course_lib.datasets import load

    ds = load("tiny")
    for i in range(len(ds)):
        check_depth(ds[i]["depth"])
    for i in range(2):
        segs = segment_objects(ds[i]["rgb"], ds[i]["depth"], ds[i]["K"])
        assert segs and all(_all_finite(g) for g in segs)


def test_same_seed_same_segments_and_the_plane_argument():
    """The same seed gives identical segments; a given plane (the generator's) gives nearly the same masks."""
    s = sy.render_scene(7, touching=False)
    a, b = _segment(s, seed=3), _segment(s, seed=3)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(x.mask, y.mask) and x.min_rect == y.min_rect and x.reason == y.reason
    given_plane = _segment(s, plane=s["meta"]["table_plane"])
    assert len(given_plane) == len(a)
    for x, y in zip(a, given_plane):
        assert _iou_valid(x.mask, y.mask, np.ones_like(x.mask)) > 0.9
    flipped = _segment(s, plane=-2.0 * np.asarray(s["meta"]["table_plane"]))  # any scale or sign
    assert [g.n_pixels for g in flipped] == [g.n_pixels for g in given_plane]


def test_bad_input_raises_naming_the_argument():
    s = sy.render_scene(1)
    rgb, depth, K = s["rgb"], s["depth"], s["K"]
    with pytest.raises(ValueError, match="rgb"):
        segment_objects(rgb[:-1], depth, K)
    with pytest.raises(ValueError, match="rgb"):
        segment_objects(rgb.astype(np.float32), depth, K)
    with pytest.raises(ValueError, match="depth"):
        segment_objects(rgb, depth[..., None], K)
    with pytest.raises(ValueError, match="K"):
        segment_objects(rgb, depth, K[:2])
    with pytest.raises(ValueError, match="K"):
        segment_objects(rgb, depth, np.diag([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="depth: every reading is missing"):
        segment_objects(rgb, np.zeros_like(depth), K)
    with pytest.raises(ValueError, match="plane"):
        segment_objects(rgb, depth, K, plane=[0, 0, 0, 1])
    with pytest.raises(ValueError, match="plane"):
        segment_objects(rgb, depth, K, plane=[0, 0, 1])
    with pytest.raises(ValueError, match="min_area_px"):
        segment_objects(rgb, depth, K, min_area_px=0)
    with pytest.raises(ValueError, match="max_opening_m"):
        segment_objects(rgb, depth, K, max_opening_m=-0.1)
    with pytest.raises(ValueError, match="detect_height_m"):
        segment_objects(rgb, depth, K, detect_height_m=0.5)


def test_an_empty_table_has_no_segments():
    """A scene whose only object lost all its readings: the table alone, no segment."""
    s = _scene(0, [dict(family="box", pose=(0.0, 0.0, 0.0), size_m=(0.1, 0.05), height_m=0.05)])
    depth = s["depth"].copy()
    depth[s["objects"][0]["mask"]] = 0.0
    assert segment_objects(s["rgb"], depth, s["K"]) == []


# --------------------------------------------------------------------------
# the generator's layout option (added for these designed cases)


def test_render_scene_layout_places_the_given_objects():
    """Objects appear at their poses (the mask centroid projects there) with their size and height."""
    s = _scene(0, TWO_BOXES)
    assert [o["class"] for o in s["objects"]] == ["box", "box"]
    assert [o["height_m"] for o in s["objects"]] == [0.06, 0.03]
    assert [o["pose"] for o in s["objects"]] == [list(e["pose"]) for e in TWO_BOXES]
    assert s["meta"]["layout"][0]["size_m"] == [0.12, 0.05]
    f, cx, cy = s["K"][0, 0], s["K"][0, 2], s["K"][1, 2]
    for o, e in zip(s["objects"], TWO_BOXES):
        ys, xs = np.nonzero(o["mask"])
        z = 0.5 - e["height_m"]  # the top, seen straight down from 0.5 m
        assert abs((xs.mean() - cx) * z / f - e["pose"][0]) < 0.004
        assert abs(-(ys.mean() - cy) * z / f - e["pose"][1]) < 0.004
    again = _scene(0, TWO_BOXES)
    assert np.array_equal(again["depth"], s["depth"])


def test_render_scene_layout_rejects_bad_entries():
    with pytest.raises(ValueError, match=r"layout\[0\]\['family'\]"):
        _scene(0, [dict(family="spoon", pose=(0, 0, 0))])
    with pytest.raises(ValueError, match=r"layout\[0\]\['pose'\]"):
        _scene(0, [dict(family="box", pose=(0, 0))])
    with pytest.raises(ValueError, match=r"layout\[0\]\['pose'\]: .* not wholly in view"):
        _scene(0, [dict(family="box", pose=(1.0, 0, 0))])
    with pytest.raises(ValueError, match=r"layout\[1\]\['size_m'\]"):
        _scene(0, [dict(family="box", pose=(0, 0, 0)), dict(family="can", pose=(0.1, 0, 0), size_m=(0.1, 0.1))])
    with pytest.raises(ValueError, match=r"layout\[0\]: unknown keys"):
        _scene(0, [dict(family="box", pose=(0, 0, 0), colour="red")])
    with pytest.raises(ValueError, match="layout"):
        _scene(0, [])


# --------------------------------------------------------------------------
# graspability: does some grasp fit (issue 10), not the footprint rectangle's short side

_CAM_M, _F_PX = 0.5, 300.0


def _height_scene(shape_fn, top_m, seed=0, size=(260, 346)):
    """A table seen straight down from 0.5 m (f = 300 px), with one object of height ``top_m`` where
    ``shape_fn(x, y)`` (metres on the object's top, x right, y down, origin at the image centre) is True.
    Depth is 0.5 - height plus 0.5 mm of seeded noise.  Returns (rgb, depth, K)."""
    h, w = size
    K = np.array([[_F_PX, 0, (w - 1) / 2], [0, _F_PX, (h - 1) / 2], [0, 0, 1.0]])
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    scale = (_CAM_M - top_m) / _F_PX  # metres per pixel on the top
    inside = shape_fn((u - K[0, 2]) * scale, (v - K[1, 2]) * scale)
    rng = np.random.default_rng(seed)
    depth = (_CAM_M - top_m * inside + rng.normal(0, 5e-4, (h, w))).astype(np.float32)
    rgb = np.where(inside[..., None], 60, 200).astype(np.uint8) * np.ones(3, np.uint8)
    return rgb, depth, K, inside


def _l_bracket(x, y):
    """Two arms 12 cm long and 2.5 cm wide, meeting at a right angle (its rectangle is 12 x 12 cm)."""
    return ((x >= -0.06) & (x <= 0.06) & (y >= 0.035) & (y <= 0.06)) | \
           ((x >= -0.06) & (x <= -0.035) & (y >= -0.06) & (y <= 0.06))


def _tape_ring(x, y):
    """A roll of tape: 11 cm across, a 1.5 cm wall around a 8 cm hole."""
    r = np.hypot(x, y)
    return (r <= 0.055) & (r >= 0.04)


def _plate(x, y):
    """A plate 20 cm across: wider than the gripper every way."""
    return np.hypot(x, y) <= 0.10


@pytest.mark.parametrize("shape_fn, top_m, span_m", [(_l_bracket, 0.015, 0.025), (_tape_ring, 0.025, 0.015)])
def test_l_bracket_and_tape_ring_are_graspable(shape_fn, top_m, span_m):
    """An L-bracket (12 x 12 cm rectangle, arms 2.5 cm) and a roll of tape (11 cm across, wall 1.5 cm) are one
    segment each, graspable: the jaws close across an arm, or across the wall with one finger in the hole.
    The old rule (short side of the minimum-area rectangle <= 8 cm) called both too wide."""
    rgb, depth, K, inside = _height_scene(shape_fn, top_m)
    segs = segment_objects(rgb, depth, K)
    assert len(segs) == 1
    (seg,) = segs
    assert seg.short_side_m > 0.09  # the rectangle alone would reject it
    assert seg.graspable and seg.reason == "", seg.reason
    assert abs(seg.span_m - span_m) < 0.006, seg.span_m


def test_two_touching_boxes_are_graspable():
    """Two 10 x 5 cm boxes of the same height touching in an L (one segment; the footprint rectangle is about
    15 x 10 cm): graspable across either box's 5 cm side, away from where they touch."""
    s = _scene(0, [dict(family="box", pose=(-0.025, 0.0, 0.0), size_m=(0.10, 0.05), height_m=0.04),
                   dict(family="box", pose=(0.05, 0.025, np.pi / 2), size_m=(0.10, 0.05), height_m=0.04)])
    assert s["meta"]["touching"]
    segs = [g for g in _segment(s) if g.n_pixels > 500]
    assert len(segs) == 1
    (seg,) = segs
    assert seg.short_side_m > 0.08
    assert seg.graspable and seg.reason == "", seg.reason
    assert abs(seg.span_m - 0.05) < 0.006, seg.span_m


def test_a_plate_wider_than_the_gripper_every_way_is_not_graspable():
    """A plate 20 cm across, 2 cm tall: no part fits the 8 cm opening; the reason gives its narrowest span."""
    rgb, depth, K, _ = _height_scene(_plate, 0.02)
    (seg,) = segment_objects(rgb, depth, K)
    assert not seg.graspable
    m = re.fullmatch(r"narrowest span (0\.\d+) m > max opening 0\.08 m", seg.reason)
    assert m, seg.reason
    assert 0.08 < float(m.group(1)) < 0.21


def test_objects_with_positive_labels_are_graspable():
    """Across 25 generated scenes (objects apart, the plane given), an object that the generator labels with a
    positive grasp (its part fits the opening with the margins) has a graspable best-matching segment in at
    least 95 % of cases.  Fails on the old rule, which rejected tape, brackets and wrenches with positives."""
    agree = total = 0
    for seed in range(25):
        s = sy.render_scene(seed, touching=False, families=["tape", "bracket", "box", "wrench", "scissors"])
        segs = _segment(s, plane=s["meta"]["table_plane"])
        valid = s["depth"] > 0
        for o in s["objects"]:
            if o["id"] not in set(s["grasp_ids"].tolist()) or o["height_m"] < 0.012:
                continue
            best = max(segs, key=lambda g: _iou_valid(g.mask, o["mask"], valid), default=None)
            if best is None or _iou_valid(best.mask, o["mask"], valid) < 0.5:
                continue
            total += 1
            agree += bool(best.graspable)
    assert total >= 20
    assert agree / total >= 0.95, (agree, total)


# --------------------------------------------------------------------------
# oblique, far views (issue 10, section 5: Cornell's camera, ~1 m away and tilted 30-45 deg)


def _kinect_distortion(depth, amp=0.008):
    """A smooth, radial depth distortion, ``Z (1 + amp r^2)`` (r = 1 at the image corners: +0.8 % there, about
    1.2 cm at 1.45 m), the size a real structured-light sensor's depth distortion has after its calibration."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    r2 = ((u - (w - 1) / 2) ** 2 + (v - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    return np.where(depth > 0, depth * (1 + amp * r2), 0.0).astype(np.float32)


def _far_view(seed, n_objects=1):
    s = sy.render_scene(seed, preset="cornell", framing="far", n_objects=n_objects, touching=False)
    d = s["depth"][s["depth"] > 0]
    assert s["meta"]["tilt_deg"] >= 30 and np.percentile(d, 1) < 0.9 and np.percentile(d, 99) > 1.3
    return s


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("distorted", [False, True])
def test_oblique_far_view_finds_the_object(seed, distorted):
    """The 'cornell' preset's far framing: 480 x 640, the camera 0.95-1.1 m away along its axis and tilted
    30-45 deg (the range runs ~0.8 m at the bottom to ~1.45 m at the top), one object covering well under 5 %
    of the frame; with and without a smooth depth distortion.  The plane is fitted.  The object's best segment
    has IoU > 0.5, no segment is more than 3 x the object, and there are at most 2 other segments (noise at
    1.45 m, where the sensor's disparity steps are 6 mm, is not an object).  The old fixed 3 mm detection
    height found 20-200 noise segments here."""
    s = _far_view(seed)
    depth = _kinect_distortion(s["depth"]) if distorted else s["depth"]
    segs = segment_objects(s["rgb"], depth, s["K"])
    (obj,) = s["objects"]
    assert obj["mask"].mean() < 0.05
    assert _best_iou(segs, obj, depth) > 0.5
    assert max(g.n_pixels for g in segs) <= 3 * obj["mask"].sum()
    assert len(segs) <= 3, [g.n_pixels for g in segs]


def test_oblique_far_view_two_objects_apart():
    """Two objects apart on the far, oblique view: each has its own segment of IoU > 0.5."""
    for seed in (10, 12):
        s = _far_view(seed, n_objects=2)
        segs = segment_objects(s["rgb"], s["depth"], s["K"])
        for obj in s["objects"]:
            if obj["mask"].sum() >= 100:
                assert _best_iou(segs, obj, s["depth"]) > 0.5, (seed, obj["class"])
        assert len(segs) <= len(s["objects"]) + 2
