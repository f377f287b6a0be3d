"""Grasp rectangles: the 5-D form ``[x, y, w, h, theta]`` and its four corners.

Convention (see docs/conventions.md):

* ``x, y``: the centre in pixels, x to the right, y down.
* ``w``: the gripper opening, measured along the closing direction.
* ``h``: the jaw (plate) size.
* ``theta``: the angle of the opening direction in radians, counter-clockwise
  as seen on screen, ``theta = atan2(-(y1 - y0), x1 - x0)`` for the opening
  edge p0 -> p1, normalised to [-pi/2, pi/2).

Corner order: p0 -> p1 is an opening edge (length w, direction theta),
p1 -> p2 a jaw edge (length h), then p3.  On screen, with theta = 0, the
corners are p0 top-left, p1 top-right, p2 bottom-right, p3 bottom-left.
"""

from __future__ import annotations

import numpy as np

__all__ = ["normalize_angle", "to_corners", "from_corners", "as_grasps"]


def normalize_angle(theta):
    """Map angles (radians) onto [-pi/2, pi/2), where a grasp and its pi-turn meet.

    A grasp is symmetric under theta + pi, so angles are kept modulo pi.

    >>> float(normalize_angle(np.pi / 2))
    -1.5707963267948966
    >>> float(normalize_angle(3 * np.pi / 4))
    -0.7853981633974483

    The result is always strictly below pi/2.  For an input a hair below
    the cut (-pi/2 less one ulp) ``np.mod`` rounds up to exactly pi, which
    would give pi/2; the guard folds that onto -pi/2, the same grasp angle:

    >>> float(normalize_angle(np.nextafter(-np.pi / 2, -np.inf)))
    -1.5707963267948966
    """
    theta = np.asarray(theta, dtype=np.float64)
    out = np.mod(theta + np.pi / 2, np.pi) - np.pi / 2
    # mod can return exactly pi for inputs a hair below a multiple of pi
    return np.where(out >= np.pi / 2, out - np.pi, out)


def as_grasps(g, name: str = "g", width: int = 5) -> np.ndarray:
    """Check and convert an array of grasps to (N, width) float64.

    A single grasp of shape (5,) becomes (1, 5).  Raises ValueError naming
    the argument when the shape is wrong, an entry is not a real number
    (complex numbers, dicts, strings that are not numbers, ragged lists) or
    a value is not finite.

    >>> as_grasps([1, 2, 3, 4, 0.5])
    array([[1. , 2. , 3. , 4. , 0.5]])
    >>> as_grasps([[1j, 0, 1, 1, 0]], "pred")
    Traceback (most recent call last):
    ...
    ValueError: pred: expected an (N, 5) array of real numbers [x, y, w, h, theta] (complex values)
    """
    try:
        raw = g if isinstance(g, np.ndarray) else np.asarray(g)
        if raw.dtype.kind == "c":  # a cast to float would drop the imaginary part without a word
            raise TypeError("complex values")
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected an (N, {width}) array of real numbers [x, y, w, h, theta] ({err})") from None
    if arr.ndim == 1 and arr.shape[0] >= width:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] < width:
        raise ValueError(f"{name}: expected an (N, {width}) array of grasps [x, y, w, h, theta], got shape {np.shape(g)}")
    if arr.size and not np.all(np.isfinite(arr[:, :width])):
        raise ValueError(f"{name}: grasps contain NaN or inf")
    return arr


def to_corners(g) -> np.ndarray:
    """Corners of grasp rectangles.

    g: (N, 5) ``[x, y, w, h, theta]`` in pixels and radians (extra columns,
    such as a score, are ignored).  Returns (N, 4, 2) float64 ``(x, y)``
    corners in the order p0, p1, p2, p3, where p0 -> p1 is the opening edge.

    >>> to_corners(np.array([[10, 20, 4, 2, 0.0]]))[0]
    array([[ 8., 19.],
           [12., 19.],
           [12., 21.],
           [ 8., 21.]])
    """
    g = as_grasps(g)
    x, y, w, h, t = (g[:, i] for i in range(5))
    # opening direction on screen (y down): theta counter-clockwise on screen
    d = np.stack([np.cos(t), -np.sin(t)], axis=-1)
    # jaw direction: d turned by +90 deg on screen (clockwise in y-down maths)
    n = np.stack([np.sin(t), np.cos(t)], axis=-1)
    c = np.stack([x, y], axis=-1)
    hw = (w / 2)[:, None] * d
    hh = (h / 2)[:, None] * n
    return np.stack([c - hw - hh, c + hw - hh, c + hw + hh, c - hw + hh], axis=1)


def from_corners(c) -> np.ndarray:
    """Grasp rectangles ``[x, y, w, h, theta]`` from corners.

    c: (N, 4, 2) ``(x, y)`` corners in pixels, p0 -> p1 the opening edge.
    The winding may be either way.  w = |p1 - p0|, h = |p2 - p1|, the centre
    is the mean of the corners and theta = atan2(-(y1 - y0), x1 - x0),
    normalised to [-pi/2, pi/2).  Returns (N, 5) float64.

    >>> from_corners(np.array([[[8, 19], [12, 19], [12, 21], [8, 21]]]))
    array([[10., 20.,  4.,  2.,  0.]])
    """
    c = np.asarray(c, dtype=np.float64)
    if c.ndim == 2 and c.shape == (4, 2):
        c = c[None]
    if c.ndim != 3 or c.shape[1:] != (4, 2):
        raise ValueError(f"c: expected an (N, 4, 2) array of corners, got shape {np.shape(c)}")
    if c.size and not np.all(np.isfinite(c)):
        raise ValueError("c: corners contain NaN or inf")
    p0, p1, p2 = c[:, 0], c[:, 1], c[:, 2]
    centre = c.mean(axis=1)
    e = p1 - p0
    w = np.hypot(e[:, 0], e[:, 1])
    f = p2 - p1
    h = np.hypot(f[:, 0], f[:, 1])
    theta = normalize_angle(np.arctan2(-e[:, 1], e[:, 0]))
    return np.stack([centre[:, 0], centre[:, 1], w, h, theta], axis=-1)
