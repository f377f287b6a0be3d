"""Where to look for a grasp: Lenz's sliding window and his two-net cascade.

A Lenz-style detector scores grasp rectangles; this module decides *which*
rectangles it scores.  Everything here is independent of the networks: a
search takes a ``score_fn(grasps (N, 5)) -> (N,)`` and counts how many
rectangles it asked about (the "network evaluations").

1. :func:`sliding_window_candidates` -- Lenz, Lee & Saxena (IJRR 2015),
   section 5: every rectangle of a grid of centres, angles and sizes inside
   each graspable object's (padded) bounding box that lies mostly on the
   object.  Lenz stepped the centres by 10 px on 640 x 480 Kinect images;
   the default step is that scaled to the image height, ``10 * H / 480``
   (5.4 px at 260 x 346).  Angles 0, 15, ..., 165 degrees.
2. :func:`exhaustive_search` -- one network scores every candidate.
3. :func:`cascade_search` -- Lenz's cascade: a small network (50 + 50
   hidden units) scores every candidate, a large one (200 + 200) re-scores
   the best 100 (:func:`rerank`), and the large network's best wins.
   :func:`rank` orders scored rectangles, by probability (Lenz) or by
   GraspLab's neighbourhood vote (``course_lib.lenz.vote``).

Wang et al. (2016)'s closed loop, which scores far fewer rectangles, is
``course_lib.lenz.closed_loop``; its names stay importable from here.

Angles follow ``course_lib.grasp``: theta is the opening direction,
counter-clockwise on screen, normalised to [-pi/2, pi/2).  Lenz's 0..165
degree grid therefore appears as -90, -75, ..., 75 degrees.

Every search returns a :class:`SearchResult`: the scored rectangles best
first, as (K, 6) ``[x, y, w, h, theta, score]``, the segment each came
from, and the evaluation counts.

(Over 500 lines because the grid, its argument checks and the result type
are shared by both searches here and by the closed loop: one home for them.)

>>> mask = np.zeros((120, 160), bool); mask[50:70, 40:120] = True    # a bar, 80 x 20 px
>>> cands = sliding_window_candidates([mask], mask.shape)
>>> cands.shape[1], bool((cands[:, 2] >= cands[:, 3]).all())
(5, True)
>>> def score(g):       # prefers openings across the bar (theta near 90 deg), 28 px wide
...     return np.exp(-np.cos(g[:, 4]) ** 2 - ((g[:, 2] - 28) / 10) ** 2)
>>> best = exhaustive_search(cands, score).best
>>> bool(abs(abs(np.degrees(best[4])) - 90) < 1)
True
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import cv2
import numpy as np

from course_lib.checks import check_float, check_int
from course_lib.grasp import as_grasps, normalize_angle
from course_lib.lenz.vote import neighbourhood_vote

__all__ = [
    "DEFAULT_ANGLES_DEG",
    "DEFAULT_WIDTHS_PX",
    "DEFAULT_HEIGHTS_PX",
    "SearchResult",
    "lenz_step_px",
    "grasp_size_grid",
    "mask_fraction",
    "valid_candidates",
    "sliding_window_candidates",
    "exhaustive_search",
    "rank",
    "rerank",
    "cascade_search",
    # shared with course_lib.lenz.closed_loop
    "MIN_SIDE_PX",
    "check_image_shape",
    "positive_values",
    "search_regions",
    "corners_inside",
    "grid_cells",
    "checked_scores",
    "ranked_result",
]

# moved to course_lib.lenz.closed_loop (issue 9); still importable from here
_MOVED = {"closed_loop_search", "angle_mean_std", "geometry_seeds"}


def __getattr__(name: str):
    if name in _MOVED:
        from course_lib.lenz import closed_loop

        return getattr(closed_loop, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: Lenz's orientations: 0, 15, ..., 165 degrees (12 angles).
DEFAULT_ANGLES_DEG = tuple(range(0, 180, 15))

#: Openings w (pixels), for the synthetic DAVIS scenes (260 x 346, camera at
#: 0.4-0.8 m), whose positive grasps open 6.6-59 px (1st-99th percentile of
#: data/generated/small): ``grasp_size_grid`` of a third of its positives
#: (the median of each of 7 equal-count bins).  Other data: fit a grid with
#: :func:`grasp_size_grid`, as ``train_lenz`` does.
DEFAULT_WIDTHS_PX = (9.2, 11.4, 13.3, 15.6, 19.8, 29.8, 46.0)

#: Jaw sizes h (pixels): the gripper's 18 mm jaw seen from 0.4-0.8 m is
#: 6.8-14.5 px; the medians of the two halves of the positives' h.
DEFAULT_HEIGHTS_PX = (8.0, 11.4)

#: No rectangle side below this (pixels).
MIN_SIDE_PX = 2.0


# --------------------------------------------------------------------------
# argument checks (shared with the closed loop)
# --------------------------------------------------------------------------


def check_image_shape(image_shape) -> tuple[int, int]:
    """(H, W) as positive ints from an image shape (extra entries ignored); ValueError naming image_shape."""
    try:
        h, w = (int(v) for v in tuple(image_shape)[:2])
    except (TypeError, ValueError):
        raise ValueError(f"image_shape: expected (H, W), got {image_shape!r}") from None
    if h < 1 or w < 1:
        raise ValueError(f"image_shape: expected positive (H, W), got {image_shape!r}")
    return h, w


def positive_values(values, name: str) -> np.ndarray:
    """The distinct values, sorted, as (K,) float64, K >= 1, each finite and > 0; ValueError naming ``name``."""
    a = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name}: expected one or more positive numbers, got {values!r}")
    return np.unique(a)


def search_regions(segments, shape: tuple[int, int], graspable_only: bool) -> list[tuple[int, np.ndarray, tuple]]:
    """(index, mask, bbox) of each segment to search: Segments (graspable ones) or (H, W) bool masks.

    segments: a list of ``Segment`` (only graspable ones with ``graspable_only``) or of (H, W) masks, or
    one mask; empty masks are skipped.  bbox: ``(x0, y0, x1, y1)``, half-open, pixels.
    """
    if isinstance(segments, np.ndarray) and segments.ndim == 2:
        segments = [segments]
    out = []
    for i, s in enumerate(segments):
        if hasattr(s, "mask"):
            if graspable_only and not getattr(s, "graspable", True):
                continue
            mask = np.asarray(s.mask)
        else:
            mask = np.asarray(s)
        if mask.shape != shape:
            raise ValueError(f"segments[{i}]: mask shape {mask.shape} does not match image_shape {shape}")
        mask = mask.astype(bool, copy=False)
        if not mask.any():
            continue
        ys, xs = np.nonzero(mask)
        out.append((i, mask, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)))
    return out


# --------------------------------------------------------------------------
# the grid
# --------------------------------------------------------------------------


def lenz_step_px(image_shape) -> float:
    """Lenz's 10 px centre step on 480-row images, scaled to this image: ``10 * H / 480`` pixels.

    >>> lenz_step_px((480, 640)), round(lenz_step_px((260, 346)), 2)
    (10.0, 5.42)
    """
    h, _ = check_image_shape(image_shape)
    return 10.0 * h / 480.0


def grasp_size_grid(grasps, n_widths: int = 7, n_heights: int = 2):
    """Grids of openings w and jaw sizes h that fit the given grasps: equal-count quantiles.

    grasps: (M, 5) positives (e.g. the training set's, concatenated), pixels.
    n_widths, n_heights: how many grid values.  Value k of a grid of n is the
    ``100 (k + 0.5) / n``-th percentile of the sizes (the median of the k-th
    of n equal-count bins), so the grid is dense where the grasps are:
    for the synthetic training set, w = 9.2, 11.4, 13.3, 15.6, 19.8, 29.8,
    46 px and h = 8.0, 11.4 px.  Returns ``(widths, heights)``: tuples of
    floats rounded to 0.1 px (at least 2 px), without repeats.

    >>> g = np.array([[0, 0, w, 10, 0] for w in (8, 16, 32, 64)], float)
    >>> grasp_size_grid(g, n_widths=2, n_heights=1)    # the 25th and 75th percentiles (linear interpolation)
    ((14.0, 40.0), (10.0,))
    """
    g = as_grasps(grasps, "grasps")
    if len(g) == 0:
        raise ValueError("grasps: need at least one grasp to fit a size grid")
    n_widths, n_heights = check_int(n_widths, "n_widths", low=1), check_int(n_heights, "n_heights", low=1)

    def grid(v, n):
        vals = np.maximum(np.percentile(v, 100.0 * (np.arange(n) + 0.5) / n), MIN_SIDE_PX)
        return tuple(float(x) for x in np.unique(np.round(vals, 1)))

    return grid(g[:, 2], n_widths), grid(g[:, 3], n_heights)


@functools.lru_cache(maxsize=8)
def _sample_offsets(k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k*k,) offsets in units of the side, cell centres of a k x k grid over [-0.5, 0.5]^2 (read-only,
    computed once per k: every search round asks for them)."""
    t = (np.arange(k) + 0.5) / k - 0.5
    u, v = np.meshgrid(t, t, indexing="xy")
    u, v = u.ravel(), v.ravel()
    u.flags.writeable = False
    v.flags.writeable = False
    return u, v


def mask_fraction(grasps, mask, samples_per_side: int = 8, segment=None) -> np.ndarray:
    """Fraction of each rectangle that lies on ``mask``, by point sampling.

    grasps: (N, 5) rectangles (pixels, radians).  mask: (H, W) bool; or,
    with ``segment``, (S, H, W) bool, one mask per segment, and segment the
    (N,) index in it of each rectangle's mask (so one call serves every
    segment of an image; the result is that of each rectangle on its own
    mask).
    Each rectangle is sampled at the centres of a ``samples_per_side`` x
    ``samples_per_side`` grid of cells over it; a sample counts when the
    nearest pixel is in the mask (samples outside the image do not count).
    Returns (N,) float64 in [0, 1], exact to ``1 / samples_per_side**2``
    for rectangles much larger than a pixel.

    >>> m = np.zeros((20, 20), bool); m[:, :10] = True     # columns 0..9 cover x in [-0.5, 9.5)
    >>> mask_fraction([[9.5, 10.0, 8.0, 4.0, 0.0]], m).tolist()   # x in [5.5, 13.5]: half on it
    [0.5]
    """
    g = as_grasps(grasps, "grasps")
    m = np.asarray(mask)
    if segment is None and m.ndim != 2:
        raise ValueError(f"mask: expected an (H, W) mask, got shape {m.shape}")
    if segment is not None:
        if m.ndim != 3:
            raise ValueError(f"mask: with segment, expected an (S, H, W) stack of masks, got shape {m.shape}")
        seg = np.asarray(segment).reshape(-1)
        if seg.shape != (len(g),) or (seg.size and (seg.dtype.kind not in "iu" or seg.min() < 0
                                                     or seg.max() >= m.shape[0])):
            raise ValueError(f"segment: expected {len(g)} indices in [0, {m.shape[0]}), got {segment!r}")
    m = m.astype(bool, copy=False)
    k = check_int(samples_per_side, "samples_per_side", low=1)
    if len(g) == 0:
        return np.zeros(0)
    u, v = _sample_offsets(k)
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    a = g[:, 2, None] * u[None, :]  # along the opening d = (cos t, -sin t)
    b = g[:, 3, None] * v[None, :]  # along the jaw n = (sin t, cos t)
    # pixel i covers [i - 0.5, i + 0.5)
    px = np.floor(g[:, 0, None] + a * c[:, None] + b * s[:, None] + 0.5).astype(np.int64)
    py = np.floor(g[:, 1, None] - a * s[:, None] + b * c[:, None] + 0.5).astype(np.int64)
    h, w = m.shape[-2:]
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    hit = np.zeros(px.shape, bool)
    if segment is None:
        hit[inside] = m[py[inside], px[inside]]
    else:
        hit[inside] = m[np.broadcast_to(seg[:, None], px.shape)[inside], py[inside], px[inside]]
    return hit.mean(axis=1)


def corners_inside(g: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(N,) bool: all four corners within [0, W-1] x [0, H-1] (pixel centres)."""
    if len(g) == 0:
        return np.zeros(0, bool)
    # the corners of course_lib.grasp.to_corners, with its arithmetic in its order (so the same floats),
    # without building the (N, 4, 2) array: every search round calls this
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    hwx, hwy = g[:, 2] / 2 * c, g[:, 2] / 2 * -s
    hhx, hhy = g[:, 3] / 2 * s, g[:, 3] / 2 * c
    h, w = shape
    ok = np.ones(len(g), bool)
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):  # p0..p3: c -/+ hw -/+ hh
        x = (g[:, 0] + hwx if sx > 0 else g[:, 0] - hwx)
        x = x + hhx if sy > 0 else x - hhx
        y = (g[:, 1] + hwy if sx > 0 else g[:, 1] - hwy)
        y = y + hhy if sy > 0 else y - hhy
        ok &= (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    return ok


def valid_candidates(grasps, mask, image_shape, min_mask_fraction: float = 0.5, segment=None) -> np.ndarray:
    """(N,) bool: the rectangles a search may score.

    A rectangle is valid when all four corners are inside the image and at
    least ``min_mask_fraction`` of it lies on ``mask`` (:func:`mask_fraction`;
    with ``segment``, mask is an (S, H, W) stack and each rectangle is
    tested on its own segment's mask).

    >>> m = np.zeros((20, 20), bool); m[5:15, 5:15] = True
    >>> valid_candidates([[10, 10, 8, 4, 0.0], [1, 1, 8, 4, 0.0]], m, m.shape).tolist()
    [True, False]
    """
    g = as_grasps(grasps, "grasps")
    shape = check_image_shape(image_shape)
    ok = corners_inside(g, shape)
    if ok.any():
        frac = check_float(min_mask_fraction, "min_mask_fraction", low=0.0, high=1.0)
        sub = None if segment is None else np.asarray(segment).reshape(-1)
        if sub is not None and sub.shape != (len(g),):
            raise ValueError(f"segment: expected {len(g)} indices, got shape {sub.shape}")
        ok[ok] = mask_fraction(g[ok], mask, segment=None if sub is None else sub[ok]) >= frac
    return ok


def grid_cells(mask, bbox, shape, theta, sizes, step: float, pad: float) -> np.ndarray:
    """The sliding window's cells around one segment, before the validity test: (N, 5) rectangles.

    mask: (H, W) bool; bbox: its ``(x0, y0, x1, y1)`` (``search_regions``); theta: (A,) radians;
    sizes: (S, 2) ``(w, h)`` pairs.  Centres on the image-wide grid ``(i * step, j * step)`` inside the
    bounding box padded by ``pad`` (and inside the image); cells whose centre is farther from the mask
    than their half-diagonal (+1 px) are left out, since no part of them can lie on it.  Ordered by
    size, angle, then centre (row-major).  :func:`sliding_window_candidates` keeps the valid ones; the
    closed loop draws its coarse seeds from them.
    """
    x0, y0, x1, y1 = bbox
    xs = np.arange(math.ceil(max(x0 - pad, 0) / step), math.floor(min(x1 - 1 + pad, shape[1] - 1) / step) + 1) * step
    ys = np.arange(math.ceil(max(y0 - pad, 0) / step), math.floor(min(y1 - 1 + pad, shape[0] - 1) / step) + 1) * step
    if xs.size == 0 or ys.size == 0:
        return np.zeros((0, 5))
    cx, cy = np.meshgrid(xs, ys, indexing="xy")
    cx, cy = cx.ravel(), cy.ravel()
    # distance from each centre to the mask: a rectangle whose half-diagonal is shorter cannot touch it
    dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
    d_c = dist[np.clip(np.rint(cy).astype(int), 0, shape[0] - 1), np.clip(np.rint(cx).astype(int), 0, shape[1] - 1)]
    out = []
    for w, h in sizes:
        near = d_c <= 0.5 * math.hypot(w, h) + 1.0
        n_c = int(near.sum())
        if not n_c:
            continue
        g = np.empty((theta.size * n_c, 5))
        g[:, 0] = np.tile(cx[near], theta.size)
        g[:, 1] = np.tile(cy[near], theta.size)
        g[:, 2], g[:, 3] = w, h
        g[:, 4] = np.repeat(theta, n_c)
        out.append(g)
    return np.concatenate(out) if out else np.zeros((0, 5))


def sliding_window_candidates(
    segments,
    image_shape,
    angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG,
    step_px: float | None = None,
    widths_px: Sequence[float] = DEFAULT_WIDTHS_PX,
    heights_px: Sequence[float] = DEFAULT_HEIGHTS_PX,
    min_mask_fraction: float = 0.5,
    pad_px: float = 20.0,
    *,
    graspable_only: bool = True,
    return_segments: bool = False,
):
    """Lenz's exhaustive grid of grasp rectangles on the graspable objects.

    segments: a list of ``course_lib.segmentation.Segment`` (only the
    graspable ones are searched, unless ``graspable_only=False``) or of
    (H, W) bool masks (all searched), or one mask.  image_shape: (H, W).
    angles_deg: orientations of the opening in degrees, Lenz's 0, 15, ...,
    165 by default; theta = the angle in radians, normalised to [-pi/2,
    pi/2).  step_px: the spacing of the centre grid (pixels); None means
    Lenz's 10 px at 480 rows scaled to this image, :func:`lenz_step_px`.
    The centres lie on the image-wide grid ``(i * step, j * step)`` inside
    each segment's bounding box padded by ``pad_px`` on every side.
    widths_px, heights_px: the grids of opening w and jaw size h (pixels);
    only pairs with ``w >= h`` are used (see ``DEFAULT_WIDTHS_PX``).
    min_mask_fraction: keep a rectangle only if at least this fraction of
    it lies on its segment's mask (:func:`mask_fraction`, 8 x 8 samples);
    and only if all its corners are inside the image.

    Returns (N, 5) float64 ``[x, y, w, h, theta]`` candidates; with
    ``return_segments=True`` also (N,) int64, the position in ``segments``
    of each candidate's segment.  Candidates of one segment come together,
    ordered by size, angle, then centre (row-major); a rectangle proposed
    by two segments (their padded boxes overlap) is kept once, for the first.

    >>> m = np.zeros((100, 100), bool); m[40:60, 30:70] = True
    >>> g, seg = sliding_window_candidates([m], m.shape, return_segments=True)
    >>> sorted(set(np.round(np.degrees(g[:, 4])).astype(int).tolist()))[:3], set(seg.tolist())
    ([-90, -75, -60], {0})
    """
    shape = check_image_shape(image_shape)
    step = lenz_step_px(shape) if step_px is None else float(step_px)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step_px: expected a positive number of pixels or None, got {step_px!r}")
    angles = np.asarray(angles_deg, dtype=np.float64).ravel()
    if angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError(f"angles_deg: expected one or more finite angles in degrees, got {angles_deg!r}")
    theta = np.unique(normalize_angle(np.deg2rad(angles)))
    widths, heights = positive_values(widths_px, "widths_px"), positive_values(heights_px, "heights_px")
    sizes = np.array([(w, h) for w in widths for h in heights if w >= h])
    if len(sizes) == 0:
        raise ValueError(f"widths_px, heights_px: no pair with w >= h in {widths_px!r} x {heights_px!r}")
    frac = check_float(min_mask_fraction, "min_mask_fraction", low=0.0, high=1.0)
    pad = float(pad_px)
    if not (math.isfinite(pad) and pad >= 0):
        raise ValueError(f"pad_px: expected a number of pixels >= 0, got {pad_px!r}")

    out, owner = [], []
    for index, mask, bbox in search_regions(segments, shape, graspable_only):
        g = grid_cells(mask, bbox, shape, theta, sizes, step, pad)
        g = g[corners_inside(g, shape)]
        if len(g):
            g = g[mask_fraction(g, mask) >= frac]
        out.append(g)
        owner.append(np.full(len(g), index, np.int64))
    cands = np.concatenate(out) if out else np.zeros((0, 5))
    seg = np.concatenate(owner) if owner else np.zeros(0, np.int64)
    if len(set(seg.tolist())) > 1:  # overlapping boxes propose some rectangles twice: keep the first
        _, first = np.unique(np.round(cands, 6), axis=0, return_index=True)
        first = np.sort(first)
        cands, seg = cands[first], seg[first]
    return (cands, seg) if return_segments else cands


# --------------------------------------------------------------------------
# results and the two grid searches
# --------------------------------------------------------------------------


@dataclass
class SearchResult:
    """What a search found and what it cost.

    grasps: (K, 6) ``[x, y, w, h, theta, score]``, best first.  The score is
    the deciding network's probability, or with a neighbourhood vote
    (:func:`neighbourhood_vote`) the mean of its probabilities over the
    rectangle's grid neighbourhood; ``probability`` (K,) always holds the
    network's own probability of each row.  segment: (K,) int64, the
    position in the ``segments`` list of each row's segment (-1: unknown).
    evaluations: the number of rectangles each scoring function was asked
    about, e.g. ``{'small': 11200, 'large': 100}`` for the cascade.
    method: 'exhaustive', 'cascade' or 'closed_loop'.  history: the closed
    loop's rounds (see :func:`closed_loop_search`), else empty.
    first_stage: every rectangle the first network scored, with its score,
    (N, 6) in the order scored (the cascade and the closed loop).
    """

    grasps: np.ndarray
    segment: np.ndarray
    evaluations: dict
    method: str
    history: list = field(default_factory=list)
    first_stage: np.ndarray | None = None
    probability: np.ndarray | None = None

    @property
    def n_evaluations(self) -> int:
        """Rectangles scored in total, over every network."""
        return int(sum(self.evaluations.values()))

    @property
    def best(self) -> np.ndarray:
        """(6,) the winning rectangle and its score; ValueError when nothing was found."""
        if len(self.grasps) == 0:
            raise ValueError("SearchResult: the search found no candidate")
        return self.grasps[0]


def checked_scores(score_fn: Callable, g: np.ndarray, name: str) -> np.ndarray:
    """score_fn(g) as (N,) float64, or ValueError naming the function."""
    if len(g) == 0:
        return np.zeros(0)
    s = np.asarray(score_fn(g), dtype=np.float64).reshape(-1)
    if s.shape != (len(g),):
        raise ValueError(f"{name}: expected {len(g)} scores for {len(g)} rectangles, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name}: returned a NaN or infinite score")
    return s


def _candidate_args(candidates, segment):
    g = as_grasps(candidates, "candidates")[:, :5]
    seg = np.full(len(g), -1, np.int64) if segment is None else np.asarray(segment, dtype=np.int64).reshape(-1)
    if seg.shape != (len(g),):
        raise ValueError(f"segment: expected {len(g)} segment indices, got shape {seg.shape}")
    return g, seg


def ranked_result(g, p, seg, method, evaluations, vote_step_px, top_k=None, small_vote=None, **extra) -> SearchResult:
    """A :class:`SearchResult` of scored rectangles, ranked by probability, or by their neighbourhood
    vote when vote_step_px is set (averaged with ``small_vote`` when that is given); ties by the
    probability; the best ``top_k`` (None: all).  ``extra`` goes to the SearchResult (history, ...)."""
    score = p if vote_step_px is None else neighbourhood_vote(g, p, vote_step_px)
    if vote_step_px is not None and small_vote is not None:
        score = 0.5 * (score + small_vote)
    order = np.lexsort((-p, -score))  # best score first, ties broken by the probability
    if top_k is not None:
        order = order[:top_k]
    rows = np.column_stack([g[order, :5], score[order]]) if len(order) else np.zeros((0, 6))
    return SearchResult(rows, seg[order], evaluations, method, probability=p[order], **extra)


def exhaustive_search(candidates, score_fn: Callable, segment=None, top_k: int | None = None,
                      vote_step_px: float | None = None, n_vote: int = 100) -> SearchResult:
    """Score every candidate with one network and rank them.

    candidates: (N, 5) from :func:`sliding_window_candidates`.  score_fn:
    ``(M, 5) -> (M,)`` probabilities (called once, on all of them).
    segment: (N,) segment index of each candidate, or None.  top_k: keep
    the best k rows (None: all).  vote_step_px: rank the best ``n_vote`` by
    their :func:`neighbourhood_vote` on a grid of this step (GraspLab's
    addition; None: by probability, Lenz's arg-max).
    ``evaluations == {'score': N}``.

    >>> r = exhaustive_search([[5, 5, 4, 2, 0.0], [6, 5, 4, 2, 0.0]], lambda g: g[:, 0] / 10)
    >>> r.grasps[:, 5].tolist(), r.n_evaluations
    ([0.6, 0.5], 2)
    """
    g, seg = _candidate_args(candidates, segment)
    p = checked_scores(score_fn, g, "score_fn")
    if vote_step_px is not None:
        keep = np.argsort(-p, kind="stable")[:check_int(n_vote, "n_vote", low=1)]
        g, p, seg = g[keep], p[keep], seg[keep]
    return ranked_result(g, p, seg, "exhaustive", {"score": len(candidates)}, vote_step_px, top_k)


def rank(grasps, probability, segment=None, vote_step_px: float | None = None, small_vote=None):
    """Rank scored rectangles: by probability, or by their :func:`neighbourhood_vote` among themselves.

    By probability is Lenz's arg-max; the vote (and the mean with the small
    network's vote) is GraspLab's addition (``course_lib.lenz.vote``).

    grasps: (K, 5); probability: (K,); segment: (K,) or None.
    small_vote: (K,) or None; with ``vote_step_px``, a second vote for each
    rectangle (the small network's, over every rectangle it scored:
    :func:`neighbourhood_vote` with ``at=grasps``), and the rank score is
    the mean of the two votes.
    Returns ``(grasps (K, 6), segment (K,), probability (K,))``, best first
    (column 5: the vote, or the mean vote, when ``vote_step_px`` is set,
    else the probability; ties by the probability).

    >>> rows, seg, p = rank([[0, 0, 8, 4, 0.0], [5, 0, 8, 4, 0.0], [50, 0, 8, 4, 0.0]], [0.6, 0.6, 0.9], vote_step_px=5)
    >>> rows[:, 0].tolist(), p.tolist()
    ([0.0, 5.0, 50.0], [0.6, 0.6, 0.9])
    """
    g, seg = _candidate_args(grasps, segment)
    p = np.asarray(probability, dtype=np.float64).reshape(-1)
    if p.shape != (len(g),):
        raise ValueError(f"probability: expected {len(g)} values, got shape {p.shape}")
    if small_vote is not None:
        small_vote = np.asarray(small_vote, dtype=np.float64).reshape(-1)
        if small_vote.shape != (len(g),):
            raise ValueError(f"small_vote: expected {len(g)} values, got shape {small_vote.shape}")
    r = ranked_result(g, p, seg, "rank", {}, vote_step_px, small_vote=small_vote)
    return r.grasps, r.segment, r.probability


def rerank(finalists, score_fn: Callable, segment=None, vote_step_px: float | None = None, first_stage=None):
    """The second stage of the cascade: re-score the finalists with the large network and :func:`rank` them.

    finalists: (K, 5); score_fn: ``(K, 5) -> (K,)``, called once.
    first_stage: (M, 6) or None: every rectangle the small network scored,
    with its score; with ``vote_step_px`` the finalists are then ranked by
    the mean of the large network's vote and the small network's
    :func:`neighbourhood_vote` over these (``small_vote`` of :func:`rank`).
    Returns ``(grasps (K, 6), segment (K,), probability (K,))``, best first.
    """
    g, seg = _candidate_args(finalists, segment)
    small_vote = None
    if first_stage is not None and vote_step_px is not None:
        first = np.asarray(first_stage, dtype=np.float64).reshape(-1, 6)
        small_vote = neighbourhood_vote(first[:, :5], first[:, 5], vote_step_px, at=g)
    return rank(g, checked_scores(score_fn, g, "score_large"), seg, vote_step_px, small_vote)


def cascade_search(candidates, score_small: Callable, score_large: Callable, segment=None,
                   n_rerank: int = 100, vote_step_px: float | None = None, both_vote: bool = False) -> SearchResult:
    """Lenz's two-network cascade: the small net ranks all, the large net re-ranks its best ``n_rerank``.

    candidates: (N, 5).  score_small, score_large: ``(M, 5) -> (M,)``
    probabilities.  segment: (N,) segment index per candidate, or None.
    Lenz's cascade is the two stages; the votes are GraspLab's addition.
    vote_step_px: rank the re-scored finalists by their
    :func:`neighbourhood_vote` on a grid of this step, where cells outside
    the finalists count 0 (None: by the large network's probability,
    Lenz's arg-max).  both_vote (with vote_step_px): rank them by the mean
    of that vote and the small network's vote over every candidate (its
    neighbourhoods are whole: it scored them all), so both networks must
    agree.  Returns the finalists (at most ``n_rerank``), best
    first; ``evaluations == {'small': N, 'large': min(N, n_rerank)}``;
    ``first_stage`` holds every candidate with its small-network score.

    >>> g = [[x, 5, 4, 2, 0.0] for x in range(6)]
    >>> r = cascade_search(g, lambda g: g[:, 0] / 10, lambda g: 1 - g[:, 0] / 10, n_rerank=2)
    >>> r.grasps[:, 0].tolist(), r.evaluations
    ([4.0, 5.0], {'small': 6, 'large': 2})
    """
    g, seg = _candidate_args(candidates, segment)
    n_rerank = check_int(n_rerank, "n_rerank", low=1)
    s_small = checked_scores(score_small, g, "score_small")
    top = np.argsort(-s_small, kind="stable")[:n_rerank]
    first = np.column_stack([g, s_small]) if len(g) else np.zeros((0, 6))
    rows, seg_out, prob = rerank(g[top], score_large, seg[top], vote_step_px, first if both_vote else None)
    return SearchResult(rows, seg_out, {"small": len(g), "large": len(top)}, "cascade", first_stage=first,
                        probability=prob)
