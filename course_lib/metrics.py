"""The grasp rectangle metric: exact rotated-rectangle IoU, angle difference, and accuracy.

A predicted grasp counts as correct (the "rectangle metric" of Jiang et al.
2011, used by Lenz 2015, GG-CNN, GR-ConvNet and most grasp papers) when some
ground-truth rectangle of the same image

* differs from it in angle by less than ``angle_thr_deg`` (30 degrees), the
  angle taken modulo pi because a grasp and its half-turn are the same grasp,
  and
* overlaps it enough: the Jaccard index (IoU) is above 0.25 (``'jaccard'``),
  or, in the variant of Wang et al. 2016, the intersection covers more than
  30 % of the ground-truth rectangle (``'gt_overlap'``).

Everything here takes grasp arrays ``[x, y, w, h, theta]`` (pixels, radians;
see :mod:`course_lib.grasp`).  Extra columns, such as a score, are ignored.

The IoU is exact (no rasterisation): each rectangle of ``a`` is clipped by
the four half-planes of each rectangle of ``b`` (Sutherland-Hodgman), with all
pairs clipped at once in numpy, and the area of the clipped polygon is taken
with the shoelace formula.  :func:`polygon_iou` is the same method written
plainly, one pair of corner lists at a time, to read; the tests hold
:func:`iou` to it.

Rectangles are bounded as :func:`course_lib.checks.check_grasps` bounds
them: |x|, |y|, w and h at most ``checks.MAX_PIXELS`` (1e6 px, far beyond
any camera image; the area of a 1e200 px rectangle overflows float64, so
larger values are a unit or parsing mistake and raise ValueError).  Unlike
``check_grasps``, the metric takes w = 0 or h = 0: such a rectangle has no
area and meets nothing (IoU 0).

The file is a little over 500 lines, on purpose: it is one idea read top
to bottom (the overlap, the angle, the metric, its evaluation), and the fast
IoU and its plain reference belong side by side.
"""

from __future__ import annotations

import numpy as np

from course_lib.checks import MAX_PIXELS, check_choice, check_float, check_int
from course_lib.grasp import as_grasps, to_corners

__all__ = [
    "intersection_area",
    "iou",
    "paired_iou",
    "polygon_iou",
    "angle_diff",
    "grasp_correct",
    "evaluate",
    "format_curve",
    "CURVE_IOU_THRESHOLDS",
    "CURVE_ANGLE_THRESHOLDS_DEG",
]

CRITERIA = ("jaccard", "gt_overlap")
DEFAULT_THRESHOLDS = {"jaccard": 0.25, "gt_overlap": 0.30}
# the grid of thresholds grasp papers tabulate accuracy over
CURVE_IOU_THRESHOLDS = np.round(np.arange(0.20, 0.35 + 1e-9, 0.05), 2)
CURVE_ANGLE_THRESHOLDS_DEG = np.array([10.0, 15.0, 20.0, 25.0, 30.0])

# pairs clipped per numpy pass: bounds memory (about 60 floats per pair) and
# keeps the working set near the CPU caches
_CHUNK_PAIRS = 16384


# --------------------------------------------------------------------------- geometry


def _rectangles(g, name: str) -> np.ndarray:
    """Validated (N, 5) float64 grasps: finite, 0 <= w, h and |x|, |y|, w, h <= MAX_PIXELS."""
    g = as_grasps(g, name)[:, :5]
    if g.size and np.any(g[:, 2:4] < 0):
        raise ValueError(f"{name}: widths and heights (columns 2 and 3) must be >= 0")
    big = np.abs(g[:, :4]) > MAX_PIXELS
    if big.any():
        i = int(np.flatnonzero(big.any(axis=1))[0])
        raise ValueError(f"{name}: row {i} has a coordinate or side beyond MAX_PIXELS = {MAX_PIXELS:g} px: "
                         f"{g[i].tolist()}; are the units pixels?")
    return g


