"""Trivial grasp predictors: the floor that every real detector must beat.

:class:`MaskCentreBaseline` puts one grasp at the centre of each object's mask,
with the dataset's mean grasp size and a fixed angle.  It knows where the
objects are (it reads the masks) but nothing about their shape, so its score
under the rectangle metric shows how much of that metric a detector gets for
free.

:class:`MaskPCABaseline` ('mask_pca') adds the mask's shape: at the mask's
centroid it closes along the mask's minor axis (principal component
analysis of the mask's pixel coordinates), opening as wide as the mask's
extent along that axis plus a margin.  It is GraspLab's rule, not a
paper's: a trivial geometric grasp that dense labels (Jacquard's) often
reward, so a learned detector is only interesting if it beats it clearly.
Both take the sample's ground-truth ``objects`` masks; MaskPCABaseline falls
back to ``segmentation.segment_objects`` when a sample has none (a real
Cornell image).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from course_lib.grasp import as_grasps, normalize_angle

__all__ = ["mean_grasp_size", "mask_axes", "MaskCentreBaseline", "MaskPCABaseline"]


def mean_grasp_size(samples) -> tuple[float, float]:
    """Mean opening w and jaw size h (pixels) over all positive grasps of some samples.

    samples: an iterable of sample dicts with ``grasps`` ((M, 5) arrays), e.g. a
    dataset.  Returns ``(w, h)`` floats.  Raises ValueError when there are no grasps.

    >>> mean_grasp_size([{"grasps": np.array([[0, 0, 10, 4, 0], [0, 0, 20, 6, 1]])}])
    (15.0, 5.0)
    """
    total = np.zeros(2)
    count = 0
    for i, s in enumerate(samples):
        if "grasps" not in s:
            raise ValueError(f"samples: sample {i} has no 'grasps'")
        g = as_grasps(s["grasps"], f"samples[{i}]['grasps']")
        total += g[:, 2:4].sum(axis=0)
        count += g.shape[0]
    if count == 0:
        raise ValueError("samples: no grasps found, so there is no mean size")
    w, h = total / count
    return float(w), float(h)


class MaskCentreBaseline:
    """One grasp at the centroid of each object mask, of a fixed size and angle.

    w, h: the opening and jaw size in pixels (see :func:`mean_grasp_size`).
    theta: the angle in radians (default 0: opening along the image x axis).

    ``predict(sample)`` returns (K, 6) ``[x, y, w, h, theta, score]``, one row
    per object with a non-empty mask, where the score is the mask's share of
    the image area, so the largest object comes first.

    >>> m = np.zeros((10, 10), bool); m[2:5, 4:7] = True
    >>> MaskCentreBaseline(8.0, 3.0).predict({"objects": [{"id": 1, "class": "box", "mask": m}]})
    array([[5.  , 3.  , 8.  , 3.  , 0.  , 0.09]])
    """

    def __init__(self, w: float, h: float, theta: float = 0.0):
        for name, v in (("w", w), ("h", h)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: expected a positive size in pixels, got {v!r}")
        if not np.isfinite(theta):
            raise ValueError(f"theta: expected a finite angle in radians, got {theta!r}")
        self.w = float(w)
        self.h = float(h)
        self.theta = float(normalize_angle(theta))

    def __repr__(self) -> str:
        return f"MaskCentreBaseline(w={self.w:.2f}, h={self.h:.2f}, theta={self.theta:.3f})"

    @classmethod
    def from_samples(cls, samples, theta: float = 0.0) -> "MaskCentreBaseline":
        """The baseline with the mean grasp size of ``samples`` (see :func:`mean_grasp_size`)."""
        w, h = mean_grasp_size(samples)
        return cls(w, h, theta)

    def predict(self, sample: dict) -> np.ndarray:
        """(K, 6) scored grasps, best (largest object) first; (0, 6) when there are no objects."""
        if "objects" not in sample:
            raise ValueError("sample: has no 'objects' (the baseline needs object masks)")
        rows = []
        for j, obj in enumerate(sample["objects"]):
            mask = np.asarray(obj.get("mask"))
            if mask.ndim != 2:
                raise ValueError(f"sample: objects[{j}]['mask'] must be an (H, W) mask, got shape {mask.shape}")
            ys, xs = np.nonzero(mask)
            if xs.size:
                rows.append([xs.mean(), ys.mean(), self.w, self.h, self.theta, xs.size / mask.size])
        if not rows:
            return np.zeros((0, 6))
        out = np.array(rows, dtype=np.float64)
        return out[np.argsort(-out[:, 5], kind="stable")]

    def save(self, path, overwrite: bool = False) -> Path:
        """Write the parameters as a checkpoint that :meth:`from_checkpoint` reads (needs torch)."""
        from course_lib.train import write_state

        return write_state(path, {"kind": "MaskCentreBaseline", "w": self.w, "h": self.h, "theta": self.theta},
                           overwrite=overwrite)

    @classmethod
    def from_checkpoint(cls, path) -> "MaskCentreBaseline":
        """Load a checkpoint written by :meth:`save` (``course_lib.train.read_state``: weights_only, integrity
        and finiteness checked); ValueError naming the file for anything else, a missing or non-numeric
        value, or a size that is not positive."""
        from course_lib.train import read_state

        path = Path(path)
        state = read_state(path)
        if not isinstance(state, dict) or state.get("kind") != "MaskCentreBaseline":
            raise ValueError(f"{path}: not a MaskCentreBaseline checkpoint")
        missing = [k for k in ("w", "h", "theta") if k not in state]
        if missing:
            raise ValueError(f"{path}: missing key(s) {missing}")
        values = {}
        for k in ("w", "h", "theta"):
            v = state[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{path}: {k}: expected a number, got {type(v).__name__}")
            values[k] = float(v)
        try:
            return cls(values["w"], values["h"], values["theta"])
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None


def mask_axes(mask) -> tuple[np.ndarray, float, float, float]:
    """Centroid and principal axes of a mask: ``(centre (x, y), theta_minor, minor_extent, major_extent)``.

    mask: (H, W) bool, not empty.  The axes are the eigenvectors of the
    covariance of the mask's pixel coordinates (x right, y down);
    ``theta_minor`` is the minor axis's angle in the grasp convention
    (counter-clockwise on screen, ``atan2(-dy, dx)``, in [-pi/2, pi/2)).
    An extent is the spread of the pixel centres' projections on that axis
    plus one pixel (a pixel's own width), in pixels.  ValueError for an empty
    or non-2-D mask.

    >>> m = np.zeros((20, 20), bool); m[8:12, 2:18] = True     # 16 wide, 4 tall
    >>> c, t, minor, major = mask_axes(m)
    >>> c.tolist(), round(abs(t), 4), minor, major
    ([9.5, 9.5], 1.5708, 4.0, 16.0)
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask: expected an (H, W) mask, got shape {mask.shape}")
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise ValueError("mask: is empty")
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    centre = pts.mean(axis=0)
    d = pts - centre
    cov = d.T @ d / len(pts)
    vals, vecs = np.linalg.eigh(cov)  # ascending: vecs[:, 0] is the minor axis
    minor, major = vecs[:, 0], vecs[:, 1]
    theta = float(normalize_angle(np.arctan2(-minor[1], minor[0])))
    span = lambda a: float(np.ptp(d @ a) + 1.0)  # noqa: E731
    return centre, theta, span(minor), span(major)


class MaskPCABaseline:
    """At each object mask's centroid, a grasp closing along the mask's minor axis (GraspLab's rule).

    For each mask (:func:`mask_axes`): the centre is the centroid; the
    opening direction is the minor axis, so ``theta`` is its angle; the
    opening ``w = minor_extent * (1 + margin)`` (default margin 0.2: the
    jaws open a fifth wider than the object, as labels leave room around
    it; ``w`` is at least ``min_w_px``); the jaw size ``h`` is fixed (the
    dataset's mean, :meth:`from_samples`) or, when ``h`` is None,
    ``h_fraction * w``.

    Masks: the sample's ``objects`` (ground truth) where it has any
    non-empty one; else ``segment_objects(rgb, depth, K, seed=0)``'s
    graspable segments (all segments when none is graspable).
    ``predict(sample)`` returns (N, 6) ``[x, y, w, h, theta, score]``, one row
    per mask, the score being the mask's share of the image, largest first.

    >>> m = np.zeros((20, 20), bool); m[8:12, 2:18] = True
    >>> MaskPCABaseline(h=3.0).predict({"objects": [{"id": 1, "class": "bar", "mask": m}]}).round(3)
    array([[ 9.5  ,  9.5  ,  4.8  ,  3.   , -1.571,  0.16 ]])
    """

    def __init__(self, h: float | None = None, h_fraction: float = 0.5, margin: float = 0.2, min_w_px: float = 2.0):
        if h is not None and (not np.isfinite(h) or h <= 0):
            raise ValueError(f"h: expected a positive jaw size in pixels or None, got {h!r}")
        for name, v, low in (("h_fraction", h_fraction, 0.0), ("min_w_px", min_w_px, 0.0)):
            if not np.isfinite(v) or v <= low:
                raise ValueError(f"{name}: expected a number > {low}, got {v!r}")
        if not np.isfinite(margin) or margin < 0:
            raise ValueError(f"margin: expected a share >= 0, got {margin!r}")
        self.h = None if h is None else float(h)
        self.h_fraction = float(h_fraction)
        self.margin = float(margin)
        self.min_w_px = float(min_w_px)

    def __repr__(self) -> str:
        h = f"{self.h:.2f}" if self.h is not None else f"{self.h_fraction:g} * w"
        return f"MaskPCABaseline(h={h}, margin={self.margin:g})"

    @classmethod
    def from_samples(cls, samples, margin: float = 0.2) -> "MaskPCABaseline":
        """The baseline whose jaw size h is the mean h of ``samples``' positive grasps (:func:`mean_grasp_size`)."""
        _, h = mean_grasp_size(samples)
        return cls(h=h, margin=margin)

    def masks(self, sample: dict) -> list[np.ndarray]:
        """The masks predict uses: ground-truth objects' where present, else segment_objects' (see the class)."""
        if not isinstance(sample, dict):
            raise ValueError(f"sample: expected a dict, got {type(sample).__name__}")
        out = []
        for j, obj in enumerate(sample.get("objects", []) or []):
            mask = np.asarray(obj.get("mask"))
            if mask.ndim != 2:
                raise ValueError(f"sample: objects[{j}]['mask'] must be an (H, W) mask, got shape {mask.shape}")
            if mask.any():
                out.append(mask.astype(bool))
        if out:
            return out
        missing = [k for k in ("rgb", "depth", "K") if k not in sample]
        if missing:
            raise ValueError(f"sample: has no object masks and no {missing} to segment objects from")
        from course_lib.segmentation import segment_objects

        segs = segment_objects(sample["rgb"], sample["depth"], sample["K"], seed=0)
        keep = [s for s in segs if getattr(s, "graspable", True)] or list(segs)
        return [np.asarray(s.mask, bool) for s in keep if np.asarray(s.mask).any()]

    def predict(self, sample: dict) -> np.ndarray:
        """(N, 6) scored grasps, best (largest mask) first; (0, 6) when there are no masks."""
        rows = []
        for mask in self.masks(sample):
            centre, theta, minor, _ = mask_axes(mask)
            w = max(minor * (1.0 + self.margin), self.min_w_px)
            h = self.h if self.h is not None else self.h_fraction * w
            rows.append([centre[0], centre[1], w, h, theta, mask.sum() / mask.size])
        if not rows:
            return np.zeros((0, 6))
        out = np.array(rows, dtype=np.float64)
        return out[np.argsort(-out[:, 5], kind="stable")]

    def save(self, path, overwrite: bool = False) -> Path:
        """Write the parameters as a checkpoint that :meth:`from_checkpoint` reads (needs torch); h None is stored as 0."""
        from course_lib.train import write_state

        return write_state(path, {"kind": "MaskPCABaseline", "h": self.h or 0.0, "h_fraction": self.h_fraction,
                                  "margin": self.margin, "min_w_px": self.min_w_px}, overwrite=overwrite)

    @classmethod
    def from_checkpoint(cls, path) -> "MaskPCABaseline":
        """Load a checkpoint written by :meth:`save` (``course_lib.train.read_state``: weights_only, integrity
        and finiteness checked); ValueError naming the file for anything else, a missing or non-numeric value,
        or a value out of range.  h = 0 means None (h = h_fraction * w)."""
        from course_lib.train import read_state

        path = Path(path)
        state = read_state(path)
        if not isinstance(state, dict) or state.get("kind") != "MaskPCABaseline":
            raise ValueError(f"{path}: not a MaskPCABaseline checkpoint")
        keys = ("h", "h_fraction", "margin", "min_w_px")
        missing = [k for k in keys if k not in state]
        if missing:
            raise ValueError(f"{path}: missing key(s) {missing}")
        values = {}
        for k in keys:
            v = state[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{path}: {k}: expected a number, got {type(v).__name__}")
            values[k] = float(v)
        try:
            return cls(h=values["h"] or None, h_fraction=values["h_fraction"], margin=values["margin"],
                       min_w_px=values["min_w_px"])
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
