"""The neighbourhood vote: a rectangle's score averaged over its grid neighbourhood (a GraspLab addition).

Neither Lenz, Lee & Saxena (IJRR 2015) nor Wang et al. (2016) vote: Lenz
takes the arg-max of the large network's probability, Wang the best of the
closed loop's last round.  The fine-tuned networks are confident (many
rectangles score 0.99 and more), and their arg-max lands on an isolated peak
about as often as on a good grasp.  GraspLab therefore ranks the finalists
by :func:`neighbourhood_vote`: the mean score over the 27 sliding-window
cells one step around a rectangle, i.e. the expected score under a one-step
error in placement or angle.  ``search['vote'] = False`` on a
``LenzDetector`` gives the papers' plain arg-max back.

>>> g = np.array([[10, 10, 8, 4, 0.0], [15, 10, 8, 4, 0.0]])
>>> (neighbourhood_vote(g, [0.9, 0.9], step_px=5) * 27).round(3).tolist()
[1.8, 1.8]
"""

from __future__ import annotations

import math

import numpy as np

from course_lib.grasp import as_grasps, normalize_angle

__all__ = ["N_NEIGHBOURHOOD_CELLS", "neighbourhood_vote"]

#: The 3 x 3 x 3 block of grid cells (x, y, angle) a vote averages over.
N_NEIGHBOURHOOD_CELLS = 27


def neighbourhood_vote(grasps, scores, step_px: float, angle_step_deg: float = 15.0, at=None) -> np.ndarray:
    """Each rectangle's score averaged over its grid neighbourhood among the given rectangles.

    GraspLab's addition to Lenz's and Wang's methods (see the module docstring).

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
    Raises ValueError when the scores do not match the grasps or the step
    is not a positive number.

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