def _clip_half_plane(u: np.ndarray, v: np.ndarray, c: np.ndarray):
    """Clip convex polygons to the half-plane ``u <= c``.

    u, v: (P, K) vertex coordinates of P convex polygons, in order (repeated
    vertices allowed); c: (P,) the bound.  Returns (P, K + 1) coordinates of
    the clipped polygons, again convex and in order, with repeated vertices
    filling the spare slots.  An empty result collapses to one point.

    The vertices outside (u > c) form one run around the polygon, because the
    polygon is convex.  The run is found from its furthest vertex m; the
    output is the polygon rolled to start at m, with the run replaced by the
    exit point X_out (where the boundary leaves the half-plane) followed by
    the entry point X_in (where it comes back):
    ``[X_out, X_in x (forward part of the run), inside vertices, X_out x (backward part)]``.
    """
    P, K = u.shape
    d = u - c[:, None]  # signed distance past the bound: > 0 is outside
    m = np.argmax(d, axis=1)
    idx = (m[:, None] + np.arange(K)) % K
    ur = np.take_along_axis(u, idx, axis=1)
    vr = np.take_along_axis(v, idx, axis=1)
    dr = np.take_along_axis(d, idx, axis=1)
    out = dr > 0
    # rolled, the run containing m is out[0 : n_fwd] plus out[K - n_back : K]
    n_fwd = np.argmin(out, axis=1)
    n_back = np.argmin(out[:, ::-1], axis=1)
    none_out = ~out[:, 0]
    all_out = out.all(axis=1)
    rows = np.arange(P)

    def crossing(j0, j1):
        # v where the edge j0 -> j1 meets u = c; d[j0] and d[j1] differ in sign
        # (or the row is masked out below), so t lies in [0, 1]
        d0, d1 = dr[rows, j0], dr[rows, j1]
        den = d0 - d1
        t = d0 / np.where(den == 0, 1.0, den)
        v0 = vr[rows, j0]
        return v0 + t * (vr[rows, j1] - v0)

    v_in = crossing(n_fwd - 1, n_fwd % K)  # last outside -> first inside
    v_out = crossing(K - n_back - 1, (K - n_back) % K)  # last inside -> first outside

    j = np.arange(K)[None, :]
    fwd = j < n_fwd[:, None]
    back = j >= (K - n_back)[:, None]
    cc = c[:, None]
    u_new = np.where(fwd | back, cc, ur)
    v_new = np.where(fwd, v_in[:, None], np.where(back, v_out[:, None], vr))
    u0 = np.where(none_out, ur[:, 0], c)
    v0 = np.where(none_out, vr[:, 0], v_out)
    u_new = np.concatenate([u0[:, None], u_new], axis=1)
    v_new = np.concatenate([v0[:, None], v_new], axis=1)
    if all_out.any():
        # nothing left: collapse to a point on the bound, which later clips keep
        u_new[all_out] = c[all_out, None]
        v_new[all_out] = 0.0
    return u_new, v_new


def _with_cos_sin(g: np.ndarray) -> np.ndarray:
    """(N, 7): [x, y, w, h, theta, cos theta, sin theta]."""
    return np.column_stack([g, np.cos(g[:, 4]), np.sin(g[:, 4])])


