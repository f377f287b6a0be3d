"""Where to look for a grasp: Lenz's sliding window, his two-net cascade, and Wang's closed loop.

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
2. :func:`cascade_search` -- Lenz's cascade: a small network (50 + 50
   hidden units) scores every candidate, a large one (200 + 200) re-scores
   the best 100, and the large network's best wins.
3. :func:`closed_loop_search` -- Wang et al. (2016)'s two-stage closed-loop
   estimation, written as a cross-entropy loop: candidates seeded from the
   object's geometry are scored, the best fraction (the elites) is kept, a
   small Gaussian mixture is fitted to them over (x, y, theta, w, h) and
   sampled for the next round, a few times.  It asks for far fewer scores
   than the grid and keeps every round's candidates for drawing.

Angles follow ``course_lib.grasp``: theta is the opening direction,
counter-clockwise on screen, normalised to [-pi/2, pi/2).  Lenz's 0..165
degree grid therefore appears as -90, -75, ..., 75 degrees.

Every search returns a :class:`SearchResult`: the scored rectangles best
first, as (K, 6) ``[x, y, w, h, theta, score]``, the segment each came
from, and the evaluation counts.

>>> mask = np.zeros((120, 160), bool); mask[50:70, 40:120] = True    # a bar, 80 x 20 px
>>> cands = sliding_window_candidates([mask], mask.shape)
>>> cands.shape[1], bool((cands[:, 2] >= cands[:, 3]).all())
(5, True)
>>> def score(g):       # prefers openings across the bar (theta near 90 deg), 28 px wide
...     return np.exp(-np.cos(g[:, 4]) ** 2 - ((g[:, 2] - 28) / 10) ** 2)
>>> res = closed_loop_search(score, [mask], mask.shape, seed=0)
>>> best = res.grasps[0]
>>> bool(abs(abs(np.degrees(best[4])) - 90) < 15), res.n_evaluations < len(cands)
(True, True)
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Callable, Sequence

import cv2
import numpy as np

from course_lib.grasp import as_grasps, normalize_angle, to_corners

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
    "neighbourhood_vote",
    "exhaustive_search",
    "rank",
    "rerank",
    "cascade_search",
    "angle_mean_std",
    "geometry_seeds",
    "closed_loop_search",
]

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

_MIN_SIDE_PX = 2.0  # no rectangle side below this


# --------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------


def _check_shape(image_shape) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in tuple(image_shape)[:2])
    except (TypeError, ValueError):
        raise ValueError(f"image_shape: expected (H, W), got {image_shape!r}") from None
    if h < 1 or w < 1:
        raise ValueError(f"image_shape: expected positive (H, W), got {image_shape!r}")
    return h, w


def _positive_values(values, name: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name}: expected one or more positive numbers, got {values!r}")
    return np.unique(a)


def _fraction(value, name: str) -> float:
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: expected a fraction in [0, 1], got {value!r}")
    return v


def _count(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _regions(segments, shape: tuple[int, int], graspable_only: bool) -> list[tuple[int, np.ndarray, tuple]]:
    """(index, mask, bbox) of each segment to search: Segments (graspable ones) or (H, W) bool masks."""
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
    h, _ = _check_shape(image_shape)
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
    n_widths, n_heights = _count(n_widths, "n_widths"), _count(n_heights, "n_heights")

    def grid(v, n):
        vals = np.maximum(np.percentile(v, 100.0 * (np.arange(n) + 0.5) / n), _MIN_SIDE_PX)
        return tuple(float(x) for x in np.unique(np.round(vals, 1)))

    return grid(g[:, 2], n_widths), grid(g[:, 3], n_heights)


def _sample_offsets(k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k*k,) offsets in units of the side, cell centres of a k x k grid over [-0.5, 0.5]^2."""
    t = (np.arange(k) + 0.5) / k - 0.5
    u, v = np.meshgrid(t, t, indexing="xy")
    return u.ravel(), v.ravel()


