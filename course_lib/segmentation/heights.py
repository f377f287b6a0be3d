"""Heights above the table: the table-plane frame, the height map with its missing readings filled, the foreground.

Steps 1-3 of the method of :mod:`course_lib.segmentation.objects` (read its
docstring first): every reading's height above the fitted table plane,
``h = n . X + d``; the missing readings (0.0) filled from their
neighbourhood or, for a large patch, decided by colour; and the foreground,
the pixels standing on the table.

The table-plane frame: origin at the foot of the camera (the point of the
plane closest to the camera centre, ``-d n``), axis ``e1`` the camera's X
axis (image right) projected onto the plane, ``e2 = e1 x n`` (image down
when the camera looks straight down), in metres.
"""

from __future__ import annotations

import cv2
import numpy as np

from course_lib.segmentation.geometry import backproject

__all__ = ["plane_sample", "plane_frame", "ray_terms", "plane_coords", "group_percentile", "fill_missing", "foreground",
           "table_surface", "NOISE_K"]

_PLANE_POINTS = 25_000  # the plane is fitted on every s-th row and column, s keeping about this many readings
_KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
_LARGE_HOLE_PX = 16  # a patch of missing depth this large (4-connected) is decided whole, by colour


def plane_sample(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The point map (from ``backproject``) of every s-th row and column, s keeping about ``_PLANE_POINTS`` readings.

    The plane is fitted on this regular subsample: RANSAC's cost grows with
    the points it scores, and 25,000 readings of a table pin it down.
    Falls back to every pixel when the subsample holds fewer than 3.
    """
    n_valid = int(np.count_nonzero(depth > 0))
    stride = max(1, int(np.ceil(np.sqrt(n_valid / _PLANE_POINTS))))
    points = backproject(depth, K)
    sub = points[::stride, ::stride]
    return sub if np.count_nonzero(np.isfinite(sub[..., 2])) >= 3 else points


def plane_frame(plane: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(n, origin, e1, e2): the table-plane frame of the module docstring."""
    n = plane[:3]
    origin = -plane[3] * n
    e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n  # the camera's X axis, projected onto the plane
    if np.linalg.norm(e1) < 1e-6:  # the camera looks along the plane: use its Y axis
        e1 = np.array([0.0, 1.0, 0.0]) - n[1] * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e1, n)  # image down when looking straight down: (e1, e2, -n) is right-handed
    return n, origin, e1, e2


