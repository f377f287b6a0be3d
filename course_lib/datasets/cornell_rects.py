"""Grasp rectangles given by their corners: Cornell's corner files and the rule for any corners read from a file.

Cornell's ``pcdXXXXcpos.txt`` / ``cneg.txt`` hold four lines of ``x y``
(pixels) per rectangle, p0 -> p1 the opening edge (the convention of docs/conventions.md);
``course_lib.datasets.cornell`` re-exports ``load_rects`` and ``save_rects``.
``rects_from_corners`` is the sanity rule every corner file goes through
(these files, and NeuroGrasp's label lines in ``neurograsp.load_labels``).
"""

from __future__ import annotations

import os
from pathlib import Path

import warnings

import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io
from course_lib.grasp import as_grasps, from_corners, to_corners

__all__ = ["load_rects", "save_rects", "rects_from_corners", "RECT_ANGLE_TOL_DEG", "RECT_SIDE_TOL", "MIN_SIDE_PX"]


def load_rects(path: os.PathLike | str, one_based: bool = False) -> np.ndarray:
    """Grasp rectangles from a Cornell corner file (``pcdXXXXcpos.txt`` / ``cneg.txt``).

    path: a text file of 4 lines ``x y`` (pixels) per rectangle, p0 -> p1 the
    opening edge; blank lines are ignored.  Rectangles of either winding are
    read correctly.  one_based: subtract 1 from every coordinate (for files
    written with 1-based pixel indices).

    Returns (N, 5) float64 ``[x, y, w, h, theta]`` (see ``course_lib.grasp``);
    an empty file gives (0, 5).  Each rectangle is sanity-checked
    (``rects_from_corners``; GraspLab's rule, the dataset states none):

    * dropped, with one warning per file giving the counts: a rectangle with
      a NaN or inf corner (real files have such rows), or of zero size (a
      side under 0.01 px);
    * ValueError naming the file and the rectangle's first line: a corner
      beyond 1e6 px, or corners that are not a rectangle: a corner more than
      5 degrees from square, or opposite sides differing by more than 5 % of
      the longer or 1 px (whichever is more).

    A line that is not two numbers raises ValueError naming the file and
    line; so does a line count that is not a multiple of 4 (naming the file
    and the count).

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "pcd0000cpos.txt"
    >>> _ = p.write_text("8 19\\n12 19\\n12 21\\n8 21\\n")
    >>> load_rects(p)
    array([[10., 20.,  4.,  2.,  0.]])
    """
    values, lines = _io.read_float_rows(path, 2)
    if len(values) % 4:
        raise ValueError(
            f"{path}: {len(values)} corner lines is not a multiple of 4 (a rectangle is 4 lines of 'x y')"
        )
    corners = values.reshape(-1, 4, 2)
    if one_based:
        corners = corners - 1.0
    return rects_from_corners(path, corners, lines[::4])


def save_rects(path: os.PathLike | str, g, overwrite: bool = False) -> Path:
    """Write grasp rectangles as a Cornell corner file; returns the path.

    g: (N, 5) ``[x, y, w, h, theta]`` (extra columns such as a score are
    ignored; an empty array writes an empty file).  Each rectangle becomes 4
    lines ``x y`` with 3 decimals, p0 -> p1 the opening edge, so
    ``load_rects`` gives it back to 1e-3 px (theta modulo pi).  An existing
    file raises FileExistsError unless ``overwrite=True``.

    >>> import tempfile, pathlib
    >>> p = save_rects(pathlib.Path(tempfile.mkdtemp()) / "pcd0000cpos.txt", [[10, 20, 4, 2, 0]])
    >>> print(p.read_text(), end="")
    8.000 19.000
    12.000 19.000
    12.000 21.000
    8.000 21.000
    """
    path = Path(path)
    if np.asarray(g).size == 0:
        corners = np.zeros((0, 4, 2))
    else:
        corners = to_corners(as_grasps(g, "g"))
    _io.check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{x:.3f} {y:.3f}\n" for x, y in corners.reshape(-1, 2)), encoding="utf-8")
    return path


