"""Depth images as 3-D points: the pinhole back-projection and surface normals.

Conventions (docs/conventions.md): ``depth`` is (H, W) float32 metres with 0.0 for a
missing reading; ``K`` is the 3x3 pinhole matrix [[fx, 0, cx], [0, fy, cy],
[0, 0, 1]].  The camera frame is OpenCV's: X right, Y down, Z forward (out of
the camera).  Pixel ``[v, u]`` (row v, column u) with depth Z is the point

    X = (u - cx) Z / fx,   Y = (v - cy) Z / fy,   Z = Z.

A point map is an (H, W, 3) array of such points, NaN where the depth is
missing; ``np.isfinite(P[..., 2])`` is its validity mask.

The depth rule is :func:`course_lib.checks.check_depth`'s, the same
everywhere: every value finite and 0 <= d <= 10 m, 0.0 a missing reading.
NaN, inf, negative or larger values raise ValueError (they used to be
taken as missing here without a word).  A depth *file*'s NaN readings are
turned into 0.0, and counted, by the loaders of ``course_lib.datasets``.
"""

from __future__ import annotations

import numpy as np

from course_lib.checks import check_depth, check_float, check_int, check_K

__all__ = ["backproject", "surface_normals"]

# old private names, kept until the end of the house issue for code that imported them
_check_depth = check_depth
_check_K = check_K


