"""File helpers shared by the dataset formats (private).

Images go through OpenCV (``cv2``): PNGs are lossless, 8-bit colour or
16-bit single channel, and float32 TIFFs are written LZW-compressed with the
floating-point predictor (lossless) and read back exactly.  OpenCV reads LZW
TIFFs without the optional ``imagecodecs`` package that tifffile needs for
them; tifffile is the fallback reader for what OpenCV cannot open.

Every reader raises FileNotFoundError naming a missing file and ValueError
naming a file it cannot use (and the line, for text files); every writer
refuses to replace an existing file unless ``overwrite=True``
(FileExistsError).  Arrays are checked with ``course_lib.checks``.

Depth read from a file follows one rule (``read_depth_tiff``): NaN and inf
are missing readings, set to 0.0 and counted (the loaders report the count
as ``meta['depth_missing']``); a finite value below 0 or above
``checks.MAX_DEPTH_M`` (10 m) means the file is corrupt or not in metres,
and raises ValueError naming the file and the plausible range.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from course_lib import checks

__all__ = [
    "check_writable",
    "read_rgb",
    "write_rgb",
    "read_float_tiff",
    "write_float_tiff",
    "read_label_png",
    "write_label_png",
    "read_json",
    "write_json",
    "to_jsonable",
    "read_float_rows",
    "load_table",
    "data_line_number",
    "pinhole_K",
    "K_matrix",
    "read_depth_tiff",
    "depth_from_file",
    "BUILD_GENERATOR",
    "build_manifest",
    "finish_command",
]


def check_writable(paths: Iterable[os.PathLike | str], overwrite: bool) -> None:
    """Raise FileExistsError naming the first path that exists, unless ``overwrite``."""
    if overwrite:
        return
    for p in paths:
        if Path(p).exists():
            raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")


def _must_exist(path: Path) -> None:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")


def K_matrix(K, name: str = "K") -> np.ndarray:
    """3x3 float64 copy of a pinhole intrinsics matrix checked by ``checks.check_K`` (ValueError naming ``name``)."""
    checks.check_K(K, name)
    return np.array(K, dtype=np.float64)


def pinhole_K(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """3x3 float64 intrinsics of an ideal pinhole with square pixels.

    fx = fy = (width / 2) / tan(hfov / 2); the principal point is the image
    centre ((width - 1) / 2, (height - 1) / 2) in pixel-centre coordinates.

    >>> pinhole_K(2, 2, 90.0)
    array([[1. , 0. , 0.5],
           [0. , 1. , 0.5],
           [0. , 0. , 1. ]])
    """
    f = (width / 2) / np.tan(np.radians(hfov_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def read_rgb(path: os.PathLike | str) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an image file (OpenCV reads BGR; the order is swapped here)."""
    path = Path(path)
    _must_exist(path)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{path}: not a readable image")
    if bgr.dtype != np.uint8:  # pragma: no cover - IMREAD_COLOR always gives 8 bits
        raise ValueError(f"{path}: expected an 8-bit colour image, got dtype {bgr.dtype}")
    return np.ascontiguousarray(bgr[..., ::-1])


def write_rgb(path: os.PathLike | str, rgb, overwrite: bool = False) -> Path:
    """Write an (H, W, 3) uint8 RGB image losslessly (PNG); returns the path."""
    path = Path(path)
    rgb = checks.check_rgb(rgb)
    check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise ValueError(f"{path}: OpenCV could not write the image")
    return path


