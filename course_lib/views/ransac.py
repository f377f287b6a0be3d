"""Notebook 04's figures and numbers: RANSAC and table segmentation, step by step.

The classical front end of Wang et al. 2016 finds the table plane in one
RGB-D image with RANSAC (Fischler and Bolles 1981), keeps what stands on it
as objects, and turns a grasp rectangle into a 3-D pose.  The algorithms
are in :mod:`course_lib.segmentation` (the fast fit and the readable
step-by-step trace, :func:`~course_lib.segmentation.ransac.ransac_trace`,
both in :mod:`course_lib.segmentation.ransac`); this module shows them
working:

* :func:`ransac_step_image` draws one step of the trace over the image;
* :func:`fit_table_plane` fits the table of a sample and scores the fit
  against what the sample knows (``meta['table_plane']``, the object masks);
  :func:`ransac_view` turns that into ``(png, html)`` for the RANSAC
  explorer widget, and :func:`explorer_settings` checks the explorer's
  arguments;
* :func:`height_above_plane` and :func:`segmentation_view` show what
  :func:`course_lib.segmentation.segment_objects` found, and why an object
  is or is not graspable;
* :func:`draw_point_cloud` draws the cloud in 3-D with the plane and grasp
  approach arrows (matplotlib; Open3D's viewer needs a window);
* :func:`compare_backends` puts the numpy fit beside Open3D's
  ``segment_plane`` on the same points (:func:`open3d_quietly` first keeps
  Open3D's start-up lines out of the notebook).

Planes are ``[a, b, c, d]`` with a unit normal (a, b, c) and ``a X + b Y + c
Z + d = 0`` on the plane, the normal turned toward the camera (d > 0 for a
plane in front of it), as everywhere in :mod:`course_lib.segmentation`.
Camera frame: X right, Y down, Z forward, metres.  The module is over 500
lines because it holds all of notebook 04's figures, the 3-D one included.
"""

from __future__ import annotations

import html as _html

import numpy as np

from course_lib import viz
from course_lib.checks import check_float, check_plane, check_rgb, check_sample, check_seed
from course_lib.segmentation import backproject, fit_plane_ransac, segment_objects
from course_lib.segmentation.ransac import RansacStep, plane_angle_deg

__all__ = [
    "STEP_COLORS",
    "INLIER_COLOR",
    "RANSAC_ITERATION_STEPS",
    "ransac_step_image",
    "fit_table_plane",
    "ransac_view",
    "explorer_settings",
    "height_above_plane",
    "segmentation_view",
    "draw_point_cloud",
    "compare_backends",
    "open3d_quietly",
]

#: best plane so far only, and of both.
STEP_COLORS = {"hypothesis": (255, 150, 0), "best": (40, 110, 255), "both": (0, 200, 80)}
#: The tint of the fitted plane's inliers in :func:`ransac_view`.
INLIER_COLOR = (40, 110, 255)
_SAMPLE_COLOR = (255, 0, 0)  # the three sampled pixels


