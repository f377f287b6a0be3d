"""Crop and resize a whole sample to a detector's input geometry, keeping grasps and K consistent.

A real image (Jacquard's 1024 x 1024, Cornell's 480 x 640) is not the shape
the course's detectors were trained on (the synthetic 260 x 346, fx = fy =
300 px).  ``crop_resize_sample`` cuts a box out of every image of a sample
and resizes it to the output shape; every other part follows the same pixel
map, so the sample stays one consistent camera:

* pixel map (pixel centres at integer coordinates, as OpenCV's resize
  samples them): ``u' = (u - x0 + 0.5) * sx - 0.5``, ``v' = (v - y0 + 0.5)
  * sy - 0.5`` with ``sx = W_out / box_w``, ``sy = H_out / box_h``.  As a
  matrix, ``[u', v', 1] = A @ [u, v, 1]`` with ``A = [[sx, 0, tx], [0, sy,
  ty], [0, 0, 1]]``;
* intrinsics: ``K' = A @ K`` (the crop shifts cx, cy; the resize scales fx,
  fy, cx, cy), so a 3-D point projects through K' onto the mapped pixel;
* grasps: the four corners are mapped as points.  Under a resize with
  sx != sy a rectangle becomes a parallelogram; GraspLab keeps the mapped
  opening edge exactly (its length is w', its direction theta') and the
  centre, and takes h' as the distance between the two mapped jaw edges
  (``h' = sx * sy * w * h / w'``, the parallelogram's area over w'), the
  rectangle of the same area.  With sx == sy this is the exact image of the
  rectangle: w' = s w, h' = s h, theta' = theta.  Grasps whose mapped centre
  falls outside the output image are dropped (``meta['crop_resize']
  ['grasps_dropped']`` counts them);
* rgb: area averaging when shrinking, bilinear when enlarging;
* depth (and ``depth_true``): ``depth_interp='masked'`` (default) averages
  only the valid readings (a resized validity weight divides a resized
  depth * validity; an output pixel with less than half valid weight is
  missing, 0.0), so missing 0.0 readings never blend into a depth;
  ``'nearest'`` takes the nearest source pixel;
* object masks: the mask resized as a float by the same rule as rgb,
  thresholded at 0.5.

``fit_box`` picks the largest box of the output's aspect ratio inside the
image (centred, or around a given point), so nothing is stretched beyond
rounding to whole pixels; ``to_geometry`` is the two together, and
``model_geometry`` reads the shape and K a detector expects.

>>> s = {"rgb": np.zeros((480, 640, 3), np.uint8), "depth": np.ones((480, 640), np.float32),
...      "K": np.array([[570.3, 0, 319.5], [0, 570.3, 239.5], [0, 0, 1]]),
...      "grasps": np.array([[320.0, 240.0, 60.0, 20.0, 0.3]])}
>>> out = to_geometry(s, (260, 346))
>>> out["rgb"].shape, out["grasps"].shape
((260, 346, 3), (1, 5))
"""

from __future__ import annotations

import cv2
import numpy as np

from course_lib import checks
from course_lib.grasp import as_grasps, from_corners, to_corners

__all__ = [
    "DEPTH_INTERPS",
    "fit_box",
    "pixel_map",
    "map_points",
    "map_grasps",
    "crop_resize_sample",
    "to_geometry",
    "model_geometry",
]

DEPTH_INTERPS = ("masked", "nearest")
_MAPPED_KEYS = {"rgb", "depth", "depth_true", "K", "grasps", "neg_grasps", "objects", "meta"}


