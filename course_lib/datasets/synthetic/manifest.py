"""A synthetic build's ``manifest.json``: what it records, how a GraspLab build is recognised, when it is complete.

``build`` writes ``<out_dir>/manifest.json`` before it writes anything else
and rewrites it when it is done.  Its fields (JSON, in this order):

* ``generator``: ``"course_lib.datasets.synthetic"`` (``GENERATOR``) and
  ``version``: 1 -- the format marker.  A folder is a GraspLab build exactly
  when its manifest.json carries this generator (``is_grasplab_manifest``);
  only such a folder may be replaced with ``overwrite=True``.  This module
  is the one place readers take the marker from (``GENERATOR``,
  ``is_grasplab_manifest``, ``is_complete``): the loaders' check of a build
  (``datasets._fileio``) imports it from here rather than keep a copy.
* ``size`` ('tiny', 'small', 'full', 'test' or the count as a string), ``n`` (scenes),
  ``seed``, ``seed_rule``, ``shape`` [H, W], ``layout``;
* ``status``: ``"incomplete"`` from the moment the build starts writing
  until its last file is in place, then ``"complete"`` (``is_complete``).  A
  reader must refuse a set whose status is not ``"complete"``: rerunning the
  same ``build`` (or ``python -m course_lib data`` with the same arguments)
  finishes it;
* ``scenes``: one entry per scene (index, seed, light, shadows);
* ``sequences``: one entry per event sequence (index, seed, light, shadows,
  n_frames, emulator, path), and ``sequence_rule`` when there are any;
* ``with_positive`` (the 'test' set only, once complete): how many of its
  scenes have a positive grasp.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from course_lib.datasets.synthetic.scene import GENERATOR

__all__ = ["MANIFEST", "GENERATOR", "COMPLETE", "INCOMPLETE", "read_manifest", "is_grasplab_manifest", "is_complete",
           "write_manifest", "with_status"]

MANIFEST = "manifest.json"
COMPLETE, INCOMPLETE = "complete", "incomplete"  # the values of the manifest's "status"


def is_grasplab_manifest(doc) -> bool:
    """True if ``doc`` (parsed JSON) carries GraspLab's format marker, ``"generator": GENERATOR``."""
    return isinstance(doc, dict) and doc.get("generator") == GENERATOR


def is_complete(doc) -> bool:
    """True if the manifest ``doc`` says its build finished (``"status": "complete"``).

    >>> is_complete({"generator": "course_lib.datasets.synthetic", "status": "complete"})
    True
    >>> is_complete({"generator": "course_lib.datasets.synthetic", "status": "incomplete"})
    False
    """
    return is_grasplab_manifest(doc) and doc.get("status") == COMPLETE


def read_manifest(folder: Path) -> dict | None:
    """The GraspLab manifest of ``folder``, or None if it has none (missing, unreadable, or another program's)."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return doc if is_grasplab_manifest(doc) else None


def with_status(doc: dict, status: str) -> dict:
    """A copy of the manifest ``doc`` with ``status`` set (the keys keep their order)."""
    return {**doc, "status": status}


def write_manifest(folder: Path, doc: dict) -> None:
    """Write ``folder/manifest.json`` atomically (a temporary file beside it, then a rename)."""
    path = Path(folder) / MANIFEST
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)