def ransac_step_image(rgb, points, step: RansacStep, threshold_m: float, alpha: float = 0.45,
                      radius: int = 4) -> np.ndarray:
    """One RANSAC step over the image: this hypothesis's inliers, the best plane's, and the 3 samples.

    rgb: (H, W, 3) uint8.  points: the (H, W, 3) point map the trace ran on
    (from ``backproject(depth, K)``).  step: a :class:`RansacStep` of
    :func:`ransac_trace` on those points.  threshold_m: the trace's
    threshold.  Pixels are tinted (opacity ``alpha``) with
    ``STEP_COLORS``: orange where only the current hypothesis has them as
    inliers, blue where only the best plane so far does, green where both
    do (after a new best, the hypothesis *is* the best, so all its inliers
    are green).  The three sampled pixels are red dots of ``radius`` pixels
    with a white ring.

    Returns a new (H, W, 3) uint8 image.

    >>> from course_lib.segmentation.ransac import ransac_trace
    >>> rgb = np.zeros((4, 6, 3), np.uint8)
    >>> P = np.dstack([*np.meshgrid(np.arange(6.0), np.arange(4.0)), np.ones((4, 6))])   # the plane Z = 1
    >>> step = ransac_trace(P, 0.01, iterations=1)[0]
    >>> img = ransac_step_image(rgb, P, step, 0.01, alpha=1.0, radius=0)
    >>> sorted({tuple(v) for v in img.reshape(-1, 3).tolist()})   # every pixel green (both), 3 red samples
    [(0, 200, 80), (255, 0, 0)]
    """
    import cv2

    img = check_rgb(rgb)
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape != img.shape[:2] + (3,):
        raise ValueError(f"points: expected the (H, W, 3) point map of the image, shape {img.shape[:2] + (3,)}, "
                         f"got {pts.shape}")
    if not isinstance(step, RansacStep):
        raise ValueError(f"step: expected a RansacStep from ransac_trace, got {type(step).__name__}")
    thr = check_float(threshold_m, "threshold_m", low=0)
    if not 0.0 <= float(alpha) <= 1.0:
        raise ValueError(f"alpha: expected a value in [0, 1], got {alpha!r}")
    valid = np.all(np.isfinite(pts), axis=2)

    def inliers(plane):
        out = np.zeros(valid.shape, bool)
        if plane is not None:
            out[valid] = np.abs(pts[valid] @ plane[:3] + plane[3]) < thr
        return out

    cur, best = inliers(step.plane), inliers(step.best_plane)
    masks = [cur & ~best, best & ~cur, cur & best]
    colors = [STEP_COLORS["hypothesis"], STEP_COLORS["best"], STEP_COLORS["both"]]
    out = viz.draw_masks(img, np.stack(masks), alpha=float(alpha), colors=colors, labels=False)
    h, w = valid.shape
    if np.any(step.sample >= h * w):
        raise ValueError(f"step: its sample indices do not fit a {h}x{w} image; was it traced on these points?")
    rows, cols = np.unravel_index(step.sample, (h, w))
    r = int(radius)
    for v, u in zip(rows.tolist(), cols.tolist()):
        if r > 0:
            cv2.circle(out, (u, v), r + 1, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(out, (u, v), r, _SAMPLE_COLOR, -1, cv2.LINE_AA)
        else:
            out[v, u] = _SAMPLE_COLOR
    return out


# ----------------------------------------------------------------------------- a sample's table


def _object_union(sample: dict, shape: tuple[int, int]) -> np.ndarray | None:
    """The union of the sample's object masks, or None when it has none."""
    objs = sample.get("objects")
    if not objs:
        return None
    union = np.zeros(shape, bool)
    for obj in objs:
        m = np.asarray(obj["mask"])
        if m.shape != shape:
            raise ValueError(f"sample: an object mask has shape {m.shape}, the image {shape}")
        union |= m.astype(bool)
    return union


def fit_table_plane(sample: dict, threshold_m: float = 0.01, iterations: int = 1000, seed=0,
                    probability: float = 0.999, backend: str = "numpy") -> dict:
    """Fit the table plane of a sample with ``fit_plane_ransac`` and score the fit.

    sample: a sample dict with ``depth`` (H, W) metres and ``K``; its
    ``meta['table_plane']`` (synthetic sets) and ``objects`` masks are used
    to score the fit when present.  threshold_m, iterations, seed,
    probability, backend: passed to
    :func:`course_lib.segmentation.fit_plane_ransac`.

    Returns a dict:

    * ``plane`` (4,) and ``inliers`` (H, W) bool: the fit;
    * ``iterations`` (hypotheses drawn; None for Open3D) and ``needed``
      (what the stopping rule asked for), from ``return_info``;
    * ``n_valid`` (pixels with depth), ``n_inliers``, ``inlier_fraction``
      (inliers / valid pixels);
    * ``angle_error_deg``: the angle between the fitted and the true
      ``meta['table_plane']`` (:func:`plane_angle_deg`), None when unknown;
      ``offset_error_m``: |d - d_true| (the fitted plane's distance from
      the camera against the true one), None when unknown;
    * ``precision``: the share of the inliers that are table pixels (in no
      object mask), and ``recall``: the share of the valid table pixels that
      are inliers; both None without object masks.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> fit = fit_table_plane(render_scene(0))
    >>> fit["angle_error_deg"] < 0.5, fit["precision"] > 0.99
    (True, True)
    """
    check_sample(sample, keys=("depth", "K"))
    depth = np.asarray(sample["depth"])
    points = backproject(depth, sample["K"])
    plane, inliers, info = fit_plane_ransac(points, threshold_m=threshold_m, iterations=iterations,
                                            probability=probability, seed=seed, backend=backend, return_info=True)
    valid = np.isfinite(points[..., 2])
    n_valid, n_in = int(valid.sum()), int(inliers.sum())
    out = {"plane": plane, "inliers": inliers, "iterations": info["iterations"], "needed": info["needed"],
           "n_valid": n_valid, "n_inliers": n_in, "inlier_fraction": n_in / n_valid,
           "angle_error_deg": None, "offset_error_m": None, "precision": None, "recall": None,
           "threshold_m": float(threshold_m), "backend": backend}
    truth = (sample.get("meta") or {}).get("table_plane")
    if truth is not None:
        true_plane = check_plane(truth, "sample['meta']['table_plane']")
        out["angle_error_deg"] = plane_angle_deg(plane, true_plane)
        out["offset_error_m"] = float(abs(abs(plane[3]) - abs(true_plane[3])))
    objects = _object_union(sample, depth.shape)
    if objects is not None:
        table = valid & ~objects
        out["precision"] = float(np.count_nonzero(inliers & table) / n_in) if n_in else 0.0
        out["recall"] = float(np.count_nonzero(inliers & table) / max(int(table.sum()), 1))
    return out


def _fmt(value, spec: str, none: str = "unknown") -> str:
    return none if value is None else format(value, spec)


def ransac_view(sample: dict, threshold_m: float = 0.01, iterations: int = 1000, seed=0,
                probability: float = 0.999) -> tuple[bytes, str]:
    """What the RANSAC explorer shows: the fitted table's inliers over the image, and a summary.

    sample: a sample dict with ``rgb``, ``depth`` and ``K`` (and optionally
    ``meta['table_plane']`` and ``objects``, see :func:`fit_table_plane`).
    threshold_m, iterations, seed, probability: ``fit_plane_ransac``'s.

    Returns ``(png, html)``: the RGB image with the inliers tinted blue
    (``INLIER_COLOR``) as PNG bytes, and an HTML table whose values sit in
    spans with these classes, for tests and for reading: ``iterations``
    (hypotheses drawn), ``needed`` (what the stopping rule asked for),
    ``n-inliers``, ``inlier-fraction`` (%), ``normal`` (a, b, c), ``offset``
    (d, m), ``angle-error`` (degrees, 'unknown' without a true plane),
    ``precision`` and ``recall`` (%, 'unknown' without object masks).

    >>> from course_lib.datasets.synthetic import render_scene
    >>> png, html = ransac_view(render_scene(0), threshold_m=0.01)
    >>> png[:4], 'class="angle-error"' in html
    (b'\\x89PNG', True)
    """
    check_sample(sample)
    fit = fit_table_plane(sample, threshold_m=threshold_m, iterations=iterations, seed=seed,
                          probability=probability)
    img = viz.draw_masks(sample["rgb"], fit["inliers"], alpha=0.45, colors=[INLIER_COLOR], labels=False)
    a, b, c, d = fit["plane"]
    pct = None if fit["precision"] is None else 100 * fit["precision"]
    rec = None if fit["recall"] is None else 100 * fit["recall"]
    rows = [
        ("threshold", f"{1000 * fit['threshold_m']:.1f} mm", "threshold"),
        ("hypotheses drawn", f"{fit['iterations']} (at most {int(iterations)})", "iterations"),
        ("stopping rule asked for", f"{fit['needed']:.0f}", "needed"),
        ("inliers", f"{fit['n_inliers']} of {fit['n_valid']} valid pixels", "n-inliers"),
        ("inlier fraction", f"{100 * fit['inlier_fraction']:.1f} %", "inlier-fraction"),
        ("normal (a, b, c)", f"({a:+.4f}, {b:+.4f}, {c:+.4f})", "normal"),
        ("offset d", f"{d:.4f} m", "offset"),
        ("angle to the true table", _fmt(fit["angle_error_deg"], ".3f") + ("" if fit["angle_error_deg"] is None
                                                                          else " °"), "angle-error"),
        ("inliers on table pixels", _fmt(pct, ".1f") + ("" if pct is None else " %"), "precision"),
        ("table pixels found", _fmt(rec, ".1f") + ("" if rec is None else " %"), "recall"),
    ]
    body = "".join(f'<tr><td>{_html.escape(k)}</td><td><span class="{cls}">{_html.escape(v)}</span></td></tr>'
                   for k, v, cls in rows)
    html = f'<table class="ransac-report">{body}</table>'
    return viz.to_png(img), html


#: The iteration caps the RANSAC explorer offers (a log-spaced selection slider).
RANSAC_ITERATION_STEPS = (1, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000)


def explorer_settings(sample: dict, threshold_mm: float = 10.0, iterations: int = 1000, seed: int = 0,
                      probability: float = 0.999) -> dict:
    """The RANSAC explorer's arguments, checked: a dict of ``sample``, ``threshold_mm``, ``iterations``, ``seed``, ``probability``.

    sample: a sample dict with ``rgb``, ``depth`` and ``K``
    (:func:`course_lib.checks.check_sample`).  threshold_mm: the starting
    inlier distance, in [0.5, 50] mm.  iterations: the starting cap, one of
    ``RANSAC_ITERATION_STEPS``.  seed: a non-negative int.  probability:
    the stopping rule's success probability, in (0, 1).

    >>> from course_lib.datasets.synthetic import render_scene
    >>> explorer_settings(render_scene(0), iterations=20)["iterations"]
    20
    """
    check_sample(sample)
    threshold_mm = check_float(threshold_mm, "threshold_mm", low=0.5, high=50.0)
    if isinstance(iterations, bool) or iterations not in RANSAC_ITERATION_STEPS:
        raise ValueError(f"iterations: expected one of {list(RANSAC_ITERATION_STEPS)}, got {iterations!r}")
    probability = check_float(probability, "probability")
    if not 0 < probability < 1:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    return {"sample": sample, "threshold_mm": threshold_mm, "iterations": int(iterations), "seed": check_seed(seed),
            "probability": probability}


# ----------------------------------------------------------------------------- objects on the table


def height_above_plane(depth, K, plane) -> np.ndarray:
    """The height of every pixel above a plane (the table): (H, W) float32 metres, NaN where depth is missing.

    depth: (H, W) metres, 0.0 missing.  K: 3x3 intrinsics.  plane:
    ``[a, b, c, d]`` with its normal toward the camera, so that what stands
    on the table is positive.  This is :func:`signed_distance` of the
    back-projected points.

    >>> K = np.array([[100.0, 0, 1], [0, 100.0, 1], [0, 0, 1]])
    >>> depth = np.array([[0.8, 0.75, 0.0]], np.float32)
    >>> h = height_above_plane(depth, K, [0, 0, -1, 0.8])
    >>> h.dtype, (np.round(h.astype(np.float64), 4) + 0.0).tolist()   # the table, 5 cm above it, missing
    (dtype('float32'), [[0.0, 0.05, nan]])
    """
    points = backproject(depth, K)
    valid = np.isfinite(points[..., 2])
    p = check_plane(plane)
    out = np.full(valid.shape, np.nan, np.float32)
    out[valid] = points[valid].astype(np.float64) @ p[:3] + p[3]
    return out


def segmentation_view(sample: dict, plane=None, threshold_m: float = 0.01, seed=0, vmax_m=None,
                      **segment_kwargs) -> tuple[bytes, str]:
    """What table segmentation found: the height map beside the segments, and a table of the segments.

    sample: a sample dict with ``rgb``, ``depth`` and ``K``.  plane: the
    table ``[a, b, c, d]``; None fits it with ``fit_plane_ransac(...,
    threshold_m, seed=seed)``.  vmax_m: the top of the height colour map
    (:func:`course_lib.viz.draw_height_map`).  segment_kwargs: passed to
    :func:`course_lib.segmentation.segment_objects`.

    The picture: the height above the table (:func:`height_above_plane`,
    :func:`course_lib.viz.draw_height_map`) beside the image with each
    segment tinted, outlined by its minimum-area footprint rectangle (white,
    drawn at the object's height) and labelled with its number and verdict
    ('1: ok', '2: no'; the table says why).  The HTML: one row per segment,
    ``<tr class="segment">``, with its number, pixel count, height (mm),
    footprint (long x short side of ``min_rect``, mm), the narrowest span a
    grasp closes on (``Segment.span_m``, mm: the opening the gripper needs),
    and verdict in
    ``<td class="graspable">yes|no</td><td class="reason">...</td>``; then
    ``<span class="n-segments">`` and ``<span class="n-graspable">``.

    Returns ``(png, html)``.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> s = render_scene(0, camera_height_m=0.6, tilt_deg=0, layout=[
    ...     dict(family="box", pose=(0, 0, 0), size_m=(0.14, 0.12), height_m=0.05)])
    >>> png, html = segmentation_view(s, plane=s["meta"]["table_plane"])
    >>> html.count('<tr class="segment">'), '<td class="graspable">no</td>' in html
    (1, True)
    """
    import cv2

    check_sample(sample)
    depth, K = sample["depth"], sample["K"]
    if plane is None:
        plane, _ = fit_plane_ransac(backproject(depth, K), threshold_m=threshold_m, seed=seed)
    plane = check_plane(plane)
    segments = segment_objects(sample["rgb"], depth, K, plane=plane, **segment_kwargs)
    heights = viz.draw_height_map(height_above_plane(depth, K, plane), vmax_m=vmax_m)
    labels = [f"{i + 1}: " + ("ok" if s.graspable else "no") for i, s in enumerate(segments)]
    masks = np.stack([s.mask for s in segments]) if segments else np.zeros((0,) + np.shape(depth), bool)
    tinted = viz.draw_masks(sample["rgb"], masks, alpha=0.5, labels=labels if segments else False)
    for i, s in enumerate(segments):  # the footprint rectangle, lifted to the top
        corners = np.round(np.asarray(s.rect_corners_px, np.float64) * 16).astype(np.int32)
        if np.all(np.abs(corners) < 2**24):
            cv2.polylines(tinted, [corners.reshape(-1, 1, 2)], True, (255, 255, 255), 1, cv2.LINE_AA, 4)
    png = viz.to_png(viz.side_by_side(heights, tinted))
    rows = []
    for i, s in enumerate(segments):
        size = f"{1000 * float(s.long_side_m):.0f} x {1000 * float(s.short_side_m):.0f}"
        rows.append(
            f'<tr class="segment"><td>{i + 1}</td><td>{int(s.n_pixels)}</td><td>{1000 * float(s.height_m):.0f}</td>'
            f'<td>{_html.escape(size)}</td><td class="span">{1000 * float(s.span_m):.0f}</td>'
            f"<td class=\"graspable\">{'yes' if s.graspable else 'no'}</td>"
            f'<td class="reason">{_html.escape(str(s.reason))}</td></tr>')
    head = ("<tr><th>#</th><th>pixels</th><th>height (mm)</th><th>footprint (mm)</th><th>narrowest span (mm)</th>"
            "<th>graspable</th>"
            "<th>reason</th></tr>")
    html = (f'<table class="segments">{head}{"".join(rows)}</table>'
            f'<p><span class="n-segments">{len(segments)}</span> segments, '
            f'<span class="n-graspable">{sum(bool(s.graspable) for s in segments)}</span> graspable</p>')
    return png, html



# ----------------------------------------------------------------------------- the cloud in 3-D


def _cloud_points(points, colors, stride: int, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The (M, 3) valid points to draw and their (M, 3) colours in [0, 1] (or None)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim not in (2, 3) or pts.shape[-1] != 3:
        raise ValueError(f"points: expected an (N, 3) array or an (H, W, 3) point map, got shape {np.shape(points)}")
    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride: expected a positive integer, got {stride!r}")
    if isinstance(max_points, bool) or int(max_points) != max_points or max_points < 1:
        raise ValueError(f"max_points: expected a positive integer, got {max_points!r}")
    col = None
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != pts.shape:
            raise ValueError(f"colors: expected shape {pts.shape} (one RGB triple per point), got {c.shape}")
        if c.dtype == np.uint8:
            col = c.astype(np.float64) / 255.0
        else:
            col = c.astype(np.float64)
            if not np.all(np.isfinite(col)) or col.min() < 0 or col.max() > 1:
                raise ValueError("colors: expected uint8 RGB, or floats in [0, 1]")
    s = int(stride)
    if pts.ndim == 3:  # a point map: every stride-th row and column
        pts = pts[::s, ::s].reshape(-1, 3)
        col = None if col is None else col[::s, ::s].reshape(-1, 3)
    else:
        pts, col = pts[::s], (None if col is None else col[::s])
    keep = np.all(np.isfinite(pts), axis=1)
    pts, col = pts[keep], (None if col is None else col[keep])
    if len(pts) > max_points:  # evenly thinned: deterministic, and the picture keeps its coverage
        idx = np.round(np.linspace(0, len(pts) - 1, int(max_points))).astype(np.int64)
        pts, col = pts[idx], (None if col is None else col[idx])
    return pts, col


def _plane_patch(plane, pts: np.ndarray) -> np.ndarray:
    """(4, 3) corners of a square on ``plane`` around the projection of ``pts`` (the points' extent)."""
    p = np.asarray(plane, dtype=np.float64).reshape(-1)
    if p.shape != (4,) or not np.all(np.isfinite(p)) or not np.linalg.norm(p[:3]) > 0:
        raise ValueError(f"plane: expected a finite [a, b, c, d] with a non-zero normal, got {plane!r}")
    p = p / np.linalg.norm(p[:3])
    n = p[:3]
    centre = pts.mean(axis=0) if len(pts) else -p[3] * n
    centre = centre - (centre @ n + p[3]) * n  # onto the plane
    # an in-plane basis: u along the camera X axis as far as the plane allows
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = helper - (helper @ n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    if len(pts):
        rel = pts - centre
        half_u, half_v = float(np.abs(rel @ u).max()), float(np.abs(rel @ v).max())
    else:
        half_u = half_v = 0.1
    half_u, half_v = max(half_u, 1e-3), max(half_v, 1e-3)
    return np.array([centre + su * half_u * u + sv * half_v * v for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def _pose_arrows(poses, arrow_m: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """(K, 2, 3) approach arrows (start, vector) ending at each pose's position, and each pose's jaw segment."""
    arrows, jaws = [], []
    for i, pose in enumerate(poses):
        try:
            pos = np.asarray(pose.position, dtype=np.float64).reshape(3)
            app = np.asarray(pose.approach, dtype=np.float64).reshape(3)
        except (AttributeError, ValueError, TypeError):
            raise ValueError(f"poses[{i}]: expected an object with (3,) .position and .approach "
                             "(a segmentation.GraspPose)") from None
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(app)) and np.linalg.norm(app) > 0):
            raise ValueError(f"poses[{i}]: position and approach must be finite, approach non-zero")
        app = app / np.linalg.norm(app)
        arrows.append([pos - arrow_m * app, arrow_m * app])
        closing, opening = getattr(pose, "closing", None), getattr(pose, "opening_m", None)
        if closing is not None and opening is not None:
            c = np.asarray(closing, dtype=np.float64).reshape(3)
            jaws.append(np.array([pos - 0.5 * float(opening) * c, pos + 0.5 * float(opening) * c]))
    return np.asarray(arrows, dtype=np.float64).reshape(-1, 2, 3), jaws


def draw_point_cloud(points, colors=None, ax=None, plane=None, poses=None, arrows=None, stride: int = 4,
                     max_points: int = 20_000, arrow_m: float = 0.08, elev: float = 30.0, azim: float = -60.0,
                     figsize=(7.0, 6.0), title: str | None = None, point_size: float = 3.0):
    """A 3-D view of a point cloud with a fitted plane and grasp approach arrows (matplotlib); returns the Figure.

    points: (N, 3) float metres, or an (H, W, 3) point map from
    :func:`course_lib.segmentation.backproject`, in the camera frame (X right,
    Y down, Z forward); points with a NaN are skipped.  colors: the points'
    colours, the same leading shape: uint8 RGB (e.g. the sample's ``rgb``)
    or floats in [0, 1]; None colours the points by depth.  stride: every
    stride-th row and column of a point map (every stride-th point of an
    (N, 3) array) is drawn; then at most ``max_points``, evenly thinned, so a
    full image stays quick to draw.

    plane: ``[a, b, c, d]`` (a X + b Y + c Z + d = 0), drawn as a
    translucent square patch spanning the drawn points.  poses: grasp poses
    (anything with ``.position`` and ``.approach``, (3,) metres and a
    direction, e.g. :class:`course_lib.segmentation.GraspPose`); each is an
    arrow ``arrow_m`` long that ends at the grasp point, pointing along the
    approach, plus the closing axis (``.closing``, ``.opening_m``) as a
    black segment where the pose has them.  arrows: more arrows, an (K, 2, 3)
    array of (start, vector) in metres.

    The axes show camera coordinates in metres, with the Y and Z axes
    reversed, so that for a camera looking down on a table the table is
    horizontal and objects stand up from it (up is toward the camera).  The
    vertical axis is stretched to at least 30 % of the widest, so heights of
    a few centimetres stay visible.  elev, azim: the view angles (degrees),
    as ``Axes3D.view_init``.  ax: a 3-D axes to draw into (``projection='3d'``);
    None makes a new figure of ``figsize`` inches.  title: the axes' title.
    point_size: the marker area (points^2).  The plane, the points and the
    arrows are drawn in that order, each over the one before (not sorted by
    depth, which would hide the points under the plane's patch).

    >>> rng = np.random.default_rng(0)
    >>> pts = np.c_[rng.uniform(-0.2, 0.2, (500, 2)), np.full(500, 0.7)]
    >>> fig = draw_point_cloud(pts, plane=[0, 0, -1, 0.7], arrows=[[[0, 0, 0.6], [0, 0, 0.1]]])
    >>> fig.axes[0].name
    '3d'
    """
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    pts, col = _cloud_points(points, colors, stride, max_points)
    arrow_m = float(arrow_m)
    if not np.isfinite(arrow_m) or arrow_m <= 0:
        raise ValueError(f"arrow_m: expected a positive length in metres, got {arrow_m!r}")
    extra = np.zeros((0, 2, 3)) if arrows is None else np.asarray(arrows, dtype=np.float64)
    if extra.ndim != 3 or extra.shape[1:] != (2, 3) or not np.all(np.isfinite(extra)):
        raise ValueError(f"arrows: expected a finite (K, 2, 3) array of (start, vector), got shape {extra.shape}")
    pose_arrows, jaws = _pose_arrows(poses, arrow_m) if poses is not None else (np.zeros((0, 2, 3)), [])
    all_arrows = np.concatenate([pose_arrows, extra])
    if ax is None:
        fig = plt.figure(figsize=figsize)
        ax = fig.add_subplot(projection="3d")
    elif getattr(ax, "name", None) != "3d":
        raise ValueError("ax: expected a 3-D axes (fig.add_subplot(projection='3d'))")
    else:
        fig = ax.figure
    # draw in a fixed order (plane, points, arrows) rather than by mplot3d's depth sorting, which
    # puts a plane patch in front of the points lying on it
    ax.computed_zorder = False

    if plane is not None:
        patch = Poly3DCollection([_plane_patch(plane, pts)], alpha=0.2, facecolor=(0.2, 0.5, 1.0),
                                 edgecolor=(0.1, 0.3, 0.8), zorder=1)
        ax.add_collection3d(patch)
    if len(pts):
        if col is None:
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=pts[:, 2], cmap="viridis_r", s=point_size, linewidths=0,
                       depthshade=False, zorder=2)
        else:
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=col, s=point_size, linewidths=0, depthshade=False, zorder=2)
    if len(all_arrows):
        s, v = all_arrows[:, 0], all_arrows[:, 1]
        ax.quiver(s[:, 0], s[:, 1], s[:, 2], v[:, 0], v[:, 1], v[:, 2], color=(0.85, 0.1, 0.1), linewidth=2,
                  arrow_length_ratio=0.25, zorder=3)
    for seg in jaws:
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="k", linewidth=2.5, zorder=4)

    _camera_axes(ax, [pts, all_arrows[:, 0], all_arrows[:, 0] + all_arrows[:, 1]] + jaws)
    ax.view_init(elev=float(elev), azim=float(azim))
    if title:
        ax.set_title(title)
    return fig


def _camera_axes(ax, drawn: list) -> None:
    """Limits from everything drawn ((..., 3) arrays), Y and Z reversed (up = toward the camera), labels."""
    every = np.concatenate([e.reshape(-1, 3) for e in drawn if np.size(e)]) if any(np.size(e) for e in drawn) \
        else np.zeros((1, 3))
    lo, hi = every.min(axis=0), every.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    pad = 0.02 * span
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(hi[1] + pad[1], lo[1] - pad[1])
    ax.set_zlim(hi[2] + pad[2], lo[2] - pad[2])
    ax.set_box_aspect((span[0], span[1], max(span[2], 0.3 * max(span[0], span[1]))))
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z, depth (m)")


# ----------------------------------------------------------------------------- numpy against Open3D


def open3d_quietly() -> str | None:
    """Make Open3D quiet in a notebook, then say why it cannot be used (one line), or None when it can.

    Open3D prints "Jupyter environment detected. Enabling Open3D
    WebVisualizer." and INFO lines when it is first imported in a notebook,
    and logs at INFO level after.  This sets ``OPEN3D_DISABLE_WEB_VISUALIZER``
    (unless the user set it) before the first import, and the log level to
    warnings and errors only.  Returns :func:`course_lib.optional.open3d_problem`.
    """
    import os
    import sys

    from course_lib.optional import open3d_problem

    if "open3d" not in sys.modules:
        os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
    problem = open3d_problem()
    if problem is None:
        import open3d

        open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Warning)
    return problem



