"""Rotated non-maximum suppression: of overlapping grasp rectangles, keep the best scored.

Greedy NMS: take the best-scored rectangle, drop every remaining one whose
exact rotated IoU with it is above ``iou_threshold``, repeat with the best of
what is left.  The result is the indices of the kept rectangles, best first.

:func:`rotated_nms` runs it in OpenCV (``cv2.dnn.NMSBoxesRotated``);
:func:`rotated_nms_reference` is the same loop written plainly over
:func:`course_lib.metrics.iou`, to read.  A test holds them together on
boxes whose IoUs are not too close to the threshold (OpenCV clips polygons in
float32, so at the threshold itself the two may decide differently).

OpenCV's rule for nested boxes: when one rectangle lies wholly inside the
other (all four corners inside), OpenCV counts their overlap as 1, whatever
the true IoU and the angles, so a box nested in a better one (or holding a
better one) is always dropped.  :func:`rotated_nms` therefore has that rule;
the reference applies it too by default (``drop_contained=True``), and
``drop_contained=False`` gives the plain IoU greedy NMS.

OpenCV's ``RotatedRect`` is ``((cx, cy), (width, height), angle)`` with the
angle in degrees, **clockwise** on screen (y down), turning the width axis;
our theta is radians counter-clockwise on screen (:mod:`course_lib.grasp`),
so ``angle_cv = -degrees(theta)``, with width = w (the opening) and height = h.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from course_lib.checks import check_float, check_grasps, check_int
from course_lib.metrics import intersection_area, iou, paired_iou

__all__ = ["rotated_nms", "rotated_nms_reference", "to_cv_rotated_rects"]


def _boxes_and_order(boxes, scores, iou_threshold, max_output):
    """Checked inputs: (N, 5) float64 boxes, the order best first (stable on ties), threshold, max_output or None."""
    if isinstance(boxes, torch.Tensor):
        boxes = boxes.detach().to("cpu", torch.float64).numpy()
    if isinstance(scores, torch.Tensor):
        scores = scores.detach().to("cpu", torch.float64).numpy()
    b = check_grasps(boxes, "boxes")
    try:
        s = np.asarray(scores, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"scores: expected an (N,) array of numbers, got {type(scores).__name__}") from None
    if s.ndim != 1 or len(s) != len(b):
        raise ValueError(f"scores: expected ({len(b)},), one per box, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("scores: contain NaN or inf")
    iou_threshold = check_float(iou_threshold, "iou_threshold", low=0.0, high=1.0)
    if max_output is not None:
        max_output = check_int(max_output, "max_output", low=0)
    order = np.argsort(-s, kind="stable")  # best first; ties keep their input order
    return b, order, iou_threshold, max_output


def to_cv_rotated_rects(boxes) -> list:
    """Grasp rectangles as OpenCV ``RotatedRect`` tuples ``((cx, cy), (w, h), angle_deg_clockwise)``.

    boxes: (N, 5) ``[x, y, w, h, theta]`` (pixels, radians counter-clockwise
    on screen).  OpenCV turns clockwise on screen, so its angle is
    ``-degrees(theta)``.

    >>> to_cv_rotated_rects(np.array([[10.0, 20.0, 8.0, 4.0, np.pi / 6]]))
    [((10.0, 20.0), (8.0, 4.0), -30.0)]
    """
    b = check_grasps(boxes, "boxes")
    return [((float(x), float(y)), (float(w), float(h)), round(-math.degrees(t), 12)) for x, y, w, h, t in b]


def rotated_nms(boxes, scores, iou_threshold=0.5, max_output=None, drop_contained=True) -> torch.Tensor:
    """Greedy rotated NMS in OpenCV: indices of the kept boxes, best score first, (K,) int64 tensor.

    boxes: (N, 5) ``[x, y, w, h, theta]`` (torch or numpy; pixels, radians;
    w, h > 0); scores: (N,) finite numbers, higher is better; iou_threshold:
    a box is dropped when its IoU with a kept, better box is above this (in
    [0, 1]), or when one of the two lies wholly inside the other (OpenCV's
    rule, see the module docstring); max_output: keep at most this many
    (None: all); drop_contained: False for IoU alone (then the exact numpy
    path runs instead of OpenCV).  Equal scores keep their input order.  The tensor is on the boxes' device when they are
    a tensor.

    OpenCV sees the boxes through :func:`to_cv_rotated_rects` and the scores
    through their rank (so its float32 scores cannot reorder near-ties).

    >>> boxes = np.array([[50, 50, 20, 8, 0.0], [52, 50, 20, 8, 0.0], [90, 50, 20, 8, 0.0]])
    >>> rotated_nms(boxes, np.array([0.5, 0.9, 0.7]))
    tensor([1, 2])
    """
    device = boxes.device if isinstance(boxes, torch.Tensor) else None
    b, order, thr, max_output = _boxes_and_order(boxes, scores, iou_threshold, max_output)
    if len(b) == 0 or max_output == 0:
        return torch.zeros(0, dtype=torch.int64, device=device)
    if not drop_contained:
        return torch.as_tensor(_greedy_exact(b, order, thr, max_output), device=device)
    rank_score = np.empty(len(b), dtype=np.float32)
    rank_score[order] = np.arange(len(b), 0, -1, dtype=np.float32)  # best gets N, worst 1 (exact in float32 up to 2**24)
    kept = cv2.dnn.NMSBoxesRotated(to_cv_rotated_rects(b), rank_score.tolist(), 0.0, thr)
    kept = np.asarray(kept, dtype=np.int64).reshape(-1)
    if max_output is not None:
        kept = kept[:max_output]
    return torch.as_tensor(kept, device=device)


def _greedy_exact(b: np.ndarray, order: np.ndarray, thr: float, max_output) -> np.ndarray:
    """Greedy NMS by exact IoU alone: which pairs overlap above thr, then one pass down the order.

    Only pairs whose circumscribed circles meet and whose area ratio (smaller
    over larger, an upper bound on IoU) is above thr can overlap above thr
    (less 1e-9, so that rounding in the IoU cannot pass the bound unseen);
    their IoU comes from metrics.paired_iou.
    """
    s = b[order]  # best first
    n = len(s)
    radius = np.hypot(s[:, 2], s[:, 3]) / 2
    area = s[:, 2] * s[:, 3]
    d2 = (s[:, None, 0] - s[None, :, 0]) ** 2 + (s[:, None, 1] - s[None, :, 1]) ** 2
    ratio = np.minimum(area[:, None], area[None, :]) / np.maximum(area[:, None], area[None, :])
    i, j = np.nonzero(np.triu((d2 <= (radius[:, None] + radius[None, :]) ** 2) & (ratio > thr - 1e-9), k=1))
    overlaps = np.zeros((n, n), dtype=bool)  # overlaps[i, j]: the better box i drops box j
    overlaps[i, j] = paired_iou(s[i], s[j]) > thr
    keep = np.ones(n, dtype=bool)
    for k in range(n):
        if keep[k]:
            keep[k + 1:] &= ~overlaps[k, k + 1:]
    kept = order[keep]
    return kept if max_output is None else kept[:max_output]


def rotated_nms_reference(boxes, scores, iou_threshold=0.5, max_output=None, drop_contained=True) -> torch.Tensor:
    """:func:`rotated_nms` as a plain greedy loop over :func:`course_lib.metrics.iou`: the readable one.

    Same arguments and result.  drop_contained: also drop a box that lies
    wholly inside the kept one or holds it (OpenCV's rule; the intersection
    is the smaller box's whole area, to a relative 1e-9); False: IoU alone.

    >>> boxes = np.array([[50, 50, 20, 8, 0.0], [52, 50, 20, 8, 0.0], [90, 50, 20, 8, 0.0]])
    >>> rotated_nms_reference(boxes, [0.5, 0.9, 0.7])
    tensor([1, 2])
    """
    device = boxes.device if isinstance(boxes, torch.Tensor) else None
    b, order, thr, max_output = _boxes_and_order(boxes, scores, iou_threshold, max_output)
    kept = []
    remaining = list(order)  # best first
    while remaining and (max_output is None or len(kept) < max_output):
        best, rest = remaining[0], remaining[1:]
        kept.append(best)
        if not rest:
            break
        drop = iou(b[[best]], b[rest])[0] > thr
        if drop_contained:
            smaller = np.minimum(b[best, 2] * b[best, 3], b[rest, 2] * b[rest, 3])
            drop |= intersection_area(b[[best]], b[rest])[0] >= smaller * (1 - 1e-9)
        remaining = [i for i, d in zip(rest, drop) if not d]
    return torch.as_tensor(np.array(kept, dtype=np.int64), device=device)
