"""The Cornell grasping dataset: corner files, depth, and the sample layout.

Files of sample ``i`` (``XXXX`` = ``f"{i:04d}"``), as in the real dataset:

* ``pcdXXXXr.png``: the RGB image (640 x 480 in the real set);
* ``pcdXXXX.txt``: the Kinect point cloud, PCD v.7 ascii;
* ``pcdXXXXcpos.txt`` / ``pcdXXXXcneg.txt``: positive / negative grasp
  rectangles, 4 lines of ``x y`` per rectangle, p0 -> p1 the opening edge;
* ``pcdXXXXd.tiff``: float32 depth in metres (optional).  In real copies
  GG-CNN's ``generate_cornell_depth`` made it from the point cloud, and it
  holds each point's Euclidean range sqrt(x^2 + y^2 + z^2), not its Z;
  GraspLab's ``save_sample`` writes camera Z, and says so in meta.json
  (``"depth_tiff": "z"``).  ``load_sample`` tells the two apart by the
  meta.json beside a GraspLab tiff and always returns Z;

and, written by GraspLab's synthetic sets (``save_sample``):

* ``pcdXXXXmask.png``: uint16 instance ids, 0 = background (lossless PNG);
* ``pcdXXXXmeta.json``: ``{"version": 1, "K": 3x3, "objects": [{"id", "class",
  ...}], "meta": {light, seed, source, ...}, "depth_tiff": "z"}``;

and, in real copies, ``z.txt``: one line per image, ``<image number>
<object number> [description]``, which ``load_object_ids`` reads for the
object-wise folds.

The real set keeps the files in folders ``01`` .. ``10`` (others repack them
by kind, e.g. ``image/``, ``pos_label/``); ``save_sample`` writes index ``i``
into ``f"{i // 100:02d}"``, and the readers find files by name anywhere
under the root, never by folder.

Intrinsics: from meta.json, else fitted to the sample's point cloud, else
the default: the Cornell set publishes no calibration, so ``CORNELL_K`` uses fx = fy = 570.3 px (the
commonly quoted Kinect v1 focal length at 640 x 480) and the image centre
(319.5, 239.5).  Treat it as approximate.

This module is the layout: finding, reading and writing a sample's files,
and the dataset over a folder of them; it is one idea, so it stays one file
(about 500 lines).  The corner files live in ``cornell_rects`` and the point
cloud reader in ``pcd``; ``load_rects``, ``save_rects``, ``depth_from_pcd``
and ``CORNELL_SHAPE`` are re-exported here, where docs/conventions.md lists them.
"""

from __future__ import annotations

import operator
import os
import re
import warnings
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io
from course_lib.datasets.cornell_rects import load_rects, save_rects
from course_lib.datasets.pcd import CORNELL_SHAPE, depth_from_pcd, depth_image, fit_intrinsics, read_pcd
from course_lib.grasp import as_grasps

__all__ = [
    "CORNELL_K",
    "CORNELL_SHAPE",
    "load_rects",
    "save_rects",
    "load_depth",
    "range_to_z",
    "load_object_ids",
    "TIFF_KINDS",
    "depth_from_pcd",
    "load_sample",
    "save_sample",
    "sample_folder",
    "CornellDataset",
]

TIFF_KINDS = ("z", "range")  # what a d.tiff may hold; meta.json's "depth_tiff" says which
MAX_FIT_RMS_PX = 2.0  # a point-cloud intrinsics fit worse than this (pixels rms) is not used
CORNELL_K = np.array([[570.3, 0.0, 319.5], [0.0, 570.3, 239.5], [0.0, 0.0, 1.0]])

