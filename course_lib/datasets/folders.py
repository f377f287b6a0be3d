"""A user's folder of grasp data: which layout it is, and its samples.

``evaluate --data <folder>`` accepts a Cornell, Jacquard or NeuroGrasp-layout
folder (docs/conventions.md).  ``detect_layout`` tells them apart by file
names alone, in this order:

* ``'grasplab'``: a GraspLab synthetic build (a ``manifest.json`` of
  ``course_lib.datasets.synthetic``), in the Cornell layout at the
  synthetic geometry: ``datasets.load`` reads it;
* ``'cornell'``: any ``pcdXXXXr.png`` under the folder (``cornell.CornellDataset``);
* ``'jacquard'``: any ``<prefix>_grasps.txt`` beside a ``<prefix>_RGB.png``
  (``jacquard.JacquardDataset``);
* ``'neurograsp'``: the folder, or folders just below it, holding a
  ``timestamps.txt`` (``neurograsp.load_sequence``; one sample a frame, events dropped).

``open_folder`` returns ``(layout, dataset)``; the NeuroGrasp dataset is a
list of the frames' samples without their events.  A folder that is none
of these raises ValueError naming it and the files looked for.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["LAYOUTS", "detect_layout", "open_folder"]

LAYOUTS = ("grasplab", "cornell", "jacquard", "neurograsp")


def _is_build(root: Path) -> bool:
    path = root / "manifest.json"
    if not path.is_file():
        return False
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError):
        return False
    from course_lib.datasets.synthetic.manifest import is_grasplab_manifest

    return is_grasplab_manifest(doc)


def _sequence_dirs(root: Path) -> list[Path]:
    if (root / "timestamps.txt").is_file():
        return [root]
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / "timestamps.txt").is_file())


def detect_layout(path: os.PathLike | str) -> str:
    """'grasplab', 'cornell', 'jacquard' or 'neurograsp' (see the module docstring).

    FileNotFoundError for a path that is not a folder; ValueError naming
    the folder when it holds none of the layouts.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp()); _ = (d / "pcd0100r.png").write_bytes(b"")
    >>> detect_layout(d)
    'cornell'
    """
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"--data: {root} is not a folder")
    if _is_build(root):
        return "grasplab"
    if next(root.rglob("pcd[0-9][0-9][0-9][0-9]*r.png"), None) is not None:
        return "cornell"
    for p in root.rglob("*_grasps.txt"):
        if Path(str(p)[: -len("_grasps.txt")] + "_RGB.png").is_file():
            return "jacquard"
    if _sequence_dirs(root):
        return "neurograsp"
    raise ValueError(
        f"--data: {root} holds no grasp data layout GraspLab reads: no Cornell pcdXXXXr.png, no Jacquard "
        "<prefix>_grasps.txt beside <prefix>_RGB.png, no NeuroGrasp timestamps.txt (in it or a folder below it)"
    )


def open_folder(path: os.PathLike | str, jacquard_depth: str = "perfect"):
    """``(layout, dataset)`` of a folder: a CornellDataset, a JacquardDataset, or a list of NeuroGrasp frames.

    jacquard_depth: 'perfect' or 'stereo' (Jacquard's two depth images).
    Errors as ``detect_layout`` and the layout's loader.
    """
    layout = detect_layout(path)
    root = Path(path)
    if layout == "grasplab":
        from course_lib.datasets import load

        return layout, load(root)
    if layout == "cornell":
        from course_lib.datasets.cornell import CornellDataset

        return layout, CornellDataset(root)
    if layout == "jacquard":
        from course_lib.datasets.jacquard import JacquardDataset

        return layout, JacquardDataset(root, depth=jacquard_depth)
    from course_lib.datasets.neurograsp import load_sequence

    frames = []
    for seq in _sequence_dirs(root):
        for s in load_sequence(seq):
            frames.append({k: v for k, v in s.items() if k not in ("events", "t_window_us")})
    return layout, frames
