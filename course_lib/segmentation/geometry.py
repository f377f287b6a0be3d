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

import cv2
import numpy as np

from course_lib.checks import check_depth, check_float, check_int, check_K

__all__ = ["backproject", "surface_normals", "jump_gate_m", "away_from_depth_edges"]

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


def jump_gate_m(z, max_jump_m: float) -> np.ndarray:
    """The largest depth step (metres) that still counts as one surface at depth ``z`` (metres).

    ``max_jump_m`` up to 1 m, then growing with Z^2 (``max_jump_m * Z^2 / 1 m^2``), as a
    structured-light sensor's depth error and its disparity steps do (and as a pixel's
    footprint on a slanted surface grows with Z): 1 cm at 0.5 m stays 1 cm, 2.1 cm at 1.45 m.
    """
    z = np.asarray(z, np.float32)
    return np.float32(max_jump_m) * np.maximum(np.float32(1.0), z * z)


def _window_sums(z: np.ndarray, radius: int, max_jump_m: float) -> list[np.ndarray]:
    """The nine gated window sums of :func:`_fit_inverse_depth`, (H, W) float64 each:
    (S1, Su, Sv, Suu, Suv, Svv, Sq, Suq, Svq), S the sum over the window's used readings
    of 1, du, dv, du^2, du dv, dv^2, q, du q and dv q.

    Two paths that give the same sums.  Where the window's readings are all within
    the gate of the centre's (most pixels: no depth edge nearby), separable box
    filters over the valid readings (``cv2.sepFilter2D``, zeros beyond the border).
    Near an edge, a loop over the window's offsets on those pixels only, with the
    gate applied per neighbour.
    """
    h, w = z.shape
    valid = np.isfinite(z)
    q = np.zeros(z.shape, np.float64)
    q[valid] = 1.0 / z[valid]
    v = valid.astype(np.float64)
    off = np.arange(-radius, radius + 1, dtype=np.float64)
    one = np.ones_like(off)

    def sep(img, kx, ky):
        return cv2.sepFilter2D(img, cv2.CV_64F, kx, ky, borderType=cv2.BORDER_CONSTANT)

    sums = [sep(v, one, one), sep(v, off, one), sep(v, one, off), sep(v, off * off, one), sep(v, off, off),
            sep(v, one, off * off), sep(q, one, one), sep(q, off, one), sep(q, one, off)]

    # pixels whose window holds a reading beyond the gate: recompute those with the gate
    size = (2 * radius + 1, 2 * radius + 1)
    kernel = np.ones(size, np.uint8)
    zf = np.where(valid, z, 0.0).astype(np.float32)
    zmax = cv2.dilate(zf, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0.0)
    zmin = cv2.erode(np.where(valid, z, 1e3).astype(np.float32), kernel, borderType=cv2.BORDER_CONSTANT,
                     borderValue=1e3)
    gate = jump_gate_m(zf, max_jump_m)
    edge = valid & ((zmax - zf > gate) | (zf - zmin > gate))
    ys, xs = np.nonzero(edge)
    if len(ys):
        wp = w + 2 * radius
        zp = np.pad(np.where(valid, z, np.nan), radius, constant_values=np.nan).ravel()
        qp = np.pad(q, radius).ravel()
        dy, dx = (a.ravel() for a in np.mgrid[-radius:radius + 1, -radius:radius + 1])
        moments = np.stack([np.ones(dx.shape), dx, dy, dx * dx, dx * dy, dy * dy]).astype(np.float64)  # (6, n_off)
        base = (ys + radius) * wp + xs + radius
        steps = dy * wp + dx
        zc, gc = zf[ys, xs], gate[ys, xs]
        for c0 in range(0, len(ys), 8192):  # chunks of pixels, so the (n_off, chunk) arrays stay small
            c = slice(c0, c0 + 8192)
            idx = base[c][None, :] + steps[:, None]
            with np.errstate(invalid="ignore"):
                use = (np.abs(zp[idx] - zc[c]) <= gc[c]).astype(np.float64)  # False at a NaN
            first = moments @ use
            second = moments[:3] @ (use * qp[idx])
            for k in range(6):
                sums[k][ys[c], xs[c]] = first[k]
            for k in range(3):
                sums[6 + k][ys[c], xs[c]] = second[k]
    return sums


