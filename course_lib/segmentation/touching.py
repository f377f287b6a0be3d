"""Touching objects of different heights, told apart at steps and walls.

Step 4 of the method of :mod:`course_lib.segmentation.objects` (read its
docstring first).  A pixel is *steep* on a step (its two neighbours along a
row or column differ by more than the jump: an occluding edge) or on a wall
(the height's gradient over position on the table plane is steeper than
the slope).  The tops, the connected non-steep parts, are the seeds; every
other foreground pixel is grown onto a neighbouring seed, and touching
regions whose tops have nearly the same height are merged again.
"""

from __future__ import annotations

import cv2
import numpy as np

from course_lib.segmentation.heights import group_percentile, plane_coords

__all__ = ["label_objects", "steep_pixels", "grow_labels", "merge_same_height", "split_touching"]

_STEP = 2  # the steepness test compares the pixels _STEP to either side
_MIN_CORE_PX = 4  # the smallest seed (and never smaller than min_area_px)


def label_objects(fg: np.ndarray, valid: np.ndarray, hs: np.ndarray, terms, plane: np.ndarray, jump_m: float,
                  wall_jump_m: float, slope: float, min_area_px: int) -> np.ndarray:
    """(H, W) int32 labels of the foreground ``fg`` (0 background), touching objects of different heights apart.

    hs: the 5 x 5 median heights (metres); valid: the pixels with a reading;
    terms: the ray terms ``(n . r, e1 . r, e2 . r)`` of :func:`ray_terms`;
    plane: the unit table plane.  The steepness test runs only on the
    foreground's bounding box (with a margin for its differences); the
    seeds are the steep-free, read pixels (:func:`split_touching`).
    """
    steep = np.zeros(fg.shape, bool)
    if fg.any():  # only the foreground's bounding box, with a margin for the differences
        ys, xs = np.nonzero(fg)
        m = _STEP + 1
        box = (slice(max(ys.min() - m, 0), ys.max() + m + 1), slice(max(xs.min() - m, 0), xs.max() + m + 1))
        steep[box] = steep_pixels(hs[box], *(t[box] for t in terms), plane, jump_m, wall_jump_m, slope)
    core = fg & ~steep & valid  # a top: flat where it was read (filled pixels are flat because filled)
    return split_touching(fg, core, hs, max(_MIN_CORE_PX, min_area_px), jump_m)


def _central(a: np.ndarray, axis: int, k: int) -> np.ndarray:
    """(a[+k] - a[-k]) / (2k) along ``axis`` (1: columns, 0: rows), float32 (cv2.filter2D, edges replicated)."""
    kernel = np.zeros(2 * k + 1, np.float32)
    kernel[0], kernel[-1] = -1.0 / (2 * k), 1.0 / (2 * k)
    kernel = kernel[None, :] if axis == 1 else kernel[:, None]
    return cv2.filter2D(np.asarray(a, np.float32), cv2.CV_32F, kernel, borderType=cv2.BORDER_REPLICATE)


def steep_pixels(hs: np.ndarray, nr, e1r, e2r, plane, jump_m: float, wall_jump_m: float, slope: float) -> np.ndarray:
    """(H, W) bool: pixels on a step or a wall (see the module docstring).

    * A step: along a row or a column, the heights of the pixel's two
      neighbours differ by more than ``jump_m`` (an occluding edge, where a
      higher top hides its wall and the surface behind it).
    * A wall: the height's gradient with respect to position on the table,
      ``grad_p h = J^-T grad_uv h`` with J the 2 x 2 Jacobian of the
      table-plane position (p1, p2) over the pixel (u, v), both by central
      differences over ``_STEP`` (2) pixels, is steeper than ``slope``
      (rise over run), and the height changes by more than ``wall_jump_m``
      over those pixels.  A vertical wall makes J nearly singular (its
      pixels share their position on the table), so the test is written
      |adj(J)^T grad_uv h| > slope |det J| and needs no division; it does
      not depend on which way the wall runs in the image.
    """
    p1, p2 = (c.astype(np.float32) for c in plane_coords(hs, nr, e1r, e2r, plane))
    steep = np.zeros(hs.shape, bool)
    for axis in (0, 1):  # steps
        lo, hi, mid = [slice(None)] * 2, [slice(None)] * 2, [slice(None)] * 2
        lo[axis], hi[axis], mid[axis] = slice(None, -2), slice(2, None), slice(1, -1)
        steep[tuple(mid)] |= np.abs(hs[tuple(hi)] - hs[tuple(lo)]) > jump_m
    k = _STEP
    gu, gv = _central(hs, 1, k), _central(hs, 0, k)
    j11, j12 = _central(p1, 1, k), _central(p1, 0, k)  # d p1 / du, d p1 / dv
    j21, j22 = _central(p2, 1, k), _central(p2, 0, k)
    det = j11 * j22 - j12 * j21
    # grad_p h = J^-T grad_uv h = adj(J)^T grad_uv h / det J
    a1, a2 = j22 * gu - j21 * gv, -j12 * gu + j11 * gv
    rise = 2 * k * np.hypot(gu, gv)  # the height change over the 2k pixels, along the steepest pixel direction
    steep |= (np.hypot(a1, a2) > slope * np.abs(det)) & (rise > wall_jump_m)
    return steep