def _check_shape(shape, name: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (H, W), two positive integers, got {shape!r}") from None
    if h < 1 or w < 1 or max(h, w) > checks.MAX_SENSOR_SIDE * 4:
        raise ValueError(f"{name}: expected (H, W), two positive integers, got {shape!r}")
    return h, w


def _check_box(box, image_shape) -> tuple[int, int, int, int]:
    try:
        x0, y0, bw, bh = (int(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError(f"box: expected (x0, y0, width, height) in whole pixels, got {box!r}") from None
    H, W = image_shape
    if bw < 1 or bh < 1 or x0 < 0 or y0 < 0 or x0 + bw > W or y0 + bh > H:
        raise ValueError(f"box: ({x0}, {y0}, {bw}, {bh}) is not a non-empty box inside the {H} x {W} image")
    return x0, y0, bw, bh


def fit_box(image_shape, out_shape, centre=None) -> tuple[int, int, int, int]:
    """The largest box with ``out_shape``'s aspect ratio inside an image: ``(x0, y0, width, height)``, ints.

    image_shape, out_shape: (H, W).  centre: the (x, y) pixel to centre the
    box on (clamped so the box stays inside); None: the image centre.
    The box side along the image's spare direction is rounded to whole pixels.

    >>> fit_box((1024, 1024), (260, 346))
    (0, 127, 1024, 769)
    >>> fit_box((480, 640), (260, 346))
    (0, 0, 639, 480)
    """
    H, W = _check_shape(image_shape, "image_shape")
    h, w = _check_shape(out_shape, "out_shape")
    aspect = w / h
    if W / H >= aspect:
        bh, bw = H, min(W, max(1, int(round(H * aspect))))
    else:
        bw, bh = W, min(H, max(1, int(round(W / aspect))))
    if centre is None:
        cx, cy = (W - 1) / 2, (H - 1) / 2
    else:
        try:
            cx, cy = (checks.check_float(v, "centre") for v in centre)
        except TypeError:
            raise ValueError(f"centre: expected (x, y) in pixels, got {centre!r}") from None
    x0 = int(np.clip(np.floor(cx + 0.5 - bw / 2), 0, W - bw))
    y0 = int(np.clip(np.floor(cy + 0.5 - bh / 2), 0, H - bh))
    return x0, y0, bw, bh


def pixel_map(box, out_shape) -> np.ndarray:
    """The 3x3 matrix A with ``[u', v', 1] = A @ [u, v, 1]`` for a crop to ``box`` and a resize to ``out_shape``.

    box: (x0, y0, width, height) pixels; out_shape (H, W).  Pixel centres are
    at integer coordinates, as ``cv2.resize`` samples them.

    >>> pixel_map((0, 0, 4, 4), (2, 2))
    array([[ 0.5 ,  0.  , -0.25],
           [ 0.  ,  0.5 , -0.25],
           [ 0.  ,  0.  ,  1.  ]])
    """
    x0, y0, bw, bh = (float(v) for v in box)
    h, w = _check_shape(out_shape, "out_shape")
    if bw <= 0 or bh <= 0:
        raise ValueError(f"box: width and height must be > 0, got {box!r}")
    sx, sy = w / bw, h / bh
    return np.array([[sx, 0.0, (0.5 - x0) * sx - 0.5], [0.0, sy, (0.5 - y0) * sy - 0.5], [0.0, 0.0, 1.0]])


def map_points(A, pts) -> np.ndarray:
    """(..., 2) pixel points mapped by the 3x3 pixel map ``A`` (scale and shift only)."""
    pts = np.asarray(pts, dtype=np.float64)
    return pts * np.array([A[0, 0], A[1, 1]]) + np.array([A[0, 2], A[1, 2]])


def map_grasps(g, A) -> np.ndarray:
    """Grasps mapped by the pixel map ``A`` (see the module docstring for h under sx != sy).

    g: (N, 5) or (N, 6) (a score column is kept).  Returns the same shape,
    float64, theta normalised to [-pi/2, pi/2).

    >>> A = pixel_map((0, 0, 10, 10), (20, 10))          # x kept, y doubled
    >>> map_grasps(np.array([[4.5, 4.5, 2.0, 1.0, np.pi / 4]]), A).round(4)
    array([[4.5   , 9.5   , 3.1623, 1.2649, 1.1071]])
    """
    A = np.asarray(A, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] not in (5, 6):
        raise ValueError(f"g: expected (N, 5) grasps or (N, 6) scored grasps, got shape {g.shape}")
    if len(g) == 0:
        return g.reshape(0, g.shape[1]).copy()
    as_grasps(g[:, :5], "g")
    sx, sy = A[0, 0], A[1, 1]
    out = g.copy()
    mapped = from_corners(map_points(A, to_corners(g[:, :5])))
    mapped[:, 3] = sx * sy * g[:, 2] * g[:, 3] / mapped[:, 2]  # distance between the mapped jaw edges
    out[:, :5] = mapped
    return out


def _resize(img: np.ndarray, size_wh, shrink: bool, nearest: bool = False) -> np.ndarray:
    if nearest:
        interp = cv2.INTER_NEAREST_EXACT
    else:
        interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(img), size_wh, interpolation=interp)


def _resize_depth(depth: np.ndarray, size_wh, shrink: bool, how: str) -> np.ndarray:
    if how == "nearest":
        return _resize(depth, size_wh, shrink, nearest=True).astype(np.float32)
    valid = (depth > 0).astype(np.float32)
    num = _resize(depth.astype(np.float32) * valid, size_wh, shrink)
    den = _resize(valid, size_wh, shrink)
    out = np.zeros_like(num, dtype=np.float32)
    ok = den >= 0.5
    out[ok] = num[ok] / den[ok]
    return out


def crop_resize_sample(sample: dict, box, out_shape, depth_interp: str = "masked") -> dict:
    """A new sample: ``sample`` cropped to ``box`` and resized to ``out_shape``, everything mapped alike.

    sample: a sample dict (rgb, depth, K; optional grasps, neg_grasps,
    objects, depth_true, meta; other keys are copied unchanged except
    ``events``, which this does not remap: ValueError).  box: (x0, y0,
    width, height) whole pixels inside the image.  out_shape: (H, W).
    depth_interp: 'masked' or 'nearest' (module docstring).

    Returns the sample with rgb (H, W, 3) uint8, depth float32, K' = A @ K,
    grasps mapped (``map_grasps``; those whose centre leaves the image
    dropped), masks resized, and ``meta['crop_resize']`` = {box,
    from_shape, out_shape, scale (sx, sy), K_before, grasps_dropped}.
    ValueError naming the argument for a bad sample, box, shape or option.
    """
    sample = checks.check_sample(sample)
    if "events" in sample:
        raise ValueError("sample['events']: crop_resize_sample does not remap events; drop them first")
    checks.check_choice(depth_interp, "depth_interp", DEPTH_INTERPS)
    H, W = sample["rgb"].shape[:2]
    x0, y0, bw, bh = _check_box(box, (H, W))
    h, w = _check_shape(out_shape, "out_shape")
    A = pixel_map((x0, y0, bw, bh), (h, w))
    shrink = w <= bw and h <= bh
    size_wh = (w, h)
    cut = lambda a: a[y0:y0 + bh, x0:x0 + bw]  # noqa: E731
    out = {k: v for k, v in sample.items() if k not in _MAPPED_KEYS}
    out["rgb"] = _resize(cut(sample["rgb"]), size_wh, shrink)
    out["depth"] = _resize_depth(cut(sample["depth"]), size_wh, shrink, depth_interp)
    if "depth_true" in sample:
        out["depth_true"] = _resize_depth(cut(np.asarray(sample["depth_true"], np.float32)), size_wh, shrink,
                                          depth_interp)
    K = np.asarray(sample["K"], dtype=np.float64)
    out["K"] = A @ K
    dropped = 0
    for key in ("grasps", "neg_grasps"):
        if key not in sample:
            continue
        g = np.asarray(sample[key], dtype=np.float64).reshape(-1, np.shape(sample[key])[-1] if np.size(sample[key]) else 5)
        m = map_grasps(g, A)
        inside = (m[:, 0] >= -0.5) & (m[:, 0] < w - 0.5) & (m[:, 1] >= -0.5) & (m[:, 1] < h - 0.5)
        if key == "grasps":
            dropped = int(np.count_nonzero(~inside))
        out[key] = m[inside]
    if "objects" in sample:
        objs = []
        for obj in sample["objects"]:
            o = dict(obj)
            o["mask"] = _resize(cut(np.asarray(obj["mask"])).astype(np.float32), size_wh, shrink) >= 0.5
            objs.append(o)
        out["objects"] = objs
    meta = dict(sample.get("meta", {}) or {})
    meta["crop_resize"] = {
        "box": [x0, y0, bw, bh], "from_shape": [H, W], "out_shape": [h, w], "scale": [A[0, 0], A[1, 1]],
        "K_before": K.tolist(), "grasps_dropped": dropped, "depth_interp": depth_interp,
    }
    out["meta"] = meta
    return out


def to_geometry(sample: dict, out_shape, centre=None, depth_interp: str = "masked") -> dict:
    """``crop_resize_sample`` with ``fit_box``'s box: the largest crop of ``out_shape``'s aspect, resized.

    centre: (x, y) to centre the crop on; None: the image centre.  A sample
    already of ``out_shape`` comes back mapped by the identity (K unchanged).
    """
    sample = checks.check_sample(sample)
    box = fit_box(sample["rgb"].shape[:2], out_shape, centre)
    return crop_resize_sample(sample, box, out_shape, depth_interp=depth_interp)


def _synthetic_geometry() -> tuple[tuple[int, int], np.ndarray]:
    from course_lib.datasets.synthetic import render
    from course_lib.datasets.synthetic.scene import F_DAVIS_PX

    shape = (260, 346)
    return shape, render.intrinsics(shape, F_DAVIS_PX)


def model_geometry(detector) -> tuple[tuple[int, int], np.ndarray, str]:
    """The input geometry a detector expects: ``((H, W), K 3x3, where it came from)``.

    Read, in order: the detector's ``input_geometry`` attribute (a dict with
    'shape' (H, W) and 'K'), its ``info['input_shape']`` and ``info['K']``
    (what a checkpoint records), else the synthetic training geometry the
    course's detectors are trained on: 260 x 346 with fx = fy = 300 px and
    the image centre (``synthetic.render_scene(size='davis')``).  The third
    value is 'detector', 'checkpoint' or 'synthetic_default'.

    >>> model_geometry(object())[0]
    (260, 346)
    """
    geo = getattr(detector, "input_geometry", None)
    if isinstance(geo, dict) and "shape" in geo and "K" in geo:
        shape = _check_shape(geo["shape"], "detector.input_geometry['shape']")
        checks.check_K(geo["K"], "detector.input_geometry['K']")
        return shape, np.array(geo["K"], dtype=np.float64), "detector"
    info = getattr(detector, "info", None)
    if isinstance(info, dict) and info.get("input_shape") is not None and info.get("K") is not None:
        shape = _check_shape(info["input_shape"], "detector.info['input_shape']")
        checks.check_K(info["K"], "detector.info['K']")
        return shape, np.array(info["K"], dtype=np.float64), "checkpoint"
    shape, K = _synthetic_geometry()
    return shape, K, "synthetic_default"
