"""The rectangles a Lenz detector learns from: labelled ones for fine-tuning, unlabelled ones for pre-training.

* :func:`training_rectangles`: per training scene, the ground-truth grasps
  and jittered copies (positives), the scene's negative rectangles, near
  misses of the positives and random rectangles on the objects, labelled by
  the rectangle metric;
* :func:`unlabelled_rectangles`: random rectangles around the objects,
  which the stacked autoencoder pre-trains on without looking at a label.

Lenz, Lee & Saxena (IJRR 2015) fine-tune on the Cornell set's labelled
rectangles and pre-train on unlabelled patches.  The jittered positives,
the near misses and the metric-labelled random rectangles are GraspLab's
additions (the synthetic scenes have few negatives of their own).

>>> from course_lib.datasets import load
>>> g, y, src = training_rectangles(load('tiny')[0], n_random=20, rng=0)
>>> g.shape[1], int(y.max())
(5, 1)
>>> unlabelled_rectangles(load('tiny')[0], 4, rng=0).shape
(4, 5)
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from course_lib.grasp import as_grasps, normalize_angle
from course_lib.lenz.search import DEFAULT_HEIGHTS_PX, DEFAULT_WIDTHS_PX, corners_inside, valid_candidates

__all__ = ["training_rectangles", "unlabelled_rectangles"]


def _object_masks(sample: dict, name: str = "sample") -> list[np.ndarray]:
    if "objects" not in sample:
        raise ValueError(f"{name}: has no 'objects' (training needs object masks)")
    return [np.asarray(o["mask"], bool) for o in sample["objects"] if np.asarray(o["mask"]).any()]


def _random_rectangles(masks, shape, n: int, rng: np.random.Generator, widths, heights,
                       min_mask_fraction: float, pad_px: float) -> np.ndarray:
    """Up to n random rectangles: centres uniform in a random object's box padded by ``pad_px``,
    any angle, w and h log-uniform over the grids' ranges with w >= h, all corners in the image
    and at least ``min_mask_fraction`` on the objects (their union)."""
    if n <= 0 or not masks:
        return np.zeros((0, 5))
    H, W = shape
    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append((max(xs.min() - pad_px, 0), max(ys.min() - pad_px, 0),
                      min(xs.max() + pad_px, W - 1), min(ys.max() + pad_px, H - 1)))
    boxes = np.array(boxes, dtype=np.float64)
    union = np.logical_or.reduce(masks)
    lw, lh = (math.log(min(widths)), math.log(max(widths))), (math.log(min(heights)), math.log(max(heights)))
    out, got = [], 0
    for _ in range(8):  # draw 4n at a time until n are valid
        k = 4 * n
        b = boxes[rng.integers(0, len(boxes), k)]
        g = np.column_stack([rng.uniform(b[:, 0], b[:, 2]), rng.uniform(b[:, 1], b[:, 3]),
                             np.exp(rng.uniform(*lw, k)), np.exp(rng.uniform(*lh, k)),
                             rng.uniform(-math.pi / 2, math.pi / 2, k)])
        g = g[g[:, 2] >= g[:, 3]]
        g = g[valid_candidates(g, union, shape, min_mask_fraction)]
        out.append(g)
        got += len(g)
        if got >= n:
            break
    return np.concatenate(out)[:n]


def _near_misses(pos: np.ndarray, shape, rng: np.random.Generator) -> np.ndarray:
    """One perturbed copy of each positive, moved too far to pass the rectangle metric
    (one change each: slid along the jaw by 0.8-1.5 h, along the opening by 0.5-1 w, turned by
    35-90 degrees, or opened to 0.35-0.55 or 1.8-2.5 times w)."""
    n = len(pos)
    g = pos.copy()
    kind = rng.integers(0, 4, n)
    sign = rng.choice([-1.0, 1.0], n)
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    jaw = np.where(kind == 0, sign * rng.uniform(0.8, 1.5, n) * g[:, 3], 0.0)  # along n = (sin t, cos t)
    opening = np.where(kind == 1, sign * rng.uniform(0.5, 1.0, n) * g[:, 2], 0.0)  # along d = (cos t, -sin t)
    g[:, 0] += jaw * s + opening * c
    g[:, 1] += jaw * c - opening * s
    g[:, 4] = np.where(kind == 2, normalize_angle(g[:, 4] + sign * np.radians(rng.uniform(35, 90, n))), g[:, 4])
    factor = np.where(sign > 0, rng.uniform(1.8, 2.5, n), rng.uniform(0.35, 0.55, n))
    g[:, 2] = np.where(kind == 3, np.maximum(g[:, 2] * factor, 2.0), g[:, 2])
    return g[corners_inside(g, shape)] if n else g


def training_rectangles(sample: dict, n_random: int = 48, rng=None, *, n_jitter: int = 2, near_misses: bool = True,
                        widths_px: Sequence[float] = DEFAULT_WIDTHS_PX,
                        heights_px: Sequence[float] = DEFAULT_HEIGHTS_PX,
                        min_mask_fraction: float = 0.5, pad_px: float = 20.0):
    """Labelled rectangles of one training sample, for fine-tuning.

    * positives: the ground-truth ``grasps``, and ``n_jitter`` jittered
      copies of each (centre +- 1 px, angle +- 4 degrees, size +- 5 %, one
      standard deviation: well within the rectangle metric);
    * negatives: the sample's ``neg_grasps``; with ``near_misses``, one
      copy of each positive moved just too far (slid along the jaw by
      0.8-1.5 h or along the opening by 0.5-1 w, turned by 35-90 degrees,
      or opened to 0.35-0.55 or 1.8-2.5 w) that then matches no positive;
    * ``n_random`` random rectangles on the objects (centre in an object's
      box padded by ``pad_px``, any angle, w and h log-uniform over the
      grids' ranges with w >= h, at least ``min_mask_fraction`` on the
      objects: what the sliding window proposes), labelled by the
      rectangle metric against the positives: negative when no positive
      matches (``grasp_correct``: IoU > 0.25 and angle within 30 degrees),
      positive when one matches closely (IoU > 0.5 and angle within 15
      degrees), dropped in between (neither).

    rng: a ``numpy.random.Generator`` or seed.  Returns ``(grasps, labels,
    source)``: (N, 5) float64, (N,) int64 (1 good, 0 bad), (N,) str
    ('positive', 'jitter', 'negative', 'near_miss', 'random').

    >>> from course_lib.datasets import load
    >>> g, y, src = training_rectangles(load('tiny')[0], n_random=20, rng=0)
    >>> g.shape[1], sorted(set(src.tolist()))[:3], bool(y[src == 'positive'].all())
    (5, ['jitter', 'near_miss', 'negative'], True)
    """
    from course_lib.metrics import grasp_correct

    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pos = as_grasps(sample.get("grasps", np.zeros((0, 5))), "sample['grasps']")[:, :5]
    neg = as_grasps(sample.get("neg_grasps", np.zeros((0, 5))), "sample['neg_grasps']")[:, :5]
    shape = np.asarray(sample["depth"]).shape
    parts, labels, source = [], [], []

    def add(g, label, name):
        parts.append(g)
        labels.append(np.full(len(g), label, np.int64))
        source.append(np.full(len(g), name))

    add(pos, 1, "positive")
    for _ in range(int(n_jitter)):
        j = pos.copy()
        j[:, :2] += rng.normal(0, 1.0, (len(j), 2))
        j[:, 2:4] *= np.exp(rng.normal(0, 0.05, (len(j), 2)))
        j[:, 4] = normalize_angle(j[:, 4] + rng.normal(0, math.radians(4.0), len(j)))
        add(j, 1, "jitter")
    add(neg, 0, "negative")
    if near_misses and len(pos):
        nm = _near_misses(pos, shape, rng)
        add(nm[~grasp_correct(nm, pos)] if len(nm) else nm, 0, "near_miss")
    rnd = _random_rectangles(_object_masks(sample), shape, int(n_random), rng, widths_px, heights_px,
                             min_mask_fraction, pad_px)
    if len(rnd) and len(pos):
        loose = grasp_correct(rnd, pos)
        strict = grasp_correct(rnd, pos, iou_thr=0.5, angle_thr_deg=15.0)
        y = np.where(strict, 1, np.where(loose, -1, 0))
    else:
        y = np.zeros(len(rnd), np.int64)
    parts.append(rnd[y >= 0])
    labels.append(y[y >= 0].astype(np.int64))
    source.append(np.full(int((y >= 0).sum()), "random"))
    return np.concatenate(parts), np.concatenate(labels), np.concatenate(source)


def unlabelled_rectangles(sample: dict, n: int = 16, rng=None, *,
                          widths_px: Sequence[float] = DEFAULT_WIDTHS_PX,
                          heights_px: Sequence[float] = DEFAULT_HEIGHTS_PX,
                          pad_px: float = 20.0) -> np.ndarray:
    """n random rectangles around the objects (centre in an object's padded box, any angle and size,
    at least 10 % on an object), for pre-training; no label is looked at.  (n, 5) float64."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    shape = np.asarray(sample["depth"]).shape
    return _random_rectangles(_object_masks(sample), shape, int(n), rng, widths_px, heights_px, 0.1, pad_px)
