"""Building a named synthetic set on disk: scenes in the Cornell layout, event sequences in the NeuroGrasp layout.

``build(out_dir, size, seed)`` runs these steps, each a function below:

1. ``_check_request``: the size, seed and sequence count, before anything is
   touched (at most ``MAX_SCENES`` scenes and ``MAX_SEQUENCES`` sequences);
2. ``_plan``: what is in ``out_dir`` already.  An empty or missing folder is
   built fresh; a previous GraspLab build (its manifest.json carries the
   format marker, see ``manifest``) of the same n and seed is resumed, and one
   of another size or seed is replaced only with ``overwrite=True``; any
   other non-empty folder is refused, overwrite or not;
3. ``_remove_leftovers``: with overwrite, the previous build's scenes beyond
   the new size and sequences beyond the new count (their own files only);
4. the manifest, ``status: "incomplete"``, then ``_write_scenes`` and
   ``_write_sequences``, then the manifest again, ``status: "complete"``.

The build never deletes or replaces a file it did not write: in a previous
build's folder it touches only the scene files ``NN/pcdXXXX*`` and the
sequence files that build's manifest lists; a user's own files beside them
stay as they are.  Every scene and sequence is written to a staging folder
beside out_dir (``.<name>.partial``, marked as the build's own by a
``.grasplab-staging`` file; a folder of that name without it is refused)
and moved into place with its meta.json last, so an interrupted build
leaves no half-written scene that looks done, and rerunning the same build
resumes it and gives byte-identical files.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from course_lib.checks import check_int, check_seed
from course_lib.datasets.synthetic.arguments import SHAPES
from course_lib.datasets.synthetic.events import render_event_sequence
from course_lib.datasets.synthetic.manifest import (COMPLETE, INCOMPLETE, MANIFEST, read_manifest, with_status,
                                                    write_manifest)
from course_lib.datasets.synthetic.scene import GENERATOR, VERSION, render_scene
from course_lib.datasets.synthetic.seeds import CONDITIONS, SEED_STRIDE, TEST_SEED, scene_seed, stream

__all__ = ["build", "check_build", "sequence_folder", "BUILD_SIZES", "SEQUENCE_COUNTS", "SEQUENCE_FRAMES",
           "SEQUENCE_SEED_OFFSET", "SEQUENCE_EMULATOR", "MAX_SCENES", "MAX_SEQUENCES", "SIZE_SEEDS", "TEST_SEED",
           "TEST_MIN_POSITIVE", "count_positive_scenes"]

# 'full' is the size of the NeuroGrasp set.  'test' is the fresh-seed test set: 240 scenes from the reserved
# TEST_SEED, so that at least TEST_MIN_POSITIVE of them have a positive grasp (the build checks it).
BUILD_SIZES = {"tiny": 32, "small": 1000, "full": 8753, "test": 240}
SIZE_SEEDS = {"test": TEST_SEED}  # a size's own seed (build's seed=None); every other size defaults to 0
TEST_MIN_POSITIVE = 200  # the 'test' build refuses to call itself complete with fewer scenes that have a positive
SEQUENCE_COUNTS = {"tiny": 8, "small": 100, "full": 1000}  # build's default number of event sequences
SEQUENCE_FRAMES = {"tiny": (1, 2), "default": (3, 6)}  # RGB frames per build sequence (inclusive range), at 30 Hz
SEQUENCE_SEED_OFFSET = 500_000  # build sequence i of a set with seed s uses scene_seed(s, 500_000 + i)
SEQUENCE_EMULATOR = "davis346"  # the DVSEmulator preset of build's sequences
# The largest build: with these, scene seeds (s * 1_000_003 + i) and sequence seeds (s * 1_000_003 + 500_000 + i)
# of any two sets never meet, and a full-size request is some hours of rendering, not years.
MAX_SCENES = 100_000
MAX_SEQUENCES = 10_000
STAGING_MARK = ".grasplab-staging"  # the file that marks a staging folder (beside out_dir) as the build's own

_MAX_LISTED_FRAMES = 10_000  # a previous manifest listing more frames for one sequence is not a build of ours
_SCENE_FILES = ("r.png", "d.tiff", "cpos.txt", "cneg.txt", "mask.png", "meta.json")
_CORNELL_KEYS = ("rgb", "depth", "K", "grasps", "neg_grasps", "objects", "meta")


def sequence_folder(index: int) -> str:
    """The folder of a build's sequence ``index``, below ``sequences/``: ``seq_0003`` for 3."""
    return f"seq_{int(index):04d}"