def mask_fraction(grasps, mask, samples_per_side: int = 8) -> np.ndarray:
    """Fraction of each rectangle that lies on ``mask``, by point sampling.

    grasps: (N, 5) rectangles (pixels, radians).  mask: (H, W) bool.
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
    if m.ndim != 2:
        raise ValueError(f"mask: expected an (H, W) mask, got shape {m.shape}")
    m = m.astype(bool, copy=False)
    k = _count(samples_per_side, "samples_per_side")
    if len(g) == 0:
        return np.zeros(0)
    u, v = _sample_offsets(k)
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    a = g[:, 2, None] * u[None, :]  # along the opening d = (cos t, -sin t)
    b = g[:, 3, None] * v[None, :]  # along the jaw n = (sin t, cos t)
    # pixel i covers [i - 0.5, i + 0.5)
    px = np.floor(g[:, 0, None] + a * c[:, None] + b * s[:, None] + 0.5).astype(np.int64)
    py = np.floor(g[:, 1, None] - a * s[:, None] + b * c[:, None] + 0.5).astype(np.int64)
    h, w = m.shape
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    hit = np.zeros(px.shape, bool)
    hit[inside] = m[py[inside], px[inside]]
    return hit.mean(axis=1)


def _corners_inside(g: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(N,) bool: all four corners within [0, W-1] x [0, H-1] (pixel centres)."""
    if len(g) == 0:
        return np.zeros(0, bool)
    c = to_corners(g)
    h, w = shape
    return np.all((c[..., 0] >= 0) & (c[..., 0] <= w - 1) & (c[..., 1] >= 0) & (c[..., 1] <= h - 1), axis=1)


def valid_candidates(grasps, mask, image_shape, min_mask_fraction: float = 0.5) -> np.ndarray:
    """(N,) bool: the rectangles a search may score.

    A rectangle is valid when all four corners are inside the image and at
    least ``min_mask_fraction`` of it lies on ``mask`` (:func:`mask_fraction`).

    >>> m = np.zeros((20, 20), bool); m[5:15, 5:15] = True
    >>> valid_candidates([[10, 10, 8, 4, 0.0], [1, 1, 8, 4, 0.0]], m, m.shape).tolist()
    [True, False]
    """
    g = as_grasps(grasps, "grasps")
    shape = _check_shape(image_shape)
    ok = _corners_inside(g, shape)
    if ok.any():
        ok[ok] = mask_fraction(g[ok], mask) >= _fraction(min_mask_fraction, "min_mask_fraction")
    return ok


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
    shape = _check_shape(image_shape)
    step = lenz_step_px(shape) if step_px is None else float(step_px)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step_px: expected a positive number of pixels or None, got {step_px!r}")
    angles = np.asarray(angles_deg, dtype=np.float64).ravel()
    if angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError(f"angles_deg: expected one or more finite angles in degrees, got {angles_deg!r}")
    theta = np.unique(normalize_angle(np.deg2rad(angles)))
    widths, heights = _positive_values(widths_px, "widths_px"), _positive_values(heights_px, "heights_px")
    sizes = np.array([(w, h) for w in widths for h in heights if w >= h])
    if len(sizes) == 0:
        raise ValueError(f"widths_px, heights_px: no pair with w >= h in {widths_px!r} x {heights_px!r}")
    frac = _fraction(min_mask_fraction, "min_mask_fraction")
    pad = float(pad_px)
    if not (math.isfinite(pad) and pad >= 0):
        raise ValueError(f"pad_px: expected a number of pixels >= 0, got {pad_px!r}")

    out, owner = [], []
    for index, mask, (x0, y0, x1, y1) in _regions(segments, shape, graspable_only):
        xs = np.arange(math.ceil(max(x0 - pad, 0) / step), math.floor(min(x1 - 1 + pad, shape[1] - 1) / step) + 1) * step
        ys = np.arange(math.ceil(max(y0 - pad, 0) / step), math.floor(min(y1 - 1 + pad, shape[0] - 1) / step) + 1) * step
        if xs.size == 0 or ys.size == 0:
            continue
        cx, cy = np.meshgrid(xs, ys, indexing="xy")
        cx, cy = cx.ravel(), cy.ravel()
        # distance from each centre to the mask: a rectangle whose half-diagonal is shorter cannot touch it
        dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
        d_c = dist[np.clip(np.rint(cy).astype(int), 0, shape[0] - 1), np.clip(np.rint(cx).astype(int), 0, shape[1] - 1)]
        for w, h in sizes:
            near = d_c <= 0.5 * math.hypot(w, h) + 1.0
            if not near.any():
                continue
            n_c = int(near.sum())
            g = np.empty((theta.size * n_c, 5))
            g[:, 0] = np.tile(cx[near], theta.size)
            g[:, 1] = np.tile(cy[near], theta.size)
            g[:, 2], g[:, 3] = w, h
            g[:, 4] = np.repeat(theta, n_c)
            keep = _corners_inside(g, shape)
            g = g[keep]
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


def _scores(score_fn: Callable, g: np.ndarray, name: str) -> np.ndarray:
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


