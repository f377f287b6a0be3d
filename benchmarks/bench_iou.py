"""Exact rotated-rectangle IoU: course_lib.metrics.iou beside shapely 2, on one core.

Both compute the full N x M IoU matrix of random, mostly overlapping grasp
rectangles (centres within 20 px, sizes 10-60 px, any angle).  shapely runs
vectorised: ``shapely.polygons`` once per side, then ``shapely.intersection``
and ``shapely.area`` on the broadcast (N, M) arrays.  Rows:

* pairs/s, ours beside shapely (target: at least as fast);
* pairs/s, ours beside the 200k pairs/s the metrics issue asks for;
* pairs/s, ours beside ``metrics.polygon_iou``, the same clipping written
  plainly one pair at a time (what a student reads; no target).

The note gives the largest |ours - shapely| over the pairs.
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Row, best_time, one_core


def _random_grasps(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        [
            rng.uniform(0, 20, n),
            rng.uniform(0, 20, n),
            rng.uniform(10, 60, n),
            rng.uniform(10, 40, n),
            rng.uniform(-np.pi / 2, np.pi / 2, n),
        ]
    )


def _shapely_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import shapely

    from course_lib.grasp import to_corners

    pa = shapely.polygons(to_corners(a))[:, None]
    pb = shapely.polygons(to_corners(b))[None, :]
    inter = shapely.area(shapely.intersection(pa, pb))
    union = shapely.area(pa) + shapely.area(pb) - inter
    return inter / union


def run(quick: bool = False, seed: int = 0) -> list[Row]:
    """Time ours and shapely on 1000 x 1000 pairs (quick: 200 x 200), one core."""
    from course_lib.metrics import iou, polygon_iou

    one_core()
    n = 200 if quick else 1000
    rng = np.random.default_rng(seed)
    a, b = _random_grasps(rng, n), _random_grasps(rng, n)
    pairs = n * n
    ours = iou(a, b)
    t_ours = best_time(lambda: iou(a, b), repeat=3)
    # shapely is the slow side: time it once (quick: best of 3) and keep its answer
    ref = {}
    t_shapely = best_time(lambda: ref.setdefault("iou", _shapely_iou(a, b)), repeat=3 if quick else 1)
    ref = ref["iou"]
    err = float(np.max(np.abs(ours - ref)))
    n_off = int(np.sum(np.abs(ours - ref) > 1e-6))
    overlapping = float(np.mean(ref > 0))
    note = f"{n}x{n} pairs, {100 * overlapping:.0f}% overlapping; max |ours - shapely| = {err:.1e}"
    if n_off:
        note += f", {n_off} pairs off by > 1e-6"
    m = 30 if quick else 100  # the plain version is slow: an m x m corner of the matrix
    plain = {}
    t_plain = best_time(lambda: plain.setdefault("iou", [[polygon_iou(g, h) for h in b[:m]] for g in a[:m]]), repeat=1)
    plain_err = float(np.max(np.abs(np.array(plain["iou"]) - ours[:m, :m])))
    return [
        Row("iou: rotated IoU pairs/s, 1 core", pairs / t_ours, "/s", "shapely 2 vectorised", pairs / t_shapely, True, 1.0, note),
        Row("iou: rotated IoU pairs/s vs target", pairs / t_ours, "/s", "target 200k pairs/s", 200_000.0, True, 1.0),
        Row("iou: rotated IoU pairs/s vs the plain clipping", pairs / t_ours, "/s", "metrics.polygon_iou, one pair at a time",
            m * m / t_plain, True, None, f"{m}x{m} pairs; max |iou - polygon_iou| = {plain_err:.1e}"),
    ]
