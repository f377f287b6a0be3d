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

Beside the fast fit sits the same algorithm written to be read, one step
per function, for a few dozen iterations (notebook 04 draws it):
:func:`ransac_trace` runs RANSAC one hypothesis at a time and records every
step (:class:`RansacStep`: the 3 sampled points, their plane, its inlier
count, the best plane so far and the iterations the stopping rule asks
for), with :func:`plane_from_points`, :func:`signed_distance`,
:func:`least_squares_plane` and :func:`refit_plane` as its steps.  With
the same seed it draws the samples ``fit_plane_ransac`` draws (for clouds
of at most ``score_points`` points, where every point is scored), so
``refit_plane`` of its best hypothesis is ``fit_plane_ransac``'s answer;
tests/test_ransac.py holds the two together.  The module is over 500
lines because it keeps the fast fit and its readable twin in one place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.checks import check_float, check_int, check_plane

__all__ = ["fit_plane_ransac", "ransac_iterations", "RansacStep", "plane_from_points", "signed_distance",
           "least_squares_plane", "refit_plane", "plane_angle_deg", "ransac_trace"]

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

    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed: backend='open3d' needs a non-negative integer seed, got {seed!r}")
    o3d = import_open3d()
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


# ----------------------------------------------------------------------------- readable, step by step


def _check_threshold(threshold_m) -> float:
    t = check_float(threshold_m, "threshold_m")
    if t <= 0:
        raise ValueError(f"threshold_m: expected a positive distance in metres, got {threshold_m!r}")
    return t


def _point_array(points, name: str = "points") -> np.ndarray:
    arr = np.asarray(points)
    if arr.ndim not in (2, 3) or arr.shape[-1] != 3 or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name}: expected an (N, 3) array or an (H, W, 3) point map, got {arr.dtype} {arr.shape}")
    return arr.astype(np.float64)


def plane_from_points(p) -> np.ndarray | None:
    """The plane through three points, or None when they are (nearly) collinear.

    p: (3, 3) float, one point (metres) per row.  The normal is the cross
    product of two edges, ``(p1 - p0) x (p2 - p0)``, made unit length and
    turned toward the camera.  Three points on one line (or two equal)
    define no plane: when the cross product is tiny beside the edges,
    ``|e1 x e2| <= 1e-6 |e1| |e2|``, the answer is None (the same test as
    ``fit_plane_ransac``, which skips such samples).

    Returns (4,) float64 ``[a, b, c, d]`` or None.

    >>> (plane_from_points([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0]]) + 0.0).tolist()   # Z = 1 (+ 0.0: no -0.0)
    [0.0, 0.0, -1.0, 1.0]
    >>> plane_from_points([[0, 0, 1.0], [1, 0, 1.0], [2, 0, 1.0]]) is None
    True
    """
    pts = np.asarray(p, dtype=np.float64)
    if pts.shape != (3, 3) or not np.all(np.isfinite(pts)):
        raise ValueError(f"p: expected three finite 3-D points, a (3, 3) array, got shape {np.shape(p)}")
    e1, e2 = pts[1] - pts[0], pts[2] - pts[0]
    normal = np.cross(e1, e2)
    length = np.linalg.norm(normal)
    if not length > 1e-6 * np.linalg.norm(e1) * np.linalg.norm(e2):
        return None
    normal = normal / length
    return _orient(np.append(normal, -normal @ pts[0]))


def signed_distance(points, plane) -> np.ndarray:
    """The signed distance of points to a plane, positive on the side its normal points to.

    points: (N, 3) or (H, W, 3) metres (NaN rows give NaN).  plane:
    ``[a, b, c, d]`` (normalised here).  Returns float64 of the leading
    shape, metres: ``a X + b Y + c Z + d``.  With the normal toward the
    camera, this is the height above a table plane; ``|distance| <
    threshold`` is the RANSAC inlier test.

    >>> np.round(signed_distance([[0, 0, 0.7], [0, 0, 1.0]], [0, 0, -1, 1.0]), 6).tolist()   # 30 cm above Z = 1, on it
    [0.3, 0.0]
    """
    pts = _point_array(points)
    p = check_plane(plane)
    return pts @ p[:3] + p[3]


