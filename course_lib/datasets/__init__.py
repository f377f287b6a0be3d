"""Grasp datasets: file formats, splits, and ``load(name)`` for the course's named sets.

Submodules load on first use (``datasets.cornell``, ``datasets.jacquard``,
``datasets.neurograsp``, ``datasets.splits``, ``datasets.synthetic``), so
importing this package costs nothing.

Named sets (``load(name)``, ``ensure(name)``, ``load_sequences(name)``, ``known_names()``):

* ``'tiny'``: ``DATA_DIR/tiny``, committed with the repository (CI's set);
* ``'small'``, ``'full'``: ``DATA_DIR/generated/<name>``, made by
  ``python -m course_lib data --size <name> --out data/generated``;
* ``'test'``: ``DATA_DIR/generated/test``, the fresh-seed test set: 240
  scenes (at least 200 with a positive grasp) from the reserved seed
  ``synthetic.seeds.TEST_SEED`` (7919), which no other build may use, so no training or
  validation set shares a scene with it; the build's usual light and shadow
  mix.  ``ensure('test')`` builds it there when it is missing (about a
  minute), as ``python -m course_lib data --size test`` does.

A set holds Cornell-layout scenes (``load``) and, in ``<set>/sequences/``,
NeuroGrasp-layout event sequences (``load_sequences`` lists them;
``neurograsp.load_sequence`` reads one).

``DATA_DIR`` is ``<repo>/data`` (the repo is the folder above
``course_lib/``), or the environment variable ``GRASPLAB_DATA_DIR`` when it
is set; it is read at each access.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

__all__ = ["load", "ensure", "load_sequences", "known_names", "data_dir", "DATA_DIR", "DatasetNotFoundError"]

_SUBMODULES = ("cornell", "jacquard", "neurograsp", "splits", "synthetic")
_KNOWN = ("tiny", "small", "full", "test")
_ENSURABLE = ("test", "small")  # the sets ``ensure`` builds when they are missing
_REPO = Path(__file__).resolve().parent.parent.parent


class DatasetNotFoundError(FileNotFoundError, ValueError):
    """A named dataset whose directory does not exist (yet); both a FileNotFoundError and a ValueError."""


def data_dir() -> Path:
    """The data directory: ``$GRASPLAB_DATA_DIR`` if set, else ``<repo>/data``."""
    env = os.environ.get("GRASPLAB_DATA_DIR")
    return Path(env) if env else _REPO / "data"


def known_names() -> list[str]:
    """The dataset names ``load`` knows: ``['tiny', 'small', 'full', 'test']``."""
    return list(_KNOWN)


def _path_of(name: str) -> Path:
    return data_dir() / name if name == "tiny" else data_dir() / "generated" / name


def load(name: str | None = None, split=None):
    """The named dataset as a ``cornell.CornellDataset``.

    name: 'tiny', 'small', 'full', 'test' (the fresh-seed test set), or the
    path of a directory in the Cornell layout; None reads ``$COURSE_DATA``
    (default 'tiny').  split: passed to ``CornellDataset`` (None: every
    sample; or a sequence of sample indices).

    A name that is neither known nor an existing directory raises ValueError
    listing the known names; a known set whose directory is missing raises
    ``DatasetNotFoundError`` (a FileNotFoundError and a ValueError) saying
    how to make it.  An incomplete GraspLab build is refused: a
    ``manifest.json`` whose status is not 'complete' raises ValueError, and a
    listed scene missing a file FileNotFoundError, both naming the command
    that finishes it (``python -m course_lib data ...``, which resumes).
    'test' is also refused (ValueError) where ``generated/test`` holds a
    GraspLab build that is not the test set (another size or seed), so a
    score on 'test' is always a score on scenes of the reserved seed.

    >>> load("no-such-set")
    Traceback (most recent call last):
    ...
    ValueError: unknown dataset 'no-such-set': expected one of ['tiny', 'small', 'full', 'test'] or an existing directory
    """
    from course_lib.datasets.cornell import CornellDataset

    root = _resolve(name)
    if (os.environ.get("COURSE_DATA", "tiny") if name is None else name) == "test":
        _check_test_build(root)
    return CornellDataset(root, split=split)


def _check_test_build(root: Path) -> None:
    """ValueError unless the GraspLab build in ``root`` (if any) is the test set: size 'test', its reserved seed."""
    from course_lib.datasets.synthetic.manifest import read_manifest
    from course_lib.datasets.synthetic.seeds import TEST_SEED

    doc = read_manifest(root)
    if doc is not None and (doc.get("size") != "test" or doc.get("seed") != TEST_SEED):
        raise ValueError(
            f"dataset 'test': {root} holds a GraspLab build of size {str(doc.get('size'))[:20]!r} and seed "
            f"{str(doc.get('seed'))[:20]}, not the fresh-seed test set (size 'test', seed {TEST_SEED}); move it "
            "away and run `python -m course_lib data --size test`")


def ensure(name: str, progress: bool = True, split=None):
    """``load(name)``, after building the set into ``DATA_DIR/generated/<name>`` if it is missing or unfinished.

    name: 'test' (the fresh-seed test set, 240 scenes, about a minute to
    build) or 'small' (1000 scenes and 100 event sequences, some minutes).
    A missing folder is built; an interrupted build (manifest status
    'incomplete') is resumed where it stopped (``synthetic.build``, which
    leaves finished scenes as they are); a complete set is only loaded.
    progress: tqdm progress bars while building.  split: passed to ``load``.
    A name other than these raises ValueError; ``load``'s errors pass
    through (a folder there that is not a GraspLab build is never written
    into: ``build`` refuses it).

    >>> ensure("tiny")
    Traceback (most recent call last):
    ...
    ValueError: ensure: name must be one of ['test', 'small'] (the sets it can build), got 'tiny'; use load('tiny')
    """
    if name not in _ENSURABLE:
        raise ValueError(f"ensure: name must be one of {list(_ENSURABLE)} (the sets it can build), got {name!r:.40}; "
                         f"use load({name!r:.40})")
    from course_lib.datasets.synthetic.manifest import is_complete, read_manifest

    path = _path_of(name)
    doc = read_manifest(path) if path.is_dir() else None
    if not path.is_dir() or not any(path.iterdir()) or (doc is not None and not is_complete(doc)):
        from course_lib.datasets.synthetic.builder import build

        build(path, name, progress=progress)
    return load(name, split=split)


def _resolve(name) -> Path:
    """The directory of a dataset name or path (None: ``$COURSE_DATA``, default 'tiny'); see ``load``."""
    if name is None:
        name = os.environ.get("COURSE_DATA", "tiny")
    name = os.fspath(name)
    if name in _KNOWN:
        path = _path_of(name)
        if not path.is_dir():
            if name == "tiny":
                how = "it ships with the repository (data/tiny), and course_lib.datasets.synthetic.build makes it"
            else:
                how = f"make it with `python -m course_lib data --size {name} --out data/generated`"
                if name in _ENSURABLE:
                    how += f" or course_lib.datasets.ensure({name!r})"
            raise DatasetNotFoundError(f"dataset {name!r}: {path} does not exist; {how}")
        return path
    if os.path.isdir(name):
        return Path(name)
    raise ValueError(f"unknown dataset {name!r}: expected one of {list(_KNOWN)} or an existing directory")


def load_sequences(name: str | None = None) -> list[Path]:
    """The event-sequence directories of a named dataset, sorted by name.

    name: as for ``load`` ('tiny', 'small', 'full', a directory, or None
    for ``$COURSE_DATA``, default 'tiny'), with the same errors.  Returns
    every folder ``<set>/sequences/*`` that holds a ``timestamps.txt`` (the
    NeuroGrasp layout that ``synthetic.build`` writes); [] when the set has
    none.  Read one with ``neurograsp.load_sequence(path)``, which yields
    one sample dict (rgb, depth, grasps, events of the frame's window, ...)
    per RGB frame.  An incomplete GraspLab build is refused as by ``load``;
    a sequence its manifest lists but whose folder lacks ``events.txt``,
    ``timestamps.txt`` or ``meta.json`` raises FileNotFoundError naming the
    file and the command that finishes the build.

    >>> [p.name for p in load_sequences("tiny")][:2]
    ['seq_0000', 'seq_0001']
    """
    from course_lib.datasets import _fileio

    root = _resolve(name)
    build = _fileio.build_manifest(root)
    if build is not None:
        listed = build.get("sequences", [])
        for entry in listed if isinstance(listed, list) else []:
            path = entry.get("path") if isinstance(entry, dict) else None
            if not isinstance(path, str):
                raise ValueError(f"{root / 'manifest.json'}: a sequence entry without a 'path': {str(entry)[:80]}")
            for f in ("timestamps.txt", "events.txt", "meta.json"):
                if not (root / path / f).is_file():
                    raise FileNotFoundError(
                        f"{root / path / f}: missing, so sequence {path} listed in {root / 'manifest.json'} is "
                        "incomplete; "
                        f"rerun `{_fileio.finish_command(root, build)}` to finish it (it resumes where it stopped)"
                    )
    folder = root / "sequences"
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_dir() and (p / "timestamps.txt").is_file())


def __getattr__(attr: str):
    if attr in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{attr}")
    if attr == "DATA_DIR":
        return data_dir()
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


def __dir__():
    return sorted(set(globals()) | set(_SUBMODULES) | {"DATA_DIR"})
