"""From a grasp rectangle to a 3-D gripper pose, after Lenz et al. 2015 and Wang et al. 2016.

A rectangle says where the gripper closes in the image; the robot needs a pose
in space.  :func:`grasp_pose_3d` reads it off the depth around the rectangle:

* the *region*: the pixels of the central third of the rectangle along the
  opening direction (|s| <= w/6 from the centre), over the full jaw size h.
  The middle of the opening is where the object is; the outer thirds reach
  the object's edges, its side walls and the table beside it, whose normals
  would tilt the approach.  The jaw (h) direction is kept whole because the
  plates touch the object along all of it;
* table points (within ``table_margin_m`` of the table plane) are dropped, so
  a rectangle whose middle shows some table still sees only the object;
* the *approach* is minus the mean surface normal of the region (normals
  point toward the camera, so the approach points into the object, away from
  the camera);
* the *grasp point* is the rectangle's centre pixel back-projected at the
  median depth of the region (the object's surface);
* the *closing* axis is the 3-D direction through the grasp point, at right
  angles to the approach, whose image is the rectangle's opening direction;
* the *opening* is w pixels at that depth: ``w Z |(cos t / fx, sin t / fy)|``,
  which is ``w Z / fx`` when fx = fy.

Camera frame: X right, Y down, Z forward (see geometry.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.checks import check_depth, check_float, check_grasps, check_int, check_K, check_plane
from course_lib.grasp import as_grasps
from course_lib.segmentation.geometry import backproject, surface_normals
from course_lib.segmentation.ransac import fit_plane_ransac

__all__ = ["GraspPose", "grasp_pose_3d"]


@dataclass
class GraspPose:
    """A parallel-jaw gripper pose in the camera frame (metres; X right, Y down, Z forward).

    position: (3,) the grasp point on the object's surface.
    approach: (3,) unit, the direction the gripper moves in along, into the
    object (away from the camera for a surface that faces it).
    closing: (3,) unit, the direction the jaws close along (the rectangle's
    opening direction), at right angles to ``approach``.
    opening_m: how far apart the jaws are, metres.
    pose: (4, 4) float64 the gripper frame in the camera frame; its columns
    are x = closing, y = jaw = approach x closing (along the plates),
    z = approach, and the position: a right-handed frame whose z axis points
    along the approach, so ``pose @ [0, 0, -0.1, 1]`` is 10 cm back from the
    object.
    pregrasp: (4, 4) the same rotation, ``pregrasp_m`` back along the approach.
    n_points: how many depth points (off the table) the estimate used.
    """

    position: np.ndarray
    approach: np.ndarray
    closing: np.ndarray
    opening_m: float
    pose: np.ndarray
    pregrasp: np.ndarray
    n_points: int

    @property
    def jaw(self) -> np.ndarray:
        """(3,) unit, along the plates: approach x closing (the pose's second column)."""
        return self.pose[:3, 1].copy()


def _frame(closing: np.ndarray, approach: np.ndarray, position: np.ndarray) -> np.ndarray:
    """4x4 with columns closing, approach x closing, approach, position."""
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = closing, np.cross(approach, closing), approach, position
    return out


def _region(grasp: np.ndarray, shape: tuple[int, int]) -> tuple[tuple[slice, slice], np.ndarray]:
    """The bounding box (slices) of the central third of the rectangle, and its (h, w) mask within the box.

    In rectangle coordinates s = along the opening d = (cos t, -sin t), j =
    along the jaw (sin t, cos t) (x right, y down), the region is
    |s| <= w / 6 and |j| <= h / 2 (pixel centres; at least the centre pixel).
    """
    x, y, w, h, t = grasp
    d, jaw = np.array([np.cos(t), -np.sin(t)]), np.array([np.sin(t), np.cos(t)])
    half_s, half_j = w / 6.0, h / 2.0
    ext = np.abs(d) * half_s + np.abs(jaw) * half_j  # half extent of the region along x and y
    H, W = shape
    u0, u1 = int(np.clip(np.floor(x - ext[0]), 0, W)), int(np.clip(np.ceil(x + ext[0]) + 1, 0, W))
    v0, v1 = int(np.clip(np.floor(y - ext[1]), 0, H)), int(np.clip(np.ceil(y + ext[1]) + 1, 0, H))
    if u0 >= u1 or v0 >= v1:
        raise ValueError(f"grasp: the rectangle centred at ({x:g}, {y:g}) lies outside the {H}x{W} image")
    du = np.arange(u0, u1, dtype=np.float64)[None, :] - x
    dv = np.arange(v0, v1, dtype=np.float64)[:, None] - y
    s = du * d[0] + dv * d[1]
    j = du * jaw[0] + dv * jaw[1]
    mask = (np.abs(s) <= half_s + 1e-9) & (np.abs(j) <= half_j + 1e-9)
    cu, cv = int(np.rint(x)) - u0, int(np.rint(y)) - v0
    if 0 <= cv < mask.shape[0] and 0 <= cu < mask.shape[1]:
        mask[cv, cu] = True  # a rectangle narrower than a pixel still has its centre
    return (slice(v0, v1), slice(u0, u1)), mask


def grasp_pose_3d(grasp, depth, K, plane=None, normals=None, *, pregrasp_m: float = 0.10,
                  table_margin_m: float = 0.01, exclude_table: bool = True, smooth_px: int = 5) -> GraspPose:
    """The 3-D gripper pose of a grasp rectangle, from the depth under it (see the module docstring).

    grasp: (5,) ``[x, y, w, h, theta]`` in pixels and radians (docs/conventions.md
    convention; a (1, 5) array is accepted; w, h > 0).  depth: (H, W) float
    metres, 0.0 missing, every value finite and in [0, 10] m
    (``course_lib.checks.check_depth``: NaN, inf, negative or larger values
    raise ValueError).  K: 3x3 intrinsics.  plane: the table ``[a, b, c, d]``
    (unit normal, as :func:`fit_plane_ransac` returns it); None fits it to
    the whole depth image with ``fit_plane_ransac`` (seed 0).  normals:
    (H, W, 3) from :func:`surface_normals` of the same depth, if already
    computed; None computes them around the rectangle with
    ``surface_normals(depth, K, smooth_px)``, smooth_px no more than the
    region's half-width w/6 (at least 1), and narrowed further (down to 1)
    where the region has no normal at that width.  pregrasp_m: how far
    back along the approach the pre-grasp pose sits (metres).
    table_margin_m: points closer than this to the table plane are table and
    are left out.  exclude_table: False keeps every point (no plane is used
    or fitted).

    Returns a :class:`GraspPose`.  Raises ValueError when the region has no
    valid depth off the table, or no valid normal, or for bad arguments
    (naming the argument).

    >>> K = np.array([[300.0, 0, 50], [0, 300.0, 40], [0, 0, 1]])
    >>> depth = np.full((81, 101), 0.60, np.float32)             # a table 60 cm away
    >>> depth[20:61, 25:76] = 0.55                                # a box 5 cm tall on it
    >>> g = grasp_pose_3d([50, 40, 30, 10, 0.0], depth, K)
    >>> (np.round(g.approach, 6) + 0.0).tolist(), (np.round(g.closing, 6) + 0.0).tolist()
    ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    >>> round(g.opening_m, 4), np.round(g.position, 4).tolist()  # 30 px at 0.55 m / 300 px
    (0.055, [0.0, 0.0, 0.55])
    >>> np.round(g.pregrasp[:3, 3], 4).tolist()
    [0.0, 0.0, 0.45]
    """
    g = as_grasps(grasp, "grasp")[:, :5]  # (5,) or (1, 5); a score column is ignored
    if g.shape[0] != 1:
        raise ValueError(f"grasp: expected one rectangle [x, y, w, h, theta], got {g.shape[0]}")
    g = check_grasps(g, "grasp")[0]
    z = check_depth(depth)
    fx, fy, cx, cy = check_K(K)
    pregrasp_m = check_float(pregrasp_m, "pregrasp_m")
    table_margin_m = check_float(table_margin_m, "table_margin_m", low=0)
    smooth_px = check_int(smooth_px, "smooth_px", low=1)
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != z.shape + (3,):
            raise ValueError(f"normals: expected shape {z.shape + (3,)} to match depth, got {normals.shape}")

    intr = (fx, fy, cx, cy)
    box, P, keep = _region_points(g, z, intr, K, plane, exclude_table, table_margin_m)
    n_points = int(keep.sum())
    approach = _approach(g, z, intr, box, keep, normals, smooth_px)

    x, y, w, _, t = g
    depth_m = float(np.median(P[keep][:, 2]))
    position = np.array([(x - cx) * depth_m / fx, (y - cy) * depth_m / fy, depth_m])
    # the fronto-parallel direction whose image is d = (cos t, -sin t), per unit of depth
    r = np.array([np.cos(t) / fx, -np.sin(t) / fy, 0.0])
    # directions whose image at the grasp point runs along d span (position, r); of those, the one
    # at right angles to the approach is the intersection line of the two planes
    closing = np.cross(approach, np.cross(position, r))
    length = np.linalg.norm(closing)
    if not length > 1e-12:
        raise ValueError("grasp: the approach is edge-on to the opening direction; no closing axis")
    closing /= length
    if closing @ r < 0:
        closing = -closing
    opening_m = float(w * depth_m * np.linalg.norm(r))
    pose = _frame(closing, approach, position)
    pre = pose.copy()
    pre[:3, 3] = position - pregrasp_m * approach
    return GraspPose(position=position, approach=approach, closing=closing, opening_m=opening_m, pose=pose,
                     pregrasp=pre, n_points=n_points)


def _region_points(g: np.ndarray, z: np.ndarray, intr: tuple[float, float, float, float], K, plane,
                   exclude_table: bool, table_margin_m: float) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray]:
    """(box, P, keep): the region's bounding box, its float64 point map, and the region's valid points
    off the table (the plane fitted to the whole depth when None); ValueError when none is left."""
    box, mask = _region(g, z.shape)
    P = backproject(z[box], _crop_K(*intr, box)).astype(np.float64)
    keep = mask & np.isfinite(P[..., 2])
    if exclude_table:
        if plane is None:
            plane, _ = fit_plane_ransac(backproject(z, K), threshold_m=table_margin_m if table_margin_m > 0 else 0.01)
        check_plane(plane)  # the rule; the unit scaling below is this function's own, as it always was
        plane = np.asarray(plane, dtype=np.float64)
        plane = plane / np.linalg.norm(plane[:3])
        with np.errstate(invalid="ignore"):
            keep &= np.abs(P @ plane[:3] + plane[3]) >= table_margin_m
    if not keep.any():
        raise ValueError(f"grasp: no valid depth points off the table in the central third of the rectangle "
                         f"centred at ({g[0]:g}, {g[1]:g})")
    return box, P, keep


