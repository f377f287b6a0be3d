"""The objects on the table: segments of an RGB-D image and whether a gripper can take them.

The method, depth first, with colour only to decide large patches of
missing depth (see :func:`segment_objects` for the parameters).  Steps 1-3
live in :mod:`course_lib.segmentation.heights`, step 4 in
:mod:`course_lib.segmentation.touching`; this module holds the pipeline,
step 5 and the :class:`Segment` it returns.

1. **Table plane.**  :func:`fit_plane_ransac` (unless a plane is given) on a
   regular subsample of the back-projected pixels (every s-th row and
   column, about 25,000 readings), then every reading's height above it,
   ``h = n . X + d`` with the unit normal n toward the camera.  Then the
   table as it actually is (``heights.table_surface``, GraspLab's): a
   quadratic surface in the pixel coordinates fitted to the heights of the
   readings near the plane (a real sensor's depth is slightly curved, and
   an oblique, far view magnifies it), subtracted from the heights, and
   the table's noise as ``sigma(Z) = s Z^2`` (a structured-light sensor's
   error grows with Z^2).  Every detection height below is at least
   ``NOISE_K`` (3) sigmas at that pixel's range, so the 6 mm disparity
   steps at 1.45 m are not objects.
2. **Missing readings** (0.0).  Each missing pixel takes the height of its
   nearest reading within ``fill_radius_px`` (a cv2 distance transform
   with labels), else the table's; that fills the dropped pixels along
   depth edges and small holes from their neighbourhood.  A larger patch
   (16 pixels or more) is decided whole by colour: it is the surface of
   the raised pixels around it that look like it if its colour is nearer
   theirs than the surrounding table's (dark and shiny parts lose their
   readings in patches, a pen sometimes across its whole width).
3. **Foreground.**  Pixels whose 3 x 3 median height is between
   the detection height (``detect_height_m``, 3 mm, or 3 noise sigmas at
   the pixel's range if more) and ``max_height_m``, closed with a 3 x 3 kernel; holes
   enclosed by foreground that hold no table reading are filled.  The
   detection height is below the graspable minimum ``min_height_m`` (1 cm)
   on purpose, so that a flat object is found and reported as too flat
   ("height 0.4 cm < 1 cm") rather than lost.
4. **Touching objects** (``split_touching``), on the 5 x 5 median height.
   A pixel is *steep* on a step (its two neighbours along a row or column
   differ by more than ``edge_jump_m``: an occluding edge) or on a wall
   (the height's gradient with respect to position on the table plane,
   from the 3-D points, is steeper than ``edge_slope``: a visible side
   wall, however the camera is tilted).  The seeds are the connected
   non-steep, well-read parts of the foreground: the tops.  Every other
   foreground pixel joins a neighbouring seed by breadth-first growth,
   preferring the lowest seed not below it (so a wall goes to its own
   top, not to the lower object beside it).  Regions whose tops differ in
   height by less than ``edge_jump_m`` are merged again (a region
   adjacency graph: a thin part, steep all over, may separate two tops of
   one object).  This splits objects of different heights that touch (two
   boxes side by side, a pen against a book); objects of nearly the same
   height pressed together stay one segment (that needs shape or colour
   cues, which the generator's multi-coloured objects make unreliable).
   Without splitting, the segments are the 8-connected components
   (``cv2.connectedComponents``).
5. **Segments** of at least ``min_area_px`` pixels, each measured: its
   height (95th percentile of the 5 x 5 median height), the
   minimum-area rectangle (``cv2.minAreaRect``, in metres) of its points
   in the upper half of its height projected onto the table plane, and
   whether some grasp fits (:mod:`course_lib.segmentation.graspability`,
   GraspLab's reading of Wang's size test): the narrowest *span*, over
   closing directions every 15 deg, of a part of the footprint that a
   strip as wide as the jaws crosses, with room for a finger (1 cm) on
   each side and faces across the closing direction.  An L-bracket is
   taken across an arm, a roll of tape across its wall (a finger in the
   hole), two touching boxes across one of them; the rectangle's short
   side (the test before issue 10) rejected all three.

The table-plane frame of ``Segment.min_rect``: origin at the foot of the
camera (the point of the plane closest to the camera centre, ``-d n``),
axis ``e1`` the camera's X axis (image right) projected onto the plane,
``e2 = e1 x n`` (image down when the camera looks straight down), in metres.
Angles in it are counter-clockwise as seen on screen, like a grasp's theta:
``atan2(-v2, v1)`` for a direction ``v1 e1 + v2 e2``, in [-pi/2, pi/2).

Measured on the synthetic scenes (``render_scene``, 260 x 346, cameras at
0.4-0.8 m, objects apart): the segment of an object covers its visible
mask with IoU 0.96-0.99 on average for boxes, books, plates, cans, tape,
brackets and T-tools, 0.94 for pens, and 0.87-0.89 for scissors and
wrenches, whose 2-3 pixel wide parts and shiny metal lose the most depth
(IoU over the pixels with a depth reading; ``tests/test_segment_objects.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from course_lib.checks import check_depth, check_float, check_int, check_K, check_plane, check_rgb
from course_lib.grasp import normalize_angle
from course_lib.segmentation import graspability, heights, touching
from course_lib.segmentation.ransac import fit_plane_ransac

__all__ = ["Segment", "segment_objects"]



@dataclass
class Segment:
    """One object on the table, as :func:`segment_objects` found it.

    mask: (H, W) bool, the object's pixels (missing-depth pixels inside it
    included).  bbox: (x0, y0, x1, y1) int pixels, x1 and y1 exclusive, so
    ``mask[y0:y1, x0:x1]`` holds it all.  min_rect: the minimum-area
    rectangle of its footprint on the table plane, ``((cx_m, cy_m),
    (long_m, short_m), angle_rad)``: the centre in the table-plane frame
    (see the module docstring), the long and short sides in metres, and the
    angle of the long side, counter-clockwise on screen, in [-pi/2, pi/2).
    rect_corners_px: (4, 2) float64 pixel (x, y) corners of that rectangle,
    lifted to ``height_m`` (the outline of the top, for drawing).
    height_m: the top's height above the table (95th percentile of the
    filtered heights), metres.  graspable: the gripper can take it (some
    span, see the module docstring, between ``min_opening_m`` and
    ``max_opening_m``, and height at least ``min_height_m``).  reason: ""
    when graspable, otherwise why not, e.g. "narrowest span 0.21 m > max
    opening 0.08 m", "narrowest span 0.3 cm < min opening 0.5 cm" or
    "height 0.4 cm < 1 cm" (several reasons are joined by "; ").  n_pixels: the mask's pixel
    count.  n_valid: how many of them have a depth reading.  centroid_px:
    (x, y) float pixels, the mask's centroid.  span_m: the narrowest span
    that fits the opening (metres; the narrowest of all if none fits, the
    rectangle's short side if no part has faces to hold), and
    span_angle_rad its closing direction in the table-plane frame
    (counter-clockwise on screen, [-pi/2, pi/2)).  label: 1-based, the
    segment's place in the returned list.
    """

    mask: np.ndarray
    bbox: tuple[int, int, int, int]
    min_rect: tuple[tuple[float, float], tuple[float, float], float]
    rect_corners_px: np.ndarray
    height_m: float
    graspable: bool
    reason: str
    n_pixels: int
    n_valid: int
    centroid_px: tuple[float, float]
    span_m: float = 0.0
    span_angle_rad: float = 0.0
    label: int = 0

    @property
    def short_side_m(self) -> float:
        """The short side of ``min_rect`` in metres: the opening the gripper needs."""
        return self.min_rect[1][1]

    @property
    def long_side_m(self) -> float:
        """The long side of ``min_rect`` in metres."""
        return self.min_rect[1][0]


# --------------------------------------------------------------------------
# argument checks


def _check_images(rgb, depth, K) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) float32 with 0.0 missing, K (3, 3) float64), or ValueError naming the argument.

    The depth rule is ``course_lib.checks.check_depth``'s: finite, 0 <= d <= 10 m.
    """
    d = check_depth(depth)
    if d.shape[0] < 3 or d.shape[1] < 3:
        raise ValueError(f"depth: expected an (H, W) depth image of at least 3 x 3 pixels, got shape {d.shape}")
    c = check_rgb(rgb)
    if c.shape != (*d.shape, 3):
        raise ValueError(f"rgb: expected shape {(*d.shape, 3)} to match depth {d.shape}, got {c.shape}")
    check_K(K)
    if not np.any(d > 0):
        raise ValueError("depth: every reading is missing (0.0); there is nothing to segment")
    return d, np.asarray(K, dtype=np.float64)


def _table_plane(plane) -> np.ndarray:
    """A given plane as (4,) float64 with a unit normal toward the camera (d > 0)."""
    check_plane(plane)  # the rule; the scaling and the sign below are this function's own, as they always were
    p = np.asarray(plane, dtype=np.float64)
    p = p / float(np.linalg.norm(p[:3]))
    if p[3] < 0:
        p = -p
    if p[3] == 0:
        raise ValueError("plane: the plane passes through the camera centre (d = 0); expected the table in front of it")
    return p


def _limits(min_height_m, max_height_m, detect_height_m, max_opening_m, min_opening_m, min_area_px, fill_radius_px,
            edge_jump_m, edge_slope) -> dict:
    """The keyword limits of segment_objects, checked (``course_lib.checks``), by name."""
    out = dict(min_height_m=check_float(min_height_m, "min_height_m", low=0),
               max_height_m=check_float(max_height_m, "max_height_m"),
               detect_height_m=check_float(detect_height_m, "detect_height_m"),
               max_opening_m=check_float(max_opening_m, "max_opening_m"),
               min_opening_m=check_float(min_opening_m, "min_opening_m", low=0),
               min_area_px=check_int(min_area_px, "min_area_px", low=1),
               fill_radius_px=check_int(fill_radius_px, "fill_radius_px", low=0),
               edge_jump_m=check_float(edge_jump_m, "edge_jump_m"),
               edge_slope=check_float(edge_slope, "edge_slope"))
    for name in ("max_height_m", "detect_height_m", "max_opening_m", "edge_jump_m", "edge_slope"):
        if not out[name] > 0:
            raise ValueError(f"{name}: expected a positive number, got {out[name]!r}")
    if not out["detect_height_m"] < out["max_height_m"]:
        raise ValueError(f"detect_height_m: {out['detect_height_m']} must be below max_height_m {out['max_height_m']}")
    return out


# --------------------------------------------------------------------------
# one segment


def _ru_sq(K, xs, ys) -> np.ndarray:
    """((u - cx)/fx)^2 + ((v - cy)/fy)^2 of pixels (xs, ys): |r|^2 - 1 for the ray r = (.., .., 1)."""
    return ((xs - K[0, 2]) / K[0, 0]) ** 2 + ((ys - K[1, 2]) / K[1, 1]) ** 2


def _describe(mask, hs, h_points, valid, plane, frame, terms, K, label, min_height_m, max_opening_m,
              min_opening_m, jaw_m=0.018, finger_m=0.01) -> Segment:
    """The :class:`Segment` of ``mask``: its height from the filtered heights ``hs``, its footprint from
    the points at the heights ``h_points`` (see segment_objects)."""
    n, origin, e1, e2 = frame
    nr, e1r, e2r = terms
    ys, xs = np.nonzero(mask)
    height = float(np.percentile(hs[ys, xs], 95))
    hp = h_points[ys, xs]
    upper = hp >= 0.5 * height  # the top and the upper half of the walls: stray low pixels do not widen it
    if np.count_nonzero(upper) < 3:
        upper = np.ones(len(ys), bool)
    yu, xu = ys[upper], xs[upper]
    t = (np.maximum(hp[upper], 0.0) - plane[3]) / nr[yu, xu]  # X = t r, n . X + d = its height
    pts = np.stack([t * e1r[yu, xu], t * e2r[yu, xu]], axis=1)
    (c1, c2), (w, h), angle_deg = cv2.minAreaRect((pts * 1000.0).astype(np.float32))  # in mm for precision
    side_a, side_b = w / 1000.0, h / 1000.0
    a = np.radians(angle_deg)
    u = np.array([np.cos(a), np.sin(a)])  # the direction of minAreaRect's first side, in (e1, e2)
    if side_b > side_a:
        u, (side_a, side_b) = np.array([-u[1], u[0]]), (side_b, side_a)
    centre = np.array([c1, c2]) / 1000.0
    long_angle = float(normalize_angle(np.arctan2(-u[1], u[0])))
    v = np.array([-u[1], u[0]])
    corners2 = centre + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) @ np.array([u * side_a / 2, v * side_b / 2])
    corners3 = origin + corners2[:, :1] * e1 + corners2[:, 1:] * e2 + height * n
    with np.errstate(divide="ignore", invalid="ignore"):
        corners_px = (corners3 @ K.T)[:, :2] / corners3[:, 2:3]

    # graspability: does some grasp fit (graspability.candidate_spans), not the rectangle's short side
    rn = np.sqrt(1.0 + _ru_sq(K, xu, yu))  # |r| of each point's ray
    cell = float(np.clip(np.median(t * rn * rn / (K[0, 0] * np.maximum(np.abs(nr[yu, xu]), 0.3))), 0.002, 0.01))
    spans = graspability.candidate_spans(pts, cell, jaw_m, finger_m, extra_angles=(a, a + np.pi / 2))
    fitting = spans[(spans[:, 0] >= min_opening_m) & (spans[:, 0] <= max_opening_m)] if len(spans) else spans
    if len(fitting):
        best = fitting[np.argmin(fitting[:, 0])]
    elif len(spans):
        best = spans[np.argmin(spans[:, 0])]
    else:  # no part with faces across a closing direction: the rectangle's short side, across its long side
        best = np.array([side_b, float(np.arctan2(v[1], v[0])), centre[0], centre[1]])
    span, span_dir = float(best[0]), np.array([np.cos(best[1]), np.sin(best[1])])
    reasons = []
    if not len(fitting):
        if span > max_opening_m or not len(spans):
            reasons.append(f"narrowest span {span:.3g} m > max opening {max_opening_m:g} m")
        else:
            reasons.append(f"narrowest span {100 * span:.1f} cm < min opening {100 * min_opening_m:g} cm")
    if height < min_height_m:
        reasons.append(f"height {100 * height:.1f} cm < {100 * min_height_m:g} cm")
    return Segment(
        mask=mask,
        bbox=(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
        min_rect=((float(centre[0]), float(centre[1])), (float(side_a), float(side_b)), long_angle),
        rect_corners_px=corners_px.astype(np.float64),
        height_m=height,
        graspable=not reasons,
        reason="; ".join(reasons),
        span_m=span,
        span_angle_rad=float(normalize_angle(np.arctan2(-span_dir[1], span_dir[0]))),
        n_pixels=int(len(xs)),
        n_valid=int(np.count_nonzero(valid[ys, xs])),
        centroid_px=(float(xs.mean()), float(ys.mean())),
        label=int(label),
    )


# --------------------------------------------------------------------------
# the pipeline


def _largest_first(labels: np.ndarray, min_area_px: int) -> list[int]:
    """The labels (> 0) of at least ``min_area_px`` pixels, largest first, ties by the first pixel in raster order."""
    n_lab = int(labels.max()) + 1
    area = np.bincount(labels.ravel(), minlength=n_lab)
    values, first = np.unique(labels.ravel(), return_index=True)  # each label's first pixel in raster order
    first_px = dict(zip(values.tolist(), first.tolist()))
    return sorted((i for i in range(1, n_lab) if area[i] >= min_area_px), key=lambda i: (-area[i], first_px[i]))


def segment_objects(rgb, depth, K, plane=None, *, min_height_m: float = 0.01, max_height_m: float = 0.30,
                    detect_height_m: float = 0.003, max_opening_m: float = 0.08, min_opening_m: float = 0.005,
                    min_area_px: int = 20, fill_radius_px: int = 8, split_touching: bool = True,
                    edge_jump_m: float = 0.005, edge_slope: float = 1.5, threshold_m: float = 0.01,
                    seed=0) -> list[Segment]:
    """Segment the objects standing on the table and say which a parallel gripper can take.

    rgb: (H, W, 3) uint8, the colour image of the same view (used only to
    decide large patches of missing depth).  depth: (H, W) float metres,
    0.0 where missing; every value finite and in [0, 10] m (the one depth
    rule, ``course_lib.checks.check_depth``: NaN, inf, negative or larger
    values raise ValueError; they used to be taken as missing here without
    a word).  K: 3x3 intrinsics.  plane: the table ``[a, b, c,
    d]`` (a X + b Y + c Z + d = 0 in the camera frame, any scale or sign),
    or None to fit it with ``fit_plane_ransac(points, threshold_m,
    seed=seed)``.  The method, step by step, is in the module docstring.

    Heights above the table, in metres: pixels from ``detect_height_m``
    (3 mm) up to ``max_height_m`` (0.30; anything higher, such as an arm
    over the table, is left out) are foreground.  A segment is graspable
    when its height is at least ``min_height_m`` (1 cm) and some grasp fits:
    a span of its footprint (module docstring, step 5) between
    ``min_opening_m`` (5 mm) and ``max_opening_m`` (8 cm, the gripper's
    widest opening), for jaws 1.8 cm wide with 1 cm fingers.  Segments of
    fewer than ``min_area_px`` pixels are dropped.  fill_radius_px: how far
    (pixels) a missing reading takes its nearest reading's height.
    split_touching: split touching objects whose heights differ by more
    than ``edge_jump_m`` (5 mm), at steps and at walls steeper than
    ``edge_slope`` (rise over run along the table); False gives the plain
    connected components.  seed: the RANSAC seed (int or
    ``numpy.random.Generator``); with a given plane nothing is random, and
    the same inputs and seed give the same segments.

    Returns a list of :class:`Segment`, largest (most pixels) first, ties
    broken by the topmost, then leftmost, first pixel; ``label`` is the
    1-based position in the list.  A missing reading never gives a NaN:
    every number in a Segment is finite.

    Raises ValueError naming the argument: rgb not (H, W, 3) uint8 or of a
    different size than depth, depth breaking the rule above or every
    reading missing, K not a finite 3x3 with fx, fy > 0, a bad plane or limit.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> s = render_scene(0, camera_height_m=0.6, tilt_deg=0, layout=[
    ...     dict(family="box", pose=(-0.07, 0, 0), size_m=(0.14, 0.12), height_m=0.05),
    ...     dict(family="pen", pose=(0.08, 0, 1.57), size_m=(0.12, 0.012))])
    >>> segs = segment_objects(s["rgb"], s["depth"], s["K"])
    >>> [(sg.label, sg.graspable, sg.reason) for sg in segs]
    [(1, False, 'narrowest span 0.119 m > max opening 0.08 m'), (2, True, '')]
    >>> round(segs[1].height_m, 3), round(segs[1].short_side_m, 3)   # the pen: 12 mm across
    (0.012, 0.012)
    """
    d, k = _check_images(rgb, depth, K)
    lim = _limits(min_height_m, max_height_m, detect_height_m, max_opening_m, min_opening_m, min_area_px,
                  fill_radius_px, edge_jump_m, edge_slope)
    detect_m = lim["detect_height_m"]
    valid = d > 0

    if plane is None:
        if int(valid.sum()) < 3:
            raise ValueError("depth: fewer than 3 readings; cannot fit the table plane")
        plane, _ = fit_plane_ransac(heights.plane_sample(d, k), threshold_m=threshold_m, seed=seed)
    plane = _table_plane(plane)
    frame = heights.plane_frame(plane)
    terms = heights.ray_terms(d.shape, k, frame[0], frame[2], frame[3])

    # 1-2. heights above the table (where the table actually is: its own surface and noise), missing
    # readings filled, noise filtered
    height = np.where(valid, d * terms[0] + plane[3], 0.0).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        z_table = np.where(terms[0] < 0, -plane[3] / terms[0], 0.0).astype(np.float32)  # the plane's Z per ray
    surface, s_noise = heights.table_surface(height, d, valid, max(threshold_m, 0.01) * max(
        1.0, float(np.median(d[valid])) ** 2))
    height = np.where(valid, height - surface, 0.0).astype(np.float32)
    # the detection height, per pixel: detect_height_m, or NOISE_K noise sigmas at that range if more
    detect_px = np.maximum(detect_m, heights.NOISE_K * s_noise * z_table ** 2).astype(np.float32)
    filled = heights.fill_missing(height, valid, np.asarray(rgb), detect_px, lim["fill_radius_px"])
    h3 = cv2.medianBlur(filled, 3)  # for the mask: keeps parts 2-3 px wide
    hs = cv2.medianBlur(filled, 5)  # for heights and slopes: less noise

    # 3. the foreground
    fg = heights.foreground(h3, height, valid, detect_px, lim["max_height_m"])

    # 4-5. objects; the step between touching tops must stand out of the noise at the objects' range
    z_fg = float(np.median(z_table[fg])) if fg.any() else 0.0
    jump_m = max(lim["edge_jump_m"], heights.NOISE_K * s_noise * z_fg ** 2)
    wall_m = max(detect_m, heights.NOISE_K * s_noise * z_fg ** 2)
    if split_touching:
        labels = touching.label_objects(fg, valid, hs, terms, plane, jump_m, wall_m, lim["edge_slope"],
                                        lim["min_area_px"])
    else:
        _, labels = cv2.connectedComponents(fg.astype(np.uint8), connectivity=8)
    ids = _largest_first(labels, lim["min_area_px"])
    # the footprint's points: a reading's own height (the median would pull the edge of a top down, and a
    # point given too low a height lands outside, by parallax); a missing pixel's, the 3 x 3 median's
    h_points = np.where(valid, filled, h3)
    return [_describe(labels == i, hs, h_points, valid, plane, frame, terms, k, j + 1, lim["min_height_m"],
                      lim["max_opening_m"], lim["min_opening_m"]) for j, i in enumerate(ids)]
