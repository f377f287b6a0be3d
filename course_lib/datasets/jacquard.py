"""The Jacquard grasping dataset: one rendered scene per file prefix.

Files of a scene ``<prefix>`` (e.g. ``.../1a2b.../0_1a2b...``):

* ``<prefix>_RGB.png``: 1024 x 1024 RGB;
* ``<prefix>_perfect_depth.tiff``: float32 depth in metres, LZW-compressed,
  rendered (no holes);
* ``<prefix>_stereo_depth.tiff``: float32 depth from simulated stereo, -1
  where invalid;
* ``<prefix>_mask.png``: the object's mask (0 background, > 0 object);
* ``<prefix>_grasps.txt``: one grasp a line, ``x;y;theta;opening;jaw``
  (pixels, theta in degrees).

Jacquard's angle turns the other way from ours (docs/conventions.md: counter-clockwise on
screen), so ``theta = normalize_angle(-radians(theta_deg))``, as GG-CNN
reads it.  Jacquard states no negatives, so samples have no ``neg_grasps``.

Intrinsics: Jacquard's files hold no camera, and its paper gives none for
the simulated (rendered) camera, so ``JACQUARD_K`` assumes a pinhole with a
60 degree horizontal field of view, fx = fy = 512 / tan(30 deg) = 886.8 px,
and the image centre (511.5, 511.5).  Treat it as approximate; every sample
records it (``K``) and where it came from (``meta['K_source'] =
'jacquard_assumed_60deg'``).  The perfect depth is taken as camera Z.

A folder of scenes (a Jacquard download, ``<root>/<model_id>/<n>_<model_id>_*``)
is a :class:`JacquardDataset`: every ``*_grasps.txt`` under the root with
its ``_RGB.png`` beside it is a scene, in sorted order.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io
from course_lib.grasp import as_grasps, normalize_angle

__all__ = ["JACQUARD_K", "JACQUARD_SHAPE", "K_SOURCE", "load_grasps", "save_grasps", "load_sample", "save_sample",
           "find_scenes", "JacquardDataset"]

JACQUARD_SHAPE = (1024, 1024)
JACQUARD_K = _io.pinhole_K(1024, 1024, 60.0)
K_SOURCE = "jacquard_assumed_60deg"  # meta['K_source'] of every Jacquard sample
_DEPTHS = {"perfect": "_perfect_depth.tiff", "stereo": "_stereo_depth.tiff"}


def _paths(prefix) -> dict[str, Path]:
    p = os.fspath(prefix)
    out = {"rgb": Path(p + "_RGB.png"), "mask": Path(p + "_mask.png"), "grasps": Path(p + "_grasps.txt")}
    out.update({k: Path(p + suffix) for k, suffix in _DEPTHS.items()})
    return out


def load_grasps(path: os.PathLike | str) -> np.ndarray:
    """(N, 5) float64 ``[x, y, w, h, theta]`` from a Jacquard ``_grasps.txt``.

    Each line is ``x;y;theta_deg;opening;jaw``; ``w`` = opening, ``h`` = jaw
    and ``theta = normalize_angle(-radians(theta_deg))``.  Blank lines are
    skipped; an empty file gives (0, 5).  ValueError naming the file and line
    for a line that is not 5 numbers, a NaN or inf, an opening or jaw that is
    not > 0, x, y or a side beyond 1e6 px, or |theta_deg| > 360 (GraspLab's
    sanity rule: Jacquard's angles lie in [-90, 90]; every such line is an
    error, none is skipped).

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "0_a_grasps.txt"
    >>> _ = p.write_text("512.0;500.5;-90.0;40.0;10.0\\n")
    >>> load_grasps(p)
    array([[512.        , 500.5       ,  40.        ,  10.        ,
             -1.57079633]])
    """
    values, lines = _io.read_float_rows(path, 5, sep=";")
    bad = ~np.all(np.isfinite(values), axis=1)
    if bad.any():
        raise ValueError(f"{path}, line {int(lines[np.argmax(bad)])}: NaN or inf in a grasp")
    if len(values) == 0:
        return np.zeros((0, 5))
    x, y, theta_deg, opening, jaw = values.T
    for what, bad in (
        ("the opening (width) must be > 0", ~(opening > 0)),
        ("the jaw size must be > 0", ~(jaw > 0)),
        (f"x, y, opening and jaw must be within {checks.MAX_PIXELS:g} px", np.any(np.abs(values[:, [0, 1, 3, 4]]) > checks.MAX_PIXELS, axis=1)),
        ("theta must be an angle in degrees within [-360, 360]", np.abs(theta_deg) > 360),
    ):
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{path}, line {int(lines[i])}: {what}, got {';'.join(f'{v:g}' for v in values[i])}")
    g = np.stack([x, y, opening, jaw, normalize_angle(-np.radians(theta_deg))], axis=1)
    return checks.check_grasps(g, name=str(path))


def save_grasps(path: os.PathLike | str, g, overwrite: bool = False) -> Path:
    """Write (N, 5) grasps as a Jacquard ``_grasps.txt`` (4 decimals); returns the path.

    theta is written as ``-degrees(theta)``; ``load_grasps`` inverts it.
    An existing file raises FileExistsError unless ``overwrite=True``.
    """
    path = Path(path)
    g = np.zeros((0, 5)) if np.asarray(g).size == 0 else as_grasps(g, "g")
    _io.check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"{x:.4f};{y:.4f};{-np.degrees(t):.4f};{w:.4f};{h:.4f}\n" for x, y, w, h, t in g[:, :5]]
    path.write_text("".join(lines), encoding="utf-8")
    return path


def _scene_meta(prefix: Path) -> dict:
    """Scene number and ShapeNet model id from a name like ``3_1a2b3c``, if it has that form."""
    m = re.match(r"^(\d+)_(.+)$", prefix.name)
    return {"scene": int(m.group(1)), "model_id": m.group(2)} if m else {}


def load_sample(prefix: os.PathLike | str, depth: str = "perfect") -> dict:
    """The Jacquard scene ``<prefix>`` as a sample dict.

    prefix: the path up to the file suffixes, e.g. ``root/1a2b/0_1a2b``.
    depth: 'perfect' (rendered) or 'stereo'.  The depth-file rule: NaN and
    inf, and stereo's -1 (Jacquard's "invalid"), become 0.0 (missing),
    counted in ``meta['depth_missing']``; any other value below 0 or above
    10 m raises ValueError naming the file and the plausible range.

    Returns ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres, ``K``
    (``JACQUARD_K``, assumed), ``grasps`` (M, 5), ``objects`` (one object,
    id 1, class 'unknown', the mask > 0; none if the mask is empty) and
    ``meta`` (source 'jacquard', depth kind, scene and model_id when the name
    says them, paths, depth_missing).  A missing file raises
    FileNotFoundError naming it; a depth or mask whose shape differs from the
    RGB, depth out of range, or a bad grasp line (``load_grasps``) raises
    ValueError naming the file.

    >>> import tempfile, pathlib
    >>> pre = pathlib.Path(tempfile.mkdtemp()) / "0_abc"
    >>> s = {"rgb": np.zeros((8, 8, 3), np.uint8), "depth": np.ones((8, 8), np.float32),
    ...      "grasps": [[4, 4, 3, 1, 0.5]]}
    >>> _ = save_sample(pre, s)
    >>> load_sample(pre)["grasps"].round(4)
    array([[4. , 4. , 3. , 1. , 0.5]])
    """
    checks.check_choice(depth, "depth", tuple(_DEPTHS))
    paths = _paths(prefix)
    rgb = _io.read_rgb(paths["rgb"])
    shape = rgb.shape[:2]
    d = _io.read_float_tiff(paths[depth])
    if d.shape != shape:
        raise ValueError(f"{paths[depth]}: depth shape {d.shape} does not match the RGB image {paths['rgb'].name} shape {shape}")
    d, n_missing = _io.depth_from_file(d, paths[depth], d == np.float32(-1) if depth == "stereo" else None)
    mask = _io.read_label_png(paths["mask"])
    if mask.shape != shape:
        raise ValueError(f"{paths['mask']}: mask shape {mask.shape} does not match the RGB image shape {shape}")
    objects = [{"id": 1, "class": "unknown", "mask": mask > 0}] if np.any(mask) else []
    meta = {"source": "jacquard", "depth_kind": depth, **_scene_meta(Path(prefix))}
    meta["paths"] = {k: str(paths[k]) for k in ("rgb", depth, "mask", "grasps")}
    meta["depth_missing"] = n_missing
    meta["K_source"] = K_SOURCE
    sample = {
        "rgb": rgb,
        "depth": d,
        "K": JACQUARD_K.copy(),
        "grasps": load_grasps(paths["grasps"]),
        "objects": objects,
        "meta": meta,
    }
    return checks.check_sample(sample, name=os.fspath(prefix))


def save_sample(prefix: os.PathLike | str, sample: dict, overwrite: bool = False, depth: str = "perfect") -> dict[str, Path]:
    """Write a sample dict as Jacquard files ``<prefix>_*``; returns {kind: path}.

    Writes ``_RGB.png``, ``_mask.png`` (255 on the object), ``_grasps.txt``
    and the depth as ``_perfect_depth.tiff`` or (``depth='stereo'``)
    ``_stereo_depth.tiff`` with 0.0 written as -1, both LZW float32.  The
    layout holds one object: more than one in ``sample['objects']`` raises
    ValueError.  K and meta are not stored (Jacquard has no place for them).
    Existing files raise FileExistsError unless ``overwrite=True``.
    """
    checks.check_choice(depth, "depth", tuple(_DEPTHS))
    for key in ("rgb", "depth", "grasps"):
        if key not in sample:
            raise ValueError(f"sample: missing {key!r}")
    rgb = checks.check_rgb(sample["rgb"], "sample['rgb']")
    shape = rgb.shape[:2]
    d = checks.check_depth(sample["depth"], "sample['depth']", shape=shape)
    objects = sample.get("objects", []) or []
    if len(objects) > 1:
        raise ValueError(f"sample['objects']: the Jacquard layout holds one object mask, got {len(objects)} objects")
    mask = np.zeros(shape, dtype=np.uint8)
    if objects:
        m = np.asarray(objects[0].get("mask"))
        if m.shape != shape or m.dtype != np.bool_:
            raise ValueError(f"sample['objects'][0]['mask']: expected an {shape} bool array, got shape {m.shape} dtype {m.dtype}")
        mask[m] = 255
    paths = _paths(prefix)
    out = {k: paths[k] for k in ("rgb", "mask", "grasps", depth)}
    _io.check_writable(out.values(), overwrite)
    if depth == "stereo":
        d = np.where(d > 0, d, np.float32(-1)).astype(np.float32)
    _io.write_rgb(out["rgb"], rgb, overwrite=True)
    _io.write_label_png(out["mask"], mask, overwrite=True)
    save_grasps(out["grasps"], sample["grasps"], overwrite=True)
    _io.write_float_tiff(out[depth], d, overwrite=True)
    return out


def find_scenes(root: os.PathLike | str) -> list[Path]:
    """The scene prefixes under ``root`` (any depth): each ``<prefix>_grasps.txt`` with a ``<prefix>_RGB.png``.

    Sorted by path.  FileNotFoundError when ``root`` is not a folder or holds
    no scene.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such dataset directory")
    found = []
    for p in sorted(root.rglob("*_grasps.txt")):
        prefix = Path(str(p)[: -len("_grasps.txt")])
        if p.is_file() and Path(str(prefix) + "_RGB.png").is_file():
            found.append(prefix)
    if not found:
        raise FileNotFoundError(f"{root}: no Jacquard scenes (<prefix>_grasps.txt beside <prefix>_RGB.png) under it")
    return found


