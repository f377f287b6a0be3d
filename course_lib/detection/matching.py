"""Target assignment: which anchors are grasps, which are background, which are left out of the loss.

An anchor is compared with every ground-truth grasp by the exact rotated IoU
(:func:`course_lib.metrics.iou`) and the angle difference modulo pi
(:func:`course_lib.metrics.angle_diff`).  The rules (Jiang et al. 2021 give
IoU > 0.5 and an angle gate for positives; the rest is Faster R-CNN's
scheme, with the numbers ours):

1. positive: IoU > ``pos_iou`` (0.5) with some gt whose angle differs by
   less than ``angle_gate_deg`` (15 degrees);
2. with ``best_per_gt`` (Faster R-CNN's second rule; ours to keep the small
   grasps, which no anchor may overlap by 0.5): for each gt, its gated
   anchors (angle within ``angle_gate_deg``) with the highest IoU are
   positive too, ties kept (IoUs within ``TIE_TOLERANCE`` = 1e-9 of the
   highest: a symmetric tie should not hang on rounding), provided that IoU
   is > 0;
3. negative: not positive, and no gt has IoU >= ``neg_iou`` (0.3) with it
   within ``neg_angle_deg`` (30 degrees) -- so an anchor over a grasp but
   turned far from it (a right angle, say) is background, which teaches the
   angle;
4. everything else is ignored (label -1): neither rewarded nor punished.

Each anchor's gated IoU is its IoU with the gts within ``angle_gate_deg``
(0 for the others); its matched gt is the one of highest gated IoU (the
first on ties), as in Faster R-CNN, where an anchor rescued by rule 2 also
regresses toward its own best gt.

:func:`assign_targets` is the fast one: it computes the exact IoU only for
pairs that could pass a rule (centres within the sum of the circumscribed
radii, angles within a gate, an area ratio that allows the IoU a rule
needs).  :func:`assign_targets_reference` is the same rules on the full IoU
matrix, to read; a test holds the two together.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.checks import check_float, check_grasps
from course_lib.metrics import angle_diff, iou, paired_iou

__all__ = ["TIE_TOLERANCE", "assign_targets", "assign_targets_reference"]

TIE_TOLERANCE = 1e-9
"""IoUs this close to a gt's highest count as tied with it in rule 2 (ours)."""


def _as_numpy_boxes(x, name: str) -> np.ndarray:
    """(N, 5) float64 boxes with w, h > 0 (torch or numpy in), via ``checks.check_grasps``."""
    if isinstance(x, torch.Tensor):
        x = x.detach().to("cpu", torch.float64).numpy()
    return check_grasps(x, name)


def _check_thresholds(pos_iou, neg_iou, angle_gate_deg, neg_angle_deg):
    """The thresholds checked: 0 < neg_iou <= pos_iou < 1, angles in [0, 90] degrees; angles returned in radians."""
    pos_iou = check_float(pos_iou, "pos_iou", low=0.0, high=1.0)
    neg_iou = check_float(neg_iou, "neg_iou", low=0.0, high=pos_iou)
    if not neg_iou > 0:
        # with neg_iou = 0 every anchor anywhere within neg_angle_deg of a gt would be "not negative"
        raise ValueError(f"neg_iou: expected a number > 0, got {neg_iou!r}")
    gate = np.deg2rad(check_float(angle_gate_deg, "angle_gate_deg", low=0.0, high=90.0))
    neg_gate = np.deg2rad(check_float(neg_angle_deg, "neg_angle_deg", low=0.0, high=90.0))
    return pos_iou, neg_iou, gate, neg_gate