# file name suffix after "pcdXXXX" -> kind
_KINDS = {
    "r.png": "rgb",
    "d.tiff": "depth_tiff",
    ".txt": "pcd",
    "cpos.txt": "cpos",
    "cneg.txt": "cneg",
    "mask.png": "mask",
    "meta.json": "meta",
}
_NAME = re.compile(r"^pcd(\d{4,})(r\.png|d\.tiff|cpos\.txt|cneg\.txt|mask\.png|meta\.json|\.txt)$")
_SUFFIX = {kind: suffix for suffix, kind in _KINDS.items()}
_DERIVED_META = ("index", "paths", "depth_source", "depth_missing", "K_source", "K_fit_rms_px")  # set by load_sample, not stored


# --------------------------------------------------------------------------- depth


def load_depth(path: os.PathLike | str) -> np.ndarray:
    """(H, W) float32 depth in metres from a float TIFF such as ``pcdXXXXd.tiff``.

    The depth-file rule (``_fileio.read_depth_tiff``): NaN and inf are
    missing readings and become 0.0 (``load_sample`` counts them in
    ``meta['depth_missing']``); a finite value below 0 or above 10 m
    (``checks.MAX_DEPTH_M``) raises ValueError naming the file and the
    plausible range, since the file is then corrupt or not in metres.
    """
    return _io.read_depth_tiff(path)[0]


# --------------------------------------------------------------------------- samples


def sample_folder(index: int) -> str:
    """The folder name ``save_sample`` uses for ``index``: ``f"{index // 100:02d}"``.

    >>> sample_folder(100), sample_folder(7)
    ('01', '00')
    """
    return f"{_check_index(index) // 100:02d}"


def _check_index(index) -> int:
    try:
        i = operator.index(index)
    except TypeError:
        raise ValueError(f"index: expected a non-negative integer, got {index!r}") from None
    if i < 0:
        raise ValueError(f"index: expected a non-negative integer, got {i}")
    return i


def _check_root(root) -> Path:
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such dataset directory")
    return root


def _scan(root: Path, index: int | None = None) -> dict[int, dict[str, Path]]:
    """{index: {kind: path}} of the Cornell files under ``root`` (any depth)."""
    pattern = "pcd*" if index is None else f"pcd{index:04d}*"
    found: dict[int, dict[str, Path]] = {}
    for p in sorted(root.rglob(pattern)):
        m = _NAME.match(p.name)
        if m is None or not p.is_file():
            continue
        i = int(m.group(1))
        if index is not None and i != index:
            continue
        kind = _KINDS[m.group(2)]
        files = found.setdefault(i, {})
        if kind in files:
            raise ValueError(f"{root}: two files for sample {i}: {files[kind]} and {p}")
        files[kind] = p
    return found


_WRITTEN = ("rgb", "depth_tiff", "cpos", "cneg", "mask", "meta")  # the kinds save_sample writes


def _find_files(root: Path, index: int) -> dict[str, Path]:
    """The files of one index: a complete set in its save_sample folder (or the root), else a full search."""
    stem = f"pcd{index:04d}"
    for folder in (root / sample_folder(index), root):
        files = {kind: folder / f"{stem}{suffix}" for suffix, kind in _KINDS.items()}
        files = {kind: p for kind, p in files.items() if p.is_file()}
        if all(kind in files for kind in _WRITTEN):
            return files
    return _scan(root, index).get(index, {})


def _file_elsewhere(root: Path, index: int, folder: Path) -> Path | None:
    """A file of ``index`` in ``root`` or a folder just below it, other than ``folder`` (None if there is none)."""
    stem = f"pcd{index:04d}"
    target = folder.resolve()
    for d in [root, *(c for c in root.iterdir() if c.is_dir())]:
        if d.resolve() == target:
            continue
        for suffix in _KINDS:
            if (d / f"{stem}{suffix}").is_file():
                return d / f"{stem}{suffix}"
    return None