RECT_ANGLE_TOL_DEG = 5.0
"""How far (degrees) a corner of a labelled rectangle may be from 90 degrees."""

RECT_SIDE_TOL = (0.05, 1.0)
"""How much opposite sides of a labelled rectangle may differ: 5 % of the longer, or 1 px, whichever is more."""

MIN_SIDE_PX = 0.01
"""A rectangle with a side shorter than this (pixels) is zero-size: dropped and counted, like a NaN one."""


def rects_from_corners(path, corners: np.ndarray, first_lines: np.ndarray, per_line: int = 4) -> np.ndarray:
    """(N, 5) grasps ``[x, y, w, h, theta]`` from the (N, 4, 2) corners read from the file ``path``.

    The rule for every corner file (Cornell ``cpos``/``cneg``, NeuroGrasp
    labels), p0 -> p1 the opening edge, either winding:

    * a rectangle with a NaN or inf corner, or a zero-size one (a side under
      ``MIN_SIDE_PX`` = 0.01 px), is dropped; one UserWarning per file gives
      the counts (real Cornell files have NaN rows);
    * a corner beyond ``checks.MAX_PIXELS`` (1e6 px), or four corners that
      are not a rectangle (a corner more than ``RECT_ANGLE_TOL_DEG`` = 5
      degrees from square, or opposite sides differing by more than 5 % of
      the longer or 1 px, whichever is more) raise ValueError naming the
      file and the rectangle's first line: such a file is corrupt or its
      lines are out of step.

    first_lines: (N,) the 1-based line of each rectangle's first corner;
    per_line: corners per line (4 for NeuroGrasp's one-rectangle lines, where
    the line named is the rectangle's line).
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    n = len(corners)
    finite = np.all(np.isfinite(corners), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        huge = finite & np.any(np.abs(corners) > checks.MAX_PIXELS, axis=(1, 2))
    if huge.any():
        i = int(np.flatnonzero(huge)[0])
        raise ValueError(f"{path}, line {int(first_lines[i])}: a corner is beyond {checks.MAX_PIXELS:g} px: "
                         f"{corners[i].tolist()}")
    c = np.where(finite[:, None, None], corners, 0.0)
    edges = np.roll(c, -1, axis=1) - c  # e_k = p_{k+1} - p_k
    sides = np.hypot(edges[..., 0], edges[..., 1])  # (N, 4)
    zero = finite & (sides.min(axis=1) < MIN_SIDE_PX)
    keep = finite & ~zero
    if keep.any():
        e, s = edges[keep], sides[keep]
        cos = np.abs(np.sum(e * np.roll(e, -1, axis=1), axis=2)) / (s * np.roll(s, -1, axis=1))
        rel, px = RECT_SIDE_TOL
        diff = np.abs(s[:, :2] - s[:, 2:])
        allowed = np.maximum(rel * np.maximum(s[:, :2], s[:, 2:]), px)
        skew = np.any(cos > np.sin(np.radians(RECT_ANGLE_TOL_DEG)), axis=1) | np.any(diff > allowed, axis=1)
        if skew.any():
            j = int(np.flatnonzero(skew)[0])
            i = int(np.flatnonzero(keep)[j])
            angle = float(np.degrees(np.arcsin(min(1.0, cos[j].max()))))
            raise ValueError(
                f"{path}, line {int(first_lines[i])}: these four corners are not a rectangle (a corner is "
                f"{angle:.1f} deg off square; sides {np.round(s[j], 2).tolist()} px); the tolerance is "
                f"{RECT_ANGLE_TOL_DEG:g} deg and opposite sides within {rel:.0%} or {px:g} px"
            )
    dropped = n - int(keep.sum())
    if dropped:
        parts = []
        if (~finite).any():
            parts.append(f"{int((~finite).sum())} with NaN corners")
        if zero.any():
            parts.append(f"{int(zero.sum())} of zero size (a side under {MIN_SIDE_PX:g} px)")
        warnings.warn(f"{path}: dropped {dropped} of {n} rectangles: {' and '.join(parts)}", stacklevel=3)
    if not keep.any():
        return np.zeros((0, 5))
    return checks.check_grasps(from_corners(corners[keep]), name=str(path))