def neighbourhood_vote(grasps, scores, step_px: float, angle_step_deg: float = 15.0, at=None) -> np.ndarray:
    """Each rectangle's score averaged over its grid neighbourhood among the given rectangles.

    grasps: (K, 5) rectangles on a sliding-window grid (centres ``step_px``
    apart, angles ``angle_step_deg`` apart); scores: (K,).  The neighbourhood
    of a rectangle is the 3 x 3 x 3 block of grid cells around it: centres
    within one step in x and in y, angle within one step (modulo 180
    degrees), the same w and h (within 1 %), 27 cells.  The vote is the sum
    of the scores found in those cells divided by 27: a cell that holds no
    rectangle counts as 0.  So a rectangle whose neighbours scored high
    too wins over an isolated peak: it is the mean score under a one-step
    error in placement or angle.  With probabilities the vote is in [0, 1].

    at: (Q, 5) rectangles to vote for, each over its neighbourhood among
    ``grasps`` (None: the grasps themselves).  Returns (Q,) or (K,).

    >>> g = np.array([[10, 10, 8, 4, 0.0], [15, 10, 8, 4, 0.0], [40, 10, 8, 4, 0.0]])
    >>> (neighbourhood_vote(g, [0.9, 0.9, 1.0], step_px=5) * 27).round(3).tolist()
    [1.8, 1.8, 1.0]
    >>> (neighbourhood_vote(g, [0.9, 0.9, 1.0], step_px=5, at=g[2:]) * 27).round(3).tolist()
    [1.0]
    """
    g = as_grasps(grasps, "grasps")[:, :5]
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape != (len(g),):
        raise ValueError(f"scores: expected {len(g)} scores, got shape {s.shape}")
    step = float(step_px)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step_px: expected a positive number of pixels, got {step_px!r}")
    q = g if at is None else as_grasps(at, "at")[:, :5]
    if len(q) == 0 or len(g) == 0:
        return np.zeros(len(q))
    reach, turn = 1.01 * step, math.radians(1.01 * float(angle_step_deg))
    # sorted by x, each rectangle's neighbours lie in one slice (a few % of them): no Q x K matrices
    order = np.argsort(g[:, 0], kind="stable")
    gx, gy, gt, s = g[order, 0], g[order, 1], g[order, 4], s[order]
    lw, lh = np.log(g[order, 2]), np.log(g[order, 3])
    first = np.searchsorted(gx, q[:, 0] - reach, side="left")
    last = np.searchsorted(gx, q[:, 0] + reach, side="right")
    qw, qh = np.log(q[:, 2]), np.log(q[:, 3])
    out = np.zeros(len(q))
    for i in range(len(q)):
        j = slice(first[i], last[i])
        near = ((np.abs(gy[j] - q[i, 1]) <= reach) & (np.abs(normalize_angle(gt[j] - q[i, 4])) <= turn)
                & (np.abs(lw[j] - qw[i]) < 0.01) & (np.abs(lh[j] - qh[i]) < 0.01))
        out[i] = s[j][near].sum()
    return out / 27.0


