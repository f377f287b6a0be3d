"""Cornell grasp-rectangle corner files (``pcdXXXXcpos.txt`` / ``cneg.txt``): read and write.

Four lines of ``x y`` (pixels) per rectangle, p0 -> p1 the opening edge
(DESIGN's convention).  ``course_lib.datasets.cornell`` re-exports both
functions; the sample reader and writer there use them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from course_lib.datasets import _fileio as _io
from course_lib.grasp import as_grasps, to_corners

__all__ = ["load_rects", "save_rects"]


def load_rects(path: os.PathLike | str, one_based: bool = False) -> np.ndarray:
    """Grasp rectangles from a Cornell corner file (``pcdXXXXcpos.txt`` / ``cneg.txt``).

    path: a text file of 4 lines ``x y`` (pixels) per rectangle, p0 -> p1 the
    opening edge; blank lines are ignored.  Rectangles of either winding are
    read correctly.  one_based: subtract 1 from every coordinate (for files
    written with 1-based pixel indices).

    Returns (N, 5) float64 ``[x, y, w, h, theta]`` (see ``course_lib.grasp``);
    an empty file gives (0, 5).  Each rectangle is sanity-checked
    (``_fileio.rects_from_corners``; GraspLab's rule, the dataset states none):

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
    return _io.rects_from_corners(path, corners, lines[::4])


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