def _pair_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection areas of the pairs a[k], b[k], both (P, 7) from _with_cos_sin; returns (P,)."""
    ca, sa = a[:, 5], a[:, 6]
    cb, sb = b[:, 5], b[:, 6]
    # work in b's frame: e1 = (cos, -sin) is the opening direction on screen and
    # e2 = (sin, cos) the jaw direction (see grasp.to_corners); there b is
    # the box |s| <= w_b / 2, |r| <= h_b / 2
    dx, dy = a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]
    s0 = dx * cb - dy * sb
    r0 = dx * sb + dy * cb
    cos_d = ca * cb + sa * sb  # cos(theta_a - theta_b)
    sin_d = sa * cb - ca * sb  # sin(theta_a - theta_b)
    hw, hh = a[:, 2] / 2, a[:, 3] / 2
    # a's half-vectors in b's frame: opening hw * (cos_d, -sin_d), jaw hh * (sin_d, cos_d)
    ws, wr = hw * cos_d, -hw * sin_d
    js, jr = hh * sin_d, hh * cos_d
    # corners p0..p3 of a, in to_corners order
    s = np.stack([s0 - ws - js, s0 + ws - js, s0 + ws + js, s0 - ws + js], axis=1)
    r = np.stack([r0 - wr - jr, r0 + wr - jr, r0 + wr + jr, r0 - wr + jr], axis=1)
    bw, bh = b[:, 2] / 2, b[:, 3] / 2
    s, r = _clip_half_plane(s, r, bw)  # s <= w_b / 2
    s, r = _clip_half_plane(-s, r, bw)  # -s <= w_b / 2
    s = -s
    r, s = _clip_half_plane(r, s, bh)  # r <= h_b / 2
    r, s = _clip_half_plane(-r, s, bh)  # -r <= h_b / 2
    r = -r
    # shoelace formula
    cross = s * np.roll(r, -1, axis=1) - np.roll(s, -1, axis=1) * r
    return np.abs(cross.sum(axis=1)) / 2


def _areas(g: np.ndarray) -> np.ndarray:
    return g[:, 2] * g[:, 3]


def _intersection_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) intersection areas of validated (N, 5) and (M, 5) rectangles."""
    n, m = len(a), len(b)
    inter = np.zeros((n, m))
    if n == 0 or m == 0:
        return inter
    # only pairs whose circumscribed circles meet can overlap
    ra = np.hypot(a[:, 2], a[:, 3]) / 2
    rb = np.hypot(b[:, 2], b[:, 3]) / 2
    area_a, area_b = _areas(a), _areas(b)
    a7, b7 = _with_cos_sin(a), _with_cos_sin(b)
    rows_per_chunk = max(1, _CHUNK_PAIRS // m)
    for i0 in range(0, n, rows_per_chunk):
        aa = a[i0 : i0 + rows_per_chunk]
        dist2 = (aa[:, None, 0] - b[None, :, 0]) ** 2 + (aa[:, None, 1] - b[None, :, 1]) ** 2
        near = dist2 <= (ra[i0 : i0 + len(aa), None] + rb[None, :]) ** 2
        # a zero-area rectangle meets nothing in a set of positive area
        near &= (area_a[i0 : i0 + len(aa), None] > 0) & (area_b[None, :] > 0)
        ii, jj = np.nonzero(near)
        for k0 in range(0, len(ii), _CHUNK_PAIRS):  # more than a chunk when m is large
            i, j = ii[k0 : k0 + _CHUNK_PAIRS], jj[k0 : k0 + _CHUNK_PAIRS]
            inter[i0 + i, j] = _pair_intersection(a7[i0 + i], b7[j])
    # rounding can put the area a hair outside [0, min(area_a, area_b)]
    return np.clip(inter, 0.0, np.minimum(area_a[:, None], area_b[None, :]))


def intersection_area(a, b) -> np.ndarray:
    """Exact areas of intersection of rotated grasp rectangles, every a with every b.

    a: (N, 5) ``[x, y, w, h, theta]`` in pixels and radians; b: (M, 5).
    Extra columns (a score) are ignored; a single grasp of shape (5,) counts
    as (1, 5).  w and h must be >= 0; a rectangle with w or h zero has area
    0 and meets nothing.  Returns (N, M) float64 in square pixels; empty
    inputs give (0, M) or (N, 0).

    >>> a = np.array([[0, 0, 10, 4, 0]])
    >>> intersection_area(a, [[5, 0, 10, 4, 0], [0, 0, 4, 10, np.pi / 2]])
    array([[20., 40.]])
    """
    return _intersection_matrix(_rectangles(a, "a"), _rectangles(b, "b"))


def iou(a, b) -> np.ndarray:
    """Exact IoU (Jaccard index) of rotated grasp rectangles, every a with every b.

    a: (N, 5) ``[x, y, w, h, theta]`` in pixels and radians; b: (M, 5).
    Extra columns (a score) are ignored; a single grasp of shape (5,) counts
    as (1, 5).  w and h must be >= 0.  Returns (N, M) float64 in [0, 1]:
    area(a & b) / area(a | b), 0 where both rectangles have zero area.  The
    result is exact up to rounding (within 1e-12 of shapely's polygons for
    boxes of pixel size).  Empty inputs give (0, M) or (N, 0).

    >>> iou(np.array([[0, 0, 10, 4, 0]]), np.array([[0, 0, 10, 4, np.pi]]))
    array([[1.]])
    >>> iou([[0, 0, 10, 4, 0]], [[5, 0, 10, 4, 0]])  # 20 / (40 + 40 - 20)
    array([[0.33333333]])
    """
    a, b = _rectangles(a, "a"), _rectangles(b, "b")
    inter = _intersection_matrix(a, b)
    union = _areas(a)[:, None] + _areas(b)[None, :] - inter
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=union > 0)
    return np.clip(out, 0.0, 1.0)