def _approach(g: np.ndarray, z: np.ndarray, intr: tuple[float, float, float, float], box: tuple[slice, slice],
              keep: np.ndarray, normals, smooth_px: int) -> np.ndarray:
    """(3,) unit approach: minus the mean surface normal of the region's kept points."""
    if normals is not None:
        nrm = _finite_rows(normals[box][keep])
    else:
        # the window is kept no wider than the region (half-width w/6 along the opening): a part
        # narrower than it (a pen seen from 0.8 m is 4 px wide) would mix in its side walls' normals;
        # where the region still has no normal at that width, narrow the window further
        start = int(min(smooth_px, max(1, np.floor(g[2] / 6.0))))
        for radius in range(start, 0, -1):
            nrm = _finite_rows(_normals_around(z, intr, box, radius)[keep])
            if len(nrm):
                break
    if len(nrm) == 0:
        raise ValueError(f"grasp: no valid surface normal in the central third of the rectangle centred at "
                         f"({g[0]:g}, {g[1]:g}) (depth edges or holes everywhere there)")
    mean = nrm.astype(np.float64).mean(axis=0)
    if not np.linalg.norm(mean) > 0:
        raise ValueError("grasp: the surface normals in the region cancel out; no approach direction")
    return -mean / np.linalg.norm(mean)