def _rays(shape: tuple[int, int], fx: float, fy: float, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """(1, W) and (H, 1) float32 ray slopes (u - cx) / fx and (v - cy) / fy."""
    h, w = shape
    ru = ((np.arange(w, dtype=np.float64) - cx) / fx).astype(np.float32)[None, :]
    rv = ((np.arange(h, dtype=np.float64) - cy) / fy).astype(np.float32)[:, None]
    return ru, rv


def _points(z: np.ndarray, ru: np.ndarray, rv: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 points of depth ``z`` (NaN where z is NaN)."""
    return np.stack(np.broadcast_arrays(ru * z, rv * z, z), axis=-1)


def backproject(depth, K) -> np.ndarray:
    """The point map of a depth image: every pixel as a 3-D point in the camera frame.

    depth: (H, W) float metres, 0.0 for a missing reading, every value
    finite and in [0, 10] m (``course_lib.checks.check_depth``: NaN, inf,
    negative or larger values raise ValueError).  K: 3x3 intrinsics.
    Returns (H, W, 3) float32 metres, ``P[v, u] = ((u - cx) Z / fx,
    (v - cy) Z / fy, Z)``, all three NaN where the reading is missing
    (``np.isfinite(P[..., 2])`` is the valid mask).

    >>> K = np.array([[100.0, 0, 2], [0, 100.0, 1], [0, 0, 1]])
    >>> depth = np.zeros((3, 5), np.float32)
    >>> depth[1, 2], depth[1, 4] = 0.5, 1.0
    >>> P = backproject(depth, K)
    >>> P[1, 2].tolist(), P[1, 4].tolist()   # the principal point, then u = cx + 2
    ([0.0, 0.0, 0.5], [0.019999999552965164, 0.0, 1.0])
    >>> bool(np.isnan(P[0, 0]).all())
    True
    """
    z = check_depth(depth).copy()  # a copy: the missing readings become NaN below
    fx, fy, cx, cy = check_K(K)
    z[z == 0] = np.nan
    ru, rv = _rays(z.shape, fx, fy, cx, cy)
    return _points(z, ru, rv)


def _shifted(a: np.ndarray, dy: int, dx: int, pad: int) -> np.ndarray:
    """``a`` (padded by ``pad`` on every side) seen from offset (dy, dx): out[v, u] = a[v + dy, u + dx]."""
    h, w = a.shape[0] - 2 * pad, a.shape[1] - 2 * pad
    return a[pad + dy: pad + dy + h, pad + dx: pad + dx + w]


def _smooth_points(P: np.ndarray, radius: int, max_jump_m: float) -> np.ndarray:
    """Edge-aware box smoothing of a point map ((H, W, 3) float32, NaN missing).

    Each valid pixel becomes the mean point of the valid pixels of its
    (2 radius + 1)^2 window whose depth is within ``max_jump_m`` of its own,
    so neither holes nor the far side of a depth edge bleed in.  Averaging
    points (rather than depths) keeps a plane's points on the plane even
    where a window is cut short by a hole or the border, so the normals
    there stay unbiased.  Missing pixels stay NaN.  The loop runs over the
    window's offsets, each step vectorised over the whole image.
    """
    if radius == 0:
        return P.copy()
    z = P[..., 2]
    padded = np.pad(P, ((radius, radius), (radius, radius), (0, 0)), constant_values=np.nan)
    padded_z = padded[..., 2].copy()  # NaN where missing: NaN never passes the depth test below
    padded = np.nan_to_num(padded, nan=0.0)  # so that a rejected neighbour adds 0 * 0, not NaN
    total = np.zeros(P.shape, np.float32)
    count = np.zeros(z.shape, np.float32)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            with np.errstate(invalid="ignore"):
                use = np.abs(_shifted(padded_z, dy, dx, radius) - z) <= max_jump_m  # False at a NaN
            total += _shifted(padded, dy, dx, radius) * use[..., None]
            count += use
    out = np.full(P.shape, np.nan, np.float32)
    ok = count > 0  # the centre pixel always counts itself when it is valid
    out[ok] = total[ok] / count[ok][:, None]
    return out


def surface_normals(depth, K, smooth_px: int = 3, max_jump_m: float = 0.01) -> np.ndarray:
    """Unit surface normals of a depth image, pointing back toward the camera.

    depth: (H, W) float metres, 0.0 missing (the rule of
    :func:`backproject`: NaN, inf, negative or over 10 m raise ValueError).
    K: 3x3 intrinsics.  smooth_px: radius of the edge-aware box filter applied to the point map
    first (0: none); each pixel's point becomes the mean point of the valid
    pixels of its (2 smooth_px + 1)^2 window whose depth is within
    ``max_jump_m`` of its own.  max_jump_m: the largest depth step (metres)
    between a pixel and a neighbour that still counts as one surface; keep
    it well above the depth noise (a few mm), or the filter rejects noise
    as edges and smooths less.  The defaults give normals within about 2 deg (median)
    on render_scene's noisy depth of a table 0.7 m away.

    Method: the depth is back-projected to a point map P and smoothed, and
    the normal is the cross product of the central differences
    ``P[v, u+s] - P[v, u-s]`` and ``P[v+s, u] - P[v-s, u]`` across the
    window, s = max(smooth_px, 1) (a wider baseline than one pixel keeps
    the depth noise from swamping the slope), normalised and flipped where
    needed so that ``n . P < 0`` (it points from the surface back toward the
    camera at the origin).

    Returns (H, W, 3) float32, NaN where the normal is unknown: the depth
    is missing there or at one of its four neighbours (s pixels away), a
    neighbour lies across a depth step larger than ``max_jump_m``, or the
    pixel is within s pixels of the image border.

    >>> K = np.array([[100.0, 0, 10], [0, 100.0, 10], [0, 0, 1]])
    >>> depth = np.full((21, 21), 0.5, np.float32)          # a wall facing the camera
    >>> n = surface_normals(depth, K)
    >>> (np.round(n[10, 10], 6) + 0.0).tolist()            # + 0.0 turns -0.0 into 0.0
    [0.0, 0.0, -1.0]
    >>> bool(np.isnan(n[0, 0]).all())                      # the border has no normal
    True
    """
    z = check_depth(depth).copy()  # a copy: the missing readings become NaN below
    fx, fy, cx, cy = check_K(K)
    smooth_px = check_int(smooth_px, "smooth_px", low=0)
    max_jump_m = check_float(max_jump_m, "max_jump_m")
    if not max_jump_m > 0:
        raise ValueError(f"max_jump_m: expected a positive number of metres, got {max_jump_m!r}")
    z[z == 0] = np.nan
    ru, rv = _rays(z.shape, fx, fy, cx, cy)
    P = _smooth_points(_points(z, ru, rv), int(smooth_px), max_jump_m)
    zs = P[..., 2]

    step = max(int(smooth_px), 1)  # the central differences span the smoothing window
    padded = np.pad(zs, step, constant_values=np.nan)
    ok = np.isfinite(zs)
    for dy, dx in ((0, step), (0, -step), (step, 0), (-step, 0)):
        with np.errstate(invalid="ignore"):
            ok &= np.abs(_shifted(padded, dy, dx, step) - zs) <= max_jump_m  # False for a NaN neighbour

    du = np.full(P.shape, np.nan, np.float32)
    dv = np.full(P.shape, np.nan, np.float32)
    du[:, step:-step] = P[:, 2 * step:] - P[:, :-2 * step]
    dv[step:-step, :] = P[2 * step:, :] - P[:-2 * step, :]
    n = np.cross(du, dv)
    length = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore"):
        ok &= length > 0  # False where n is NaN
    n[~ok] = np.nan
    n[ok] /= length[ok][:, None]
    # orient toward the camera: n . P < 0 (P is where the surface is, seen from the origin)
    away = np.zeros(ok.shape, bool)
    away[ok] = np.sum(n[ok] * P[ok], axis=-1) > 0
    n[away] *= -1
    return n