def paired_iou(a, b) -> np.ndarray:
    """Exact IoU of rotated grasp rectangles taken in pairs: a[k] with b[k].

    a, b: (P, 5) ``[x, y, w, h, theta]`` in pixels and radians, the same length
    (extra columns are ignored).  Returns (P,) float64 in [0, 1], equal to the
    diagonal of ``iou(a, b)`` without computing the rest of the matrix (what
    target assignment needs once it has picked candidate pairs).

    >>> paired_iou([[0, 0, 10, 4, 0], [0, 0, 10, 4, 0]], [[5, 0, 10, 4, 0], [0, 0, 4, 10, np.pi / 2]])
    array([0.33333333, 1.        ])
    """
    a, b = _rectangles(a, "a"), _rectangles(b, "b")
    if len(a) != len(b):
        raise ValueError(f"a and b: paired_iou needs rows in pairs, got {len(a)} and {len(b)} rows")
    area_a, area_b = _areas(a), _areas(b)
    inter = np.zeros(len(a))
    ok = (area_a > 0) & (area_b > 0)
    # only pairs whose circumscribed circles meet can overlap
    reach = (np.hypot(a[:, 2], a[:, 3]) + np.hypot(b[:, 2], b[:, 3])) / 2
    ok &= (a[:, 0] - b[:, 0]) ** 2 + (a[:, 1] - b[:, 1]) ** 2 <= reach ** 2
    idx = np.flatnonzero(ok)
    a7, b7 = _with_cos_sin(a[idx]), _with_cos_sin(b[idx])
    for k0 in range(0, len(idx), _CHUNK_PAIRS):
        inter[idx[k0:k0 + _CHUNK_PAIRS]] = _pair_intersection(a7[k0:k0 + _CHUNK_PAIRS], b7[k0:k0 + _CHUNK_PAIRS])
    inter = np.clip(inter, 0.0, np.minimum(area_a, area_b))
    union = area_a + area_b - inter
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=union > 0)
    return np.clip(out, 0.0, 1.0)


def _shoelace(polygon: list) -> float:
    """Signed area of a polygon given as a list of (x, y) corners (positive for one winding, negative for the other)."""
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(polygon, polygon[1:] + polygon[:1]))


def _clip(subject: list, clip: list) -> list:
    """Sutherland-Hodgman: the part of the polygon ``subject`` inside the convex polygon ``clip``.

    Both are lists of (x, y) corners in order.  The subject is cut by the
    line of each edge a -> b of ``clip`` in turn, keeping the side the clip
    polygon lies on (the sign of the cross product, for either winding).
    """
    winding = 1.0 if _shoelace(clip) > 0 else -1.0
    out = list(subject)
    for a, b in zip(clip, clip[1:] + clip[:1]):
        points, out = out, []
        for p, q in zip(points[-1:] + points[:-1], points):  # every edge p -> q of the polygon so far
            sp, sq = winding * _cross(a, b, p), winding * _cross(a, b, q)  # > 0 inside, < 0 outside
            if sq >= 0:
                if sp < 0:  # coming in: the crossing point, then q
                    out.append(_crossing(p, q, sp, sq))
                out.append(q)
            elif sp >= 0:  # going out: only the crossing point
                out.append(_crossing(p, q, sp, sq))
    return out