def _objects_from(meta_json: dict, meta_path: Path | None, files: dict[str, Path], shape) -> list[dict]:
    listed = meta_json.get("objects", [])
    if not isinstance(listed, list) or not all(isinstance(o, dict) and "id" in o for o in listed):
        raise ValueError(f"{meta_path}: 'objects' must be a list of objects with an 'id'")
    for n, o in enumerate(listed):
        oid = o["id"]
        if isinstance(oid, bool) or not isinstance(oid, int) or not 1 <= oid <= 65535:
            raise ValueError(f"{meta_path}: objects[{n}]['id'] must be an integer in 1..65535, got {str(oid)[:40]}")
        if not isinstance(o.get("class", ""), str):
            raise ValueError(f"{meta_path}: objects[{n}]['class'] must be a string, got {str(o['class'])[:40]}")
    if "mask" not in files:
        if listed:
            raise FileNotFoundError(
                f"{meta_path} lists {len(listed)} objects but their instance mask "
                f"{meta_path.name.replace('meta.json', 'mask.png')} is missing"
            )
        return []
    inst = _io.read_label_png(files["mask"])
    if inst.shape != tuple(shape):
        raise ValueError(f"{files['mask']}: mask shape {inst.shape} does not match the RGB image shape {tuple(shape)}")
    present = {int(v) for v in np.unique(inst)} - {0}
    if not listed:
        return [{"id": k, "class": "unknown", "mask": inst == k} for k in sorted(present)]
    ids = [o["id"] for o in listed]
    if not all(isinstance(i, int) and not isinstance(i, bool) for i in ids) or len(set(ids)) != len(ids):
        raise ValueError(f"{meta_path}: object ids must be distinct integers, got {ids}")
    unlisted = sorted(present - set(ids))
    if unlisted:
        raise ValueError(f"{files['mask']}: instance ids {unlisted} are not listed in {meta_path}")
    return [{"class": "unknown", **o, "mask": inst == o["id"]} for o in listed]


def _finish_hint(root: Path | None) -> str:
    """How to finish a GraspLab build under ``root`` (empty when ``root`` is not one)."""
    doc = _io.build_manifest(root, require_complete=False) if root is not None else None
    if doc is None:
        return ""
    return f"; rerun `{_io.finish_command(root, doc)}` to finish the build (it resumes where it stopped)"


def _check_files_complete(index: int, files: dict[str, Path], build_root: Path | None) -> None:
    """FileNotFoundError when a sample of a GraspLab build (``build_root``) lacks one of its files.

    A build writes all six files ``save_sample`` writes for every scene
    (meta.json last), so a scene with any missing was cut short.  Outside a
    build nothing is required beyond the RGB, a depth and cpos (the real
    Cornell set has no mask or meta.json; a mask without meta.json gets
    class 'unknown').
    """
    if build_root is None:
        return
    stem = f"pcd{index:04d}"
    missing = [f"{stem}{_SUFFIX[k]}" for k in _WRITTEN if k not in files]
    if missing:
        where = files.get("rgb", next(iter(files.values()), None))
        folder = where.parent if where is not None else build_root
        raise FileNotFoundError(
            f"{folder}: sample {index} of the build in {build_root} is incomplete: {', '.join(missing)} "
            f"missing{_finish_hint(build_root)}"
        )


