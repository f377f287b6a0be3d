"""Cornell's Kinect point clouds (PCD v.7 ascii, ``pcdXXXX.txt``) read as a depth image.

The reader behind ``cornell.depth_from_pcd`` and ``cornell.load_sample``
(which reads depth from the point cloud whenever a sample has one): the
header is checked line by line, each point's camera Z (or, with
``value='range'``, its Euclidean range, which is what GG-CNN's
``generate_cornell_depth`` writes into ``pcdXXXXd.tiff``) lands on the pixel
its ``index`` names, and the holes are inpainted as GG-CNN does.  Since the
points are x, y, z in the camera frame at known pixels, the intrinsics can
be recovered too: ``fit_intrinsics`` solves u = fx x / z + cx and
v = fy y / z + cy by least squares.  Every error names the file and line.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io

__all__ = ["CORNELL_SHAPE", "PCD_VALUES", "depth_from_pcd", "depth_and_missing_from_pcd", "read_pcd", "fit_intrinsics",
           "read_pcd_header", "inpaint_holes"]

CORNELL_SHAPE = (480, 640)  # (H, W) of the Cornell images: the Kinect v1 frame the point indices are pixels of
PCD_VALUES = ("z", "range")  # what depth_from_pcd puts on each pixel
MIN_FIT_POINTS = 10  # fewer valid points than this: no intrinsics are fitted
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


def depth_from_pcd(path: os.PathLike | str, shape: tuple[int, int] = CORNELL_SHAPE, inpaint: bool = True,
                   value: str = "z") -> np.ndarray:
    """(H, W) float32 depth in metres from a Cornell point cloud ``pcdXXXX.txt``.

    The file is PCD v.7 ascii: header lines (``FIELDS x y z rgb index``,
    ``COUNT``, ``POINTS``, ..., ``DATA ascii``), then one point a line, x y z
    in millimetres (camera frame, z along the optical axis).  Point
    ``index`` lands on pixel (row, col) = (index // W, index % W), and its
    value is, with ``value='z'`` (the default, the course's depth
    convention), the camera Z, z / 1000 metres; with ``value='range'``, the
    Euclidean range sqrt(x^2 + y^2 + z^2) / 1000, which is what GG-CNN's
    conversion writes into the ``pcdXXXXd.tiff`` files most Cornell copies
    carry (a range, not a Z).  If an index repeats, the last point wins.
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
           [0. , 0.4]], dtype=float32)
    >>> depth_from_pcd(p, shape=(2, 2), inpaint=False, value="range")
    array([[0.5, 0. ],
           [0. , 0.5]], dtype=float32)
    """
    return depth_and_missing_from_pcd(path, shape, inpaint, value=value)[0]


def depth_and_missing_from_pcd(path, shape, inpaint: bool, shape_of: Path | None = None,
                               value: str = "z") -> tuple[np.ndarray, int]:
    """``depth_from_pcd`` and the number of its pixels that had no valid point (before inpainting).

    shape_of: the image whose size ``shape`` is, named in the error for an index outside it.
    """
    index, xyz, shape = read_pcd(path, shape, shape_of)
    return depth_image(index, xyz, shape, inpaint, value)


def depth_image(index: np.ndarray, xyz: np.ndarray, shape, inpaint: bool, value: str = "z") -> tuple[np.ndarray, int]:
    """(depth (H, W) float32 metres, pixels without a valid point) from ``read_pcd``'s points."""
    checks.check_choice(value, "value", PCD_VALUES)
    valid = np.all(np.isfinite(xyz), axis=1)
    out = np.zeros(len(xyz))
    if value == "z":
        out[valid] = xyz[valid, 2] / 1000.0
    else:
        out[valid] = np.sqrt(np.sum(xyz[valid] ** 2, axis=1)) / 1000.0
    depth = np.zeros(shape[0] * shape[1], dtype=np.float32)
    depth[index.astype(np.int64)] = np.maximum(out, 0.0).astype(np.float32)
    depth = depth.reshape(shape)
    n_missing = int(np.count_nonzero(depth == 0))
    return (inpaint_holes(depth) if inpaint else depth), n_missing


def read_pcd(path, shape=CORNELL_SHAPE, shape_of: Path | None = None) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """The points of a Cornell PCD file: ``(index (N,) int64, xyz (N, 3) float64 mm, shape)``.

    A point with a NaN or inf coordinate is kept with its NaN (a missing
    reading).  Errors as ``depth_from_pcd``.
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
    xyz = np.where(valid[:, None], xyz, np.nan)
    return index.astype(np.int64), xyz, shape


def fit_intrinsics(index, xyz, shape) -> tuple[np.ndarray | None, float]:
    """Pinhole intrinsics recovered from points at known pixels: ``(K 3x3 or None, rms residual px)``.

    index: (N,) pixel indices (row = index // W, col = index % W) of
    points ``xyz`` (N, 3), in any unit, camera frame with z > 0 in front;
    shape: (H, W).  Least squares on u = fx x / z + cx and v = fy y / z + cy
    over the finite points with z > 0, each axis on its own.  Returns
    (None, nan) when there are fewer than ``MIN_FIT_POINTS`` points or x / z
    or y / z does not vary (the fit is then not defined).  The rms residual
    (pixels, over both axes) says how well a pinhole explains the cloud.

    >>> K = np.array([[500.0, 0, 30], [0, 510, 20], [0, 0, 1]])
    >>> v, u = np.mgrid[0:40, 0:60]; z = 1.0 + 0.01 * u
    >>> xyz = np.stack([(u - 30) * z / 500, (v - 20) * z / 510, z], -1).reshape(-1, 3)
    >>> Kf, rms = fit_intrinsics(np.arange(2400), xyz, (40, 60))
    >>> np.allclose(Kf, K), rms < 1e-9
    (True, True)
    """
    index = np.asarray(index, dtype=np.int64)
    xyz = np.asarray(xyz, dtype=np.float64)
    H, W = (int(s) for s in shape)
    ok = np.all(np.isfinite(xyz), axis=1) & (xyz[:, 2] > 0)
    if np.count_nonzero(ok) < MIN_FIT_POINTS:
        return None, float("nan")
    u = (index[ok] % W).astype(np.float64)
    v = (index[ok] // W).astype(np.float64)
    a = xyz[ok, 0] / xyz[ok, 2]
    b = xyz[ok, 1] / xyz[ok, 2]
    if np.ptp(a) <= 1e-12 or np.ptp(b) <= 1e-12:
        return None, float("nan")
    (fx, cx), *_ = np.linalg.lstsq(np.stack([a, np.ones_like(a)], 1), u, rcond=None)
    (fy, cy), *_ = np.linalg.lstsq(np.stack([b, np.ones_like(b)], 1), v, rcond=None)
    res = np.concatenate([fx * a + cx - u, fy * b + cy - v])
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return K, float(np.sqrt(np.mean(res ** 2)))