def _labels_from(ious, angles, pos_iou, neg_iou, gate, neg_gate, best_per_gt):
    """The rules 1-4 of the module docstring on (N, M) IoU and angle-difference matrices.

    Pairs never computed hold IoU 0 in ``ious``; ``angles`` need only be right
    where they decide (it is compared with the gates).
    """
    n, m = ious.shape
    gated = np.where(angles < gate, ious, 0.0)
    matched = np.argmax(gated, axis=1)  # first on ties
    best = gated[np.arange(n), matched]
    positive = best > pos_iou  # rule 1
    if best_per_gt:  # rule 2: each gt's best gated anchors, ties kept, when that IoU is > 0
        top = gated.max(axis=0)
        positive |= ((gated >= top[None, :] - TIE_TOLERANCE) & (gated > 0)).any(axis=1)
    near = ((ious >= neg_iou) & (angles < neg_gate)).any(axis=1)  # rule 3
    labels = np.where(positive, 1, np.where(near, -1, 0)).astype(np.int64)
    return labels, np.where(positive, matched, 0).astype(np.int64), best.astype(np.float32)


def _outputs(labels, matched, best, like):
    """The three results as torch tensors (on ``like``'s device when it is a tensor)."""
    device = like.device if isinstance(like, torch.Tensor) else None
    return (torch.as_tensor(labels, device=device), torch.as_tensor(matched, device=device),
            torch.as_tensor(best, device=device))


def _candidates(a, g, neg_iou, gate, neg_gate) -> tuple[np.ndarray, np.ndarray]:
    """The (anchor, gt) index pairs whose IoU a rule can need; for every other pair, IoU 0 decides the same.

    Per gt, cheap bounds first: a pair can overlap only if the circumscribed
    circles meet; it counts for the gated IoU (rules 1 and 2) only if the
    angle is within ``gate``, for rule 3 only if within ``neg_gate`` and the
    ratio of the smaller area to the larger is >= ``neg_iou`` (IoU is at most
    that ratio: the intersection is at most the smaller area, the union at
    least the larger).
    """
    radius_a = np.hypot(a[:, 2], a[:, 3]) / 2
    radius_g = np.hypot(g[:, 2], g[:, 3]) / 2
    area_a, area_g = a[:, 2] * a[:, 3], g[:, 2] * g[:, 3]
    pairs_a, pairs_g = [], []
    for j in range(len(g)):
        reach = radius_a + radius_g[j]
        near = np.flatnonzero((a[:, 0] - g[j, 0]) ** 2 + (a[:, 1] - g[j, 1]) ** 2 <= reach * reach)
        turn = np.mod(a[near, 4] - g[j, 4], np.pi)
        turn = np.minimum(turn, np.pi - turn)  # the angle difference modulo pi, as metrics.angle_diff
        ratio = np.minimum(area_a[near], area_g[j]) / np.maximum(area_a[near], area_g[j])
        # a gated pair counts for the gated IoU (rules 1, 2 and best_iou); otherwise only
        # for rule 3, which needs IoU >= neg_iou (less 1e-9: the computed IoU may round past the ratio)
        useful = (turn < gate) | ((turn < neg_gate) & (ratio >= neg_iou - 1e-9))
        pairs_a.append(near[useful])
        pairs_g.append(np.full(int(useful.sum()), j))
    return np.concatenate(pairs_a), np.concatenate(pairs_g)