def ray_terms(shape, K, n, e1, e2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n . r, e1 . r, e2 . r), each (H, W) float64, for the pixel rays r = ((u - cx)/fx, (v - cy)/fy, 1)."""
    h, w = shape
    ru = (np.arange(w) - K[0, 2]) / K[0, 0]
    rv = (np.arange(h) - K[1, 2]) / K[1, 1]
    terms = []
    for a in (n, e1, e2):
        terms.append(a[0] * ru[None, :] + a[1] * rv[:, None] + a[2])
    return terms[0], terms[1], terms[2]


def plane_coords(height, nr, e1r, e2r, plane) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2) table-plane coordinates (metres, about the origin) of the points at ``height`` on each ray.

    A point X = t r with n . X + d = height has t = (height - d) / (n . r);
    its plane coordinates are t (e1 . r), t (e2 . r) (e1, e2 are orthogonal
    to n, and the origin -d n has none).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - plane[3]) / nr
    t = np.where(np.isfinite(t) & (t > 0), t, 0.0)
    return t * e1r, t * e2r


def group_percentile(groups: np.ndarray, values: np.ndarray, n: int, q: float) -> np.ndarray:
    """(n,) the q-th percentile (nearest rank, rounded down) of ``values`` in each group 0..n-1; 0 for empty ones."""
    out = np.zeros(n)
    if len(values) == 0:
        return out
    order = np.lexsort((values, groups))
    counts = np.bincount(groups, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    pick = starts[has] + np.floor(q / 100.0 * (counts[has] - 1)).astype(np.int64)
    out[has] = values[order][pick]
    return out


def fill_missing(height: np.ndarray, valid: np.ndarray, rgb: np.ndarray, detect_m,
                  radius_px: int) -> np.ndarray:
    """``height`` with the missing pixels filled from their neighbourhood (step 2 of the module docstring).

    height: (H, W) float32 metres, valid: (H, W) bool readings, rgb the
    colour image.  Each missing pixel first takes its nearest reading's
    height, if one is within ``radius_px`` (else 0, the table).  Then each
    larger patch of missing pixels (4-connected, at least
    ``_LARGE_HOLE_PX``) with raised pixels (3 x 3 median height above
    ``detect_m``) on its border is decided whole, by colour.  Of the raised
    border pixels, the half whose colour is nearest the patch's mean colour
    are its likely surface; if their mean colour is nearer the patch's than the mean
    colour of the table pixels on its border, the patch is that surface
    (dark and shiny parts lose readings) and takes the 90th percentile of
    their heights (a patch on a top is bordered by the top and by lower
    wall pixels); otherwise it is table.  So a pen whose depth is missing
    across its whole width is neither cut in two nor given the height of
    the book it lies against, and a patch of table without readings beside
    an object is not added to it.  Returns the filled heights, (H, W) float32.
    """
    if valid.all():
        return height
    src = (~valid).astype(np.uint8)  # distanceTransform measures the distance to the nearest zero (valid) pixel
    dist, lab = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    values = np.zeros(int(lab.max()) + 1, np.float32)  # lab numbers the valid pixels; look each number up
    values[lab[valid]] = height[valid]
    out = values[lab]
    out[valid] = height[valid]
    out[~valid & (dist > radius_px)] = 0.0

    n, holes, stats, _ = cv2.connectedComponentsWithStats(src, connectivity=4)
    large = stats[:, cv2.CC_STAT_AREA] >= _LARGE_HOLE_PX
    large[0] = False
    if not large.any():
        return out
    # the ring of valid pixels around each patch, labelled with the patch (the largest label where two meet)
    ring_of = cv2.dilate(holes.astype(np.float32), _KERNEL).astype(np.int64).ravel()
    ring_of[~valid.ravel()] = 0
    ring_of[~large[ring_of]] = 0
    col = rgb.reshape(-1, 3)
    flat_out = out.ravel()

    def group_mean(idx, groups):
        """(n, 3) mean colour and (n,) count of the pixels ``idx`` (flat indices) in ``groups``."""
        count = np.bincount(groups, minlength=n)
        c = col[idx].astype(np.float64)
        total = np.stack([np.bincount(groups, weights=c[:, j], minlength=n) for j in range(3)], 1)
        return total / np.maximum(count, 1)[:, None], count

    in_hole = np.flatnonzero(large[holes.ravel()])
    c_hole, _ = group_mean(in_hole, holes.ravel()[in_hole])
    ring = np.flatnonzero(ring_of)
    detect = np.broadcast_to(np.asarray(detect_m, np.float32), out.shape).ravel()[ring]  # a number or per pixel
    up = cv2.medianBlur(out, 3).ravel()[ring] > detect  # the median: a noisy table reading is not raised
    raised, table = ring[up], ring[~up]
    c_table, n_table = group_mean(table, ring_of[table])
    # the raised border pixels that look most like the patch: colour distance up to the median
    g = ring_of[raised]
    dcol = np.linalg.norm(col[raised].astype(np.float64) - c_hole[g], axis=1)
    like = raised[dcol <= group_percentile(g, dcol, n, 50.0)[g]]
    c_like, n_like = group_mean(like, ring_of[like])
    h_like = group_percentile(ring_of[like], flat_out[like], n, 90.0)
    nearer = np.linalg.norm(c_hole - c_like, axis=1) < np.linalg.norm(c_hole - c_table, axis=1)
    n_raised = np.bincount(g, minlength=n)
    # an object's surface: it looks like its raised border, or the raised pixels hold most of its border
    # (a patch that bridges two parts of one object, as a projector shadow across a ring of tape does)
    obj = large & (n_like >= 2) & ((n_table == 0) | nearer | (n_raised >= 1.5 * n_table))
    fill = np.where(obj, h_like, 0.0).astype(np.float32)
    decided = large[holes]
    out[decided] = fill[holes[decided]]
    return out


def _fill_enclosed_holes(fg: np.ndarray, table_reading: np.ndarray) -> np.ndarray:
    """``fg`` with its holes filled where the hole has (almost) no table reading in it.

    A hole is a 4-connected background region that does not touch the image
    border.  The hole of a roll of tape shows the table and stays; a patch
    of missing depth inside an object is filled.
    """
    n, lab = cv2.connectedComponents((~fg).astype(np.uint8), connectivity=4)
    if n <= 2:
        return fg
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    area = np.bincount(lab.ravel(), minlength=n)
    table = np.bincount(lab.ravel(), weights=table_reading.ravel(), minlength=n)
    fill = table <= 0.1 * area
    fill[border] = False
    return fg | fill[lab]


def foreground(h3: np.ndarray, height: np.ndarray, valid: np.ndarray, detect_m, max_m: float) -> np.ndarray:
    """(H, W) bool, the pixels standing on the table (step 3 of the objects docstring).

    h3: the 3 x 3 median of the filled heights; pixels with ``detect_m <
    h3 <= max_m`` (metres), closed with a 3 x 3 kernel, then the holes that
    hold no table reading (``valid`` readings of ``height`` <= detect_m)
    filled.
    """
    fg = (h3 > detect_m) & (h3 <= max_m)
    fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_CLOSE, _KERNEL).astype(bool)
    return _fill_enclosed_holes(fg, valid & (height <= detect_m))


_TABLE_FIT_POINTS = 5_000  # the table surface is fitted on at most about this many readings
NOISE_K = 3.0  # a pixel stands on the table when its (3 x 3 median) height is NOISE_K noise sigmas above it


def table_surface(height: np.ndarray, depth: np.ndarray, valid: np.ndarray, band_m: float,
                  iterations: int = 3) -> tuple[np.ndarray, float]:
    """The table's own shape and noise in the heights above the fitted plane: (surface (H, W) float32, s).

    GraspLab's (Wang et al. fit one plane and say no more).  A real table
    seen obliquely from a metre is not quite the RANSAC plane: the sensor's
    depth is slightly curved (lens and disparity distortion), the plane was
    fitted on a subsample, and its noise grows with Z^2.  So the heights of
    the readings within ``band_m`` of the plane (the table, nearly all of
    it) get a least-squares quadratic surface in the pixel coordinates,
    refitted ``iterations`` times on the readings within 3 noise sigmas of
    the last fit, and the noise is modelled as ``sigma(Z) = s Z^2`` (a
    structured-light sensor's depth error), s from the median absolute
    residual over Z^2 (1.4826 MAD, metres per m^2).  Heights minus the
    surface are heights above the table where it actually is.  With fewer
    than 200 table readings the surface is 0 and s is 0.
    """
    h, w = height.shape
    ys, xs = np.nonzero(valid & (np.abs(height) < band_m))
    if len(ys) < 200:
        return np.zeros(height.shape, np.float32), 0.0
    step = max(1, len(ys) // _TABLE_FIT_POINTS)
    ys, xs = ys[::step], xs[::step]
    u, v = xs / max(w - 1, 1) - 0.5, ys / max(h - 1, 1) - 0.5
    A = np.stack([np.ones(len(u)), u, v, u * u, u * v, v * v], axis=1)
    hv = height[ys, xs].astype(np.float64)
    z2 = depth[ys, xs].astype(np.float64) ** 2
    keep = np.ones(len(u), bool)
    coef = np.zeros(6)
    s = 0.0
    for _ in range(iterations):
        if keep.sum() < 200:
            break
        coef, *_ = np.linalg.lstsq(A[keep], hv[keep], rcond=None)
        r = hv - A @ coef
        s = float(1.4826 * np.median(np.abs(r[keep]) / z2[keep]))
        keep = np.abs(r) <= np.maximum(3 * s * z2, 1e-4)
    uu, vv = np.meshgrid(np.arange(w) / max(w - 1, 1) - 0.5, np.arange(h) / max(h - 1, 1) - 0.5)
    surface = coef[0] + coef[1] * uu + coef[2] * vv + coef[3] * uu * uu + coef[4] * uu * vv + coef[5] * vv * vv
    return surface.astype(np.float32), s