def read_float_tiff(path: os.PathLike | str) -> np.ndarray:
    """(H, W) float32 from a single-channel float TIFF (LZW or uncompressed).

    Raises ValueError naming the file when it is not a 2-D float image.
    """
    path = Path(path)
    _must_exist(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        try:
            import tifffile

            img = tifffile.imread(str(path))
        except Exception as exc:  # noqa: BLE001 - any reader failure means an unusable file
            raise ValueError(f"{path}: not a readable TIFF ({exc})") from exc
    img = np.asarray(img)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel depth image, got shape {img.shape}")
    if not np.issubdtype(img.dtype, np.floating):
        raise ValueError(f"{path}: expected a float depth image in metres, got dtype {img.dtype}")
    return img.astype(np.float32, copy=False)


def depth_from_file(values, path: os.PathLike | str, missing=None) -> tuple[np.ndarray, int]:
    """Apply the depth-file rule to an array read from ``path``: ``(depth (H, W) float32, n_missing)``.

    NaN and inf become 0.0 (missing) and are counted, as are the pixels of
    the optional bool ``missing`` mask (a format's own sentinel, e.g.
    Jacquard stereo's -1); a finite value < 0 or > ``checks.MAX_DEPTH_M``
    elsewhere raises ValueError naming the file, the pixel and the plausible
    range.  ``n_missing`` counts only the readings set to 0.0 here (zeros
    already in the file are missing too, but were stored as such).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        depth = np.asarray(values).astype(np.float32, copy=True)
    gone = ~np.isfinite(depth)
    if missing is not None:
        gone |= missing
    n_missing = int(gone.sum())
    if n_missing:
        depth[gone] = 0.0
    bad = (depth < 0) | (depth > checks.MAX_DEPTH_M)
    if bad.any():
        r, c = np.unravel_index(int(np.flatnonzero(bad)[0]), bad.shape)
        raise ValueError(
            f"{path}: depth {float(np.asarray(values)[r, c]):g} at (row {r}, col {c}) is outside the plausible "
            f"range 0 <= d <= {checks.MAX_DEPTH_M} m; the file is corrupt or not in metres (NaN/inf mark a missing "
            "reading)"
        )
    return depth, n_missing


def read_depth_tiff(path: os.PathLike | str, shape: tuple[int, int] | None = None, missing_value=None) -> tuple[np.ndarray, int]:
    """``(depth (H, W) float32 metres, n_missing)`` from a float TIFF, by the depth-file rule (``depth_from_file``).

    shape: the RGB image's (H, W), checked when given (ValueError naming the
    file).  missing_value: a format's "no reading" code (e.g. -1), counted as
    missing like NaN.
    """
    raw = read_float_tiff(path)
    if shape is not None and raw.shape != tuple(shape):
        raise ValueError(f"{path}: depth shape {raw.shape} does not match the RGB image shape {tuple(shape)}")
    sentinel = None if missing_value is None else raw == np.float32(missing_value)
    return depth_from_file(raw, path, sentinel)


def write_float_tiff(path: os.PathLike | str, img, overwrite: bool = False) -> Path:
    """Write an (H, W) float32 image as an LZW-compressed (lossless) TIFF; returns the path."""
    path = Path(path)
    img = np.ascontiguousarray(np.asarray(img, dtype=np.float32))
    if img.ndim != 2:
        raise ValueError(f"img: expected an (H, W) array, got shape {img.shape}")
    check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    # 5 = LZW in libtiff's numbering; OpenCV adds the floating-point predictor for float32
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_TIFF_COMPRESSION, 5]):
        raise ValueError(f"{path}: OpenCV could not write the TIFF")
    return path


def read_label_png(path: os.PathLike | str) -> np.ndarray:
    """(H, W) integer label image (8- or 16-bit single-channel PNG), as read."""
    path = Path(path)
    _must_exist(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable image")
    if img.ndim == 3:
        raise ValueError(f"{path}: expected a single-channel label image, got shape {img.shape}")
    if img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"{path}: expected an 8- or 16-bit label image, got dtype {img.dtype}")
    return img


def write_label_png(path: os.PathLike | str, labels, overwrite: bool = False) -> Path:
    """Write an (H, W) uint8 or uint16 label image as a lossless PNG; returns the path."""
    path = Path(path)
    labels = np.asarray(labels)
    if labels.ndim != 2 or labels.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"labels: expected an (H, W) uint8 or uint16 image, got shape {labels.shape} dtype {labels.dtype}")
    check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(labels)):
        raise ValueError(f"{path}: OpenCV could not write the PNG")
    return path


def to_jsonable(obj, where: str = "meta"):
    """A copy of ``obj`` made of dict/list/str/int/float/bool/None.

    numpy arrays become nested lists and numpy scalars Python numbers; tuples
    become lists; Path becomes str.  Anything else raises ValueError naming
    the key path (``where``), e.g. ``meta['pose']``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise ValueError(f"{where}: cannot store an array of dtype {obj.dtype} in JSON")
        return obj.tolist()
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ValueError(f"{where}: JSON keys must be strings, got {k!r}")
            out[k] = to_jsonable(v, f"{where}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise ValueError(f"{where}: cannot store a {type(obj).__name__} in JSON")


def read_json(path: os.PathLike | str) -> dict:
    """A JSON object from ``path`` (UTF-8), or ValueError naming the file (and the line when it has one).

    Refused, each with the file named: text that is not UTF-8 (e.g. UTF-16),
    invalid JSON, nesting too deep for the parser, an integer of more than
    4300 digits, and a top level that is not an object.  (A big int that
    parses is left to the reader of that key: ``checks`` refuses it there.)
    """
    path = Path(path)
    _must_exist(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start}); JSON files must be UTF-8") from None
    try:
        out = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}, line {exc.lineno}: invalid JSON ({exc.msg})") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply to read") from None
    except ValueError as exc:  # e.g. "Exceeds the limit (4300 digits) for integer string conversion"
        raise ValueError(f"{path}: unreadable JSON value ({exc})") from None
    if not isinstance(out, dict):
        raise ValueError(f"{path}: expected a JSON object at the top level, got a {type(out).__name__}")
    return out


