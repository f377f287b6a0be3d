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
* whose two faces stand across the closing direction: along the jaw the
  part's ends move by no more than ``tan(10 deg)`` of the jaw's width, plus
  one raster cell (so a box corner pinched between the jaws, which would
  slip out, is no grasp; a face leaning up to about 20 deg still is),
* and that the jaws touch over most of their width (two thirds of the
  strip's rows).

The footprint is rasterised in the table plane (cells of ``cell_m``, closed
over one cell so the gaps between the points of neighbouring pixels do not
count as room for a finger), once per closing direction.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["candidate_spans", "N_DIRECTIONS", "FACE_SLOPE"]

N_DIRECTIONS = 18  # closing directions tried, every 10 deg (and the footprint rectangle's two axes)
FACE_SLOPE = np.tan(np.radians(10.0))  # a face may lean this much from across the closing direction (+ 1 cell)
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
    out = []
    if len(pts) < 3:
        return np.zeros((0, 4))
    k = max(1, int(round(jaw_m / cell_m)))  # rows per jaw
    finger = max(1, int(np.ceil(finger_m / cell_m)))
    tol = int(round(FACE_SLOPE * k)) + 1  # cells; the + 1 is the raster's own jitter
    angles = np.concatenate([np.arange(N_DIRECTIONS) * np.pi / N_DIRECTIONS, np.asarray(extra_angles, float)])
    for ang in angles:
        d = np.array([np.cos(ang), np.sin(ang)])
        p = np.array([-d[1], d[0]])
        a, b = pts @ d, pts @ p
        a0, b0 = a.min() - 2 * cell_m, b.min() - 2 * cell_m
        cols = ((a - a0) / cell_m).astype(np.int64)
        rows = ((b - b0) / cell_m).astype(np.int64)
        grid = np.zeros((rows.max() + 3, cols.max() + 3), np.uint8)
        grid[rows, cols] = 1
        grid = cv2.morphologyEx(grid, cv2.MORPH_CLOSE, _CLOSE).astype(bool)
        n_rows = grid.shape[0]
        for r in range(0, max(n_rows - k, 0) + 1, max(1, k // 2)):
            strip = grid[r:r + k]
            prof = strip.any(axis=0)
            edges = np.diff(np.concatenate([[0], prof.astype(np.int8), [0]]))
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            for i, (s, e) in enumerate(zip(starts, ends)):
                if i > 0 and s - ends[i - 1] < finger:
                    continue
                if i + 1 < len(starts) and starts[i + 1] - e < finger:
                    continue
                part = strip[:, s:e]
                has = part.any(axis=1)
                if has.sum() < 2 * k / 3:
                    continue
                first = np.argmax(part[has], axis=1)
                last = part.shape[1] - 1 - np.argmax(part[has][:, ::-1], axis=1)
                if first.max() - first.min() > tol or last.max() - last.min() > tol:
                    continue
                # the span from the points themselves (the raster only found the part)
                sel = (rows >= r) & (rows < r + k) & (cols >= s) & (cols < e)
                if not sel.any():
                    continue
                lo, hi = a[sel].min(), a[sel].max()
                c = (lo + hi) / 2 * d + (b0 + (r + k / 2) * cell_m) * p
                out.append([hi - lo, ang, c[0], c[1]])
    return np.array(out, np.float64).reshape(-1, 4)