def _fit_inverse_depth(z: np.ndarray, radius: int, max_jump_m: float):
    """Per pixel, the least-squares plane of the inverse depth q = 1/Z over its window.

    A plane n . X + d = 0 seen through pixel rays r = ((u - cx)/fx, (v - cy)/fy, 1)
    has q = 1/Z = -(n . r) / d: the inverse depth is *linear* in the pixel, and
    q's error is the same everywhere for a structured-light sensor (it measures
    disparity, proportional to q).  So each pixel with a reading fits
    ``q = q0 + a du + b dv`` (du, dv pixel offsets) to the readings of its
    (2 radius + 1)^2 window whose depth is within ``jump_gate_m`` of its own
    (neither holes nor the far side of a depth edge count).  Returns (a, b, q0,
    ok): ok False where the pixel has no reading or the window's readings do not
    span two directions (fewer than 6, or spread less than half a pixel across).
    """
    s1, su, sv, suu, suv, svv, sq, suq, svq = _window_sums(z, radius, max_jump_m)
    valid = np.isfinite(z)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.maximum(s1, 1.0)
        cuu, cvv, cuv = suu - su * su / n, svv - sv * sv / n, suv - su * sv / n  # the centred scatter
        cuq, cvq = suq - su * sq / n, svq - sv * sq / n
        det = cuu * cvv - cuv * cuv
        # the smaller eigenvalue of the scatter per point: the window's spread across its thinnest direction
        tr = (cuu + cvv) / 2
        low = (tr - np.sqrt(np.maximum(tr * tr - det, 0.0))) / n
        ok = valid & (s1 >= 5.5) & (low >= 0.25)
        safe = np.where(ok, det, 1.0)
        a = np.where(ok, (cvv * cuq - cuv * cvq) / safe, 0.0)
        b = np.where(ok, (cuu * cvq - cuv * cuq) / safe, 0.0)
        q0 = np.where(ok, (sq - a * su - b * sv) / n, 0.0)
    return a, b, q0, ok