_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def grow_labels(seeds: np.ndarray, fg: np.ndarray, height: np.ndarray, seed_height: np.ndarray,
                 tol_m: float) -> np.ndarray:
    """``seeds`` (H, W) int32 (0 unknown) grown over ``fg``; 0 outside ``fg``.

    Breadth-first growth in 8-connected steps that stay inside the
    foreground.  Each round, every unlabelled foreground pixel next to a
    labelled one takes one of its neighbours' labels: the lowest seed that
    is not below the pixel (seed height >= pixel height - ``tol_m``), or,
    if every neighbouring seed is below it, the highest.  A side wall is
    below its own top and above the lower object beside it, so it goes to
    its own object, and a pen's edge next to a book goes to the pen.
    Ties go to the first neighbour in raster order, so the result depends
    only on the input.  seed_height: (m + 1,) metres per label (index 0
    unused); height: (H, W) metres per pixel.
    """
    h, w = fg.shape
    lab = np.pad(np.where(fg, seeds, 0).astype(np.int32), 1)
    ys, xs = np.nonzero(fg & (seeds == 0))
    hp = height[ys, xs]
    big = 1e3  # larger than any height in metres: the keys of seeds below the pixel come after the others
    while len(ys):
        cand = np.stack([lab[ys + 1 + dy, xs + 1 + dx] for dy, dx in _NEIGHBOURS])  # (8, m)
        has = cand > 0
        new = has.any(axis=0)
        if not new.any():
            break
        hc = seed_height[cand]
        key = np.where(hc >= hp - tol_m, hc, big + (hp - hc))
        best = np.argmin(np.where(has, key, np.inf), axis=0)
        chosen = cand[best, np.arange(len(ys))]
        lab[ys[new] + 1, xs[new] + 1] = chosen[new]
        ys, xs, hp = ys[~new], xs[~new], hp[~new]
    return lab[1:h + 1, 1:w + 1]


def merge_same_height(labels: np.ndarray, seed_height: np.ndarray, jump_m: float) -> np.ndarray:
    """``labels`` with neighbouring regions merged where their seeds' heights differ by less than ``jump_m``.

    The region adjacency graph: two labels are neighbours where two
    8-connected pixels carry them.  The merged groups (union-find over the
    edges that join tops of nearly the same height) are renumbered 1..k in
    order of their smallest old label.  seed_height: (m + 1,) metres, per label.
    """
    m = int(labels.max())
    pairs = []
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :]),
                 (labels[:-1, :-1], labels[1:, 1:]), (labels[:-1, 1:], labels[1:, :-1])):
        sel = (a > 0) & (b > 0) & (a != b)
        pairs.append(np.stack([a[sel], b[sel]], 1))
    edges = np.unique(np.sort(np.concatenate(pairs), axis=1), axis=0)
    parent = np.arange(m + 1)

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:  # one edge per pair of touching regions: few
        if abs(seed_height[a] - seed_height[b]) < jump_m:
            ra, rb = root(a), root(b)
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(i) for i in range(m + 1)])
    _, new = np.unique(roots, return_inverse=True)  # root 0 (the background) stays 0
    return new.reshape(-1)[labels].astype(np.int32)


def split_touching(fg: np.ndarray, core: np.ndarray, hs: np.ndarray, min_core_px: int,
                    jump_m: float) -> np.ndarray:
    """(H, W) int32 labels of ``fg`` (0 background), touching objects of different heights apart.

    The seeds are the connected parts of ``core`` (the tops) of at least
    ``min_core_px`` pixels; the other foreground pixels (the visible walls,
    the steps between tops, parts without readings) are given to the seeds
    by :func:`grow_labels`.  Then touching regions whose seeds' median
    heights differ by less than ``jump_m`` are one object again
    (:func:`merge_same_height`: a thin part, all steep, can separate two
    tops of one object).  A foreground component with no seed keeps its
    own label.
    """
    n, lab, stats, _ = cv2.connectedComponentsWithStats(core.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_core_px
    keep[0] = False
    remap = np.zeros(n, np.int32)
    remap[keep] = np.arange(1, int(keep.sum()) + 1)
    seeds = remap[lab]
    m = int(keep.sum())
    heights = np.zeros(m + 1)
    if m:
        heights[1:] = group_percentile(seeds[seeds > 0] - 1, hs[seeds > 0], m, 50.0)
    labels = grow_labels(seeds, fg, hs, heights, jump_m)
    if m > 1:
        labels = merge_same_height(labels, heights, jump_m)
    n_comp, comp = cv2.connectedComponents((fg & (labels == 0)).astype(np.uint8), connectivity=8)
    if n_comp > 1:  # foreground without a seed: its own objects
        labels = np.where(comp > 0, comp + labels.max(), labels).astype(np.int32)
    return labels