def _finish(g, p, seg, method, evaluations, vote_step_px, top_k=None, small_vote=None, **extra) -> SearchResult:
    """Rank rectangles by probability, or by their neighbourhood vote when vote_step_px is set
    (averaged with ``small_vote`` when that is given)."""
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
    their :func:`neighbourhood_vote` on a grid of this step (None: by
    probability, Lenz's arg-max).  ``evaluations == {'score': N}``.

    >>> r = exhaustive_search([[5, 5, 4, 2, 0.0], [6, 5, 4, 2, 0.0]], lambda g: g[:, 0] / 10)
    >>> r.grasps[:, 5].tolist(), r.n_evaluations
    ([0.6, 0.5], 2)
    """
    g, seg = _candidate_args(candidates, segment)
    p = _scores(score_fn, g, "score_fn")
    if vote_step_px is not None:
        keep = np.argsort(-p, kind="stable")[:_count(n_vote, "n_vote")]
        g, p, seg = g[keep], p[keep], seg[keep]
    return _finish(g, p, seg, "exhaustive", {"score": len(candidates)}, vote_step_px, top_k)


def rank(grasps, probability, segment=None, vote_step_px: float | None = None, small_vote=None):
    """Rank scored rectangles: by probability, or by their :func:`neighbourhood_vote` among themselves.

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
    r = _finish(g, p, seg, "rank", {}, vote_step_px, small_vote=small_vote)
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
    return rank(g, _scores(score_fn, g, "score_large"), seg, vote_step_px, small_vote)


def cascade_search(candidates, score_small: Callable, score_large: Callable, segment=None,
                   n_rerank: int = 100, vote_step_px: float | None = None, both_vote: bool = False) -> SearchResult:
    """Lenz's two-network cascade: the small net ranks all, the large net re-ranks its best ``n_rerank``.

    candidates: (N, 5).  score_small, score_large: ``(M, 5) -> (M,)``
    probabilities.  segment: (N,) segment index per candidate, or None.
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
    n_rerank = _count(n_rerank, "n_rerank")
    s_small = _scores(score_small, g, "score_small")
    top = np.argsort(-s_small, kind="stable")[:n_rerank]
    first = np.column_stack([g, s_small]) if len(g) else np.zeros((0, 6))
    rows, seg_out, prob = rerank(g[top], score_large, seg[top], vote_step_px, first if both_vote else None)
    return SearchResult(rows, seg_out, {"small": len(g), "large": len(top)}, "cascade", first_stage=first,
                        probability=prob)


# --------------------------------------------------------------------------
# the closed loop
# --------------------------------------------------------------------------


def angle_mean_std(theta, weights=None) -> tuple[float, float]:
    """Mean and spread of grasp angles, which live on a circle of period pi.

    theta: (N,) radians.  The mean is taken on the doubled angle, ``mean =
    atan2(sum w sin 2t, sum w cos 2t) / 2``, normalised to [-pi/2, pi/2);
    the spread is the weighted RMS of each angle's difference from it,
    wrapped to [-pi/2, pi/2).  So 89 and -89 degrees average to -90 (the
    same grasp direction), not 0.

    >>> m, s = angle_mean_std(np.radians([89.0, -89.0]))
    >>> round(float(abs(np.degrees(m))), 6), round(float(np.degrees(s)), 6)
    (90.0, 1.0)
    """
    t = np.asarray(theta, dtype=np.float64).reshape(-1)
    if t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError(f"theta: expected one or more finite angles, got {theta!r}")
    w = np.ones_like(t) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != t.shape or np.any(w < 0) or not w.sum() > 0:
        raise ValueError("weights: expected one non-negative weight per angle, not all zero")
    mean = float(normalize_angle(0.5 * math.atan2(float(np.sum(w * np.sin(2 * t))), float(np.sum(w * np.cos(2 * t))))))
    dev = normalize_angle(t - mean)
    return mean, float(np.sqrt(np.sum(w * dev * dev) / w.sum()))


def geometry_seeds(mask, heights_px: Sequence[float] = DEFAULT_HEIGHTS_PX, n_along: int = 5) -> np.ndarray:
    """Grasps suggested by a segment's shape: across its minimum-area rectangle, and along it.

    mask: (H, W) bool, one object.  The minimum-area rectangle of its pixels
    (``cv2.minAreaRect``) has a long side L and a short side S.  Seeds open
    across the short axis (theta along it) at ``n_along`` positions spread
    over the middle 80 % of L, with openings S + 0.3 h and S + 0.8 h (room
    for the fingers beside the object) for every jaw size h; plus one that
    opens along the long axis at the centre (L + 0.5 h), per jaw size.
    Returns (n_along * 2 * len(heights) + len(heights), 5); (0, 5) for an
    empty mask.

    >>> m = np.zeros((60, 80), bool); m[25:35, 10:70] = True     # 60 x 10 px, long axis along x
    >>> s = geometry_seeds(m, heights_px=(8.0,), n_along=3)
    >>> s.shape, sorted(set(np.round(np.abs(np.degrees(s[:, 4]))).astype(int).tolist()))
    ((7, 5), [0, 90])
    """
    m = np.asarray(mask, dtype=bool)
    ys, xs = np.nonzero(m)
    if xs.size == 0:
        return np.zeros((0, 5))
    heights = _positive_values(heights_px, "heights_px")
    n_along = _count(n_along, "n_along")
    (cx, cy), (a, b), angle_deg = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
    a, b = max(a, 1.0), max(b, 1.0)
    u = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])  # first side, image x-y
    if b > a:  # make u the long axis
        u, (a, b) = np.array([-u[1], u[0]]), (b, a)
    v = np.array([-u[1], u[0]])  # the short axis
    long_theta = math.atan2(-u[1], u[0])  # on screen, y down: theta = atan2(-dy, dx)
    short_theta = math.atan2(-v[1], v[0])
    along = np.linspace(-0.4, 0.4, n_along) * a if n_along > 1 else np.zeros(1)
    rows = []
    for h in heights:
        for extra in (0.3, 0.8):
            for t in along:
                rows.append([cx + t * u[0], cy + t * u[1], b + extra * h, h, short_theta])
        rows.append([cx, cy, a + 0.5 * h, h, long_theta])
    g = np.array(rows, dtype=np.float64)
    g[:, 4] = normalize_angle(g[:, 4])
    return g


@dataclass
class _Component:
    mean: np.ndarray  # (5,) x, y, theta, log w, log h
    std: np.ndarray   # (5,)
    weight: float
    segment: int


_INIT_STD = np.array([np.nan, np.nan, math.radians(15.0), 0.25, 0.15])  # x, y use the step
_MIN_STD = np.array([0.75, 0.75, math.radians(2.0), 0.04, 0.03])


def _to_params(g: np.ndarray) -> np.ndarray:
    return np.column_stack([g[:, 0], g[:, 1], g[:, 4], np.log(g[:, 2]), np.log(g[:, 3])])


def _from_params(p: np.ndarray) -> np.ndarray:
    return np.column_stack([p[:, 0], p[:, 1], np.exp(p[:, 3]), np.exp(p[:, 4]), normalize_angle(p[:, 2])])


def _cluster(elites: np.ndarray, seg: np.ndarray, max_components: int, angle_rad: float) -> list[np.ndarray]:
    """Greedy clusters of elites (best first): a rectangle joins the first cluster leader of its segment
    whose centre is within half the leader's opening (at least its jaw size) and whose angle is within
    ``angle_rad``.  Returns index arrays, at most ``max_components``."""
    leaders: list[int] = []
    members: list[list[int]] = []
    for i in range(len(elites)):
        placed = False
        for k, j in enumerate(leaders):
            if seg[i] != seg[j]:
                continue
            r = max(0.5 * elites[j, 2], elites[j, 3])
            if (math.hypot(elites[i, 0] - elites[j, 0], elites[i, 1] - elites[j, 1]) <= r
                    and abs(float(normalize_angle(elites[i, 4] - elites[j, 4]))) <= angle_rad):
                members[k].append(i)
                placed = True
                break
        if not placed and len(leaders) < max_components:
            leaders.append(i)
            members.append([i])
    return [np.array(m) for m in members]


def _fit_components(elites: np.ndarray, scores: np.ndarray, seg: np.ndarray, max_components: int,
                    init_xy_std: float, min_std: np.ndarray = _MIN_STD) -> list[_Component]:
    """One diagonal Gaussian per elite cluster over (x, y, theta, log w, log h); theta periodic (pi)."""
    comps = []
    init = _INIT_STD.copy()
    init[:2] = init_xy_std
    for idx in _cluster(elites, seg, max_components, math.radians(30.0)):
        g, s = elites[idx], scores[idx]
        p = _to_params(g)
        wts = np.maximum(s, 1e-12)
        mean = np.average(p, axis=0, weights=wts)
        t_mean, t_std = angle_mean_std(g[:, 4], wts)
        mean[2] = t_mean
        dev = p - mean
        dev[:, 2] = normalize_angle(g[:, 4] - t_mean)
        std = np.sqrt(np.average(dev * dev, axis=0, weights=wts))
        std[2] = t_std
        if len(idx) < 3:  # too few to measure a spread: keep exploring at the initial width
            std = np.maximum(std, init)
        comps.append(_Component(mean, np.maximum(std, min_std), float(wts.sum()), int(seg[idx[0]])))
    return comps


def _allocate(weights: np.ndarray, n: int) -> np.ndarray:
    """n samples split over components in proportion to their weights, at least one each where n allows."""
    k = len(weights)
    base = np.ones(k, np.int64) if n >= k else np.zeros(k, np.int64)
    rest = n - int(base.sum())
    share = weights / weights.sum() * rest
    extra = np.floor(share).astype(np.int64)
    left = rest - int(extra.sum())
    extra[np.argsort(-(share - extra), kind="stable")[:left]] += 1
    return base + extra


class _Grid:
    """The sliding-window grid: snaps rectangles to its cells and names each cell by an integer key."""

    def __init__(self, step: float, angles_deg, widths, heights):
        self.step = float(step)
        self.theta = np.unique(normalize_angle(np.deg2rad(np.asarray(angles_deg, dtype=np.float64))))
        self.widths = _positive_values(widths, "widths_px")
        self.heights = _positive_values(heights, "heights_px")

    def min_std(self) -> np.ndarray:
        """Spread floors (x, y, theta, log w, log h) of half a cell: finer sampling only repeats cells."""
        def half_log_ratio(v):
            return 0.5 * float(np.mean(np.diff(np.log(v)))) if len(v) > 1 else 0.03
        dt = 0.5 * float(np.mean(np.diff(self.theta))) if len(self.theta) > 1 else math.radians(2.0)
        return np.array([0.5 * self.step, 0.5 * self.step, dt, half_log_ratio(self.widths),
                         half_log_ratio(self.heights)])

    def snap(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 5) rectangles moved to their nearest cell, pairs with w < h dropped; and their (N,) int64 keys."""
        if len(g) == 0:
            return np.zeros((0, 5)), np.zeros(0, np.int64)
        ix = np.rint(g[:, 0] / self.step).astype(np.int64)
        iy = np.rint(g[:, 1] / self.step).astype(np.int64)
        it = np.argmin(np.abs(normalize_angle(g[:, 4, None] - self.theta[None, :])), axis=1)
        iw = np.argmin(np.abs(np.log(g[:, 2, None] / self.widths[None, :])), axis=1)
        ih = np.argmin(np.abs(np.log(g[:, 3, None] / self.heights[None, :])), axis=1)
        out = np.column_stack([ix * self.step, iy * self.step, self.widths[iw], self.heights[ih], self.theta[it]])
        ok = (out[:, 2] >= out[:, 3]) & (ix >= 0) & (iy >= 0)
        key = (((ix * 8192 + iy) * 64 + it) * 64 + iw) * 64 + ih
        return out[ok], key[ok]


def _new_cells(g: np.ndarray, key: np.ndarray, seen: set) -> tuple[np.ndarray, np.ndarray]:
    """The rectangles whose cells are not in ``seen`` (first of each repeated cell), and their keys."""
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    fresh = np.array([int(k) not in seen for k in key[first]], dtype=bool)
    idx = first[fresh]
    return g[idx], key[idx]


def closed_loop_search(
    score_fn: Callable,
    segments,
    image_shape,
    *,
    n_iter: int = 5,
    elite_frac: float = 0.15,
    n_samples: int = 96,
    n_grid_seed: int = 48,
    max_components: int = 4,
    angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG,
    widths_px: Sequence[float] = DEFAULT_WIDTHS_PX,
    heights_px: Sequence[float] = DEFAULT_HEIGHTS_PX,
    step_px: float | None = None,
    snap_to_grid: bool = True,
    n_complete: int = 0,
    min_mask_fraction: float = 0.5,
    pad_px: float = 20.0,
    graspable_only: bool = True,
    top_k: int | None = None,
    seed=0,
) -> SearchResult:
    """Wang et al. (2016)'s two-stage closed-loop grasp estimation, as a cross-entropy loop.

    score_fn: ``(M, 5) -> (M,)`` scores (a network's probabilities), called
    once per round.  segments, image_shape, graspable_only: as for
    :func:`sliding_window_candidates`.

    Round 0 (the seeds), per segment: :func:`geometry_seeds` (across the
    minimum-area rectangle's short axis at 5 positions along its long axis,
    and along the long axis), plus ``n_grid_seed`` rectangles drawn at
    random from a coarse sliding-window grid (twice the centre step, every
    other one of the angles, ``widths_px`` x ``heights_px``).  Rounds 1 to
    ``n_iter``, for each segment on its own (so that every object keeps
    being explored, as the sliding window explores every object): the
    elites are the best ``elite_frac`` of the segment's rectangles scored
    in the last round plus its previous elites (so the best so far is never
    lost; at least 2); they are clustered greedily (centres within half the
    opening, angles within 30 degrees; at most ``max_components`` clusters)
    and each cluster gets a diagonal Gaussian over (x, y, theta, log w,
    log h), the angle's mean and spread taken on the circle of period pi
    (:func:`angle_mean_std`); ``n_samples`` new rectangles are drawn from
    the segment's mixture, each cluster's share in proportion to its
    elites' summed score.  A drawn rectangle is kept
    only if valid (:func:`valid_candidates` on its cluster's segment, with
    ``min_mask_fraction``); invalid ones are redrawn (up to 6 tries) and
    never scored.

    snap_to_grid: every rectangle is moved to its nearest cell of the
    sliding-window grid (``step_px``, ``angles_deg``, ``widths_px`` x
    ``heights_px``, w >= h) and no cell is scored twice, so the loop scores a
    subset of the very candidates the exhaustive search scores, and
    :func:`neighbourhood_vote` applies to its result; the spreads then have
    floors of half a cell.  Without snapping the floors are 0.75 px, 2
    degrees, 4 % in w and 3 % in h.  n_complete (with snapping): after the
    last round, one more round scores the not-yet-scored grid neighbours
    (one step in x, y and angle, :func:`neighbourhood_vote`'s 27 cells) of
    the ``n_complete`` best cells so far, so that a vote over the result
    sees their neighbourhoods whole.

    seed: int or ``numpy.random.Generator``; the same seed and scores give
    the same search.  top_k: keep the best k rows of the result (None: all).

    Returns a :class:`SearchResult` with every scored rectangle (seeds and
    samples) best first, ``evaluations == {'score': rows scored}``, and
    ``history``: one dict per round (0 = the seeds) with ``'candidates'``
    (M, 5) and ``'scores'`` (M,) of that round, ``'segment'`` (M,), and,
    for the Gaussians fitted after it, ``'elites'`` (E, 6), ``'means'`` (K, 5)
    and ``'stds'`` (K, 5) as ``[x, y, w, h, theta]`` (w, h: the exp of the
    log means; their stds are of log w and log h), ``'weights'`` (K,) and
    ``'component_segment'`` (K,), the segment of each Gaussian.

    >>> m = np.zeros((80, 80), bool); m[30:50, 20:60] = True
    >>> r = closed_loop_search(lambda g: np.exp(-np.hypot(g[:, 0] - 40, g[:, 1] - 40) / 5), [m], m.shape, seed=1)
    >>> bool(np.hypot(*(r.best[:2] - 40)) < 2), len(r.history)
    (True, 6)
    """
    shape = _check_shape(image_shape)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n_iter = _count(n_iter, "n_iter", 0)
    elite_frac = _fraction(elite_frac, "elite_frac")
    if elite_frac == 0:
        raise ValueError("elite_frac: must be > 0")
    n_samples = _count(n_samples, "n_samples")
    n_grid_seed = _count(n_grid_seed, "n_grid_seed", 0)
    max_components = _count(max_components, "max_components")
    frac = _fraction(min_mask_fraction, "min_mask_fraction")
    step = lenz_step_px(shape) if step_px is None else float(step_px)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step_px: expected a positive number of pixels or None, got {step_px!r}")
    heights = _positive_values(heights_px, "heights_px")
    grid = _Grid(step, angles_deg, widths_px, heights) if snap_to_grid else None
    min_std = grid.min_std() if grid is not None else _MIN_STD
    regions = _regions(segments, shape, graspable_only)
    masks = {index: mask for index, mask, _ in regions}
    seen: set = set()

    # round 0: the seeds
    seeds, seed_seg = [], []
    for index, mask, _ in regions:
        g = geometry_seeds(mask, heights)
        coarse = sliding_window_candidates([mask], shape, angles_deg=list(angles_deg)[::2], step_px=2 * step,
                                           widths_px=widths_px, heights_px=heights, min_mask_fraction=frac,
                                           pad_px=pad_px)
        if len(coarse) > n_grid_seed:
            coarse = coarse[np.sort(rng.choice(len(coarse), n_grid_seed, replace=False))]
        g = np.concatenate([g, coarse])
        g = g[valid_candidates(g, mask, shape, frac)] if len(g) else g
        if grid is not None:
            g, key = grid.snap(g)
            ok = valid_candidates(g, mask, shape, frac)
            g, key = _new_cells(g[ok], key[ok], seen)
            seen.update(int(k) for k in key)
        seeds.append(g)
        seed_seg.append(np.full(len(g), index, np.int64))
    cand = np.concatenate(seeds) if seeds else np.zeros((0, 5))
    cand_seg = np.concatenate(seed_seg) if seed_seg else np.zeros(0, np.int64)

    all_g, all_s, all_seg, history = [], [], [], []
    elites = {index: (np.zeros((0, 5)), np.zeros(0)) for index in masks}  # per segment: rectangles, scores
    n_scored = 0
    for it in range(n_iter + 1):
        s = _scores(score_fn, cand, "score_fn")
        n_scored += len(cand)
        all_g.append(cand)
        all_s.append(s)
        all_seg.append(cand_seg)
        entry = {"iteration": it, "candidates": cand.copy(), "scores": s.copy(), "segment": cand_seg.copy()}
        history.append(entry)
        if it == n_iter or len(cand) == 0:
            break
        # per segment, the elites (the best fraction of this round plus the last elites), a mixture, new samples
        comps_all, new_g, new_seg, elite_rows = [], [], [], []
        for index in masks:
            mine = cand_seg == index
            if not mine.any() and len(elites[index][0]) == 0:
                continue
            n_elite = max(2, int(math.ceil(elite_frac * int(mine.sum()))))
            top = np.flatnonzero(mine)[np.argsort(-s[mine], kind="stable")[:n_elite]]
            pool_g = np.concatenate([elites[index][0], cand[top]])
            pool_s = np.concatenate([elites[index][1], s[top]])
            order = np.argsort(-pool_s, kind="stable")[:n_elite]
            elites[index] = (pool_g[order], pool_s[order])
            seg_ids = np.full(len(order), index, np.int64)
            comps = _fit_components(elites[index][0], elites[index][1], seg_ids, max_components, step, min_std)
            g_new, s_new = _sample_mixture(comps, masks, shape, frac, n_samples, rng, grid, seen)
            comps_all += comps
            elite_rows.append(np.column_stack([elites[index][0], elites[index][1]]))
            new_g.append(g_new)
            new_seg.append(s_new)
        if not comps_all:
            break
        entry["elites"] = np.concatenate(elite_rows)
        entry["means"] = _from_params(np.array([c.mean for c in comps_all]))
        entry["stds"] = np.array([[c.std[0], c.std[1], c.std[3], c.std[4], c.std[2]] for c in comps_all])
        entry["weights"] = np.array([c.weight for c in comps_all])
        entry["component_segment"] = np.array([c.segment for c in comps_all], dtype=np.int64)
        cand, cand_seg = np.concatenate(new_g), np.concatenate(new_seg)

    g = np.concatenate(all_g) if all_g else np.zeros((0, 5))
    s = np.concatenate(all_s) if all_s else np.zeros(0)
    seg = np.concatenate(all_seg) if all_seg else np.zeros(0, np.int64)
    n_complete = _count(n_complete, "n_complete", 0)
    if n_complete and grid is not None and len(g):
        cand, cand_seg = _neighbours(g, s, seg, n_complete, grid, masks, shape, frac, seen)
        sc = _scores(score_fn, cand, "score_fn")
        n_scored += len(cand)
        history.append({"iteration": len(history), "completion": True, "candidates": cand.copy(),
                        "scores": sc.copy(), "segment": cand_seg.copy()})
        g, s, seg = np.concatenate([g, cand]), np.concatenate([s, sc]), np.concatenate([seg, cand_seg])
    res = _finish(g, s, seg, "closed_loop", {"score": n_scored}, None, top_k, history=history)
    res.first_stage = np.column_stack([g, s]) if len(g) else np.zeros((0, 6))
    return res


def _neighbours(g, s, seg, n_best: int, grid: _Grid, masks: dict, shape, frac: float, seen: set):
    """The valid, not yet scored grid cells within one step (x, y, angle) of the n_best best cells."""
    best = np.argsort(-s, kind="stable")[:n_best]
    dt = float(np.mean(np.diff(grid.theta))) if len(grid.theta) > 1 else 0.0
    offsets = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                        if (i, j, k) != (0, 0, 0)], dtype=np.float64)
    out, owner = [], []
    for b in best:
        c = np.repeat(g[b][None, :], len(offsets), axis=0)
        c[:, 0] += offsets[:, 0] * grid.step
        c[:, 1] += offsets[:, 1] * grid.step
        c[:, 4] = normalize_angle(c[:, 4] + offsets[:, 2] * dt)
        c, key = grid.snap(c)
        ok = valid_candidates(c, masks[int(seg[b])], shape, frac)
        c, key = _new_cells(c[ok], key[ok], seen)
        seen.update(int(q) for q in key)
        out.append(c)
        owner.append(np.full(len(c), int(seg[b]), np.int64))
    if not out:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    return np.concatenate(out), np.concatenate(owner)