def least_squares_plane(points) -> np.ndarray:
    """The least-squares plane of points (the refit after RANSAC).

    points: (N, 3) metres, N >= 3, rows with a NaN left out.  The plane
    that minimises the sum of squared distances passes through the centroid,
    and its normal is the direction in which the points vary least: the last
    right singular vector of the centred points.  Returns (4,) float64
    ``[a, b, c, d]``, normal toward the camera.

    >>> rng = np.random.default_rng(0)
    >>> xy = rng.uniform(-1, 1, (100, 2))
    >>> (np.round(least_squares_plane(np.c_[xy, 0.5 + 0.1 * xy[:, 0]]), 6) + 0.0).tolist()   # Z = 0.5 + 0.1 X
    [0.099504, 0.0, -0.995037, 0.497519]
    """
    pts = _point_array(points).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        raise ValueError(f"points: a plane needs at least 3 valid points, got {len(pts)}")
    centroid = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centroid, full_matrices=False)
    normal = vt[-1]
    return _orient(np.append(normal, -normal @ centroid))


def refit_plane(points, plane, threshold_m: float) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC's last step: the least-squares plane of a hypothesis's inliers, and its own inliers.

    points: (N, 3) or (H, W, 3) metres (NaN rows are never inliers).
    plane: the best hypothesis ``[a, b, c, d]``.  threshold_m: the inlier
    distance.  The plane through 3 noisy points tilts with their noise; the
    least-squares plane of all its inliers (:func:`least_squares_plane`)
    averages the noise out, and its inliers are selected again.  This is
    what ``fit_plane_ransac`` does after its search, so
    ``refit_plane(points, ransac_trace(...)[-1].best_plane, threshold_m)``
    gives ``fit_plane_ransac``'s answer when the trace drew the same samples.

    Returns ``(plane (4,), inliers)``: inliers a bool mask of the leading shape.

    >>> rng = np.random.default_rng(1)
    >>> pts = np.c_[rng.uniform(-0.3, 0.3, (2000, 2)), 0.7 + rng.normal(0, 0.002, 2000)]
    >>> tilted = plane_from_points(pts[:3])
    >>> refit, inl = refit_plane(pts, tilted, 0.01)
    >>> plane_angle_deg(refit, [0, 0, -1, 0.7]) < plane_angle_deg(tilted, [0, 0, -1, 0.7]), bool(inl.all())
    (True, True)
    """
    thr = _check_threshold(threshold_m)
    pts = _point_array(points)
    p = check_plane(plane)
    valid = np.all(np.isfinite(pts), axis=-1)
    first = np.zeros(valid.shape, bool)
    first[valid] = np.abs(pts[valid] @ p[:3] + p[3]) < thr
    if int(first.sum()) < 3:
        raise ValueError(f"plane: it has {int(first.sum())} inliers within threshold_m; a refit needs at least 3")
    refit = least_squares_plane(pts[first])
    inliers = np.zeros(valid.shape, bool)
    inliers[valid] = np.abs(pts[valid] @ refit[:3] + refit[3]) < thr
    return refit, inliers


def plane_angle_deg(a, b) -> float:
    """The angle between two planes (or normals, or directions), in degrees in [0, 90].

    a, b: ``[a, b, c, d]`` planes or (3,) vectors; only the first three
    numbers count.  The sign of a normal does not matter (a plane has two),
    so this is ``arccos |n_a . n_b|``.

    >>> round(plane_angle_deg([0, 0, -1, 0.7], [0, np.sin(0.1), np.cos(0.1)]), 4)   # 0.1 rad, either sign
    5.7296
    """
    u = np.asarray(a, dtype=np.float64).reshape(-1)
    v = np.asarray(b, dtype=np.float64).reshape(-1)
    for name, x in (("a", u), ("b", v)):
        if x.shape not in ((3,), (4,)) or not np.all(np.isfinite(x)) or not np.linalg.norm(x[:3]) > 0:
            raise ValueError(f"{name}: expected a finite plane [a, b, c, d] or a non-zero 3-vector, "
                             f"got shape {x.shape}")
    cos = abs(u[:3] @ v[:3]) / (np.linalg.norm(u[:3]) * np.linalg.norm(v[:3]))
    return float(np.degrees(np.arccos(min(cos, 1.0))))


# ----------------------------------------------------------------------------- the trace


@dataclass(frozen=True)
class RansacStep:
    """One RANSAC iteration, as :func:`ransac_trace` records it.

    iteration: 1, 2, ...  sample: (3,) int64 the sampled points, as flat
    indices into the input's leading shape (row indices of an (N, 3) array;
    ``np.unravel_index(sample, (H, W))`` gives the pixels of a point map).
    plane: (4,) the hypothesis through them, or None when they were
    collinear.  n_inliers: its inliers (0 without a plane).  best_plane,
    best_inliers, best_iteration: the best hypothesis so far (the one with
    the most inliers; the first one on a tie), after this step.  needed:
    the iterations the stopping rule asks for after this step,
    ``ransac_iterations(1 - best_inliers / n_points, probability)``
    (inf until some hypothesis has inliers).  n_points: the valid points.
    """

    iteration: int
    sample: np.ndarray
    plane: np.ndarray | None
    n_inliers: int
    best_plane: np.ndarray | None
    best_inliers: int
    best_iteration: int
    needed: float
    n_points: int


def _valid_points(points) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """(M, 3) valid points, their (M,) flat indices into the leading shape, the leading shape."""
    arr = _point_array(points)
    lead = arr.shape[:-1]
    flat = arr.reshape(-1, 3)
    idx = np.flatnonzero(np.all(np.isfinite(flat), axis=1))
    if len(idx) < 3:
        raise ValueError(f"points: a plane needs at least 3 valid (finite) points, got {len(idx)}")
    return flat[idx], idx, lead


def ransac_trace(points, threshold_m: float = 0.01, iterations: int = 20, seed=0, probability: float = 0.999,
                 stop_early: bool = False) -> list[RansacStep]:
    """Run RANSAC for a plane one iteration at a time and record every step.

    points: (N, 3) float metres or an (H, W, 3) point map; rows with a NaN
    (missing depth) are left out.  threshold_m: a point is an inlier when
    its distance to the plane is below this.  iterations: how many
    hypotheses to draw.  seed: int or ``numpy.random.Generator``.
    probability: the wanted chance of drawing at least one all-inlier
    sample, for the stopping rule.  stop_early: stop once the stopping rule
    is met (after ``needed`` iterations), as ``fit_plane_ransac`` does;
    False (default) runs all ``iterations``, to see what more would bring.

    Each iteration:

    1. draws 3 of the valid points, ``rng.integers(0, M, size=3)`` with
       ``rng = np.random.default_rng(seed)``: the same draws, in the same
       order, as ``fit_plane_ransac`` with that seed (when it scores every
       point, i.e. M <= its ``score_points``, 100 000 by default);
    2. takes the plane through them (:func:`plane_from_points`);
    3. counts its inliers among all valid points, ``|distance| <
       threshold_m`` (:func:`signed_distance`);
    4. keeps it if it has more inliers than the best so far, and updates
       the iterations needed, ``N = log(1 - p) / log(1 - w^3)`` with w the
       best inlier ratio (:func:`course_lib.segmentation.ransac_iterations`).

    ``fit_plane_ransac`` then refits the best plane by least squares on its
    inliers (:func:`least_squares_plane`); the trace stops before that.
    This loop is for reading and for a few dozen iterations (each costs
    one pass over the points); ``fit_plane_ransac`` is the fast one.

    Returns a list of :class:`RansacStep`, one per iteration run.

    >>> rng = np.random.default_rng(0)
    >>> table = np.c_[rng.uniform(-1, 1, (300, 2)), np.full(300, 0.8)]
    >>> clutter = rng.uniform([-1, -1, 0.3], [1, 1, 0.7], (100, 3))
    >>> steps = ransac_trace(np.r_[table, clutter], threshold_m=0.01, iterations=10)
    >>> [s.best_inliers for s in steps][-1], (np.round(steps[-1].best_plane, 6) + 0.0).tolist()
    (300, [0.0, 0.0, -1.0, 0.8])
    >>> all(a.best_inliers <= b.best_inliers for a, b in zip(steps, steps[1:]))   # never gets worse
    True
    """
    thr = _check_threshold(threshold_m)
    n_iter = check_int(iterations, "iterations", low=1)
    probability = float(probability)
    if not 0 < probability < 1:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    pts, flat_idx, _ = _valid_points(points)
    n = len(pts)
    rng = np.random.default_rng(seed)

    steps: list[RansacStep] = []
    best_plane, best_count, best_it, needed = None, 0, 0, float("inf")
    for it in range(1, n_iter + 1):
        pick = rng.integers(0, n, size=3)  # step 1: three random points
        plane = plane_from_points(pts[pick])  # step 2: the plane through them
        count = 0
        if plane is not None:  # step 3: its inliers among all the points
            count = int(np.count_nonzero(np.abs(pts @ plane[:3] + plane[3]) < thr))
        if count > best_count:  # step 4: keep the best, and update the stopping rule
            best_plane, best_count, best_it = plane, count, it
            needed = float(ransac_iterations(1.0 - best_count / n, probability))
        steps.append(RansacStep(iteration=it, sample=flat_idx[pick], plane=plane, n_inliers=count,
                                best_plane=best_plane, best_inliers=best_count, best_iteration=best_it,
                                needed=needed, n_points=n))
        if stop_early and it >= needed:
            break
    return steps

