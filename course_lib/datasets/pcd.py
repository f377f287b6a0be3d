"""Cornell's Kinect point clouds (PCD v.7 ascii, ``pcdXXXX.txt``) read as a depth image.

The reader behind ``cornell.depth_from_pcd`` and ``cornell.load_sample``
(when a sample has no ``pcdXXXXd.tiff``): the header is checked line by
line, each point's Euclidean range lands on the pixel its ``index`` names,
and the holes are inpainted as GG-CNN's ``generate_cornell_depth`` does.
Every error names the file and line.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io

__all__ = ["CORNELL_SHAPE", "depth_from_pcd", "depth_and_missing_from_pcd", "read_pcd_header", "inpaint_holes"]

CORNELL_SHAPE = (480, 640)  # (H, W) of the Cornell images: the Kinect v1 frame the point indices are pixels of
PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


def read_pcd_header(path: Path) -> tuple[dict[str, int], int, int | None]:
    """Columns of the PCD fields, the number of header lines, and POINTS (or None)."""
    header: dict[str, tuple[list[str], int]] = {}
    n_lines = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            key, *vals = text.split()
            if key.upper() not in PCD_KEYS:
                raise ValueError(
                    f"{path}, line {lineno}: {key!r} is not a PCD header keyword ({', '.join(PCD_KEYS)}) "
                    "and no DATA line came before it"
                )
            header[key.upper()] = (vals, lineno)
            if key.upper() == "DATA":
                n_lines = lineno
                break
    if "DATA" not in header:
        raise ValueError(f"{path}: no 'DATA ascii' line; not a PCD file")
    data, data_line = header["DATA"]
    if [v.lower() for v in data] != ["ascii"]:
        raise ValueError(f"{path}, line {data_line}: only 'DATA ascii' point clouds are supported, got {' '.join(data)!r}")
    if "FIELDS" not in header:
        raise ValueError(f"{path}: the PCD header has no FIELDS line")
    fields, fields_line = header["FIELDS"]
    counts = [1] * len(fields)
    if "COUNT" in header:
        vals, lineno = header["COUNT"]
        try:
            counts = [int(v) for v in vals]
        except ValueError:
            raise ValueError(f"{path}, line {lineno}: COUNT must be integers, got {' '.join(vals)!r}") from None
        if len(counts) != len(fields) or min(counts, default=1) < 1:
            raise ValueError(f"{path}, line {lineno}: COUNT needs one positive integer per field ({len(fields)})")
    for key in ("SIZE", "TYPE"):
        if key in header and len(header[key][0]) != len(fields):
            raise ValueError(f"{path}, line {header[key][1]}: {key} has {len(header[key][0])} entries for {len(fields)} fields")
    points = None
    if "POINTS" in header:
        vals, lineno = header["POINTS"]
        if len(vals) != 1 or not vals[0].isdigit():
            raise ValueError(f"{path}, line {lineno}: POINTS must be one non-negative integer, got {' '.join(vals)!r}")
        points = int(vals[0])
    columns, col = {}, 0
    for name, count in zip(fields, counts):
        columns[name.lower()] = col
        col += count
    missing = [f for f in ("x", "y", "z", "index") if f not in columns]
    if missing:
        raise ValueError(f"{path}, line {fields_line}: FIELDS lacks {missing}; need x y z ... index")
    columns["_total"] = col
    return columns, n_lines, points


def inpaint_holes(depth: np.ndarray) -> np.ndarray:
    """Fill 0.0 pixels of a float32 depth image by Navier-Stokes inpainting.

    The GG-CNN recipe: pad one pixel (reflected) so that holes on the border
    have neighbours, scale into [0, 1] (cv2.inpaint takes float32 only in a
    bounded range), inpaint with radius 1 (cv2.INPAINT_NS), then unpad and
    scale back.  Known pixels are kept exactly.
    """
    holes = depth == 0
    if not holes.any() or holes.all():
        return depth
    padded = cv2.copyMakeBorder(depth, 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = (padded == 0).astype(np.uint8)
    scale = float(np.abs(padded).max())
    filled = cv2.inpaint((padded / scale).astype(np.float32), mask, 1, cv2.INPAINT_NS)
    out = (filled[1:-1, 1:-1] * scale).astype(np.float32)
    out[~holes] = depth[~holes]
    return out


def depth_from_pcd(path: os.PathLike | str, shape: tuple[int, int] = CORNELL_SHAPE, inpaint: bool = True) -> np.ndarray:
    """(H, W) float32 depth in metres from a Cornell point cloud ``pcdXXXX.txt``.

    The file is PCD v.7 ascii: header lines (``FIELDS x y z rgb index``,
    ``COUNT``, ``POINTS``, ..., ``DATA ascii``), then one point a line, x y z
    in millimetres.  Point ``index`` lands on pixel (row, col) =
    (index // W, index % W), and its value is the Euclidean range
    sqrt(x^2 + y^2 + z^2) / 1000 (metres), as GG-CNN makes Cornell depth, so
    it is a range, not a z-depth.  If an index repeats, the last point wins.
    Pixels with no point are 0.0, and with ``inpaint`` (the default, as in
    GG-CNN) they are filled by ``cv2.inpaint`` (Navier-Stokes, radius 1) on
    the image scaled into [0, 1]; measured pixels keep their values.

    A point with a NaN or inf coordinate is a missing reading (its pixel
    stays a hole, counted by ``cornell.load_sample`` in ``meta['depth_missing']``).

    Raises ValueError naming the file and line for a bad header (no FIELDS,
    no x y z index, DATA not ascii, an unknown keyword), a data line with the
    wrong number of fields, an index that is not an integer in [0, H*W), a
    point whose range is over 10 m (``checks.MAX_DEPTH_M``: the file is
    corrupt or not in millimetres), and a point count that differs from POINTS.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "pcd0000.txt"
    >>> _ = p.write_text("FIELDS x y z rgb index\\nPOINTS 2\\nDATA ascii\\n"
    ...                  "0 0 500 0 0\\n300 0 400 0 3\\n")
    >>> depth_from_pcd(p, shape=(2, 2), inpaint=False)
    array([[0.5, 0. ],
           [0. , 0.5]], dtype=float32)
    """
    return depth_and_missing_from_pcd(path, shape, inpaint)[0]


def depth_and_missing_from_pcd(path, shape, inpaint: bool, shape_of: Path | None = None) -> tuple[np.ndarray, int]:
    """``depth_from_pcd`` and the number of its pixels that had no valid point (before inpainting).

    shape_of: the image whose size ``shape`` is, named in the error for an index outside it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        shape = tuple(int(s) for s in shape)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"shape: expected (H, W) with positive sizes, got {shape!r}") from None
    if len(shape) != 2 or min(shape) < 1 or shape[0] * shape[1] > checks.MAX_SENSOR_SIDE**2:
        raise ValueError(f"shape: expected (H, W) with positive sizes, got {shape}")
    columns, skip, points = read_pcd_header(path)
    data = _io.load_table(path, columns["_total"], np.float64, skip=skip)
    if points is not None and len(data) != points:
        raise ValueError(f"{path}: the header says POINTS {points} but there are {len(data)} data lines")
    index = data[:, columns["index"]]
    bad = ~np.isfinite(index) | (index != np.round(index)) | (index < 0) | (index >= shape[0] * shape[1])
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(
            f"{path}, line {_io.data_line_number(path, row, skip)}: index {float(index[row]):g} is not a pixel of a "
            f"{shape[0]} x {shape[1]} image" + ("" if shape_of is None else f" (the size of {shape_of})")
        )
    xyz = data[:, [columns["x"], columns["y"], columns["z"]]]
    valid = np.all(np.isfinite(xyz), axis=1)
    limit_mm = checks.MAX_DEPTH_M * 1000.0
    far = valid & np.any(np.abs(xyz) > limit_mm, axis=1)  # checked before squaring, which could overflow
    rng = np.zeros(len(xyz))
    rng[valid & ~far] = np.sqrt(np.sum(xyz[valid & ~far] ** 2, axis=1)) / 1000.0
    far |= rng > checks.MAX_DEPTH_M
    if far.any():
        row = int(np.argmax(far))
        raise ValueError(
            f"{path}, line {_io.data_line_number(path, row, skip)}: the point {xyz[row].tolist()} mm is more than "
            f"{checks.MAX_DEPTH_M:g} m away (the plausible range is 0-{checks.MAX_DEPTH_M:g} m; x y z are in mm)"
        )
    depth = np.zeros(shape[0] * shape[1], dtype=np.float32)
    depth[index.astype(np.int64)] = rng.astype(np.float32)
    depth = depth.reshape(shape)
    n_missing = int(np.count_nonzero(depth == 0))
    return (inpaint_holes(depth) if inpaint else depth), n_missing