def _sample_mixture(comps: list[_Component], masks: dict, shape, frac: float, n: int,
                    rng: np.random.Generator, grid: _Grid | None = None, seen: set | None = None,
                    tries: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """n valid rectangles from the mixture (fewer if redrawing keeps failing), with their segments.
    With a grid, each is snapped to its cell and only cells not yet in ``seen`` are kept (and added)."""
    if not comps:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    counts = _allocate(np.array([c.weight for c in comps]), n)
    out, seg = [], []
    for comp, k in zip(comps, counts):
        got = np.zeros((0, 5))
        for _ in range(tries):
            need = int(k) - len(got)
            if need <= 0:
                break
            p = comp.mean + comp.std * rng.standard_normal((2 * need, 5))
            g = _from_params(p)
            g[:, 2:4] = np.maximum(g[:, 2:4], _MIN_SIDE_PX)
            if grid is not None:
                g, key = grid.snap(g)
                ok = valid_candidates(g, masks[comp.segment], shape, frac)
                g, key = _new_cells(g[ok], key[ok], seen)
                g, key = g[:need], key[:need]
                seen.update(int(q) for q in key)
            else:
                g = g[valid_candidates(g, masks[comp.segment], shape, frac)][:need]
            got = np.concatenate([got, g])
        out.append(got)
        seg.append(np.full(len(got), comp.segment, np.int64))
    return np.concatenate(out), np.concatenate(seg)