def assign_targets(anchors, gts, pos_iou=0.5, neg_iou=0.3, angle_gate_deg=15.0, neg_angle_deg=30.0, best_per_gt=True):
    """Label every anchor positive (1), negative (0) or ignored (-1) against one image's ground-truth grasps.

    anchors: (N, 5) ``[x, y, w, h, theta]`` (torch or numpy; pixels,
    radians, w, h > 0); gts: (M, 5), the grasps of the same image.  The
    rules, with pos_iou, neg_iou, angle_gate_deg, neg_angle_deg and
    best_per_gt, are the module docstring's; angles in degrees, differences
    modulo 180.  M = 0 makes every anchor negative.

    Returns three torch tensors (on the anchors' device when they are a
    tensor): ``labels`` (N,) int64 in {1, 0, -1}; ``matched`` (N,) int64,
    the index of the anchor's gt of highest gated IoU where labels == 1, 0
    elsewhere; ``best_iou`` (N,) float32, that gated IoU (IoU with the gts
    within ``angle_gate_deg``, 0 where none).

    The exact IoU (:func:`course_lib.metrics.paired_iou`) is computed only
    for the pairs whose IoU a rule can need: centres no further apart than
    the sum of the circumscribed radii (else the IoU is 0), and the angle
    within angle_gate_deg, or within neg_angle_deg with an area ratio that
    allows IoU >= neg_iou.  Anchors in no such pair are negative with gated
    IoU 0 (rule 2 never picks an IoU of 0).

    Raises ValueError naming the argument for bad boxes, thresholds outside
    0 < neg_iou <= pos_iou <= 1 or angles outside [0, 90] degrees.

    >>> anchors = torch.tensor([[50.0, 50, 12, 8, 0.0],           # the gt itself
    ...                         [50.0, 50, 12, 8, np.pi / 2],     # a right angle off
    ...                         [51.0, 50, 12, 8, 0.0],           # close: IoU 11/13 > 0.5
    ...                         [150.0, 50, 12, 8, 0.0]])         # far away
    >>> labels, matched, best = assign_targets(anchors, [[50.0, 50, 12, 8, 0.0]])
    >>> labels
    tensor([1, 0, 1, 0])
    >>> best
    tensor([1.0000, 0.0000, 0.8462, 0.0000])
    """
    pos_iou, neg_iou, gate, neg_gate = _check_thresholds(pos_iou, neg_iou, angle_gate_deg, neg_angle_deg)
    a = _as_numpy_boxes(anchors, "anchors")
    g = _as_numpy_boxes(gts, "gts")
    n, m = len(a), len(g)
    if m == 0:
        return _outputs(np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.float32), anchors)
    ii, jj = _candidates(a, g, neg_iou, gate, neg_gate)
    # the anchors in no candidate pair have gated IoU 0 with every gt and no IoU >= neg_iou within
    # neg_angle_deg: negative, best_iou 0, matched 0.  The others get the rules on their rows of the
    # IoU matrix, exact (metrics.paired_iou) on the candidate pairs and 0 elsewhere
    labels, matched, best = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.float32)
    rows, row_of = np.unique(ii, return_inverse=True)
    if rows.size:
        ious = np.zeros((len(rows), m))
        ious[row_of, jj] = paired_iou(a[ii], g[jj])
        labels[rows], matched[rows], best[rows] = _labels_from(ious, angle_diff(a[rows], g), pos_iou, neg_iou,
                                                               gate, neg_gate, best_per_gt)
    return _outputs(labels, matched, best, anchors)


def assign_targets_reference(anchors, gts, pos_iou=0.5, neg_iou=0.3, angle_gate_deg=15.0, neg_angle_deg=30.0,
                             best_per_gt=True):
    """:func:`assign_targets` the plain way: the full (N, M) IoU and angle matrices, then the rules.

    Same arguments and results; slower (every pair's IoU), to read and to
    test the fast one against.

    >>> labels, matched, best = assign_targets_reference(np.array([[50.0, 50, 12, 8, 0.0]]), np.zeros((0, 5)))
    >>> labels
    tensor([0])
    """
    pos_iou, neg_iou, gate, neg_gate = _check_thresholds(pos_iou, neg_iou, angle_gate_deg, neg_angle_deg)
    a = _as_numpy_boxes(anchors, "anchors")
    g = _as_numpy_boxes(gts, "gts")
    ious = iou(a, g)  # (N, M)
    angles = angle_diff(a, g)  # (N, M), modulo pi
    if len(g) == 0:
        ious = angles = np.zeros((len(a), 0))
    n = len(a)
    gated = np.where(angles < gate, ious, 0.0)
    best = gated.max(axis=1, initial=0.0)
    matched = np.argmax(gated, axis=1) if len(g) else np.zeros(n, np.int64)
    positive = best > pos_iou
    if best_per_gt:
        for j in range(len(g)):
            top = gated[:, j].max(initial=0.0)
            if top > 0:
                positive |= (gated[:, j] >= top - TIE_TOLERANCE) & (gated[:, j] > 0)
    negative = ~positive & ~((ious >= neg_iou) & (angles < neg_gate)).any(axis=1)
    labels = np.where(positive, 1, np.where(negative, 0, -1)).astype(np.int64)
    return _outputs(labels, np.where(positive, matched, 0).astype(np.int64), best.astype(np.float32), anchors)