# --------------------------------------------------------------------------
# 1. the request


def _check_seed_for(size_name: str, seed) -> int:
    """The set seed of a build of ``size_name`` (None: the size's own, ``SIZE_SEEDS`` or 0), or ValueError.

    The test set's seed is reserved: 'test' takes only TEST_SEED, and no other size takes it.
    """
    if seed is None:
        return SIZE_SEEDS.get(size_name, 0)
    seed = check_seed(seed)
    if size_name == "test" and seed != TEST_SEED:
        raise ValueError(f"seed: the 'test' set is always built from its reserved seed TEST_SEED = {TEST_SEED}, "
                         f"got {seed}; leave seed out (None), or build another size for other seeds")
    if size_name != "test" and seed == TEST_SEED:
        raise ValueError(f"seed: {seed} is TEST_SEED, reserved for the fresh-seed test set (size 'test'), so that "
                         "no training or validation set shares a scene with it; choose another seed")
    return seed


def _check_request(size, seed, sequences) -> tuple[int, str, int, int | None]:
    """(n scenes, the size's name, seed, sequences or None), or ValueError naming the bad argument."""
    if isinstance(size, str):
        if size not in BUILD_SIZES:
            raise ValueError(f"size: expected one of {list(BUILD_SIZES)} or a positive integer, got {size!r}")
        n, size_name = BUILD_SIZES[size], size
    else:
        try:
            n = check_int(size, "size", low=1, high=MAX_SCENES)
        except ValueError as err:
            raise ValueError(f"{err} (size is one of {list(BUILD_SIZES)} or a number of scenes, "
                             f"at most MAX_SCENES = {MAX_SCENES})") from None
        size_name = str(n)
    seed = _check_seed_for(size_name, seed)
    if sequences is not None:
        try:
            sequences = check_int(sequences, "sequences", low=0, high=MAX_SEQUENCES)
        except ValueError as err:
            raise ValueError(f"{err} (sequences is None for the size's default, or a count of at most "
                             f"MAX_SEQUENCES = {MAX_SEQUENCES})") from None
    return n, size_name, seed, sequences


# --------------------------------------------------------------------------
# 2. what is there already


@dataclass
class _Plan:
    """What ``build`` does to out_dir: ``previous`` is the GraspLab manifest found there (or None), ``same``
    whether it is this build (same version, n, seed and shape), ``prev_seqs`` its sequence entries and
    ``n_seq`` the number of sequences to build."""

    previous: dict | None
    same: bool
    prev_seqs: list = field(default_factory=list)
    n_seq: int = 0


def _previous_sequences(out: Path, previous: dict | None) -> list[dict]:
    """The previous build's sequence entries whose path is a folder of its own ``sequences/``."""
    entries = previous.get("sequences", []) if previous is not None else []
    if not isinstance(entries, list):
        raise ValueError(f"{out / MANIFEST}: 'sequences' is not a list; this is not a build GraspLab can replace")
    seq_root = (out / "sequences").resolve()
    keep = []
    for e in entries:
        ok = isinstance(e, dict) and isinstance(e.get("path"), str) and (out / e["path"]).resolve().parent == seq_root
        if not ok or not isinstance(e.get("n_frames"), int) or not 0 <= e["n_frames"] <= _MAX_LISTED_FRAMES:
            raise ValueError(f"{out / MANIFEST}: sequence entry {e!r:.80} is malformed; this is not a build "
                             "GraspLab can replace (remove the folder yourself, or choose another)")
        keep.append(e)
    return keep