def _cross(a, b, p) -> float:
    """(b - a) x (p - a): positive on one side of the line a -> b, negative on the other, 0 on it."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


def _crossing(p, q, sp: float, sq: float) -> tuple:
    """The point where the edge p -> q crosses the line whose side values at p and q are sp and sq."""
    t = sp / (sp - sq)
    return (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))


def polygon_iou(g, h) -> float:
    """IoU of two grasp rectangles by clipping one polygon with the other: the readable reference.

    g, h: one grasp each, ``[x, y, w, h, theta]`` (pixels, radians).  The
    rectangle g's corners (:func:`course_lib.grasp.to_corners`) are clipped
    by each edge of h (Sutherland-Hodgman), the shoelace formula gives the
    area of what is left, and IoU = inter / (area g + area h - inter), 0 when
    either rectangle has no area.  This is what :func:`iou` computes, for all
    pairs at once and faster; the tests hold the two together.

    >>> polygon_iou([0, 0, 10, 4, 0], [5, 0, 10, 4, 0])  # 20 / (40 + 40 - 20)
    0.3333333333333333
    """
    g, h = _rectangles(g, "g"), _rectangles(h, "h")
    if len(g) != 1 or len(h) != 1:
        raise ValueError(f"g, h: expected one rectangle each, got {len(g)} and {len(h)}")
    area_g, area_h = g[0, 2] * g[0, 3], h[0, 2] * h[0, 3]
    if area_g == 0 or area_h == 0:
        return 0.0
    corners_g = [tuple(c) for c in to_corners(g)[0].tolist()]
    corners_h = [tuple(c) for c in to_corners(h)[0].tolist()]
    inter = abs(_shoelace(_clip(corners_g, corners_h)))
    return float(min(max(inter / (area_g + area_h - inter), 0.0), 1.0))


def angle_diff(a, b) -> np.ndarray:
    """Absolute angle differences of grasps, modulo pi, every a with every b.

    a: (N, 5) grasps and b: (M, 5) grasps; only theta (column 4, radians) is
    used.  A grasp is the same grasp turned by pi, so the difference is taken
    modulo pi and folded: the result is (N, M) float64 radians in [0, pi/2].

    >>> d = angle_diff([[0, 0, 1, 1, np.deg2rad(89)]], [[0, 0, 1, 1, np.deg2rad(-89)]])
    >>> np.round(np.rad2deg(d), 6)
    array([[2.]])
    """
    ta = as_grasps(a, "a")[:, 4]
    tb = as_grasps(b, "b")[:, 4]
    r = np.mod(ta[:, None] - tb[None, :], np.pi)
    return np.minimum(r, np.pi - r)


# --------------------------------------------------------------------------- the rectangle metric


def _check_criterion(criterion: str, iou_thr):
    check_choice(criterion, "criterion", CRITERIA)
    if iou_thr is None:
        return DEFAULT_THRESHOLDS[criterion]
    return check_float(iou_thr, "iou_thr", low=0.0, high=1.0)


def _check_angle(angle_thr_deg) -> float:
    """The angle threshold in radians; ValueError unless it is a finite number of degrees >= 0."""
    return np.deg2rad(check_float(angle_thr_deg, "angle_thr_deg", low=0.0))


def _overlap(pred: np.ndarray, gts: np.ndarray, criterion: str) -> np.ndarray:
    """(N, M) IoU ('jaccard') or intersection / gt area ('gt_overlap')."""
    if criterion == "jaccard":
        return iou(pred, gts)
    inter = _intersection_matrix(pred, gts)
    gt_area = _areas(gts)[None, :]
    out = np.zeros_like(inter)
    np.divide(inter, gt_area, out=out, where=gt_area > 0)
    return np.clip(out, 0.0, 1.0)


def grasp_correct(pred, gts, iou_thr=None, angle_thr_deg=30.0, criterion="jaccard") -> np.ndarray:
    """Which predictions are correct grasps under the rectangle metric.

    pred: (N, 5) or scored (N, 6) predicted grasps; gts: (M, 5) ground-truth
    grasps of ONE image (pixels, radians).  A prediction is correct when some
    ground truth g has ``angle_diff(pred, g) < angle_thr_deg`` (degrees,
    modulo 180) and

    * ``criterion='jaccard'``: IoU(pred, g) > iou_thr, default 0.25;
    * ``criterion='gt_overlap'``: area(pred & g) / area(g) > iou_thr,
      default 0.30 (Wang et al. 2016).

    ``iou_thr=None`` picks that criterion's default.  Returns (N,) bool; with
    no ground truth nothing is correct.  Raises ValueError naming the
    argument for an unknown criterion, ``iou_thr`` outside [0, 1],
    ``angle_thr_deg`` NaN, infinite or negative (a threshold that would
    silently fail every prediction), or rectangles that :func:`iou` refuses.

    >>> gts = np.array([[50, 50, 40, 20, np.deg2rad(89)]])
    >>> pred = np.array([[52, 50, 40, 20, np.deg2rad(-89), 0.9],   # 2 deg apart
    ...                  [52, 50, 40, 20, 0.0, 0.8]])               # 89 deg apart
    >>> grasp_correct(pred, gts)
    array([ True, False])
    """
    thr = _check_criterion(criterion, iou_thr)
    angle_thr = _check_angle(angle_thr_deg)
    pred, gts = _rectangles(pred, "pred"), _rectangles(gts, "gts")
    if len(pred) == 0 or len(gts) == 0:
        return np.zeros(len(pred), dtype=bool)
    ok = (_overlap(pred, gts, criterion) > thr) & (angle_diff(pred, gts) < angle_thr)
    return ok.any(axis=1)


def _ground_truth(sample, i: int) -> np.ndarray:
    if isinstance(sample, dict):
        if "grasps" not in sample:
            raise ValueError(f"samples[{i}]: a sample dict needs the ground truth under key 'grasps'")
        sample = sample["grasps"]
    return _rectangles(sample, f"samples[{i}]")


def _top_predictions(p, i: int, top_k: int) -> np.ndarray:
    try:
        empty = p is None or np.size(p) == 0  # no predictions for this image
    except ValueError:  # a ragged list: as_grasps below says so, naming the entry
        empty = False
    if empty:
        return np.zeros((0, 5))
    p = as_grasps(p, f"predictions[{i}]")
    if p.shape[1] >= 6:
        if not np.all(np.isfinite(p[:, 5])):  # NaN compares False and would pass the order check
            raise ValueError(f"predictions[{i}]: scores (column 5) must be finite")
        if len(p) > 1 and np.any(np.diff(p[:, 5]) > 0):
            raise ValueError(f"predictions[{i}]: scored predictions must be sorted best first (score column 5 non-increasing)")
    return _rectangles(p[:top_k], f"predictions[{i}]")


def _as_list(items, name: str) -> list:
    if isinstance(items, (dict, str, bytes)) or items is None:
        raise ValueError(f"{name}: expected a list with one entry per image, got {type(items).__name__}")
    try:
        return list(items)
    except TypeError:
        raise ValueError(f"{name}: expected a list with one entry per image, got {type(items).__name__}") from None


def evaluate(predictions, samples, top_k=1, iou_thr=None, angle_thr_deg=30.0, criterion="jaccard") -> dict:
    """Grasp detection accuracy over images, by the rectangle metric.

    predictions: a list with one entry per image, each an (N, 6) array of
    scored predictions sorted best first (or (N, 5), taken as already in
    order; an empty array, ``[]`` or None for an image with none).  samples: a list of the same length of sample dicts
    (ground truth (M, 5) under key ``'grasps'``) or of (M, 5) arrays.  An
    image counts as correct when any of its first ``top_k`` predictions is
    correct by :func:`grasp_correct` with ``iou_thr``, ``angle_thr_deg`` and
    ``criterion``; an image with no predictions counts as wrong.

    Returns a dict:

    * ``'accuracy'`` (float in [0, 1]), ``'n_correct'``, ``'n_images'``;
    * ``'top_k'``, ``'criterion'``, ``'iou_thr'`` (the threshold used, after
      the default for ``None``), ``'angle_thr_deg'``;
    * ``'per_image'``: (n_images,) bool;
    * ``'curve'``: accuracy over the grid grasp papers tabulate, a dict with
      ``'iou_thresholds'`` (0.20, 0.25, 0.30, 0.35; overlap thresholds for
      ``'gt_overlap'``), ``'angle_thresholds_deg'`` (10, 15, 20, 25, 30) and
      ``'accuracy'`` of shape (4, 5).

    Raises ValueError (naming the argument, or the entry as
    ``predictions[i]`` / ``samples[i]``) when the lengths differ, the lists
    are empty, top_k is not a positive integer, the criterion is unknown,
    ``iou_thr`` is not in [0, 1], ``angle_thr_deg`` is NaN, infinite or
    negative, an entry holds anything but real numbers (complex numbers,
    dicts), a score is not finite, or the scores are not sorted best first.

    >>> gts = [np.array([[50, 50, 40, 20, 0.0]]), np.array([[30, 30, 20, 10, 1.0]])]
    >>> preds = [np.array([[51, 50, 40, 20, 0.1, 0.9]]), np.zeros((0, 6))]
    >>> r = evaluate(preds, gts)
    >>> r["accuracy"], r["per_image"]
    (0.5, array([ True, False]))
    """
    thr = _check_criterion(criterion, iou_thr)
    angle_thr = _check_angle(angle_thr_deg)
    top_k = check_int(top_k, "top_k", low=1)
    predictions, samples = _as_list(predictions, "predictions"), _as_list(samples, "samples")
    if len(predictions) != len(samples):
        raise ValueError(f"predictions and samples: lengths differ ({len(predictions)} vs {len(samples)})")
    if not predictions:
        raise ValueError("predictions and samples: both empty, nothing to evaluate")
    iou_grid = CURVE_IOU_THRESHOLDS
    angle_grid = np.deg2rad(CURVE_ANGLE_THRESHOLDS_DEG)
    per_image = np.zeros(len(samples), dtype=bool)
    grid_hits = np.zeros((len(samples), len(iou_grid), len(angle_grid)), dtype=bool)
    for i, (p, s) in enumerate(zip(predictions, samples)):
        gts = _ground_truth(s, i)
        top = _top_predictions(p, i, int(top_k))
        if len(top) == 0 or len(gts) == 0:
            continue
        ov = _overlap(top, gts, criterion).ravel()
        ad = angle_diff(top, gts).ravel()
        per_image[i] = np.any((ov > thr) & (ad < angle_thr))
        grid_hits[i] = np.any((ov[:, None, None] > iou_grid[:, None]) & (ad[:, None, None] < angle_grid[None, :]), axis=0)
    n_correct = int(per_image.sum())
    return {
        "accuracy": n_correct / len(samples),
        "n_correct": n_correct,
        "n_images": len(samples),
        "top_k": int(top_k),
        "criterion": criterion,
        "iou_thr": thr,
        "angle_thr_deg": float(angle_thr_deg),
        "per_image": per_image,
        "curve": {
            "iou_thresholds": iou_grid.copy(),
            "angle_thresholds_deg": CURVE_ANGLE_THRESHOLDS_DEG.copy(),
            "accuracy": grid_hits.mean(axis=0),
        },
    }


def format_curve(result: dict) -> str:
    """The accuracy grid of :func:`evaluate` as a text table, in percent.

    Rows are the overlap thresholds (IoU for ``'jaccard'``, intersection
    over ground-truth area for ``'gt_overlap'``), columns the angle thresholds.

    >>> r = evaluate([np.array([[50, 50, 40, 20, 0.0]])], [np.array([[50, 50, 40, 20, 0.0]])])
    >>> print(format_curve(r))
    top-1 accuracy (%) over 1 images, criterion 'jaccard'
                < 10 deg  < 15 deg  < 20 deg  < 25 deg  < 30 deg
    IoU > 0.20     100.0     100.0     100.0     100.0     100.0
    IoU > 0.25     100.0     100.0     100.0     100.0     100.0
    IoU > 0.30     100.0     100.0     100.0     100.0     100.0
    IoU > 0.35     100.0     100.0     100.0     100.0     100.0
    """
    curve = result["curve"]
    criterion = result.get("criterion", "jaccard")
    label = "IoU >" if criterion == "jaccard" else "ov. >"
    lines = [
        f"top-{result.get('top_k', 1)} accuracy (%) over {result.get('n_images', '?')} images, criterion {criterion!r}",
        " " * 10 + "".join(f"{f'< {a:g} deg':>10s}" for a in curve["angle_thresholds_deg"]),
    ]
    for thr, row in zip(curve["iou_thresholds"], np.asarray(curve["accuracy"])):
        lines.append(f"{label} {thr:.2f}".ljust(10) + "".join(f"{100 * v:10.1f}" for v in row))
    return "\n".join(lines)
