"""Can a parallel gripper take this footprint?  The spans its opening could close on.

Step 5 of the method of :mod:`course_lib.segmentation.objects` (read its
docstring first).  Wang et al. 2016 keep an object when its size fits the
gripper; they do not say how the size is measured.  GraspLab used to take
the short side of the footprint's minimum-area rectangle, which rejects an
L-bracket, a roll of tape and two touching boxes although each has a part
the jaws can close on.  So the test here (GraspLab's own) asks whether
*some grasp fits*: along some closing direction, a strip as wide as the jaws
crosses a part of the footprint

* whose extent along the closing direction (the *span*) the opening can
  take,
* with room for each finger beside it (``finger_m`` of free table, or the
  hole of a ring, before the next part of the footprint in the strip),
* whose two faces stand across the closing direction: the jaws, over
  their whole width, hold all of the part but ``tan(10 deg)`` of the jaw's
  width at each end (so a box corner pinched between the jaws, which would
  slip out, is no grasp; a face leaning up to about 20 deg still is),
* and that the jaws touch over their width (all the strip's rows but one,
  at all but those leaning ends).

The footprint is rasterised in the table plane (cells of ``cell_m``, closed
over one cell so the gaps between the points of neighbouring pixels do not
count as room for a finger), once per closing direction.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["candidate_spans", "N_DIRECTIONS", "FACE_SLOPE"]

N_DIRECTIONS = 12  # closing directions tried, every 15 deg (and the footprint rectangle's two axes)
FACE_SLOPE = np.tan(np.radians(10.0))  # the part the jaws may leave unheld at each end, per jaw width
_CLOSE = np.ones((3, 3), np.uint8)


def candidate_spans(points_m: np.ndarray, cell_m: float, jaw_m: float, finger_m: float,
                    extra_angles=()) -> np.ndarray:
    """(K, 4) float64 rows ``[span_m, angle_rad, c1_m, c2_m]``: every part of the footprint a grasp could
    close on (see the module docstring), its span, the closing direction ``(cos a, sin a)`` in the
    footprint's own 2-D frame, and the span's middle.

    points_m: (N, 2) footprint points in metres (any planar frame).
    cell_m: the raster's cell (metres, about a pixel's footprint).  jaw_m:
    the jaws' width; finger_m: the free room each finger needs beside the
    part.  extra_angles: more closing directions (radians) to try beside
    the ``N_DIRECTIONS`` regular ones.  An empty result means no part has
    faces a parallel gripper could hold.

    >>> ring = np.array([[np.cos(a) * r, np.sin(a) * r] for a in np.linspace(0, 2 * np.pi, 400)
    ...                  for r in np.linspace(0.035, 0.05, 8)])    # tape: 10 cm across, 1.5 cm wall
    >>> spans = candidate_spans(ring, 0.002, 0.018, 0.01)
    >>> bool(0.014 < spans[:, 0].min() < 0.02)                       # the wall, between hole and table
    True
    """
    pts = np.asarray(points_m, np.float64)
    if len(pts) < 3:
        return np.zeros((0, 4))
    k = max(1, int(round(jaw_m / cell_m)))  # rows per jaw
    finger = max(1, int(np.ceil(finger_m / cell_m)))
    tol = max(1, int(round(FACE_SLOPE * k)))  # cells at each end that the jaws may leave unheld
    touch = max(1, k - 1)  # rows of the strip that must meet the part where it is held (all but one)
    angles = np.concatenate([np.arange(N_DIRECTIONS) * np.pi / N_DIRECTIONS, np.asarray(extra_angles, float)])
    out = []
    for ang in angles:
        d = np.array([np.cos(ang), np.sin(ang)])
        p = np.array([-d[1], d[0]])
        a, b = pts @ d, pts @ p
        a0, b0 = a.min() - 2 * cell_m, b.min() - 2 * cell_m
        cols = ((a - a0) / cell_m).astype(np.int64)
        rows = ((b - b0) / cell_m).astype(np.int64)
        n_cols = cols.max() + 3
        grid = np.zeros((rows.max() + 3, n_cols), np.uint8)
        grid[rows, cols] = 1
        grid = cv2.morphologyEx(grid, cv2.MORPH_CLOSE, _CLOSE)
        # each strip of k rows (every k // 2 rows): how many of its rows meet each column
        cs = np.concatenate([np.zeros((1, n_cols), np.int32), np.cumsum(grid, axis=0, dtype=np.int32)])
        r0 = np.arange(0, max(grid.shape[0] - k, 0) + 1, max(1, k // 2))
        count = cs[np.minimum(r0 + k, grid.shape[0])] - cs[r0]  # (n_strips, n_cols)
        prof = count > 0  # where the strip meets the footprint at all
        held = count >= touch  # where the jaws would meet it over their width
        edges = np.diff(np.pad(prof.astype(np.int8), ((0, 0), (1, 1))), axis=1)
        si, s_col = np.nonzero(edges == 1)
        ei, e_col = np.nonzero(edges == -1)  # same order: run j of strip i starts at s_col, ends at e_col
        if not len(si):
            continue
        same_prev = np.r_[False, si[1:] == si[:-1]]
        same_next = np.r_[si[:-1] == si[1:], False]
        gap_before = np.where(same_prev, s_col - np.r_[0, e_col[:-1]], finger)
        gap_after = np.where(same_next, np.r_[s_col[1:], 0] - e_col, finger)
        hc = np.concatenate([np.zeros((len(r0), 1), np.int32), np.cumsum(held, axis=1, dtype=np.int32)], axis=1)
        n_held = hc[si, e_col] - hc[si, s_col]
        # faces across the closing direction: the part is held over all but tol cells at each end
        ok = (gap_before >= finger) & (gap_after >= finger) & (n_held >= (e_col - s_col) - 2 * tol) & (n_held > 0)
        if not ok.any():
            continue
        # the span from the points themselves: per column, the least and largest a of its points
        cmin = np.full(n_cols, np.inf)
        cmax = np.full(n_cols, -np.inf)
        np.minimum.at(cmin, cols, a)
        np.maximum.at(cmax, cols, a)
        # a closed-only column (no point) takes its cell's edge
        edge_lo, edge_hi = a0 + np.arange(n_cols) * cell_m, a0 + (np.arange(n_cols) + 1) * cell_m
        cmin, cmax = np.where(np.isfinite(cmin), cmin, edge_lo), np.where(np.isfinite(cmax), cmax, edge_hi)
        lo, hi = cmin[s_col[ok]], cmax[e_col[ok] - 1]
        mid_b = b0 + (r0[si[ok]] + k / 2) * cell_m
        centre = ((lo + hi) / 2)[:, None] * d + mid_b[:, None] * p
        out.append(np.c_[hi - lo, np.full(len(lo), ang), centre])
    return np.concatenate(out).astype(np.float64) if out else np.zeros((0, 4))