class JacquardDataset:
    """The Jacquard scenes of a folder, loaded on access (``load_sample``).

    root: the folder (scenes found at any depth by ``find_scenes``).  split:
    None for every scene, or a sequence of positions into the sorted scenes
    (e.g. from ``splits.image_wise(len(ds))`` or
    ``splits.object_wise(ds.object_ids())``).  depth: 'perfect' or 'stereo'.

    ``prefixes`` lists the scenes of the split; ``ds[i]``, ``len(ds)`` and
    iteration follow.  ``object_ids()`` gives each scene's ShapeNet model
    id (the name after ``<n>_``, else the folder name), for object-wise folds.
    A bad split raises ValueError naming it.

    >>> import tempfile, pathlib
    >>> root = pathlib.Path(tempfile.mkdtemp())
    >>> s = {"rgb": np.zeros((8, 8, 3), np.uint8), "depth": np.ones((8, 8), np.float32), "grasps": [[4, 4, 3, 1, 0]]}
    >>> for n in (0, 1):
    ...     _ = save_sample(root / "abc" / f"{n}_abc", s)
    >>> ds = JacquardDataset(root)
    >>> len(ds), ds.object_ids(), ds[1]["meta"]["scene"]
    (2, ['abc', 'abc'], 1)
    """

    def __init__(self, root: os.PathLike | str, split=None, depth: str = "perfect"):
        checks.check_choice(depth, "depth", tuple(_DEPTHS))
        self.root = Path(root)
        self.depth = depth
        self._all = find_scenes(self.root)
        if split is None:
            self.prefixes = list(self._all)
        else:
            arr = np.asarray(split)
            if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
                raise ValueError(f"split: expected a 1-D sequence of integer scene positions, got {arr.dtype} shape {arr.shape}")
            bad = [int(i) for i in arr if not 0 <= int(i) < len(self._all)]
            if bad:
                raise ValueError(f"split: positions {bad[:10]} are not among the {len(self._all)} scenes under {self.root}")
            if len(set(arr.tolist())) != len(arr):
                raise ValueError("split: contains repeated positions")
            self.prefixes = [self._all[int(i)] for i in sorted(arr.tolist())]
        self.indices = list(range(len(self.prefixes)))

    def __len__(self) -> int:
        return len(self.prefixes)

    def __getitem__(self, i) -> dict:
        pos = checks.check_position(i, len(self), "JacquardDataset", "scene")
        return load_sample(self.prefixes[pos], depth=self.depth)

    def __iter__(self):
        for pos in range(len(self)):
            yield self[pos]

    def object_ids(self) -> list[str]:
        """The ShapeNet model id of each scene (``<n>_<model_id>``; else the scene's folder name)."""
        return [_scene_meta(p).get("model_id", p.parent.name) for p in self.prefixes]

    def __repr__(self) -> str:
        return f"JacquardDataset({str(self.root)!r}, {len(self)} scenes, depth={self.depth!r})"