def range_to_z(r, K) -> np.ndarray:
    """Camera Z (H, W) float32 from a Euclidean range image ``r`` (metres, 0 = missing) and intrinsics K.

    Z = r / sqrt(((u - cx) / fx)^2 + ((v - cy) / fy)^2 + 1) at pixel (u, v)
    (the ray through the pixel has length sqrt(a^2 + b^2 + 1) per unit Z).
    Missing readings (0) stay 0.

    >>> K = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]])
    >>> range_to_z(np.array([[2.0, 2.0]], np.float32), K)
    array([[2.       , 1.4142135]], dtype=float32)
    """
    r = np.asarray(r, dtype=np.float64)
    fx, fy, cx, cy = checks.check_K(K)
    v, u = np.mgrid[0:r.shape[0], 0:r.shape[1]]
    scale = np.sqrt(((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2 + 1.0)
    return (r / scale).astype(np.float32)


def _tiff_kind(meta_json: dict, meta_path: Path | None) -> str:
    """'z' or 'range': what a sample's ``d.tiff`` holds (see ``load_sample``)."""
    if meta_path is None:
        return "range"  # no meta.json: a real Cornell copy, whose tiffs GG-CNN's script made (ranges)
    kind = meta_json.get("depth_tiff", "z")  # GraspLab's writer: Z (stated since issue 10, implied before)
    if kind not in TIFF_KINDS:
        raise ValueError(f"{meta_path}: 'depth_tiff' must be one of {list(TIFF_KINDS)}, got {str(kind)[:40]!r}")
    return kind


def _depth_and_K(index: int, files: dict[str, Path], shape, meta_json: dict, meta_path: Path | None):
    """(depth Z, n_missing, K, meta entries saying where each came from) of one sample."""
    stem = f"pcd{index:04d}"
    how: dict = {}
    if "K" in meta_json:
        K, how["K_source"] = _io.K_matrix(meta_json["K"], name=f"{meta_path}: K"), "meta_json"
    else:
        K, how["K_source"] = CORNELL_K.copy(), "default"
    if "pcd" in files:
        idx, xyz, _ = read_pcd(files["pcd"], shape, files["rgb"])
        depth, n_missing = depth_image(idx, xyz, shape, inpaint=True, value="z")
        how["depth_source"] = "pointcloud"
        if how["K_source"] == "default":
            fitted, rms = fit_intrinsics(idx, xyz, shape)
            if fitted is not None and rms <= MAX_FIT_RMS_PX:
                K, how["K_source"] = fitted, "pointcloud_fit"
            how["K_fit_rms_px"] = rms
        return depth, n_missing, K, how
    if "depth_tiff" not in files:
        raise FileNotFoundError(
            f"{files['rgb'].parent}: sample {index} has no depth: neither {stem}d.tiff nor the point cloud "
            f"{stem}.txt was found"
        )
    raw = _io.read_float_tiff(files["depth_tiff"])
    if raw.shape != shape:
        raise ValueError(
            f"{files['depth_tiff']}: depth shape {raw.shape} does not match the RGB image "
            f"{files['rgb'].name} shape {shape}"
        )
    depth, n_missing = _io.depth_from_file(raw, files["depth_tiff"])
    if _tiff_kind(meta_json, meta_path) == "range":
        depth = range_to_z(depth, K)
        how["depth_source"] = "range_tiff"
    else:
        how["depth_source"] = "z_tiff"
    return depth, n_missing, K, how


def _load_files(index: int, files: dict[str, Path], build_root: Path | None = None) -> dict:
    """A sample dict from the files of one index (see ``load_sample``); ``build_root``: the GraspLab build it is in."""
    stem = f"pcd{index:04d}"
    _check_files_complete(index, files, build_root)
    rgb = _io.read_rgb(files["rgb"])
    shape = rgb.shape[:2]
    meta_json, meta_path = {}, files.get("meta")
    if meta_path is not None:
        meta_json = _io.read_json(meta_path)
    depth, n_missing, K, how = _depth_and_K(index, files, shape, meta_json, meta_path)
    if "cpos" not in files:
        raise FileNotFoundError(f"{files['rgb'].parent}: sample {index} has no grasp file {stem}cpos.txt")
    meta = meta_json.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: 'meta' must be a JSON object")
    meta = dict(meta)
    meta.setdefault("source", "cornell")
    meta["index"] = index
    meta["paths"] = {kind: str(p) for kind, p in sorted(files.items())}
    meta["depth_missing"] = n_missing
    meta.update(how)
    sample = {
        "rgb": rgb,
        "depth": depth,
        "K": K,
        "grasps": load_rects(files["cpos"]),
        "neg_grasps": load_rects(files["cneg"]) if "cneg" in files else np.zeros((0, 5)),
        "objects": _objects_from(meta_json, meta_path, files, shape),
        "meta": meta,
    }
    return checks.check_sample(sample, name=f"{files['rgb'].parent / stem}")


def load_sample(root: os.PathLike | str, index: int) -> dict:
    """Sample ``index`` of the Cornell-layout dataset under ``root``.

    The files ``pcdXXXX*`` are found by name anywhere under ``root`` (a
    complete set as ``save_sample`` writes it, in its folder, is used
    without searching the tree).
    Returns the course sample dict:

    * ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 camera Z in metres:
      from the point cloud ``pcdXXXX.txt`` when there is one (its z,
      ``depth_from_pcd``, inpainted; ``meta['depth_source'] = 'pointcloud'``),
      else from ``pcdXXXXd.tiff``.  A TIFF is a Z image when a meta.json
      stands beside it (GraspLab's ``save_sample`` writes both, and states
      ``"depth_tiff": "z"`` in meta.json; meta.json may say ``"range"``
      instead): ``'z_tiff'``.  A TIFF without a meta.json is taken as what
      GG-CNN's conversion script wrote into real Cornell copies, each
      point's Euclidean range sqrt(x^2 + y^2 + z^2), and is converted to Z
      with K (``range_to_z``): ``'range_tiff'``;
    * ``K`` 3x3 float64: from meta.json (``meta['K_source'] = 'meta_json'``);
      else, with a point cloud, fitted to its points (``pcd.fit_intrinsics``,
      least squares on u = fx x/z + cx, v = fy y/z + cy; ``'pointcloud_fit'``,
      the fit's rms in ``meta['K_fit_rms_px']``; a fit worse than
      ``MAX_FIT_RMS_PX`` is not used); else ``CORNELL_K`` (``'default'``);
    * ``grasps`` (M, 5) from cpos, ``neg_grasps`` (M', 5) from cneg ((0, 5)
      when there is no cneg file);
    * ``objects``: ``[{"id", "class", "mask" (H, W) bool, ...}]`` from the
      mask PNG and meta.json (ids not in meta.json get class "unknown"), or
      ``[]`` without a mask;
    * ``meta``: meta.json's "meta" plus ``source`` ("cornell" unless stated),
      ``index``, ``paths`` ({kind: path}), ``depth_source`` ('pointcloud',
      'z_tiff' or 'range_tiff') and ``K_source`` (above).

    * ``meta['depth_missing']``: how many depth readings the file marked
      missing (NaN/inf in the TIFF, pixels with no valid point in the point
      cloud), now 0.0 (or inpainted, for the point cloud).

    Raises FileNotFoundError naming the root or the missing file (no RGB, no
    depth, no cpos; in a GraspLab build, any of a scene's six files, with
    the command that finishes the build).  ValueError names
    the file (and line) that is bad: a shape that does not match the RGB
    image, depth outside 0-10 m, a rectangle that is not one (``load_rects``),
    an unreadable meta.json (not UTF-8, not JSON, nested too deep, a
    number too long, ``K`` not a finite 3x3 matrix with positive focal
    lengths, object ids not distinct integers in 1..65535).  A GraspLab
    build whose ``manifest.json`` says it is incomplete is refused
    (ValueError, with the command that finishes it).

    >>> import tempfile
    >>> root = tempfile.mkdtemp()
    >>> s = {"rgb": np.zeros((4, 6, 3), np.uint8), "depth": np.ones((4, 6), np.float32),
    ...      "K": np.eye(3), "grasps": [[3, 2, 2, 1, 0]]}
    >>> _ = save_sample(root, 5, s)
    >>> load_sample(root, 5)["grasps"]
    array([[3., 2., 2., 1., 0.]])
    """
    root = _check_root(root)
    index = _check_index(index)
    build = _io.build_manifest(root)
    files = _find_files(root, index)
    if "rgb" not in files:
        raise FileNotFoundError(f"{root}: no pcd{index:04d}r.png under it{_finish_hint(root if build else None)}")
    return _load_files(index, files, root if build is not None and index in _build_indices(build, root) else None)


def load_object_ids(root: os.PathLike | str) -> dict[int, str]:
    """{image index: object id} from the Cornell ``z.txt`` under ``root`` (searched at any depth).

    Each non-blank line is ``<image number> <object number> [description
    ...]`` (the description, free text, is ignored); the object number is
    returned as a string so that it can be any token.  These ids make the
    object-wise folds (``splits.object_wise``).  FileNotFoundError when
    there is no z.txt (the object-wise folds need it); ValueError naming the
    file and line for a line without two fields, an image number that is
    not a non-negative integer, or an image listed twice.

    >>> import tempfile, pathlib
    >>> root = pathlib.Path(tempfile.mkdtemp()); _ = (root / "z.txt").write_text("100 3 mug\\n101 3 mug\\n")
    >>> load_object_ids(root)
    {100: '3', 101: '3'}
    """
    root = _check_root(root)
    found = sorted(p for p in root.rglob("z.txt") if p.is_file())
    if not found:
        raise FileNotFoundError(f"{root}: no z.txt (Cornell's image -> object table) under it; the object-wise "
                                "folds need it")
    if len(found) > 1:
        raise ValueError(f"{root}: two z.txt files, {found[0]} and {found[1]}; keep one")
    out: dict[int, str] = {}
    with open(found[0], encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) < 2 or not parts[0].isdigit():
                raise ValueError(f"{found[0]}, line {lineno}: expected '<image number> <object number> ...', "
                                 f"got {line.strip()[:80]!r}")
            i = int(parts[0])
            if i in out:
                raise ValueError(f"{found[0]}, line {lineno}: image {i} is listed twice")
            out[i] = parts[1]
    return out


def _build_indices(manifest: dict, root: Path) -> set[int]:
    """The scene indices a build manifest lists (n scenes: 0..n-1), or ValueError naming the manifest."""
    n = manifest.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 10**7:
        raise ValueError(f"{root / 'manifest.json'}: 'n' must be the number of scenes, got {str(n)[:40]}")
    return set(range(n))


def _instance_image(objects, shape) -> tuple[np.ndarray, list[dict]]:
    """(H, W) uint16 instance ids and the objects' JSON-able fields (no masks)."""
    inst = np.zeros(shape, dtype=np.uint16)
    listed, seen = [], set()
    for n, obj in enumerate(objects):
        where = f"sample['objects'][{n}]"
        if not isinstance(obj, dict) or "id" not in obj or "mask" not in obj:
            raise ValueError(f"{where}: expected a dict with 'id' and 'mask'")
        try:
            oid = operator.index(obj["id"])
        except TypeError:
            raise ValueError(f"{where}['id']: expected an integer, got {obj['id']!r}") from None
        if not 1 <= oid <= 65535:
            raise ValueError(f"{where}['id']: {oid} is not in 1..65535 (0 is the background)")
        if oid in seen:
            raise ValueError(f"{where}['id']: id {oid} is used twice")
        seen.add(oid)
        mask = np.asarray(obj["mask"])
        if mask.shape != tuple(shape) or mask.dtype != np.bool_:
            raise ValueError(f"{where}['mask']: expected an {tuple(shape)} bool array, got shape {mask.shape} dtype {mask.dtype}")
        clash = inst[mask]
        if np.any(clash):
            raise ValueError(
                f"{where}['mask']: overlaps object id {int(clash[clash > 0][0])}; "
                "the instance PNG holds one id per pixel (store visible masks)"
            )
        inst[mask] = oid
        fields = {k: v for k, v in obj.items() if k != "mask"}
        fields["id"] = oid
        listed.append(_io.to_jsonable(fields, where))
    return inst, listed


def save_sample(root: os.PathLike | str, index: int, sample: dict, overwrite: bool = False) -> dict[str, Path]:
    """Write a sample dict in the Cornell layout under ``root/f"{index // 100:02d}"``.

    Writes ``pcdXXXXr.png`` (lossless RGB), ``d.tiff`` (float32 metres, LZW,
    exact), ``cpos.txt`` / ``cneg.txt`` (corners, 1e-3 px), ``mask.png``
    (uint16 instance ids) and ``meta.json`` (K exactly, the objects without
    their masks, and ``sample['meta']`` less the keys ``load_sample`` adds).

    sample: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float (cast to
    float32; ``checks.check_depth``: finite, 0-10 m), ``K`` 3x3, ``grasps`` (M, 5); optional
    ``neg_grasps`` (default none), ``objects`` (dicts with an ``id`` in
    1..65535 and a (H, W) bool ``mask``; masks must not overlap; other fields
    must be JSON-able; numpy arrays are stored as lists) and ``meta``
    (JSON-able).  Other keys are not stored, with a warning.

    Returns {kind: path}.  Bad input raises ValueError naming the key;
    existing files raise FileExistsError unless ``overwrite=True``; files of
    the same index in ``root`` itself or another folder just below it raise
    ValueError either way (they would make the index ambiguous).  The cost
    does not grow with the number of samples already saved.  ``load_sample(root, index)`` gives the
    sample back: rgb, depth, K and masks exactly, grasps to 1e-3 px.
    """
    root = Path(root)
    index = _check_index(index)
    if not isinstance(sample, dict):
        raise ValueError(f"sample: expected a dict, got {type(sample).__name__}")
    for key in ("rgb", "depth", "K", "grasps"):
        if key not in sample:
            raise ValueError(f"sample: missing {key!r}")
    extra = sorted(set(sample) - {"rgb", "depth", "K", "grasps", "neg_grasps", "objects", "meta"})
    if extra:
        warnings.warn(f"save_sample: the Cornell layout does not store {extra}", stacklevel=2)
    rgb = checks.check_rgb(sample["rgb"], "sample['rgb']")
    shape = rgb.shape[:2]
    depth = checks.check_depth(sample["depth"], "sample['depth']", shape=shape)
    K = _io.K_matrix(sample["K"], "sample['K']")
    grasps = _as_rects(sample["grasps"], "sample['grasps']")
    neg = _as_rects(sample.get("neg_grasps", np.zeros((0, 5))), "sample['neg_grasps']")
    inst, listed = _instance_image(sample.get("objects", []) or [], shape)
    meta = sample.get("meta", {}) or {}
    if not isinstance(meta, dict):
        raise ValueError("sample['meta']: expected a dict")
    meta = _io.to_jsonable({k: v for k, v in meta.items() if k not in _DERIVED_META}, "sample['meta']")
    doc = {"version": 1, "K": K.tolist(), "depth_tiff": "z", "objects": listed, "meta": meta}

    folder = root / sample_folder(index)
    stem = f"pcd{index:04d}"
    paths = {kind: folder / f"{stem}{_SUFFIX[kind]}" for kind in ("rgb", "depth_tiff", "cpos", "cneg", "mask", "meta")}
    other = _file_elsewhere(root, index, folder) if root.is_dir() else None
    if other is not None:
        raise ValueError(f"{other}: sample {index} already has files outside {folder}; remove them or pick another root")
    _io.check_writable(paths.values(), overwrite)
    _io.write_rgb(paths["rgb"], rgb, overwrite=True)
    _io.write_float_tiff(paths["depth_tiff"], depth, overwrite=True)
    save_rects(paths["cpos"], grasps, overwrite=True)
    save_rects(paths["cneg"], neg, overwrite=True)
    _io.write_label_png(paths["mask"], inst, overwrite=True)
    _io.write_json(paths["meta"], doc, overwrite=True)
    return paths


def _as_rects(g, name: str) -> np.ndarray:
    if np.asarray(g).size == 0:
        return np.zeros((0, 5))
    return as_grasps(g, name)


# --------------------------------------------------------------------------- dataset


class CornellDataset:
    """The samples of a Cornell-layout directory, loaded on access.

    root: the dataset directory (files found at any depth).  split: None for
    every sample, or a sequence of sample indices (the ``XXXX`` of the file
    names, e.g. from ``splits.image_wise(ds.indices)``).

    ``indices`` is the sorted list of the sample indices in the split;
    ``ds[i]`` is the sample ``indices[i]`` (positional, negative from the
    end), ``len(ds)`` and iteration follow.  A missing root or a root with no
    ``pcdXXXXr.png`` raises FileNotFoundError; a split index with no sample
    raises ValueError naming it.  A GraspLab build (a ``manifest.json`` of
    ``course_lib.datasets.synthetic``) must be complete: a manifest whose
    status is not 'complete' raises ValueError, and a listed scene with a
    file missing FileNotFoundError, each naming the command that finishes
    the build (``python -m course_lib data ...``; it resumes).

    >>> import tempfile
    >>> root = tempfile.mkdtemp()
    >>> s = {"rgb": np.zeros((4, 6, 3), np.uint8), "depth": np.ones((4, 6), np.float32),
    ...      "K": np.eye(3), "grasps": np.zeros((0, 5))}
    >>> for i in (3, 1, 2):
    ...     _ = save_sample(root, i, s)
    >>> ds = CornellDataset(root, split=[3, 1])
    >>> ds.indices, len(ds), ds[0]["meta"]["index"]
    ([1, 3], 2, 1)
    """

    def __init__(self, root: os.PathLike | str, split: Sequence[int] | None = None):
        self.root = _check_root(root)
        build = _io.build_manifest(self.root)
        scanned = _scan(self.root)
        self._build_root = None
        if build is not None:
            self._build_root = self.root
            for i in sorted(_build_indices(build, self.root)):  # every listed scene is whole
                _check_files_complete(i, scanned.get(i, {}), self.root)
        self._files = {i: f for i, f in scanned.items() if "rgb" in f}
        if not self._files:
            raise FileNotFoundError(f"{self.root}: no Cornell samples (pcdXXXXr.png) under it")
        if split is None:
            self.indices = sorted(self._files)
        else:
            arr = np.asarray(split)
            if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
                raise ValueError(f"split: expected a 1-D sequence of integer sample indices, got {arr.dtype} shape {arr.shape}")
            wanted = [int(i) for i in arr]
            if len(set(wanted)) != len(wanted):
                raise ValueError("split: contains repeated indices")
            missing = [i for i in wanted if i not in self._files]
            if missing:
                raise ValueError(
                    f"split: indices {missing[:10]}{' ...' if len(missing) > 10 else ''} have no sample under "
                    f"{self.root} (it has {min(self._files)}..{max(self._files)})"
                )
            self.indices = sorted(wanted)

    def __len__(self) -> int:
        return len(self.indices)

    def object_ids(self) -> list[str]:
        """The object id of each sample in ``indices`` order, from the root's ``z.txt`` (``load_object_ids``).

        For ``splits.object_wise(ds.object_ids(), ...)``.  ValueError naming
        z.txt when it does not list one of the samples.
        """
        table = load_object_ids(self.root)
        missing = [i for i in self.indices if i not in table]
        if missing:
            raise ValueError(f"{self.root}: z.txt lists no object for images {missing[:10]}")
        return [table[i] for i in self.indices]

    def __getitem__(self, i) -> dict:
        pos = checks.check_position(i, len(self), "CornellDataset", "sample")
        index = self.indices[pos]
        return _load_files(index, self._files[index], self._build_root)

    def __iter__(self) -> Iterator[dict]:
        for pos in range(len(self)):
            yield self[pos]

    def __repr__(self) -> str:
        return f"CornellDataset({str(self.root)!r}, {len(self)} samples)"
