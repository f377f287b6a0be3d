"""NeuroGrasp-style sequences: RGB frames, DVS events and per-frame grasp labels.

NeuroGrasp pairs RGB frames with the events of the same scene and labels
grasp rectangles on the frames (the paper's Table I lists its data).  This
module reads and writes GraspLab's directory layout for such a sequence:

* ``events.txt``: one event a line, ``t x y p`` (see ``load_events``);
* ``timestamps.txt``: ``frameNumber timestamp`` lines, the timestamp in the
  same units as the events (integers: microseconds; with a '.' or an
  exponent: seconds);
* ``frames/frame_NNNNNN.png``: the RGB frame ``NNNNNN`` (= frameNumber);
* ``labels/frame_NNNNNN.txt``: its grasp rectangles, one a line,
  ``x1 y1 x2 y2 x3 y3 x4 y4`` (the corners, p0 -> p1 the opening edge);
* ``depth/frame_NNNNNN.tiff``: float32 depth in metres (optional);
* ``meta.json``: ``{"version": 1, "sensor_size": [H, W], "K": 3x3,
  "has_depth": bool, "meta": {light, seed, ...}}`` (optional).

Events are ``EVENT_DTYPE`` arrays (re-exported here from
``course_lib.eventtypes``): t int64 microseconds, x, y uint16, p +1/-1,
sorted by t.

The module stays one file (about 540 lines): it is one layout, whose
readers and writers (events, timestamps, labels, the whole sequence) share
its time-format rules and are only used together.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from course_lib import checks
from course_lib.datasets import _fileio as _io
from course_lib.datasets.cornell_rects import rects_from_corners
from course_lib.eventtypes import EVENT_DTYPE, as_events
from course_lib.grasp import as_grasps, to_corners

__all__ = [
    "EVENT_DTYPE",
    "load_events",
    "save_events",
    "load_timestamps",
    "load_labels",
    "save_labels",
    "save_sequence",
    "load_sequence",
    "frame_name",
    "MAX_TIME_US",
]

MAX_TIME_US = 2**53
"""The largest |t| a file may hold, in microseconds (about 285 years): beyond it a float seconds value cannot
hold whole microseconds, and t arithmetic would come near int64's wrap at 2^63 (9.2e18 us)."""

_FORMATS = ("auto", "seconds", "microseconds")
_DETECT_LINES = 1000
_WRITE_CHUNK = 100_000
_SECONDS_RECORD = np.dtype([("t", "<f8"), ("x", "<i8"), ("y", "<i8"), ("p", "<i8")])
_FLOAT_TOKEN = re.compile(r"[.eEnN]")  # a decimal point, an exponent, nan or inf


def frame_name(n: int) -> str:
    """The file stem of frame number ``n``: ``frame_000042`` for 42."""
    return f"frame_{int(n):06d}"


def _check_format(format: str) -> None:
    if format not in _FORMATS:
        raise ValueError(f"format: expected one of {_FORMATS}, got {format!r}")


def _detect_time_format(path: Path, column: int) -> str:
    """'seconds' if a time token of the first 1000 data lines has a '.', an exponent, nan or inf, else 'microseconds'."""
    seen = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            parts = text.split()
            if len(parts) > column and _FLOAT_TOKEN.search(parts[column]):
                return "seconds"
            seen += 1
            if seen >= _DETECT_LINES:
                break
    return "microseconds"


def _integral_column(path: Path, col: np.ndarray, what: str, lo: float, hi: float) -> np.ndarray:
    """col as int64, or ValueError naming the file and line of the first value outside [lo, hi] or not whole."""
    bad = ~np.isfinite(col) | (col != np.round(col)) | (col < lo) | (col > hi)
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: {what} {float(col[row]):g} is not an integer in [{lo}, {hi}]")
    return col.astype(np.int64)