def compare_backends(points, threshold_m: float = 0.01, iterations: int = 1000, seed: int = 0,
                     probability: float = 0.999) -> dict:
    """Fit the same points with ``fit_plane_ransac``'s numpy and Open3D backends and compare.

    points: (N, 3) or (H, W, 3) metres.  The other arguments are passed to
    both.  Needs Open3D (``course_lib.optional.import_open3d``): raises its
    ImportError, one line saying why, where Open3D cannot be imported.

    Returns a dict: ``numpy`` and ``open3d``, each ``(plane, inliers)``;
    ``angle_deg`` (:func:`plane_angle_deg` between the two planes),
    ``offset_m`` (|d_numpy - d_open3d|), ``agreement`` (the share of valid
    points on which the two inlier masks agree) and ``inlier_iou`` (the
    intersection over union of the two inlier sets).
    """
    from course_lib.optional import import_open3d

    import_open3d()  # the one-line ImportError, before any work
    kw = dict(threshold_m=threshold_m, iterations=iterations, seed=seed, probability=probability)
    p_np, in_np = fit_plane_ransac(points, backend="numpy", **kw)
    p_o3, in_o3 = fit_plane_ransac(points, backend="open3d", **kw)
    valid = np.all(np.isfinite(np.asarray(points, dtype=np.float64)), axis=-1)
    union = int(np.count_nonzero(in_np | in_o3))
    return {"numpy": (p_np, in_np), "open3d": (p_o3, in_o3), "angle_deg": plane_angle_deg(p_np, p_o3),
            "offset_m": float(abs(p_np[3] - p_o3[3])),
            "agreement": float(np.count_nonzero((in_np == in_o3) & valid) / max(int(valid.sum()), 1)),
            "inlier_iou": float(np.count_nonzero(in_np & in_o3) / union) if union else 1.0}