def surface_normals(depth, K, smooth_px: int = 5, max_jump_m: float = 0.01, fill_px: int = 10) -> np.ndarray:
    """Unit surface normals of a depth image, pointing back toward the camera.

    depth: (H, W) float metres, 0.0 missing (the rule of
    :func:`backproject`: NaN, inf, negative or over 10 m raise ValueError).
    K: 3x3 intrinsics.  smooth_px: the radius (pixels) of the window a plane
    is fitted over at each pixel, (2 smooth_px + 1)^2 (0 is taken as 1).
    max_jump_m: the largest depth step between a pixel and a window
    neighbour that still counts as one surface, up to 1 m away; beyond, it
    grows with Z^2 like a structured-light sensor's error (``jump_gate_m``).
    Keep it well above the depth noise.  fill_px: a pixel with no normal of
    its own (no reading, or too few same-surface readings around it) takes
    the normal of the nearest pixel that has one, if that is within
    ``fill_px`` pixels (0: no filling).

    Method (GraspLab's; Lenz and Wang use normals but do not say how they
    were computed): at each pixel with a reading, a least-squares plane of the
    inverse depth 1/Z over the valid same-surface pixels of its window
    (:func:`_fit_inverse_depth`: 1/Z is linear in the pixel on a plane, and a
    structured-light sensor's error and disparity steps are even in 1/Z).
    The fitted coefficients are the plane itself: ``1/Z = alpha (u - cx)/fx
    + beta (v - cy)/fy + gamma`` means ``(alpha, beta, gamma) . X = 1``, so
    the normal is ``-(alpha, beta, gamma)`` normalised (it has ``n . X < 0``:
    it points from the surface back to the camera at the origin).  A fit over
    a window, rather than a difference of two pixels, is defined wherever
    enough of the window is read, so holes, disparity steps and the image
    border cost only the pixels that no fit reaches; those are filled from
    the nearest fitted pixel within ``fill_px``.

    Returns (H, W, 3) float32, NaN where the normal is unknown (no fitted
    pixel within ``fill_px``).  Near a depth edge a pixel's window holds
    only its own side, so the normal there is its own surface's.

    >>> K = np.array([[100.0, 0, 10], [0, 100.0, 10], [0, 0, 1]])
    >>> depth = np.full((21, 21), 0.5, np.float32)          # a wall facing the camera
    >>> depth[8:13, 8:13] = 0.0                             # with a hole in it
    >>> n = surface_normals(depth, K)
    >>> (np.round(n[10, 10], 6) + 0.0).tolist()            # + 0.0 turns -0.0 into 0.0
    [0.0, 0.0, -1.0]
    >>> bool(np.isfinite(n).all())                          # the hole and the border too
    True
    """
    z = check_depth(depth).copy()  # a copy: the missing readings become NaN below
    fx, fy, cx, cy = check_K(K)
    smooth_px = check_int(smooth_px, "smooth_px", low=0)
    fill_px = check_int(fill_px, "fill_px", low=0)
    max_jump_m = check_float(max_jump_m, "max_jump_m")
    if not max_jump_m > 0:
        raise ValueError(f"max_jump_m: expected a positive number of metres, got {max_jump_m!r}")
    z[z == 0] = np.nan
    a, b, q0, ok = _fit_inverse_depth(z, max(int(smooth_px), 1), max_jump_m)
    ru, rv = _rays(z.shape, fx, fy, cx, cy)
    alpha, beta = a * fx, b * fy  # per unit ray slope: du = fx d(ru)
    gamma = q0 - alpha * ru - beta * rv
    n = -np.stack([alpha, beta, gamma], axis=-1)
    length = np.linalg.norm(n, axis=-1)
    ok &= length > 0
    out = np.full(n.shape, np.nan, np.float32)
    out[ok] = n[ok] / length[ok][:, None]
    if fill_px and ok.any() and not ok.all():
        dist, lab = cv2.distanceTransformWithLabels((~ok).astype(np.uint8), cv2.DIST_L2, 5,
                                                     labelType=cv2.DIST_LABEL_PIXEL)
        table = np.full((int(lab.max()) + 1, 3), np.nan, np.float32)  # lab numbers the fitted pixels
        table[lab[ok]] = out[ok]
        near = ~ok & (dist <= fill_px)
        out[near] = table[lab[near]]
    return out


def away_from_depth_edges(mask, depth, edge_px: float = 3.0, max_jump_m: float = 0.01) -> np.ndarray:
    """(H, W) bool: the pixels of ``mask`` more than ``edge_px`` pixels from a depth edge or the mask's border.

    A depth edge is a pixel whose 4-neighbour in ``depth`` (metres, best the
    noise-free depth) differs by more than ``jump_gate_m(Z, max_jump_m)``, or
    a missing reading (0.0) of it.  The object interior on which the normals'
    coverage is measured (issue 10: at least 90 % of it must get a normal).

    >>> m = np.zeros((11, 11), bool); m[1:10, 1:10] = True
    >>> int(away_from_depth_edges(m, np.full((11, 11), 0.5, np.float32)).sum())   # the 3 x 3 middle
    9
    """
    mask = np.asarray(mask, bool)
    z = check_depth(depth)
    if mask.shape != z.shape:
        raise ValueError(f"mask: expected shape {z.shape} to match depth, got {mask.shape}")
    gate = jump_gate_m(z, check_float(max_jump_m, "max_jump_m"))
    edge = z == 0
    dx = np.abs(np.diff(z, axis=1)) > np.minimum(gate[:, 1:], gate[:, :-1])
    dy = np.abs(np.diff(z, axis=0)) > np.minimum(gate[1:], gate[:-1])
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:] |= dy
    edge[:-1] |= dy
    keep = np.pad(mask & ~edge, 1)  # the image border counts as the mask's border
    dist = cv2.distanceTransform(keep.astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    return dist > check_float(edge_px, "edge_px")
