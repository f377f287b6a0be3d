"""Wang et al. (2016)'s two-stage closed-loop grasp estimation, as a cross-entropy loop.

Instead of scoring every rectangle of Lenz's sliding window
(``course_lib.lenz.search``), the closed loop scores a few, keeps the best,
and samples the next rectangles near them:

1. **seeds** (round 0): rectangles suggested by each object's shape
   (:func:`geometry_seeds`) and a random handful of a coarse grid;
2. **rounds** 1..n: per object, the best fraction so far (the elites) is
   clustered, a diagonal Gaussian is fitted to each cluster over
   (x, y, theta, log w, log h) (the angle on the circle of period pi,
   :func:`angle_mean_std`), and new rectangles are drawn from that mixture;
3. (GraspLab) **completion**: one last round scores the missing grid
   neighbours of the best cells, for the neighbourhood vote.

Which parts are Wang's and which are GraspLab's:

* **Wang et al. (2016)**: the two-stage closed-loop candidate estimator
  itself: a first stage that proposes rectangles from the segmented
  object's shape (here :func:`geometry_seeds`), and a second stage in which
  the network's scores decide where the next rectangles are proposed,
  round after round, so that far fewer rectangles are scored than by
  Lenz's sliding window.
* **GraspLab's reading, where the paper is silent**: the proposal rule is
  written as a cross-entropy method: elites (the best ``elite_frac`` so
  far), greedy clustering, a diagonal Gaussian mixture over (x, y, theta,
  log w, log h) with the angle on the circle of period pi, resampling; the
  coarse random grid sample added to the shape seeds in round 0; the
  round and sample counts.
* **GraspLab's own additions**, in neither paper:

  * **grid snapping** (``snap_to_grid=True``, the default): every rectangle
    is moved to its nearest cell of Lenz's sliding-window grid and no cell
    is scored twice, so the loop scores a subset of the very rectangles the
    exhaustive search scores (its result can be compared with it cell for
    cell, and voted on);
  * the **completion round** (``n_complete``) and the neighbourhood vote it
    feeds (``course_lib.lenz.vote``).

Speed: a round costs a few vectorised numpy calls however many mixture
components and segments there are (every component is drawn at once, each
rectangle tested on its own segment's mask in one call, and a cell that
was scored or found invalid is never tested again); ``_sample_mixture_plain``
keeps the per-component loop beside it for reading, and a test holds the
two together.  The network's rounds are scored by the caller's
``score_fn``, the same function the exhaustive search uses.

(Over 500 lines: the loop's steps and the small pieces they use -- angles
on a circle, shape seeds, clustering, the mixture, the grid cells -- are
one idea, kept together so the loop reads top to bottom.)

>>> mask = np.zeros((120, 160), bool); mask[50:70, 40:120] = True    # a bar, 80 x 20 px
>>> def score(g):       # prefers openings across the bar (theta near 90 deg), 28 px wide
...     return np.exp(-np.cos(g[:, 4]) ** 2 - ((g[:, 2] - 28) / 10) ** 2)
>>> res = closed_loop_search(score, [mask], mask.shape, seed=0)
>>> best = res.grasps[0]
>>> n_grid = len(sliding_window_candidates([mask], mask.shape))
>>> bool(abs(abs(np.degrees(best[4])) - 90) < 15), res.n_evaluations < n_grid
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import cv2
import numpy as np

from course_lib.checks import check_float, check_int
from course_lib.grasp import normalize_angle
from course_lib.lenz.search import (
    DEFAULT_ANGLES_DEG,
    DEFAULT_HEIGHTS_PX,
    DEFAULT_WIDTHS_PX,
    MIN_SIDE_PX,
    SearchResult,
    check_image_shape,
    checked_scores,
    grid_cells,
    lenz_step_px,
    positive_values,
    ranked_result,
    search_regions,
    sliding_window_candidates,
    valid_candidates,
)

__all__ = ["angle_mean_std", "geometry_seeds", "closed_loop_search"]


# --------------------------------------------------------------------------
# the pieces: angles on a circle of period pi, shape seeds, the mixture, the grid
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
    heights = positive_values(heights_px, "heights_px")
    n_along = check_int(n_along, "n_along", low=1)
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
        self.widths = positive_values(widths, "widths_px")
        self.heights = positive_values(heights, "heights_px")

    def min_std(self) -> np.ndarray:
        """Spread floors (x, y, theta, log w, log h) of half a cell: finer sampling only repeats cells."""
        def half_log_ratio(v):
            return 0.5 * float(np.mean(np.diff(np.log(v)))) if len(v) > 1 else 0.03
        dt = 0.5 * float(np.mean(np.diff(self.theta))) if len(self.theta) > 1 else math.radians(2.0)
        return np.array([0.5 * self.step, 0.5 * self.step, dt, half_log_ratio(self.widths),
                         half_log_ratio(self.heights)])

    def snap(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 5) rectangles moved to their nearest cell, pairs with w < h dropped; and their (N,) int64 keys."""
        out, key, _ = self.snap_rows(g)
        return out, key

    def snap_rows(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`snap`, plus the (N,) positions in ``g`` of the rows kept."""
        if len(g) == 0:
            return np.zeros((0, 5)), np.zeros(0, np.int64), np.zeros(0, np.int64)
        ix = np.rint(g[:, 0] / self.step).astype(np.int64)
        iy = np.rint(g[:, 1] / self.step).astype(np.int64)
        it = np.argmin(np.abs(normalize_angle(g[:, 4, None] - self.theta[None, :])), axis=1)
        iw = np.argmin(np.abs(np.log(g[:, 2, None] / self.widths[None, :])), axis=1)
        ih = np.argmin(np.abs(np.log(g[:, 3, None] / self.heights[None, :])), axis=1)
        out = np.column_stack([ix * self.step, iy * self.step, self.widths[iw], self.heights[ih], self.theta[it]])
        ok = (out[:, 2] >= out[:, 3]) & (ix >= 0) & (iy >= 0)
        key = (((ix * 8192 + iy) * 64 + it) * 64 + iw) * 64 + ih
        return out[ok], key[ok], np.flatnonzero(ok)


def _new_cells(g: np.ndarray, key: np.ndarray, seen: set) -> tuple[np.ndarray, np.ndarray]:
    """The rectangles whose cells are not in ``seen`` (first of each repeated cell), and their keys."""
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    fresh = np.array([int(k) not in seen for k in key[first]], dtype=bool)
    idx = first[fresh]
    return g[idx], key[idx]



# --------------------------------------------------------------------------
# the loop, step by step
# --------------------------------------------------------------------------


@dataclass
class _LoopSettings:
    """The checked arguments of one closed-loop search and what they imply."""

    shape: tuple[int, int]
    n_iter: int
    elite_frac: float
    n_samples: int
    n_grid_seed: int
    max_components: int
    n_complete: int
    frac: float  # min_mask_fraction
    step: float
    angles_deg: Sequence[float]
    widths_px: Sequence[float]
    heights: np.ndarray
    pad_px: float
    grid: "_Grid | None"
    min_std: np.ndarray
    sizes: np.ndarray  # (S, 2) the (w, h) pairs with w >= h
    coarse_theta: np.ndarray  # the seeds' coarse grid: every other angle


def _loop_settings(image_shape, *, n_iter, elite_frac, n_samples, n_grid_seed, max_components, n_complete,
                   angles_deg, widths_px, heights_px, step_px, snap_to_grid, min_mask_fraction,
                   pad_px) -> _LoopSettings:
    shape = check_image_shape(image_shape)
    n_iter = check_int(n_iter, "n_iter", low=0)
    elite_frac = check_float(elite_frac, "elite_frac", low=0.0, high=1.0)
    if elite_frac == 0:
        raise ValueError("elite_frac: must be > 0")
    n_samples = check_int(n_samples, "n_samples", low=1)
    n_grid_seed = check_int(n_grid_seed, "n_grid_seed", low=0)
    max_components = check_int(max_components, "max_components", low=1)
    n_complete = check_int(n_complete, "n_complete", low=0)
    frac = check_float(min_mask_fraction, "min_mask_fraction", low=0.0, high=1.0)
    step = lenz_step_px(shape) if step_px is None else float(step_px)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step_px: expected a positive number of pixels or None, got {step_px!r}")
    heights = positive_values(heights_px, "heights_px")
    widths = positive_values(widths_px, "widths_px")
    sizes = np.array([(w, h) for w in widths for h in heights if w >= h])
    if len(sizes) == 0:
        raise ValueError(f"widths_px, heights_px: no pair with w >= h in {widths_px!r} x {heights_px!r}")
    angles = np.asarray(angles_deg, dtype=np.float64).ravel()
    if angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError(f"angles_deg: expected one or more finite angles in degrees, got {angles_deg!r}")
    coarse_theta = np.unique(normalize_angle(np.deg2rad(angles[::2])))
    pad = float(pad_px)
    if not (math.isfinite(pad) and pad >= 0):
        raise ValueError(f"pad_px: expected a number of pixels >= 0, got {pad_px!r}")
    grid = _Grid(step, angles_deg, widths_px, heights) if snap_to_grid else None
    min_std = grid.min_std() if grid is not None else _MIN_STD
    return _LoopSettings(shape, n_iter, elite_frac, n_samples, n_grid_seed, max_components, n_complete, frac,
                         step, angles_deg, widths_px, heights, pad, grid, min_std, sizes, coarse_theta)


def _keep_new(g: np.ndarray, mask: np.ndarray, cfg: _LoopSettings, seen: set) -> np.ndarray:
    """With a grid (GraspLab's snapping): the rectangles moved to their cells, valid ones of cells not yet
    in ``seen`` (then added to it).  Without one: g as it is."""
    if cfg.grid is None:
        return g
    g, key = cfg.grid.snap(g)
    ok = valid_candidates(g, mask, cfg.shape, cfg.frac)
    g, key = _new_cells(g[ok], key[ok], seen)
    seen.update(int(k) for k in key)
    return g


def _coarse_seeds(mask, bbox, cfg: _LoopSettings, rng: np.random.Generator) -> np.ndarray:
    """``n_grid_seed`` valid cells drawn at random (uniformly, without repeats) from the coarse grid on one
    segment: twice the centre step, every other angle.  The cells are visited in a random order and
    tested for validity a few at a time, so the many cells that are never drawn are never tested."""
    cells = grid_cells(mask, bbox, cfg.shape, cfg.coarse_theta, cfg.sizes, 2 * cfg.step, cfg.pad_px)
    if cfg.n_grid_seed == 0 or len(cells) == 0:
        return np.zeros((0, 5))
    order = rng.permutation(len(cells))
    chosen, chunk = [], 2 * cfg.n_grid_seed
    for start in range(0, len(order), chunk):
        idx = order[start:start + chunk]
        chosen.append(idx[valid_candidates(cells[idx], mask, cfg.shape, cfg.frac)])
        if sum(len(c) for c in chosen) >= cfg.n_grid_seed:
            break
    return cells[np.sort(np.concatenate(chosen)[:cfg.n_grid_seed])]


def _seed_round(regions, cfg: _LoopSettings, rng: np.random.Generator, seen: set):
    """Round 0, per segment: :func:`geometry_seeds` and ``n_grid_seed`` cells drawn from a coarse grid
    (twice the step, every other angle).  Returns the (M, 5) candidates and their (M,) segments."""
    seeds, seed_seg = [], []
    for index, mask, bbox in regions:
        g = geometry_seeds(mask, cfg.heights)
        g = np.concatenate([g[valid_candidates(g, mask, cfg.shape, cfg.frac)], _coarse_seeds(mask, bbox, cfg, rng)])
        g = _keep_new(g, mask, cfg, seen)
        seeds.append(g)
        seed_seg.append(np.full(len(g), index, np.int64))
    if not seeds:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    return np.concatenate(seeds), np.concatenate(seed_seg)


def _update_elites(elites: tuple, cand, cand_seg, s, index: int, elite_frac: float) -> tuple:
    """A segment's elites: the best ``elite_frac`` (at least 2) of its rectangles scored this round
    together with its previous elites, best first, as ``(rectangles, scores)``."""
    mine = cand_seg == index
    n_elite = max(2, int(math.ceil(elite_frac * int(mine.sum()))))
    top = np.flatnonzero(mine)[np.argsort(-s[mine], kind="stable")[:n_elite]]
    pool_g = np.concatenate([elites[0], cand[top]])
    pool_s = np.concatenate([elites[1], s[top]])
    order = np.argsort(-pool_s, kind="stable")[:n_elite]
    return pool_g[order], pool_s[order]


def _next_round(cand, cand_seg, s, elites: dict, masks: dict, cfg: _LoopSettings, rng, seen: set):
    """Rounds 1..n_iter: per segment, update its elites and fit a mixture to them; then draw the next
    candidates from every segment's mixture at once (``n_samples`` per segment).  ``elites`` is updated in
    place.  Returns ``(candidates, segments, fitted)``, with ``fitted`` the history entries of the
    Gaussians, or None when no segment has elites."""
    comps_all, counts, elite_rows = [], [], []
    for index in masks:
        if not (cand_seg == index).any() and len(elites[index][0]) == 0:
            continue
        elites[index] = _update_elites(elites[index], cand, cand_seg, s, index, cfg.elite_frac)
        e_g, e_s = elites[index]
        comps = _fit_components(e_g, e_s, np.full(len(e_g), index, np.int64), cfg.max_components, cfg.step,
                                cfg.min_std)
        comps_all += comps
        counts.append(_allocate(np.array([c.weight for c in comps]), cfg.n_samples))
        elite_rows.append(np.column_stack([e_g, e_s]))
    if not comps_all:
        return None, None, None
    new_g, new_seg = _sample_mixture(comps_all, np.concatenate(counts), masks, cfg.shape, cfg.frac, rng,
                                     cfg.grid, seen)
    fitted = {
        "elites": np.concatenate(elite_rows),
        "means": _from_params(np.array([c.mean for c in comps_all])),
        "stds": np.array([[c.std[0], c.std[1], c.std[3], c.std[4], c.std[2]] for c in comps_all]),
        "weights": np.array([c.weight for c in comps_all]),
        "component_segment": np.array([c.segment for c in comps_all], dtype=np.int64),
    }
    return new_g, new_seg, fitted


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
    ``min_mask_fraction``); invalid ones are redrawn (up to 4 tries, drawing 2, 4, 8 and 16 times
    what is still missing) and
    never scored.

    snap_to_grid (GraspLab's addition, not Wang's): every rectangle is moved to its nearest cell of the
    sliding-window grid (``step_px``, ``angles_deg``, ``widths_px`` x
    ``heights_px``, w >= h) and no cell is scored twice, so the loop scores a
    subset of the very candidates the exhaustive search scores, and
    ``course_lib.lenz.vote.neighbourhood_vote`` applies to its result; the spreads then have
    floors of half a cell.  Without snapping the floors are 0.75 px, 2
    degrees, 4 % in w and 3 % in h.  n_complete (with snapping; GraspLab's
    addition, for the vote, which is GraspLab's too): after the
    last round, one more round scores the not-yet-scored grid neighbours
    (one step in x, y and angle, the vote's 27 cells) of
    the ``n_complete`` best cells so far, so that a vote over the result
    sees their neighbourhoods whole.

    Raises ValueError naming the argument for a bad setting, or naming
    score_fn when it returns the wrong number of scores or a non-finite one.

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
    cfg = _loop_settings(image_shape, n_iter=n_iter, elite_frac=elite_frac, n_samples=n_samples,
                         n_grid_seed=n_grid_seed, max_components=max_components, n_complete=n_complete,
                         angles_deg=angles_deg, widths_px=widths_px, heights_px=heights_px, step_px=step_px,
                         snap_to_grid=snap_to_grid, min_mask_fraction=min_mask_fraction, pad_px=pad_px)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    regions = search_regions(segments, cfg.shape, graspable_only)
    masks = {index: mask for index, mask, _ in regions}
    seen: set = set()  # the grid cells scored so far (with snapping)
    elites = {index: (np.zeros((0, 5)), np.zeros(0)) for index in masks}  # per segment: rectangles, scores

    cand, cand_seg = _seed_round(regions, cfg, rng, seen)
    all_g, all_s, all_seg, history = [], [], [], []
    for it in range(cfg.n_iter + 1):
        s = checked_scores(score_fn, cand, "score_fn")
        all_g.append(cand)
        all_s.append(s)
        all_seg.append(cand_seg)
        entry = {"iteration": it, "candidates": cand.copy(), "scores": s.copy(), "segment": cand_seg.copy()}
        history.append(entry)
        if it == cfg.n_iter or len(cand) == 0:
            break
        cand, cand_seg, fitted = _next_round(cand, cand_seg, s, elites, masks, cfg, rng, seen)
        if fitted is None:
            break
        entry.update(fitted)

    g, s, seg = np.concatenate(all_g), np.concatenate(all_s), np.concatenate(all_seg)
    if cfg.n_complete and cfg.grid is not None and len(g):
        # GraspLab's completion round: the missing grid neighbours of the best cells, for the vote
        cand, cand_seg = _neighbours(g, s, seg, cfg.n_complete, cfg.grid, masks, cfg.shape, cfg.frac, seen)
        sc = checked_scores(score_fn, cand, "score_fn")
        history.append({"iteration": len(history), "completion": True, "candidates": cand.copy(),
                        "scores": sc.copy(), "segment": cand_seg.copy()})
        g, s, seg = np.concatenate([g, cand]), np.concatenate([s, sc]), np.concatenate([seg, cand_seg])
    res = ranked_result(g, s, seg, "closed_loop", {"score": len(g)}, None, top_k, history=history)
    res.first_stage = np.column_stack([g, s]) if len(g) else np.zeros((0, 6))
    return res

def _refused_code(key: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Negative codes of (cell, segment) pairs found invalid, kept in the same ``seen`` set as the scored
    cells' (non-negative) keys."""
    return -(key * 65536 + seg) - 1  # segment positions < 65536; keys < 2**47 (the grid key layout)


def _valid_on_segments(g: np.ndarray, seg: np.ndarray, masks: dict, shape, frac: float) -> np.ndarray:
    """(N,) bool: :func:`valid_candidates` of each rectangle on its own segment ``masks[seg[i]]``, in one call."""
    if len(g) == 0:
        return np.zeros(0, bool)
    used = np.unique(seg)
    if len(used) == 1:
        return valid_candidates(g, masks[int(used[0])], shape, frac)
    stack = np.stack([masks[int(i)] for i in used])
    return valid_candidates(g, stack, shape, frac, segment=np.searchsorted(used, seg))


def _neighbours(g, s, seg, n_best: int, grid: _Grid, masks: dict, shape, frac: float, seen: set):
    """The valid, not yet scored grid cells within one step (x, y, angle) of the n_best best cells,
    in the order of the best cells (each cell once, for the first best cell it neighbours)."""
    best = np.argsort(-s, kind="stable")[:n_best]
    dt = float(np.mean(np.diff(grid.theta))) if len(grid.theta) > 1 else 0.0
    offsets = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                        if (i, j, k) != (0, 0, 0)], dtype=np.float64)
    if len(best) == 0:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    c = np.repeat(g[best], len(offsets), axis=0)
    owner = np.repeat(seg[best], len(offsets)).astype(np.int64)
    off = np.tile(offsets, (len(best), 1))
    c[:, 0] += off[:, 0] * grid.step
    c[:, 1] += off[:, 1] * grid.step
    c[:, 4] = normalize_angle(c[:, 4] + off[:, 2] * dt)
    c, key, rows = grid.snap_rows(c)
    owner = owner[rows]
    ok = _valid_on_segments(c, owner, masks, shape, frac)
    c, key, owner = c[ok], key[ok], owner[ok]
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    first = first[np.array([int(k) not in seen for k in key[first]], dtype=bool)]
    seen.update(int(q) for q in key[first])
    return c[first], owner[first]