def _plan(out: Path, n: int, size_name: str, seed: int, sequences: int | None, overwrite: bool) -> _Plan:
    """Look at out_dir and decide; ValueError (naming the folder) where build must not write there."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a directory")
    non_empty = out.is_dir() and any(out.iterdir())
    previous = read_manifest(out) if non_empty else None
    if non_empty and previous is None:
        raise ValueError(
            f"out_dir: {out} is not empty and is not a GraspLab build (it has no manifest.json with "
            f"\"generator\": \"{GENERATOR}\"); refusing to write into it, with or without overwrite "
            "(overwrite only replaces a previous GraspLab build). Choose an empty or new directory")
    same = previous is not None and previous.get("version") == VERSION and previous.get("n") == n \
        and previous.get("seed") == seed and previous.get("shape") == list(SHAPES["davis"])
    prev_seqs = _previous_sequences(out, previous)
    if sequences is None:
        n_seq = max(SEQUENCE_COUNTS.get(size_name, 0), len(prev_seqs) if same else 0)
    else:
        n_seq = sequences
    if previous is not None and not same and not overwrite:
        raise ValueError(
            f"out_dir: {out} holds a GraspLab build of a different size or seed (n={previous.get('n')!r:.20}, "
            f"seed={previous.get('seed')!r:.30}); refusing to write into it. Pass overwrite=True (or --overwrite "
            f"on the command line) to replace it with the {size_name!r} set with seed={seed}, or choose an "
            "empty directory")
    if same and n_seq < len(prev_seqs) and not overwrite:
        raise ValueError(
            f"sequences: {out} holds {len(prev_seqs)} sequences from a previous build and {n_seq} were asked for; "
            f"pass overwrite=True to remove sequences {n_seq}..{len(prev_seqs) - 1}, or sequences=None to keep them")
    staging = staging_folder(out)
    if staging.exists() and not (staging / STAGING_MARK).is_file():
        raise ValueError(f"out_dir: the build stages its files in {staging}, which exists and was not made by a "
                         "GraspLab build (it has no .grasplab-staging file); remove or rename it, or choose another "
                         "out_dir")
    return _Plan(previous, same, prev_seqs, n_seq)


def staging_folder(out: Path) -> Path:
    """The folder beside ``out`` where build writes each scene and sequence before moving it in."""
    return out.parent / f".{out.name}.partial"


def _fresh_staging(staging: Path) -> None:
    """Empty the staging folder (the build's own, see ``_plan``) and mark it as the build's."""
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    (staging / STAGING_MARK).write_text("a GraspLab build writes here; it is removed when the build ends\n")


# --------------------------------------------------------------------------
# 3. a previous build's files beyond the new size


def _scene_paths(out: Path, index: int) -> list[Path]:
    """The files ``cornell.save_sample`` writes for scene ``index``, meta.json last."""
    from course_lib.datasets import cornell

    folder = out / cornell.sample_folder(index)
    return [folder / f"pcd{index:04d}{suffix}" for suffix in _SCENE_FILES]


def _sequence_files(folder: Path, n_frames: int) -> list[Path]:
    """The files ``neurograsp.save_sequence`` writes for a sequence of ``n_frames`` RGB frames, meta.json first."""
    from course_lib.datasets.neurograsp import frame_name

    frames = [folder / sub / f"{frame_name(k)}{ext}" for k in range(n_frames)
              for sub, ext in (("frames", ".png"), ("labels", ".txt"), ("depth", ".tiff"))]
    return [folder / "meta.json", folder / "events.txt", folder / "timestamps.txt", *frames]


def _remove_files(paths, top: Path) -> None:
    """Unlink ``paths`` where they exist, then the folders strictly below ``top`` that this left empty."""
    folders = set()
    for p in paths:
        p.unlink(missing_ok=True)
        folders.update(q for q in p.parents if q != top and top in q.parents)
    for d in sorted(folders, key=lambda q: len(q.parts), reverse=True):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()


def _remove_leftovers(out: Path, plan: _Plan, n: int) -> None:
    """With overwrite: the previous build's scenes from n on and sequences from n_seq on (their files only)."""
    prev_n = plan.previous.get("n", 0) if plan.previous is not None and not plan.same else 0
    prev_n = prev_n if isinstance(prev_n, int) and not isinstance(prev_n, bool) else 0
    extra_scenes = range(n, min(prev_n, MAX_SCENES))
    extra_seqs = plan.prev_seqs[plan.n_seq:]
    if not extra_scenes and not extra_seqs:
        return
    write_manifest(out, with_status(plan.previous, INCOMPLETE))  # the old set is no longer whole
    for i in extra_scenes:
        paths = _scene_paths(out, i)[::-1]  # meta.json first: a scene without it is not done
        _remove_files(paths, paths[0].parent)
    for e in extra_seqs:
        _remove_files(_sequence_files(out / e["path"], e["n_frames"]), out / "sequences")


# --------------------------------------------------------------------------
# 4. the manifest, scenes and sequences


def _build_conditions(seed: int) -> tuple[str, bool]:
    """The light condition and shadows of a build's scene: dark one time in three, shadows one in two."""
    u = stream(seed, CONDITIONS, 1).random(2)
    return ("dark" if u[0] < 1 / 3 else "light"), bool(u[1] < 0.5)


def _scene_entries(seed: int, n: int) -> list[dict]:
    """The manifest entries of a build's n scenes: index, seed, light, shadows."""
    scenes = []
    for i in range(n):
        light, shadows = _build_conditions(scene_seed(seed, i))
        scenes.append({"index": i, "seed": scene_seed(seed, i), "light": light, "shadows": shadows})
    return scenes


def _sequence_entries(seed: int, count: int, size_name: str) -> list[dict]:
    """The manifest entries of a build's first ``count`` sequences (see build)."""
    lo, hi = SEQUENCE_FRAMES.get(size_name, SEQUENCE_FRAMES["default"])
    entries = []
    for i in range(count):
        s = scene_seed(seed, SEQUENCE_SEED_OFFSET + i)
        n_frames = int(stream(s, CONDITIONS, 2).integers(lo, hi + 1))
        entries.append({"index": i, "seed": s, "light": "light" if i % 2 == 0 else "dark",
                        "shadows": _build_conditions(s)[1], "n_frames": n_frames, "emulator": SEQUENCE_EMULATOR,
                        "path": f"sequences/{sequence_folder(i)}"})
    return entries


def _new_manifest(n: int, size_name: str, seed: int, scenes: list, seq_entries: list) -> dict:
    """The manifest of this build, status 'incomplete' (see the ``manifest`` module for the fields)."""
    manifest = {"generator": GENERATOR, "version": VERSION, "size": size_name, "n": n, "seed": seed,
                "seed_rule": f"scene i: render_scene(seed * {SEED_STRIDE} + i, light, shadows as listed)",
                "shape": list(SHAPES["davis"]), "layout": "cornell (course_lib.datasets.cornell.save_sample)",
                "status": INCOMPLETE, "scenes": scenes, "sequences": seq_entries}
    if seq_entries:
        manifest["sequence_rule"] = (
            f"sequence i: render_event_sequence(seed * {SEED_STRIDE} + {SEQUENCE_SEED_OFFSET} + i, light, "
            "n_rgb_frames=n_frames, emulator, shadows as listed), written by neurograsp.save_sequence to path")
    return manifest


def _move_in(staged: list[Path], staging: Path, out: Path) -> None:
    """Move staged files to the same place below ``out``, in order (the caller puts meta.json last)."""
    for src in staged:
        dst = out / Path(src).relative_to(staging)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


def _write_scene(out: Path, staging: Path, entry: dict) -> None:
    """Render and save one build scene: staged, then moved in with its meta.json last."""
    from course_lib.datasets import cornell  # imported here: synthetic scenes render without it

    i = entry["index"]
    sample = render_scene(entry["seed"], light=entry["light"], shadows=entry["shadows"])
    sample = {k: sample[k] for k in _CORNELL_KEYS} | {"meta": {
        **sample["meta"], "grasp_ids": sample["grasp_ids"], "neg_grasp_ids": sample["neg_grasp_ids"],
        "neg_kinds": sample["neg_kinds"], "build_index": i}}
    _fresh_staging(staging)
    staged = cornell.save_sample(staging, i, sample)
    _scene_paths(out, i)[-1].unlink(missing_ok=True)  # a scene with an old meta.json would look done half-way
    _move_in(sorted(staged.values(), key=lambda p: Path(p).name.endswith("meta.json")), staging, out)


def _sequence_done(folder: Path, entry: dict) -> bool:
    """True if ``folder`` holds a finished sequence of this manifest entry (its meta.json arrives last)."""
    try:
        doc = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    meta = doc.get("meta", {}) if isinstance(doc, dict) else {}
    return (meta.get("seed") == entry["seed"] and meta.get("build_entry") == entry
            and (folder / "events.txt").is_file() and (folder / "timestamps.txt").is_file())


def _write_sequence(out: Path, staging: Path, entry: dict, previous: dict | None) -> None:
    """Render, emulate and save one build sequence: staged, then moved in with its meta.json last.

    previous: the manifest entry of the sequence this one replaces (its files are removed first), or None.
    """
    from course_lib.datasets import neurograsp

    q = render_event_sequence(entry["seed"], entry["light"], n_rgb_frames=entry["n_frames"],
                              emulator=entry["emulator"], shadows=entry["shadows"])
    meta = {**q["meta"], "build_index": entry["index"], "build_entry": entry,
            "n_events": int(len(q["events"])), "classes": [o["class"] for o in q["objects_per_frame"][0]]}
    _fresh_staging(staging)
    staged = staging / entry["path"]
    neurograsp.save_sequence(staged, q["rgb_frames"], q["rgb_t_us"], q["labels"], q["events"], meta=meta,
                             depth=q["depth"], K=q["K"], sensor_size=q["sensor_size"])
    final = out / entry["path"]
    old = _sequence_files(final, previous["n_frames"]) if previous is not None else []
    _remove_files([final / "meta.json"] + old, out / "sequences")
    files = sorted((p for p in staged.rglob("*") if p.is_file()), key=lambda p: (p == staged / "meta.json", str(p)))
    _move_in(files, staging, out)


def _write_scenes(out: Path, staging: Path, scenes: list, resume: bool, progress: bool, desc: str) -> None:
    from tqdm.auto import tqdm

    for entry in tqdm(scenes, desc=desc, unit="scene", disable=not progress):
        if resume and all(p.is_file() for p in _scene_paths(out, entry["index"])):
            continue
        _write_scene(out, staging, entry)


def _write_sequences(out: Path, staging: Path, entries: list, previous: dict, resume: bool, progress: bool,
                     desc: str) -> None:
    """Write the sequences; previous: {path: the previous build's manifest entry of that folder}."""
    from tqdm.auto import tqdm

    for entry in tqdm(entries, desc=desc, unit="seq", disable=not progress or not entries):
        old = previous.get(entry["path"])
        if resume and old == entry and _sequence_done(out / entry["path"], entry):
            continue
        _write_sequence(out, staging, entry, old)


def count_positive_scenes(out_dir, n: int) -> int:
    """How many of the scenes 0..n-1 written in ``out_dir`` (Cornell layout) have at least one positive grasp.

    A scene counts when its ``pcdXXXXcpos.txt`` holds a rectangle (``cornell.load_rects``); a missing file
    raises FileNotFoundError naming it.
    """
    from course_lib.datasets import cornell

    out = Path(out_dir)
    return sum(len(cornell.load_rects(_scene_paths(out, i)[2])) > 0 for i in range(n))


def _check_test_set(out: Path, manifest: dict) -> dict:
    """The 'test' build's manifest with ``with_positive``; RuntimeError if fewer than TEST_MIN_POSITIVE."""
    k = count_positive_scenes(out, manifest["n"])
    if k < TEST_MIN_POSITIVE:
        raise RuntimeError(
            f"{out}: only {k} of the test set's {manifest['n']} scenes have a positive grasp, fewer than "
            f"TEST_MIN_POSITIVE = {TEST_MIN_POSITIVE}; the generator labels fewer scenes than it did, so raise "
            "BUILD_SIZES['test'] (course_lib/datasets/synthetic/builder.py). The set stays marked incomplete")
    return {**manifest, "with_positive": k}


def check_build(out_dir, size, seed=None, overwrite: bool = False, sequences=None) -> None:
    """Raise the ValueError that ``build`` with these arguments would raise before writing anything, else None.

    For a command line that checks its arguments before it prints a banner; it writes nothing.

    >>> import tempfile
    >>> check_build(tempfile.mkdtemp(), 10**20)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: size: expected an integer in [1, 100000], got 100000000000000000000 (size is one of ...
    """
    n, size_name, seed, sequences = _check_request(size, seed, sequences)
    _plan(Path(out_dir), n, size_name, seed, sequences, overwrite)


def build(out_dir, size, seed=None, overwrite: bool = False, resume: bool = True, progress: bool = True,
          sequences=None) -> Path:
    """Write a synthetic grasp set in the Cornell layout, with event sequences; returns the directory.

    out_dir: the directory (made if missing).  size: 'tiny' (32 scenes),
    'small' (1000), 'full' (8753, the size of the NeuroGrasp set), 'test'
    (240, the fresh-seed test set, below) or a positive int, at most
    ``MAX_SCENES`` (100,000).  seed: the set's seed (None: the size's own,
    0 for every size but 'test'); scene i is ``render_scene(scene_seed(seed,
    i), light=..., shadows=...)`` (``seed * 1_000_003 + i``), 260 x 346,
    dark one time in three and with shadows one in two, drawn from that
    seed; it is written by ``cornell.save_sample`` (files ``pcdXXXX*`` in
    ``f"{i // 100:02d}"``).

    The test set ('test'): seed ``TEST_SEED`` (7919), reserved for it:
    'test' with any other seed, and any other size with TEST_SEED, raise
    ValueError, so no other GraspLab build shares a scene seed with it (a
    build's seeds lie in ``[seed * 1_000_003, (seed + 1) * 1_000_003)``).
    It has the same light and shadow mix as every build and no event
    sequences by default.  Its 240 scenes are more than the 200 it promises
    with a positive grasp: the build counts them (``with_positive`` in its
    manifest) and, with fewer than ``TEST_MIN_POSITIVE`` (200), raises
    RuntimeError and leaves the set marked incomplete.  GraspLab's own
    choice: a fixed count, not "render until 200", so scene i of the test
    set is the same seed whatever the generator labels.

    sequences: how many event sequences to emulate as well, at most
    ``MAX_SEQUENCES`` (10,000); None: the size's default in
    ``SEQUENCE_COUNTS`` (tiny 8, small 100, full 1000, an integer size 0), or
    the previous build's count if it made more.  Sequence i is
    ``render_event_sequence(scene_seed(seed, 500_000 + i), light, ...)``,
    'light' for even i and 'dark' for odd i, with 1-2 ('tiny') or 3-6 RGB
    frames at 30 Hz, written by ``neurograsp.save_sequence`` to
    ``out_dir/sequences/seq_XXXX/``.  ``manifest.json`` records the set and
    says ``"status": "incomplete"`` until the build has finished (see the
    ``manifest`` module).

    resume: skip the scenes and sequences of a previous build of the same
    (n, seed) that are complete.  overwrite: allow replacing a previous
    GraspLab build of another size or seed, or asking for fewer sequences
    than it made (its scenes and sequences beyond the new ones are removed).
    A non-empty folder that is not a GraspLab build is refused either way:
    ValueError naming the folder.  progress: tqdm progress bars.

    >>> import tempfile
    >>> root = build(tempfile.mkdtemp() + "/set", 2, seed=1, progress=False)
    >>> sorted(p.name for p in (root / "00").iterdir())[:3]
    ['pcd0000cneg.txt', 'pcd0000cpos.txt', 'pcd0000d.tiff']
    """
    n, size_name, seed, sequences = _check_request(size, seed, sequences)
    out = Path(out_dir)
    plan = _plan(out, n, size_name, seed, sequences, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out, plan, n)

    seq_entries = _sequence_entries(seed, plan.n_seq, size_name)
    manifest = _new_manifest(n, size_name, seed, _scene_entries(seed, n), seq_entries)
    write_manifest(out, manifest)
    staging = staging_folder(out)
    previous = {e["path"]: e for e in plan.prev_seqs[:plan.n_seq]}
    try:
        _write_scenes(out, staging, manifest["scenes"], resume and plan.same, progress, f"synthetic {size_name}")
        _write_sequences(out, staging, seq_entries, previous, resume and plan.same, progress,
                         f"synthetic {size_name} sequences")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if size_name == "test":
        manifest = _check_test_set(out, manifest)
    write_manifest(out, with_status(manifest, COMPLETE))
    return out