def write_json(path: os.PathLike | str, obj: dict, overwrite: bool = False) -> Path:
    """Write a JSON-able dict (see ``to_jsonable``) with an indent; returns the path."""
    path = Path(path)
    text = json.dumps(obj, indent=1, allow_nan=False)
    check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n", encoding="utf-8")
    return path


def read_float_rows(path: os.PathLike | str, ncols: int, sep: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``ncols`` floats from a small text file, one row a line.

    Blank lines are skipped.  ``sep`` None splits on whitespace.  Returns
    ``(values (L, ncols) float64, line_numbers (L,) int)`` with 1-based line
    numbers; NaN tokens are kept.  A line that is not ``ncols`` floats raises
    ValueError naming the file and the line.
    """
    path = Path(path)
    _must_exist(path)
    rows, lines = [], []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            parts = text.split(sep) if sep is not None else text.split()
            if len(parts) != ncols:
                raise ValueError(f"{path}, line {lineno}: expected {ncols} numbers, got {len(parts)}: {text!r}")
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                raise ValueError(f"{path}, line {lineno}: not {ncols} numbers: {text!r}") from None
            lines.append(lineno)
    values = np.array(rows, dtype=np.float64).reshape(-1, ncols)
    return values, np.array(lines, dtype=np.int64)


def data_line_number(path: os.PathLike | str, row: int, skip: int = 0) -> int:
    """1-based line of data row ``row`` (0-based), counting only non-blank, non-'#' lines after ``skip`` lines."""
    seen = -1
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            if lineno <= skip:
                continue
            text = line.strip()
            if text and not text.startswith("#"):
                seen += 1
                if seen == row:
                    return lineno
    return -1


def _strict_int(token: str) -> int:
    if not _INT_TOKEN.fullmatch(token):
        raise ValueError(token)
    return int(token)


def _strict_float(token: str) -> float:
    if not token.isascii() or "_" in token:
        raise ValueError(token)
    return float(token)


_INT_TOKEN = re.compile(r"[+-]?[0-9]+")


def _first_bad_line(path, ncols: int, integer: bool, skip: int) -> tuple[int, str]:
    """(line, why) of the first line np.loadtxt would refuse; (-1, '') when none is found."""
    parse = _strict_int if integer else _strict_float
    kind = "integers" if integer else "numbers"
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            if lineno <= skip:
                continue
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            parts = text.split()
            if len(parts) != ncols:
                return lineno, f"expected {ncols} fields, got {len(parts)}: {text[:80]!r}"
            try:
                vals = [parse(p) for p in parts]
            except ValueError:
                return lineno, f"expected {ncols} {kind}: {text[:80]!r}"
            big = [v for v in vals if integer and not -2**63 <= v < 2**63]
            if big:
                return lineno, f"the integer {str(big[0])[:40]} does not fit in 64 bits"
    return -1, ""


def load_table(path: os.PathLike | str, ncols: int, dtype=np.float64, skip: int = 0) -> np.ndarray:
    """(N, ncols) array of a whitespace-separated numeric text file, parsed in C (np.loadtxt).

    ``skip`` header lines are skipped, then blank lines and '#' comments.
    dtype: np.float64 or np.int64.  A line with the wrong field count or a
    token that does not parse raises ValueError naming the file and the line
    (found by a second, Python pass that runs only on failure).  An empty
    table gives (0, ncols).
    """
    path = Path(path)
    _must_exist(path)
    integer = np.issubdtype(np.dtype(dtype), np.integer)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            data = np.loadtxt(path, dtype=dtype, skiprows=skip, ndmin=2, comments="#")
    except ValueError as exc:  # also UnicodeDecodeError, a ValueError: the Python pass reads with replacement
        lineno, why = _first_bad_line(path, ncols, integer, skip)
        if lineno < 0:
            raise ValueError(f"{path}: not a table of {ncols} numbers a line ({str(exc)[:120]})") from None
        raise ValueError(f"{path}, line {lineno}: {why}") from None
    if data.size == 0:
        return np.zeros((0, ncols), dtype=dtype)
    if data.shape[1] != ncols:
        raise ValueError(f"{path}, line {data_line_number(path, 0, skip)}: expected {ncols} fields, got {data.shape[1]}")
    return data


# --------------------------------------------------------------------------- GraspLab builds

def __getattr__(name: str):
    if name == "BUILD_GENERATOR":  # the "generator" a synthetic build writes into manifest.json (one source)
        from course_lib.datasets.synthetic.manifest import GENERATOR

        return GENERATOR
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def finish_command(root: os.PathLike | str, manifest: dict) -> str:
    """The ``python -m course_lib data ...`` command that finishes (resumes) the build in ``root``.

    >>> finish_command("data/generated/small", {"size": "small", "n": 1000, "seed": 0, "sequences": []})
    'python -m course_lib data --size small --out data/generated --seed 0 --sequences 0'
    """
    from course_lib.datasets.synthetic.builder import BUILD_SIZES  # lazily: the synthetic package costs ~120 ms

    root = Path(root)
    size, n, seed = manifest.get("size"), manifest.get("n"), manifest.get("seed", 0)
    seqs = manifest.get("sequences")
    if isinstance(size, str) and size in BUILD_SIZES and root.name == size:
        where = f"--size {size} --out {root.parent}"
    else:
        where = f"--size {n} --out {root}"
    more = f" --sequences {len(seqs)}" if isinstance(seqs, list) else ""
    return f"python -m course_lib data {where} --seed {seed}{more}"


def build_manifest(root: os.PathLike | str, require_complete: bool = True) -> dict | None:
    """The ``manifest.json`` of the GraspLab synthetic build in ``root``, or None when ``root`` is not one.

    A ``manifest.json`` whose "generator" is not ``course_lib.datasets.synthetic``
    (a user's own file) means "not a build" (None).  With
    ``require_complete``, a build whose status is not 'complete' (it was
    interrupted, or is still being written) raises ValueError naming the
    manifest and the command that finishes it.  A manifest that cannot be
    read raises ValueError naming it (``read_json``).
    """
    path = Path(root) / "manifest.json"
    if not path.is_file():
        return None
    from course_lib.datasets.synthetic.manifest import is_grasplab_manifest

    doc = read_json(path)
    if not is_grasplab_manifest(doc):
        return None
    if require_complete and doc.get("status") != "complete":
        raise ValueError(
            f"{path}: this GraspLab build is incomplete (status {str(doc.get('status'))[:40]!r}, it was interrupted "
            f"or is still being written); finish it with `{finish_command(root, doc)}` (it resumes where it stopped)"
        )
    return doc