def _sample_mixture(comps: list[_Component], counts: np.ndarray, masks: dict, shape, frac: float,
                    rng: np.random.Generator, grid: _Grid | None = None, seen: set | None = None,
                    tries: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """``counts[k]`` valid rectangles from each component k (fewer if redrawing keeps failing), with their
    segments, grouped by component.  With a grid, each is snapped to its cell and only cells not yet in
    ``seen`` are kept (and added).

    Every component is drawn at once (twice what it still needs, then the valid ones in draw order), so
    a round costs a few numpy calls per try, not a Python loop over components (``_sample_mixture_plain``
    is the per-component version, kept beside it for reading; a test holds the two together)."""
    if not comps:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    mean = np.array([c.mean for c in comps])
    std = np.array([c.std for c in comps])
    comp_seg = np.array([c.segment for c in comps], dtype=np.int64)
    need = np.asarray(counts, dtype=np.int64).copy()
    got_g, got_c = [], []
    for attempt in range(tries):
        if not (need > 0).any():
            break
        comp = np.repeat(np.arange(len(comps)), (2 << attempt) * np.maximum(need, 0))  # 2x, 4x, 8x, ...
        g = _from_params(mean[comp] + std[comp] * rng.standard_normal((len(comp), 5)))
        g[:, 2:4] = np.maximum(g[:, 2:4], MIN_SIDE_PX)
        key = None
        if grid is not None:  # the first draw of each cell, of the cells not scored or refused before
            g, key, rows = grid.snap_rows(g)
            comp = comp[rows]
            _, first = np.unique(key, return_index=True)
            first = np.sort(first)
            g, comp, key = g[first], comp[first], key[first]
            known = np.fromiter(seen, np.int64, len(seen))
            fresh = ~np.isin(key, known) & ~np.isin(_refused_code(key, comp_seg[comp]), known)
            g, comp, key = g[fresh], comp[fresh], key[fresh]
        ok = _valid_on_segments(g, comp_seg[comp], masks, shape, frac)
        if key is not None:  # an invalid cell stays invalid for its segment: never test it again
            seen.update(int(q) for q in _refused_code(key[~ok], comp_seg[comp[~ok]]))
            key = key[ok]
        g, comp = g[ok], comp[ok]
        # the first need[k] of component k, in draw order
        order = np.argsort(comp, kind="stable")
        g, comp = g[order], comp[order]
        key = key[order] if key is not None else None
        starts = np.searchsorted(comp, np.arange(len(comps)))
        rank = np.arange(len(comp)) - starts[comp]
        take = rank < need[comp]
        if key is not None:
            seen.update(int(q) for q in key[take])
        got_g.append(g[take])
        got_c.append(comp[take])
        need -= np.bincount(comp[take], minlength=len(comps))
    g, comp = np.concatenate(got_g), np.concatenate(got_c)
    order = np.argsort(comp, kind="stable")
    return g[order], comp_seg[comp[order]]


def _sample_mixture_plain(comps: list[_Component], counts: np.ndarray, masks: dict, shape, frac: float,
                          rng: np.random.Generator, tries: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The readable form of :func:`_sample_mixture` without a grid: per component, draw 2, 4, 8, ... times
    what it still needs from its Gaussian and keep the valid ones, up to ``tries`` times.  It draws the same
    numbers in the same order when one component is sampled, so for one component the two agree."""
    out, seg = [], []
    for comp, k in zip(comps, counts):
        got = np.zeros((0, 5))
        for attempt in range(tries):
            need = int(k) - len(got)
            if need <= 0:
                break
            g = _from_params(comp.mean + comp.std * rng.standard_normal(((2 << attempt) * need, 5)))
            g[:, 2:4] = np.maximum(g[:, 2:4], MIN_SIDE_PX)
            got = np.concatenate([got, g[valid_candidates(g, masks[comp.segment], shape, frac)][:need]])
        out.append(got)
        seg.append(np.full(len(got), comp.segment, np.int64))
    return np.concatenate(out), np.concatenate(seg)
