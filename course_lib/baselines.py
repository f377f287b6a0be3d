"""Trivial grasp predictors: the floor that every real detector must beat.

:class:`MaskCentreBaseline` puts one grasp at the centre of each object's mask,
with the dataset's mean grasp size and a fixed angle.  It knows where the
objects are (it reads the masks) but nothing about their shape, so its score
under the rectangle metric shows how much of that metric a detector gets for
free.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from course_lib.grasp import as_grasps, normalize_angle

__all__ = ["mean_grasp_size", "MaskCentreBaseline"]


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
