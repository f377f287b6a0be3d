"""The table plane by RANSAC (Fischler and Bolles 1981), in numpy, with Open3D as a peer.

RANSAC fits a model to data with many outliers by trial: draw the smallest
sample that defines a model (3 points for a plane), count the points within
``threshold_m`` of it (the inliers), keep the best model, and stop once a
better one is unlikely to turn up.  Here:

1. hypotheses come in batches (16 first, then twice as many each time, up
   to ``batch``): 3 random points each, from
   ``np.random.default_rng(seed)``; a sample whose points are (nearly)
   collinear or repeated defines no plane and is skipped;
2. a batch is scored with one matrix product, the distances of the points
   (all of them, or a fixed random subsample of ``score_points``) to every
   plane of the batch, taken in chunks so memory stays bounded;
3. after each batch the number of hypotheses needed is updated from the best
   inlier ratio w so far, ``N = log(1 - p) / log(1 - w^3)``
   (:func:`ransac_iterations`), and the search stops after
   ``min(N, iterations)`` hypotheses;
4. the best plane is refitted by least squares (SVD) on its inliers among
   all the points, and the inliers are selected again with the refitted
   plane.

A plane is ``[a, b, c, d]`` with a unit normal (a, b, c), the points X on it
satisfying ``a X + b Y + c Z + d = 0``.  The normal is turned toward the
camera, so that ``d > 0`` for a plane in front of the camera (the camera
centre, the origin, is on the side the normal points to); this is the
convention of ``render_scene``'s ``meta['table_plane']``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_plane_ransac", "ransac_iterations"]

_CHUNK_ELEMENTS = 1 << 18  # distances held at once while scoring: 256k float32 = 1 MB, cache-sized
_FIRST_BATCH = 16  # hypotheses in the first batch; each later batch doubles, up to ``batch``


def ransac_iterations(outlier_ratio, probability: float = 0.999, sample_size: int = 3):
    """How many random samples RANSAC needs to draw one free of outliers.

    With outlier ratio e, a sample of s points is all inliers with
    probability (1 - e)^s, so N samples contain at least one such sample
    with probability p when ``N = log(1 - p) / log(1 - (1 - e)^s)``, rounded
    up.  outlier_ratio: a number or array in [0, 1]; probability in (0, 1);
    sample_size: s >= 1 (3 for a plane).  Returns a float (or float
    array): 1 where there are no outliers, inf where every point is one.

    >>> float(ransac_iterations(0.5, 0.99))    # log(0.01) / log(1 - 1/8)
    35.0
    >>> float(ransac_iterations(0.0)), float(ransac_iterations(1.0))
    (1.0, inf)
    """
    e = np.asarray(outlier_ratio, dtype=np.float64)
    if np.any(~np.isfinite(e)) or np.any(e < 0) or np.any(e > 1):
        raise ValueError(f"outlier_ratio: expected values in [0, 1], got {outlier_ratio!r}")
    probability = float(probability)
    if not 0 < probability < 1:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    if isinstance(sample_size, bool) or not isinstance(sample_size, (int, np.integer)) or sample_size < 1:
        raise ValueError(f"sample_size: expected a positive integer, got {sample_size!r}")
    good = (1.0 - e) ** int(sample_size)  # chance that one sample is all inliers
    with np.errstate(divide="ignore"):
        n = np.where(good >= 1, 1.0, np.log1p(-probability) / np.log1p(-np.minimum(good, 1.0)))
    n = np.where(good <= 0, np.inf, np.ceil(n - 1e-9))
    n = np.maximum(n, 1.0)
    return n if n.ndim else n[()]


def _check_points(points) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """(valid points (M, 3) float64, valid mask of the leading shape, leading shape)."""
    arr = np.asarray(points)
    if arr.ndim not in (2, 3) or arr.shape[-1] != 3:
        raise ValueError(f"points: expected an (N, 3) array or an (H, W, 3) point map, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"points: expected numbers, got dtype {arr.dtype}")
    lead = arr.shape[:-1]
    flat = arr.reshape(-1, 3).astype(np.float64)
    valid = np.all(np.isfinite(flat), axis=1)
    if int(valid.sum()) < 3:
        raise ValueError(f"points: a plane needs at least 3 valid (finite) points, got {int(valid.sum())}")
    return flat[valid], valid, lead


def _orient(plane: np.ndarray) -> np.ndarray:
    """The same plane with its normal toward the camera (d >= 0)."""
    return -plane if plane[3] < 0 else plane


def _hypotheses(pts: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) planes through 3 random points each; rows of NaN where the sample is degenerate.

    A sample is degenerate when its triangle's area is tiny beside its edges
    (collinear or repeated points): |(b - a) x (c - a)| <= 1e-6 |b - a| |c - a|.
    """
    idx = rng.integers(0, len(pts), size=(n, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    e1, e2 = b - a, c - a
    normal = np.cross(e1, e2)
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-6 * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    planes = np.full((n, 4), np.nan)
    planes[ok, :3] = normal[ok] / length[ok, None]
    planes[ok, 3] = -np.sum(planes[ok, :3] * a[ok], axis=1)
    return planes


def _count_inliers(pts32: np.ndarray, planes: np.ndarray, threshold_m: float) -> np.ndarray:
    """(B,) inlier counts of (B, 4) planes among (M, 3) float32 points, |n . x + d| < threshold_m."""
    normals = planes[:, :3].T.astype(np.float32)  # (3, B)
    offsets = planes[:, 3].astype(np.float32)  # (B,)
    counts = np.zeros(len(planes), np.int64)
    step = max(1, _CHUNK_ELEMENTS // max(len(planes), 1))
    for start in range(0, len(pts32), step):
        dist = pts32[start:start + step] @ normals  # (chunk, B): one matmul per chunk
        dist += offsets
        np.abs(dist, out=dist)
        counts += np.count_nonzero(dist < threshold_m, axis=0)
    return counts


def _refit(pts: np.ndarray, plane: np.ndarray, threshold_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane of ``plane``'s inliers, and the inliers of the refitted plane.

    The least-squares plane through points is the one through their
    centroid whose normal is the direction of least variance: the last
    right singular vector of the centred points.
    """
    inl = np.abs(pts @ plane[:3] + plane[3]) < threshold_m
    sel = pts[inl]
    centroid = sel.mean(axis=0)
    _, _, vt = np.linalg.svd(sel - centroid, full_matrices=False)
    normal = vt[-1]
    refit = np.append(normal, -normal @ centroid)
    return refit, np.abs(pts @ refit[:3] + refit[3]) < threshold_m


def _numpy_ransac(pts, threshold_m, iterations, probability, rng, batch, score_points):
    """The numpy search: (best plane, hypotheses drawn, hypotheses needed, best score ratio)."""
    n = len(pts)
    centre = pts.mean(axis=0)  # score in centred float32 coordinates, for precision
    local = pts - centre
    if n > score_points:
        score = local[rng.choice(n, size=score_points, replace=False)].astype(np.float32)
    else:
        score = local.astype(np.float32)
    best, best_count, drawn, needed = None, -1, 0, float(iterations)
    size = min(batch, _FIRST_BATCH)
    while drawn < min(needed, iterations):
        # batches grow from _FIRST_BATCH to ``batch``, so an easy cloud stops after a few hypotheses
        size = int(min(size, iterations - drawn, needed - drawn))
        planes = _hypotheses(local, rng, size)
        drawn += size
        ok = np.isfinite(planes[:, 0])
        if not ok.any():
            continue
        planes = planes[ok]
        counts = _count_inliers(score, planes, threshold_m)
        k = int(np.argmax(counts))  # the first best in draw order, so ties resolve the same way every run
        if counts[k] > best_count:
            best, best_count = planes[k], int(counts[k])
            needed = float(ransac_iterations(1.0 - best_count / len(score), probability))
        size = min(2 * size, batch)
    if best is None:
        raise ValueError(f"points: every one of the {drawn} samples was degenerate (the points are collinear)")
    plane = best.copy()
    plane[3] -= plane[:3] @ centre  # back to camera coordinates
    return plane, drawn, needed, best_count / len(score)


def _open3d_ransac(pts, threshold_m, iterations, probability, seed):
    """Open3D's ``segment_plane`` on the same points: (plane, inlier mask)."""
    from course_lib.optional import import_open3d

    o3d = import_open3d()
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed: backend='open3d' needs a non-negative integer seed, got {seed!r}")
    o3d.utility.random.seed(int(seed))  # without it segment_plane differs from run to run
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    # segment_plane draws its samples from one generator shared by TBB worker threads, so with
    # more than one thread the draws each hypothesis gets depend on scheduling and a busy machine
    # returns a different plane for the same seed; one thread makes the seed reproducible.  TBB
    # ignores OMP_NUM_THREADS, so the limit is set here and the caller's limit put back after.
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        plane, idx = cloud.segment_plane(distance_threshold=float(threshold_m), ransac_n=3,
                                         num_iterations=int(iterations), probability=float(probability))
    finally:
        o3d.utility.set_max_threads(threads)
    plane = np.asarray(plane, dtype=np.float64).reshape(4)
    norm = np.linalg.norm(plane[:3])
    if len(idx) < 3 or not np.isfinite(norm) or norm == 0:
        raise ValueError("points: Open3D's segment_plane found no plane")
    plane = plane / norm
    # Open3D's list holds the inliers of its best hypothesis, before its least-squares refit; select
    # them again with the plane it returns, as the numpy backend does, so both masks mean the same
    return plane, np.abs(pts @ plane[:3] + plane[3]) < threshold_m


def fit_plane_ransac(points, threshold_m: float = 0.01, iterations: int = 1000, probability: float = 0.999,
                     seed=0, backend: str = "numpy", batch: int = 256, score_points: int = 100_000,
                     return_info: bool = False):
    """The dominant plane of a point cloud (the table), by RANSAC, and its inliers.

    points: (N, 3) float metres, or an (H, W, 3) point map from
    :func:`backproject`; rows with a NaN or inf (missing depth) are ignored.
    threshold_m: a point is an inlier when its distance to the plane is
    below this (metres).  iterations: the most hypotheses to draw.
    probability: the wanted chance of drawing at least one all-inlier sample;
    the search stops once :func:`ransac_iterations` says enough were drawn
    for the best inlier ratio seen.  seed: int or ``numpy.random.Generator``
    (the numpy backend draws samples, and the scoring subsample, from
    ``np.random.default_rng(seed)``; Open3D is seeded with
    ``o3d.utility.random.seed(seed)`` and run on one thread, since its
    worker threads share one generator).  backend: 'numpy' (see the module
    docstring) or 'open3d' (``PointCloud.segment_plane`` with ``ransac_n=3``
    and the same threshold, iteration cap and probability; Open3D refits
    its plane by least squares too, and the inliers returned are the points
    within ``threshold_m`` of that refitted plane, as for numpy).
    batch: the most hypotheses scored per matrix product (numpy).
    score_points: hypotheses are scored on a fixed random subsample of this
    many points when there are more (numpy); the final refit and inliers
    use all the points.  return_info: also return a dict.

    Returns ``(plane, inliers)``: plane (4,) float64 ``[a, b, c, d]`` with
    a unit normal toward the camera (d > 0 for a plane in front of it),
    points on it satisfying ``a X + b Y + c Z + d = 0``; inliers a bool
    mask of the input's leading shape, (N,) or (H, W), False at invalid
    points.  With ``return_info=True``, ``(plane, inliers, info)`` where
    info has ``iterations`` (hypotheses drawn; None for Open3D, which does
    not say), ``needed`` (what the stopping rule asked for at the end),
    ``inlier_ratio`` (inliers over valid points) and ``backend``.

    Raises ValueError (naming the argument) for a bad shape or parameter,
    fewer than 3 valid points, or only collinear samples.

    >>> rng = np.random.default_rng(0)
    >>> xy = rng.uniform(-1, 1, (500, 2))
    >>> table = np.c_[xy, np.full(500, 0.8)]                 # the plane Z = 0.8
    >>> clutter = rng.uniform([-1, -1, 0.3], [1, 1, 0.7], (300, 3))
    >>> plane, inliers = fit_plane_ransac(np.r_[table, clutter], threshold_m=0.01)
    >>> (np.round(plane, 6) + 0.0).tolist(), int(inliers.sum())  # -Z + 0.8 = 0: the normal faces the camera
    ([0.0, 0.0, -1.0, 0.8], 500)
    """
    threshold_m = float(threshold_m)
    if not np.isfinite(threshold_m) or threshold_m <= 0:
        raise ValueError(f"threshold_m: expected a positive distance in metres, got {threshold_m!r}")
    for name, value in (("iterations", iterations), ("batch", batch), ("score_points", score_points)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    probability = float(probability)
    if not 0 < probability < 1:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    if backend not in ("numpy", "open3d"):
        raise ValueError(f"backend: expected 'numpy' or 'open3d', got {backend!r}")
    pts, valid, lead = _check_points(points)

    if backend == "numpy":
        rng = np.random.default_rng(seed)
        best, drawn, needed, _ = _numpy_ransac(pts, threshold_m, int(iterations), probability, rng,
                                               int(batch), int(score_points))
        plane, inl = _refit(pts, best, threshold_m)
        info = dict(iterations=int(drawn), needed=needed)
    else:
        plane, inl = _open3d_ransac(pts, threshold_m, int(iterations), probability, seed)
        info = dict(iterations=None, needed=None)
    plane = _orient(plane)
    mask = np.zeros(valid.shape, bool)
    mask[valid] = inl
    mask = mask.reshape(lead)
    if not return_info:
        return plane, mask
    info.update(inlier_ratio=float(inl.mean()), backend=backend)
    return plane, mask, info