def _times_us(path: Path, col: np.ndarray, fmt: str) -> np.ndarray:
    """Times as int64 microseconds, or ValueError naming the file and line of the first one out of range."""
    if fmt == "microseconds":
        bad = (col < -MAX_TIME_US) | (col > MAX_TIME_US)
        unit = "us"
    else:
        bad = ~np.isfinite(col)
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: timestamp {float(col[row]):g} is not a number")
        with np.errstate(over="ignore"):
            bad = ~(np.abs(col * 1e6) <= MAX_TIME_US)
        unit = "s"
    if bad.any():
        row = int(np.argmax(bad))
        limit = MAX_TIME_US if fmt == "microseconds" else MAX_TIME_US / 1e6
        raise ValueError(
            f"{path}, line {_io.data_line_number(path, row)}: timestamp {float(col[row]):g} {unit} is out of range "
            f"(|t| <= {limit:g} {unit}, i.e. 2^53 microseconds)"
        )
    if fmt == "microseconds":
        return col.astype(np.int64)
    return np.round(col * 1e6).astype(np.int64)


def load_events(path: os.PathLike | str, format: str = "auto", sort: bool = False) -> np.ndarray:
    """Events from a text file, one ``t x y p`` a line, as an ``EVENT_DTYPE`` array.

    Two forms are read:

    * 'seconds': t a float in seconds (rounded to whole microseconds), e.g.
      the RPG / ESIM ``events.txt``;
    * 'microseconds': t an integer number of microseconds.

    format='auto' picks 'seconds' when a t token of the first 1000 data
    lines has a '.', an exponent, nan or inf, and 'microseconds' otherwise
    (so a file of whole-second integer times needs ``format='seconds'``).
    Polarity is read by value in either form: p in {0, 1} or in {-1, 1}, 0
    and -1 both meaning "darker" (a file may not mix 0 and -1).  Blank lines
    and '#' comments are skipped.

    t must not decrease: the first line out of order raises ValueError naming
    the file and the line, unless ``sort=True`` (a stable sort by t).  A line
    with the wrong number of fields or a bad token, a time beyond
    ``MAX_TIME_US`` (2^53 us, about 285 years; e.g. 1e300 s, or 9.3e12 s,
    which would wrap int64), x or y not an integer in [0, 65535], or another
    polarity raises ValueError naming the file and line.  Parsing is vectorised (np.loadtxt); the line of an error is found
    by a second pass only when there is one.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "events.txt"
    >>> _ = p.write_text("0.000010 3 4 1\\n0.000025 5 6 0\\n")
    >>> load_events(p)
    array([(10, 3, 4,  1), (25, 5, 6, -1)],
          dtype=[('t', '<i8'), ('x', '<u2'), ('y', '<u2'), ('p', 'i1')])
    """
    path = Path(path)
    _check_format(format)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    fmt = _detect_time_format(path, 0) if format == "auto" else format
    if fmt == "microseconds":
        data = _io.load_table(path, 4, np.int64)
        t, x, y, p = _times_us(path, data[:, 0], fmt), data[:, 1], data[:, 2], data[:, 3]
    else:
        try:  # fast path: float t, integer x y p, all parsed in C
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
                rec = np.loadtxt(path, dtype=_SECONDS_RECORD, ndmin=1, comments="#")
        except ValueError:  # a bad line, or x y p written as floats: parse all as floats, then check
            data = _io.load_table(path, 4, np.float64)
            t = _times_us(path, data[:, 0], fmt)
            x = _integral_column(path, data[:, 1], "x", 0, 65535)
            y = _integral_column(path, data[:, 2], "y", 0, 65535)
            p = _integral_column(path, data[:, 3], "polarity", -1, 1)
        else:
            t, x, y, p = _times_us(path, rec["t"], fmt), rec["x"], rec["y"], rec["p"]
    for col, what in ((x, "x"), (y, "y")):
        bad = (col < 0) | (col > 65535)
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: {what} {col[row]} is not in [0, 65535]")
    bad = (p != 1) & (p != 0) & (p != -1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: polarity {p[row]} is not 0, 1 or -1")
    zero, minus = p == 0, p == -1
    if zero.any() and minus.any():
        row = int(max(np.argmax(zero), np.argmax(minus)))
        raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: polarity {p[row]} mixes the 0/1 and -1/+1 forms")
    ev = np.empty(len(t), dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"] = t, x, y
    ev["p"] = np.where(p > 0, 1, -1)
    if len(ev) > 1:
        down = np.flatnonzero(np.diff(ev["t"]) < 0)
        if down.size:
            if not sort:
                row = int(down[0]) + 1
                raise ValueError(
                    f"{path}, line {_io.data_line_number(path, row)}: t = {ev['t'][row]} us is earlier than the line "
                    "before; events must be sorted by t (pass sort=True to sort them)"
                )
            ev = ev[np.argsort(ev["t"], kind="stable")]
    return ev


def save_events(path: os.PathLike | str, ev, format: str = "microseconds", overwrite: bool = False) -> Path:
    """Write events as ``t x y p`` lines; returns the path.

    format 'microseconds': t integer microseconds, p -1/+1.  'seconds': t in
    seconds with 6 decimals (exact; needs t >= 0), p 0/1.  ``load_events``
    reads either back exactly.  ev must be an ``EVENT_DTYPE``-like array
    sorted by t; an existing file raises FileExistsError unless
    ``overwrite=True``.
    """
    path = Path(path)
    if format not in ("seconds", "microseconds"):
        raise ValueError(f"format: expected 'seconds' or 'microseconds', got {format!r}")
    ev = as_events(ev, "ev")
    _io.check_writable([path], overwrite)
    t = ev["t"].astype(np.int64)
    if format == "microseconds":
        cols = np.stack([t, ev["x"], ev["y"], ev["p"]], axis=1)
        line = "%d %d %d %d\n"
    else:
        if t.size and t.min() < 0:
            raise ValueError("ev['t']: the 'seconds' format needs t >= 0; use format='microseconds'")
        cols = np.stack([t // 1_000_000, t % 1_000_000, ev["x"], ev["y"], (ev["p"] > 0).astype(np.int64)], axis=1)
        line = "%d.%06d %d %d %d\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        # one C-level % per chunk of rows: no Python loop per event
        for start in range(0, len(cols), _WRITE_CHUNK):
            chunk = cols[start : start + _WRITE_CHUNK]
            fh.write((line * len(chunk)) % tuple(chunk.ravel().tolist()))
    return path


def load_timestamps(path: os.PathLike | str, format: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """``(frame_numbers (T,) int64, t_us (T,) int64)`` from ``timestamps.txt`` lines ``frameNumber timestamp``.

    The timestamp's unit follows the rule of ``load_events`` ('auto':
    seconds if a timestamp has a '.' or an exponent, else microseconds).
    Frame numbers must be distinct non-negative integers and the timestamps
    strictly increasing and within ``MAX_TIME_US``; a bad line raises
    ValueError naming the file and line, and a file with no frame ValueError
    naming the file.
    """
    path = Path(path)
    _check_format(format)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    fmt = _detect_time_format(path, 1) if format == "auto" else format
    data = _io.load_table(path, 2, np.int64 if fmt == "microseconds" else np.float64)
    if len(data) == 0:
        raise ValueError(f"{path}: no frames (the file has no 'frameNumber timestamp' line)")
    frames = _integral_column(path, data[:, 0].astype(np.float64), "frame number", 0, 2**53)
    t = _times_us(path, data[:, 1], fmt)
    if len(t) > 1:
        down = np.flatnonzero(np.diff(t) <= 0)
        if down.size:
            row = int(down[0]) + 1
            raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: timestamp {t[row]} us is not after the line before")
    _, first = np.unique(frames, return_index=True)
    if len(first) != len(frames):
        row = int(np.setdiff1d(np.arange(len(frames)), first)[0])
        raise ValueError(f"{path}, line {_io.data_line_number(path, row)}: frame number {frames[row]} repeats")
    return frames, t


def load_labels(path: os.PathLike | str) -> np.ndarray:
    """(N, 5) grasps from a label file of ``x1 y1 x2 y2 x3 y3 x4 y4`` lines (p0 -> p1 the opening).

    The rectangles follow the rule of ``cornell.load_rects``
    (``cornell_rects.rects_from_corners``): a NaN/inf or zero-size rectangle is
    dropped with one warning per file giving the counts; corners beyond 1e6
    px or that are not a rectangle (5 degrees, 5 % / 1 px) raise ValueError
    naming the file and line, as does a line that is not 8 numbers.
    """
    values, lines = _io.read_float_rows(path, 8)
    return rects_from_corners(path, values.reshape(-1, 4, 2), lines)


def save_labels(path: os.PathLike | str, g, overwrite: bool = False) -> Path:
    """Write (N, 5) grasps as corner lines ``x1 y1 ... x4 y4`` (3 decimals); returns the path."""
    path = Path(path)
    corners = np.zeros((0, 4, 2)) if np.asarray(g).size == 0 else to_corners(as_grasps(g, "g"))
    _io.check_writable([path], overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(" ".join(f"{v:.3f}" for v in c.ravel()) + "\n" for c in corners), encoding="utf-8")
    return path


def _sequence_paths(root: Path, frames: Sequence[int]) -> dict[str, list[Path]]:
    return {
        "rgb": [root / "frames" / f"{frame_name(n)}.png" for n in frames],
        "labels": [root / "labels" / f"{frame_name(n)}.txt" for n in frames],
        "depth": [root / "depth" / f"{frame_name(n)}.tiff" for n in frames],
    }


def save_sequence(
    dir: os.PathLike | str,
    frames_rgb,
    t_us,
    labels,
    events,
    meta: dict | None = None,
    depth=None,
    overwrite: bool = False,
    K=None,
    sensor_size: tuple[int, int] | None = None,
) -> Path:
    """Write a sequence directory (layout in the module docstring); returns it.

    frames_rgb: (T, H, W, 3) uint8 (or a sequence of T such images), frame
    numbers 0..T-1.  t_us: (T,) strictly increasing integer microseconds.
    labels: T arrays of (M_k, 5) grasps.  events: an ``EVENT_DTYPE`` array,
    sorted, inside ``sensor_size``.  meta: JSON-able dict (light, seed, ...);
    its 'K' and 'sensor_size', if any, are used when the arguments are None.
    depth: None or (T, H, W) float metres (``checks.check_depth``: finite,
    0-10 m).  K: 3x3 (default: a 60 degree pinhole of the frame size).
    sensor_size: (H, W) of the event sensor (``checks.check_sensor_size``;
    default: the frame size).  Events and timestamps are written in
    microseconds; every time must be within ``MAX_TIME_US``, so that
    ``load_sequence`` reads the files back.

    Bad input raises ValueError naming the argument.  Existing files raise
    FileExistsError unless ``overwrite=True``; with it, depth files of these
    frames left from an earlier save are removed when ``depth`` is None.
    """
    root = Path(dir)
    frames_rgb = [checks.check_rgb(f, f"frames_rgb[{k}]") for k, f in enumerate(frames_rgb)]
    T = len(frames_rgb)
    if T == 0:
        raise ValueError("frames_rgb: a sequence needs at least one frame")
    shape = frames_rgb[0].shape[:2]
    for k, f in enumerate(frames_rgb):
        if f.shape[:2] != shape:
            raise ValueError(f"frames_rgb[{k}]: shape {f.shape[:2]} differs from frame 0's {shape}")
    t = np.asarray(t_us)
    if t.shape != (T,) or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"t_us: expected ({T},) integer microseconds, got shape {t.shape} dtype {t.dtype}")
    if T > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t_us: frame timestamps must be strictly increasing")
    if max(-int(t.min()), int(t.max())) > MAX_TIME_US:
        raise ValueError(f"t_us: frame timestamps must be within +-{MAX_TIME_US} us (2^53)")
    if len(labels) != T:
        raise ValueError(f"labels: expected {T} grasp arrays (one per frame), got {len(labels)}")
    grasps = [np.zeros((0, 5)) if np.asarray(g).size == 0 else as_grasps(g, f"labels[{k}]") for k, g in enumerate(labels)]
    meta = dict(meta or {})
    if K is None:
        K = meta.pop("K", None)
    else:
        meta.pop("K", None)
    K = _io.pinhole_K(shape[1], shape[0], 60.0) if K is None else _io.K_matrix(K)
    if sensor_size is None:
        sensor_size = meta.pop("sensor_size", None)
    else:
        meta.pop("sensor_size", None)
    sensor_size = checks.check_sensor_size(tuple(shape) if sensor_size is None else sensor_size)
    ev = as_events(events, "events")
    if ev.size and (ev["x"].max() >= sensor_size[1] or ev["y"].max() >= sensor_size[0]):
        raise ValueError(f"events: x or y outside sensor_size (H, W) = {sensor_size}")
    if ev.size and max(-int(ev["t"][0]), int(ev["t"][-1])) > MAX_TIME_US:
        raise ValueError(f"events: times must be within +-{MAX_TIME_US} us (2^53)")
    if depth is not None:
        if len(depth) != T:
            raise ValueError(f"depth: expected {T} depth images, got {len(depth)}")
        depth = [checks.check_depth(d, f"depth[{k}]", shape=shape) for k, d in enumerate(depth)]
    doc = {
        "version": 1,
        "sensor_size": list(sensor_size),
        "K": K.tolist(),
        "has_depth": depth is not None,
        "meta": _io.to_jsonable(meta, "meta"),
    }
    frames = list(range(T))
    paths = _sequence_paths(root, frames)
    singles = [root / "events.txt", root / "timestamps.txt", root / "meta.json"]
    _io.check_writable(singles + paths["rgb"] + paths["labels"] + paths["depth"], overwrite)

    root.mkdir(parents=True, exist_ok=True)
    save_events(root / "events.txt", ev, overwrite=True)
    (root / "timestamps.txt").write_text("".join(f"{n} {int(tk)}\n" for n, tk in zip(frames, t)), encoding="utf-8")
    for k in range(T):
        _io.write_rgb(paths["rgb"][k], frames_rgb[k], overwrite=True)
        save_labels(paths["labels"][k], grasps[k], overwrite=True)
        if depth is not None:
            _io.write_float_tiff(paths["depth"][k], depth[k], overwrite=True)
        elif paths["depth"][k].exists():
            paths["depth"][k].unlink()
    _io.write_json(root / "meta.json", doc, overwrite=True)
    return root


def _sequence_doc(root: Path, sensor_size) -> dict:
    """meta.json of a sequence, checked: {'K': 3x3 or None, 'sensor_size': (H, W) or None, 'has_depth', 'meta'}."""
    path = root / "meta.json"
    doc = _io.read_json(path) if path.is_file() else {}
    base_meta = doc.get("meta", {})
    if not isinstance(base_meta, dict):
        raise ValueError(f"{path}: 'meta' must be a JSON object")
    has_depth = doc.get("has_depth")
    if has_depth is not None and not isinstance(has_depth, bool):
        raise ValueError(f"{path}: 'has_depth' must be true or false, got {str(has_depth)[:40]}")
    K = doc.get("K")
    K = None if K is None else _io.K_matrix(K, f"{path}: K")
    if sensor_size is not None:
        sensor = checks.check_sensor_size(sensor_size)
    elif doc.get("sensor_size") is not None:
        sensor = checks.check_sensor_size(doc["sensor_size"], f"{path}: sensor_size")
    else:
        sensor = None
    return {"K": K, "sensor_size": sensor, "has_depth": has_depth, "meta": base_meta}


def _check_events_on_sensor(path: Path, ev: np.ndarray, sensor: tuple[int, int]) -> None:
    """ValueError naming the file and line of the first event outside the sensor (H, W)."""
    for field, size in (("x", sensor[1]), ("y", sensor[0])):
        out = ev[field] >= size
        if out.any():
            row = int(np.argmax(out))
            raise ValueError(
                f"{path}, line {_io.data_line_number(path, row)}: {field} = {int(ev[field][row])} is outside the sensor "
                f"(sensor_size (H, W) = {sensor} needs 0 <= {field} < {size})"
            )


def load_sequence(dir: os.PathLike | str, window_ms: float | None = None, format: str = "auto",
                  sensor_size=None) -> Iterator[dict]:
    """Iterate over a sequence directory's frames as sample dicts.

    One sample per line of ``timestamps.txt``, in order:

    * ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 metres from
      ``depth/`` when stored (the depth-file rule: NaN/inf are missing
      readings, set to 0.0; a finite value outside 0-10 m is a ValueError
      naming the file), else zeros;
    * ``K`` from meta.json (default: a 60 degree pinhole of the frame size);
    * ``grasps`` (M, 5) from the frame's label file; ``objects`` [];
    * ``events``: the events of the frame's window, ``t_window_us`` (t0, t1):
      t1 is the frame's timestamp and the window is half-open, t0 <= t < t1,
      the convention of ``course_lib.events`` (``slice_time``, ``windows``
      and the encodings' t0/t1), so ``frequency_encoding(s['events'],
      size, *s['t_window_us'])`` sees exactly the sample's events.
      window_ms None: t0 is the previous frame's timestamp, so the windows
      tile the stream; for the first frame t0 = min(0, t1).  window_ms = w > 0:
      t0 = t1 - 1000 w for every frame (windows may overlap or leave gaps).
      Events at or after the last frame's time are in no window.
    * ``meta``: meta.json's meta plus ``source`` ('neurograsp'), ``frame``
      (its number), ``index`` (its position), ``sensor_size`` (H, W),
      ``depth_missing`` (an int: the depth readings the frame lacks, NaN/inf
      in its TIFF, or every pixel, H * W, when no depth is stored; 0 for a
      whole TIFF) and ``paths``.

    ``format`` ('auto', 'seconds', 'microseconds') is the time unit of both
    events.txt and timestamps.txt (see ``load_events``).  ``sensor_size``
    (H, W) overrides meta.json's (``checks.check_sensor_size``: two ints in
    1..4096, so ``[346, 260, 2]``, ``[0, 0]`` and ``"260x346"`` are refused);
    with neither, it is the frame size.  Every event must lie on the sensor
    (x < W, y < H): one that does not raises ValueError naming events.txt
    and its line.

    The text files and meta.json are read and checked at the call, so a bad
    line raises ValueError (file and line), a missing file (a listed frame's
    RGB or label, or its depth when meta.json says ``has_depth``)
    FileNotFoundError, and an empty timestamps.txt ValueError, before
    iteration; the images are read as the iterator reaches them.
    """
    root = Path(dir)
    _check_format(format)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such sequence directory")
    if window_ms is not None:
        window_ms = checks.check_float(window_ms, "window_ms", low=0)
        if not window_ms > 0:
            raise ValueError(f"window_ms: expected a positive number of milliseconds or None, got {window_ms!r}")
    doc = _sequence_doc(root, sensor_size)
    frames, t_frames = load_timestamps(root / "timestamps.txt", format)
    ev = load_events(root / "events.txt", format)
    paths = _sequence_paths(root, frames)
    for p in paths["rgb"] + paths["labels"]:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file (frame listed in {root / 'timestamps.txt'})")
    if doc["has_depth"]:
        for p in paths["depth"]:
            if not p.is_file():
                raise FileNotFoundError(f"{p}: no such file ({root / 'meta.json'} says the sequence has depth)")
    grasps = [load_labels(p) for p in paths["labels"]]
    use_depth = doc["has_depth"] is not False
    if doc["sensor_size"] is not None:
        _check_events_on_sensor(root / "events.txt", ev, doc["sensor_size"])

    t1s = t_frames
    if window_ms is None:
        t0s = np.concatenate([[min(0, int(t1s[0]))], t1s[:-1]])
    else:
        t0s = t1s - int(round(window_ms * 1000))
    lo = np.searchsorted(ev["t"], t0s, side="left")
    hi = np.searchsorted(ev["t"], t1s, side="left")

    def samples() -> Iterator[dict]:
        for k, n in enumerate(frames):
            rgb = _io.read_rgb(paths["rgb"][k])
            shape = rgb.shape[:2]
            if doc["sensor_size"] is None and k == 0:
                _check_events_on_sensor(root / "events.txt", ev, shape)
            dpath = paths["depth"][k]
            if use_depth and dpath.is_file():
                depth, missing = _io.read_depth_tiff(dpath, shape)
            else:
                depth, missing = np.zeros(shape, dtype=np.float32), shape[0] * shape[1]
            K = _io.pinhole_K(shape[1], shape[0], 60.0) if doc["K"] is None else doc["K"].copy()
            meta = dict(doc["meta"])
            meta.setdefault("source", "neurograsp")
            meta.update(
                frame=int(n),
                index=k,
                sensor_size=doc["sensor_size"] or tuple(shape),
                depth_missing=missing,
                paths={"rgb": str(paths["rgb"][k]), "labels": str(paths["labels"][k]), "events": str(root / "events.txt")},
            )
            if use_depth and dpath.is_file():
                meta["paths"]["depth"] = str(dpath)
            sample = {
                "rgb": rgb,
                "depth": depth,
                "K": K,
                "grasps": grasps[k],
                "objects": [],
                "events": ev[lo[k] : hi[k]].copy(),
                "t_window_us": (int(t0s[k]), int(t1s[k])),
                "meta": meta,
            }
            yield checks.check_sample(sample, name=str(paths["rgb"][k]))

    return samples()