def _crop_K(fx: float, fy: float, cx: float, cy: float, box: tuple[slice, slice]) -> np.ndarray:
    """The intrinsics of the crop ``box`` of an image: the principal point moves with the corner."""
    return np.array([[fx, 0.0, cx - box[1].start], [0.0, fy, cy - box[0].start], [0.0, 0.0, 1.0]])


def _finite_rows(a: np.ndarray) -> np.ndarray:
    """The rows of (N, 3) ``a`` with no NaN."""
    return a[np.all(np.isfinite(a), axis=1)]


def _normals_around(z: np.ndarray, intr: tuple[float, float, float, float], box: tuple[slice, slice],
                    smooth_px: int) -> np.ndarray:
    """surface_normals of the crop ``box``, computed on the crop widened by enough pixels that they
    equal the whole image's there."""
    pad = max(smooth_px, 1) + 10  # the fit window, then the fill radius (surface_normals' fill_px)
    H, W = z.shape
    v0, v1 = max(box[0].start - pad, 0), min(box[0].stop + pad, H)
    u0, u1 = max(box[1].start - pad, 0), min(box[1].stop + pad, W)
    wide = (slice(v0, v1), slice(u0, u1))
    n = surface_normals(z[wide], _crop_K(*intr, wide), smooth_px=smooth_px)
    return n[box[0].start - v0: box[0].stop - v0, box[1].start - u0: box[1].stop - u0]
