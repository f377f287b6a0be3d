"""The one set of input validators for GraspLab's conventions (docs/conventions.md).

Every public function of ``course_lib`` checks its arguments here, once, at
the boundary; the code behind it trusts what these return.  Each convention
has exactly one rule, stated in the validator's docstring:

========================  ====================================================
``check_rgb``             (H, W, 3) uint8, RGB order
``check_depth``           (H, W) float32 metres, finite, 0 <= d <= 10 m
                          (``MAX_DEPTH_M``); 0.0 is a missing reading
``check_K``               3x3 finite pinhole matrix with fx, fy > 0
``check_grasps``          (N, 5) ``[x, y, w, h, theta]``, finite, w, h > 0
``check_scored``          (N, 6) grasps plus a score, sorted best first
``check_sample``          a sample dict; each present key checked
``check_events``          1-D ``EVENT_DTYPE``, sorted t, p = +-1, x < W, y < H
``check_sensor_size``     (H, W), two ints in 1..4096 (``MAX_SENSOR_SIDE``)
``check_int``             an integer (bool rejected), optionally bounded
``check_float``           a finite real number (bool rejected), optionally bounded
``check_seed`` / ``as_rng``  a non-negative int seed / a numpy Generator
``check_plane``           (4,) ``[a, b, c, d]`` with a finite, unit normal
``check_choice``          one of a fixed set of options
========================  ====================================================

Every error is a ``ValueError`` whose message starts with the argument's
name (a loader passes ``"<file>, line <n>"`` or ``"<file>"`` as the name, so
the message names the file instead), then says what was expected.  A
missing reading in a depth *file* is a loader's business: the readers in
``course_lib.datasets`` turn NaN/inf read from a file into 0.0 and count
them in ``meta['depth_missing']`` before the array reaches ``check_depth``,
which accepts no NaN.

The module is one file by design (about 600 lines, most of them the rules'
docstrings): it is the single gate at the boundary, so every convention's
rule is found in one place and no module keeps a private copy.

>>> check_sensor_size((260, 346))
(260, 346)
>>> check_sensor_size("260x346")
Traceback (most recent call last):
...
ValueError: sensor_size: expected (H, W), two integers, got the string '260x346'
"""

from __future__ import annotations

import math
import numbers
import operator

import numpy as np

from course_lib.eventtypes import EVENT_DTYPE

__all__ = [
    "check_numbers",
    "check_position",
    "MAX_DEPTH_M",
    "MAX_SENSOR_SIDE",
    "MAX_PIXELS",
    "check_rgb",
    "check_depth",
    "check_K",
    "check_grasps",
    "check_scored",
    "check_sample",
    "check_events",
    "check_sensor_size",
    "check_int",
    "check_float",
    "check_seed",
    "as_rng",
    "check_plane",
    "check_choice",
]

MAX_DEPTH_M = 10.0
"""The largest plausible depth in metres: a tabletop RGB-D camera sees 0.2-3 m; anything over 10 m is corrupt or not metres."""

MAX_SENSOR_SIDE = 4096
"""The largest sensor side accepted, in pixels (a DAVIS346 is 260 x 346; the largest event cameras are about 1280 x 720)."""

MAX_PIXELS = 1e6
"""The largest grasp coordinate or side accepted, in pixels (no image is a million pixels wide)."""

# events are checked in chunks this long, so a chunk stays in cache (one pass over memory)
_CHUNK = 1 << 16


def _shape_of(x) -> str:
    shape = getattr(x, "shape", None)
    if shape is not None:
        return f"shape {tuple(shape)} dtype {getattr(x, 'dtype', '?')}"
    return f"a {type(x).__name__}"


def _real_array(x, name: str, what: str) -> np.ndarray:
    """``x`` as a float64 array, or ValueError naming ``name`` (strings, objects, complex and bool refused)."""
    if isinstance(x, (str, bytes, dict)):
        raise ValueError(f"{name}: expected {what}, got {x!r:.60}")
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise ValueError(f"{name}: expected {what}, got {_shape_of(x)}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name}: expected {what} of real numbers, got dtype {arr.dtype}")
    with np.errstate(over="ignore"):
        return arr.astype(np.float64, copy=False)


# --------------------------------------------------------------------------
# scalars
# --------------------------------------------------------------------------


def check_int(v, name: str, low: int | None = None, high: int | None = None) -> int:
    """``v`` as a Python int, checked ``low <= v <= high`` (each bound optional).

    Python and numpy integers pass; bool, floats (even 3.0), strings and
    None raise ValueError naming ``name``.

    >>> check_int(3, "top_k", low=1)
    3
    >>> check_int(True, "top_k")
    Traceback (most recent call last):
    ...
    ValueError: top_k: expected an integer, got True
    >>> check_int(0, "top_k", low=1)
    Traceback (most recent call last):
    ...
    ValueError: top_k: expected an integer >= 1, got 0
    """
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise ValueError(f"{name}: expected an integer, got {v!r:.60}")
    v = int(v)
    if low is not None and high is not None and not low <= v <= high:
        raise ValueError(f"{name}: expected an integer in [{low}, {high}], got {_short(v)}")
    if low is not None and v < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {_short(v)}")
    if high is not None and v > high:
        raise ValueError(f"{name}: expected an integer <= {high}, got {_short(v)}")
    return v


def _short(v: int) -> str:
    s = str(v) if abs(v) < 10**30 else f"an integer of {len(str(abs(v)))} digits"
    return s


def check_numbers(values, name: str, positive: bool = False) -> tuple[float, ...]:
    """A non-empty 1-D sequence of finite numbers as a tuple of floats (``positive``: each > 0).

    The one rule for lists of anchor scales, ratios and angles.  A string, a
    dict, a scalar or an empty sequence raises ValueError naming ``name``; a
    bad entry raises it naming ``name[i]``.

    >>> check_numbers([4, 8.0], "scales", positive=True)
    (4.0, 8.0)
    """
    if isinstance(values, (str, bytes, dict)) or np.ndim(values) != 1 or len(values) == 0:
        raise ValueError(f"{name}: expected a non-empty sequence of numbers, got {values!r:.60}")
    out = tuple(check_float(v, f"{name}[{i}]") for i, v in enumerate(values))
    for i, v in enumerate(out):
        if positive and not v > 0:
            raise ValueError(f"{name}[{i}]: expected a number > 0, got {v!r}")
    return out


def check_float(v, name: str, low: float | None = None, high: float | None = None) -> float:
    """``v`` as a finite Python float, checked ``low <= v <= high`` (each bound optional).

    Ints and numpy numbers pass; bool, NaN, inf, an int too large for a
    float, strings and None raise ValueError naming ``name``.

    >>> check_float(0.25, "iou_thr", low=0, high=1)
    0.25
    >>> check_float(float("nan"), "angle_thr_deg", low=0)
    Traceback (most recent call last):
    ...
    ValueError: angle_thr_deg: expected a finite number, got nan
    """
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise ValueError(f"{name}: expected a finite number, got {v!r:.60}")
    try:
        f = float(v)
    except OverflowError:
        raise ValueError(f"{name}: expected a finite number, got {_short(int(v))}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name}: expected a finite number, got {f!r}")
    if low is not None and f < low:
        raise ValueError(f"{name}: expected a number >= {low}, got {f!r}")
    if high is not None and f > high:
        raise ValueError(f"{name}: expected a number <= {high}, got {f!r}")
    return f


def check_choice(v, name: str, choices):
    """``v`` unchanged when it is one of ``choices``; else ValueError listing them.

    >>> check_choice("jaccard", "criterion", ("jaccard", "gt_overlap"))
    'jaccard'
    >>> check_choice("iou", "criterion", ("jaccard", "gt_overlap"))
    Traceback (most recent call last):
    ...
    ValueError: criterion: expected one of ('jaccard', 'gt_overlap'), got 'iou'
    """
    choices = tuple(choices)
    try:
        ok = any(type(v) is type(c) and v == c for c in choices)
    except (TypeError, ValueError):  # e.g. an array compared with a string
        ok = False
    if not ok:
        raise ValueError(f"{name}: expected one of {choices}, got {v!r:.60}")
    return v


def check_seed(seed, name: str = "seed") -> int:
    """A seed as a non-negative Python int (what ``numpy.random.default_rng`` takes).

    None is refused: nothing in GraspLab draws from fresh entropy.

    >>> check_seed(7)
    7
    >>> check_seed(-1)
    Traceback (most recent call last):
    ...
    ValueError: seed: expected an integer >= 0, got -1
    """
    return check_int(seed, name, low=0)


def as_rng(seed_or_rng, name: str = "seed") -> np.random.Generator:
    """A ``numpy.random.Generator``: passed through, or made from a seed (``check_seed``).

    >>> int(as_rng(0).integers(10)) == int(np.random.default_rng(0).integers(10))
    True
    """
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    if isinstance(seed_or_rng, np.random.RandomState):
        raise ValueError(f"{name}: expected a seed or a numpy.random.Generator, got a legacy RandomState")
    return np.random.default_rng(check_seed(seed_or_rng, name))


# --------------------------------------------------------------------------
# images and cameras
# --------------------------------------------------------------------------


def check_rgb(rgb, name: str = "rgb") -> np.ndarray:
    """(H, W, 3) uint8 RGB image, returned as is (no copy), or ValueError naming ``name``.

    No other dtype is converted: a float image in [0, 1] or a (H, W, 4)
    RGBA image is an error, since guessing the scale would be a silent
    wrong answer.

    >>> check_rgb(np.zeros((2, 3, 3), np.uint8)).shape
    (2, 3, 3)
    >>> check_rgb(np.zeros((2, 3, 3)))
    Traceback (most recent call last):
    ...
    ValueError: rgb: expected an (H, W, 3) uint8 RGB image, got shape (2, 3, 3) dtype float64
    """
    arr = rgb if isinstance(rgb, np.ndarray) else None
    if arr is None or arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8 or 0 in arr.shape:
        raise ValueError(f"{name}: expected an (H, W, 3) uint8 RGB image, got {_shape_of(rgb)}")
    return arr


def check_depth(depth, name: str = "depth", shape: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W) float32 depth in metres, or ValueError naming ``name``.

    The rule: every value is finite and ``0 <= d <= MAX_DEPTH_M`` (10 m);
    0.0 means a missing reading.  NaN, inf, negative or larger values raise
    ValueError naming the first offending pixel and the plausible range.
    Float and integer dtypes are cast to float32 (no copy when already
    float32: copy before writing into it); bool, complex and object arrays
    are refused.  ``shape`` (H, W), when given, must match (the rgb's).

    A reader of a depth *file* turns NaN/inf there into 0.0 first and counts
    them in ``meta['depth_missing']`` (``course_lib.datasets``).

    >>> check_depth(np.array([[0.0, 0.5]])).dtype
    dtype('float32')
    >>> check_depth(np.array([[0.0, 1e30]]))
    Traceback (most recent call last):
    ...
    ValueError: depth: 1e+30 at (row 0, col 1) is outside the plausible range 0 <= d <= 10.0 m (0.0 = missing)
    """
    if not isinstance(depth, np.ndarray):
        try:
            depth = np.asarray(depth)
        except (TypeError, ValueError, OverflowError, RecursionError):
            raise ValueError(f"{name}: expected an (H, W) float array of metres, got {_shape_of(depth)}") from None
    if depth.ndim != 2 or depth.dtype.kind not in "iuf" or 0 in depth.shape:
        raise ValueError(f"{name}: expected an (H, W) float array of metres, got {_shape_of(depth)}")
    if shape is not None and depth.shape != tuple(shape):
        raise ValueError(f"{name}: shape {depth.shape} does not match the image shape {tuple(shape)}")
    with np.errstate(over="ignore", invalid="ignore"):
        arr = depth.astype(np.float32, copy=False)
        bad = ~((arr >= 0) & (arr <= MAX_DEPTH_M))  # NaN fails both comparisons
        if depth.dtype.kind == "f" and depth.dtype.itemsize > 4:  # a float64 value too large for float32
            bad |= ~((depth >= 0) & (depth <= MAX_DEPTH_M))
    if bad.any():
        r, c = np.unravel_index(int(np.flatnonzero(bad)[0]), bad.shape)
        v = depth[r, c]
        raise ValueError(
            f"{name}: {float(v):g} at (row {r}, col {c}) is outside the plausible range "
            f"0 <= d <= {MAX_DEPTH_M} m (0.0 = missing)"
        )
    return arr


def check_K(K, name: str = "K") -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a 3x3 pinhole intrinsics matrix, or ValueError naming ``name``.

    The rule: 3x3, every entry a finite real number, fx = K[0, 0] > 0 and
    fy = K[1, 1] > 0.  (Skew and the bottom row are not read.)

    >>> check_K([[500, 0, 320], [0, 500, 240], [0, 0, 1]])
    (500.0, 500.0, 320.0, 240.0)
    >>> check_K("eye")
    Traceback (most recent call last):
    ...
    ValueError: K: expected a finite 3x3 intrinsics matrix, got 'eye'
    """
    arr = _real_array(K, name, "a finite 3x3 intrinsics matrix")
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite 3x3 intrinsics matrix, got {_shape_of(arr)}"
                         + ("" if arr.shape != (3, 3) else " with NaN or inf"))
    fx, fy, cx, cy = arr[0, 0], arr[1, 1], arr[0, 2], arr[1, 2]
    if not (fx > 0 and fy > 0):
        raise ValueError(f"{name}: focal lengths must be positive, got fx={fx}, fy={fy}")
    return float(fx), float(fy), float(cx), float(cy)


def check_plane(plane, name: str = "plane") -> np.ndarray:
    """(4,) float64 plane ``[a, b, c, d]`` (a x + b y + c z + d = 0) with a unit normal.

    The rule: four finite numbers and a non-zero normal (a, b, c).  A normal
    whose length differs from 1 by more than 1e-9 is rescaled (with d) to
    unit length; a unit one is returned unchanged.

    >>> check_plane([0, 0, 2, -2])
    array([ 0.,  0.,  1., -1.])
    >>> check_plane([0, 0, 0, 1])
    Traceback (most recent call last):
    ...
    ValueError: plane: the normal (a, b, c) is zero
    """
    arr = _real_array(plane, name, "a plane [a, b, c, d]")
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected four finite numbers [a, b, c, d], got {_shape_of(arr)}")
    norm = float(np.linalg.norm(arr[:3]))
    if norm == 0 or not math.isfinite(norm):
        raise ValueError(f"{name}: the normal (a, b, c) is zero")
    if abs(norm - 1.0) > 1e-9:
        arr = arr / norm
    return arr


# --------------------------------------------------------------------------
# grasps
# --------------------------------------------------------------------------


def _rows(g, name: str, width: int, what: str) -> np.ndarray:
    arr = _real_array(g, name, what)
    if arr.size == 0 and arr.ndim <= 2:
        return np.zeros((0, width), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: expected {what}, got {_shape_of(arr)}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"{name}: row {i} contains NaN or inf: {arr[i].tolist()}")
    big = np.abs(arr[:, :4]) > MAX_PIXELS
    if big.any():
        i = int(np.flatnonzero(big.any(axis=1))[0])
        raise ValueError(f"{name}: row {i} has a coordinate or side beyond {MAX_PIXELS:g} px: {arr[i].tolist()}")
    small = ~((arr[:, 2] > 0) & (arr[:, 3] > 0))
    if small.any():
        i = int(np.flatnonzero(small)[0])
        raise ValueError(f"{name}: row {i} has w = {arr[i, 2]:g}, h = {arr[i, 3]:g}; both must be > 0")
    return arr


def check_grasps(g, name: str = "grasps") -> np.ndarray:
    """(N, 5) float64 grasp rectangles ``[x, y, w, h, theta]``, or ValueError naming ``name``.

    The rule: shape (N, 5) (an empty input gives (0, 5)); every value finite;
    w > 0 and h > 0 (pixels); |x|, |y|, w, h <= ``MAX_PIXELS``.  theta is any
    finite angle in radians (``grasp.normalize_angle`` maps it to
    [-pi/2, pi/2)).  The error names the first bad row.

    >>> check_grasps([[10, 20, 30, 10, 0.5]])
    array([[10. , 20. , 30. , 10. ,  0.5]])
    >>> check_grasps([[10, 20, 0, 10, 0.5]])
    Traceback (most recent call last):
    ...
    ValueError: grasps: row 0 has w = 0, h = 10; both must be > 0
    """
    return _rows(g, name, 5, "an (N, 5) array of grasps [x, y, w, h, theta]")


def check_scored(p, name: str = "predictions") -> np.ndarray:
    """(N, 6) float64 scored grasps ``[x, y, w, h, theta, score]``, sorted best first.

    The rule: the first five columns as in ``check_grasps``; the score is
    finite (a NaN score is refused: it would make "sorted" meaningless) and
    non-increasing down the rows (ties allowed).

    >>> check_scored([[0, 0, 4, 2, 0, 0.9], [0, 0, 4, 2, 0, 0.1]]).shape
    (2, 6)
    >>> check_scored([[0, 0, 4, 2, 0, 0.1], [0, 0, 4, 2, 0, 0.9]])
    Traceback (most recent call last):
    ...
    ValueError: predictions: not sorted best first: row 1 scores 0.9 > row 0's 0.1
    """
    arr = _rows(p, name, 6, "an (N, 6) array of scored grasps [x, y, w, h, theta, score]")
    up = np.flatnonzero(np.diff(arr[:, 5]) > 0)
    if up.size:
        i = int(up[0]) + 1
        raise ValueError(f"{name}: not sorted best first: row {i} scores {arr[i, 5]:g} > row {i - 1}'s {arr[i - 1, 5]:g}")
    return arr


# --------------------------------------------------------------------------
# events
# --------------------------------------------------------------------------


def check_sensor_size(sensor_size, name: str = "sensor_size") -> tuple[int, int]:
    """(H, W) as two Python ints, each in 1..``MAX_SENSOR_SIDE`` (4096), or ValueError naming ``name``.

    A DAVIS346 is (260, 346).  Refused: strings such as ``"260x346"``, three
    values (tonic's (W, H, P) layout: convert with
    ``events.from_tonic_sensor_size``), bools, floats, zero, negative or
    sides over 4096 (a 100000 x 100000 sensor would ask for 80 GB a frame).

    >>> check_sensor_size([260, 346])
    (260, 346)
    >>> check_sensor_size([346, 260, 2])
    Traceback (most recent call last):
    ...
    ValueError: sensor_size: expected (H, W), got 3 values [346, 260, 2]; that looks like tonic's (W, H, P): convert it with events.from_tonic_sensor_size
    """
    if isinstance(sensor_size, (str, bytes)):
        raise ValueError(f"{name}: expected (H, W), two integers, got the string {sensor_size!r:.60}")
    try:
        vals = tuple(np.asarray(sensor_size).tolist()) if isinstance(sensor_size, np.ndarray) else tuple(sensor_size)
    except TypeError:
        raise ValueError(f"{name}: expected (H, W), two integers, got {sensor_size!r:.60}") from None
    if len(vals) == 3:
        raise ValueError(
            f"{name}: expected (H, W), got 3 values {sensor_size!r:.60}; that looks like tonic's (W, H, P): "
            "convert it with events.from_tonic_sensor_size"
        )
    if len(vals) != 2:
        raise ValueError(f"{name}: expected (H, W), two integers, got {len(vals)} values")
    out = []
    for axis, v in zip(("H", "W"), vals):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral) or not 1 <= v <= MAX_SENSOR_SIDE:
            raise ValueError(
                f"{name}: expected (H, W), two integers in 1..{MAX_SENSOR_SIDE}, got {axis} = {v!r:.40}"
            )
        out.append(int(v))
    return out[0], out[1]


def check_events(ev, name: str = "ev", sensor_size=None) -> np.ndarray:
    """A 1-D ``EVENT_DTYPE`` event array, returned as is (no copy), or ValueError naming ``name``.

    The rule: exactly ``EVENT_DTYPE`` (t int64 microseconds, x, y uint16,
    p int8); t non-decreasing (ties fine); p is +1 or -1; and, when
    ``sensor_size`` (H, W) is given (``check_sensor_size``), x < W and y < H.
    The error names the first offending event.  The pass is vectorised,
    chunk by chunk (one pass over memory).

    >>> ev = np.array([(0, 1, 2, 1), (5, 3, 0, -1)], dtype=EVENT_DTYPE)
    >>> check_events(ev, sensor_size=(4, 4)) is ev
    True
    >>> check_events(ev, sensor_size=(2, 4))
    Traceback (most recent call last):
    ...
    ValueError: ev['y'][0] = 2 is outside the sensor: sensor_size (H, W) = (2, 4) needs 0 <= y < 2
    """
    if not isinstance(ev, np.ndarray) or ev.dtype.names is None:
        raise ValueError(f"{name}: expected a structured array of EVENT_DTYPE {EVENT_DTYPE.descr}, got {_shape_of(ev)}")
    if ev.dtype != EVENT_DTYPE:
        raise ValueError(
            f"{name}: expected dtype EVENT_DTYPE {EVENT_DTYPE.descr}, got {ev.dtype.descr}; "
            "convert with course_lib.eventtypes.as_events (or events.from_tonic for tonic's layout)"
        )
    if ev.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D event array, got shape {ev.shape}")
    H, W = check_sensor_size(sensor_size) if sensor_size is not None else (None, None)
    t, x, y, p = ev["t"], ev["x"], ev["y"], ev["p"]
    n = ev.shape[0]
    for i in range(0, n, _CHUNK):
        j = min(i + _CHUNK, n)
        k0 = max(i - 1, 0)  # each chunk also compares its first event with the previous one
        tc = t[k0:j]
        down = np.flatnonzero(tc[1:] < tc[:-1])
        if down.size:
            k = int(down[0]) + k0 + 1
            raise ValueError(
                f"{name}: not sorted by t: {name}['t'][{k}] = {int(t[k])} is earlier than "
                f"{name}['t'][{k - 1}] = {int(t[k - 1])}"
            )
        bad = np.flatnonzero(np.abs(p[i:j]) != 1)
        if bad.size:
            k = int(bad[0]) + i
            raise ValueError(f"{name}['p'][{k}] = {int(p[k])}: polarity must be +1 or -1")
        if H is not None:
            for field, col, size in (("x", x, W), ("y", y, H)):
                out = np.flatnonzero(col[i:j] >= size)
                if out.size:
                    k = int(out[0]) + i
                    raise ValueError(
                        f"{name}['{field}'][{k}] = {int(col[k])} is outside the sensor: "
                        f"sensor_size (H, W) = {(H, W)} needs 0 <= {field} < {size}"
                    )
    return ev


# --------------------------------------------------------------------------
# samples
# --------------------------------------------------------------------------


def _check_window(w, name: str) -> tuple[int, int]:
    if isinstance(w, (str, bytes)):
        raise ValueError(f"{name}: expected (t0, t1) in microseconds, got {w!r:.60}")
    try:
        t0, t1 = w
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (t0, t1) in microseconds, got {w!r:.60}") from None
    t0, t1 = check_int(t0, f"{name}[0]"), check_int(t1, f"{name}[1]")
    if t1 < t0:
        raise ValueError(f"{name}: t1 = {t1} is before t0 = {t0} (windows are [t0, t1))")
    return t0, t1


def _check_objects(objects, name: str, shape) -> None:
    if not isinstance(objects, (list, tuple)):
        raise ValueError(f"{name}: expected a list of object dicts, got {type(objects).__name__}")
    for i, o in enumerate(objects):
        where = f"{name}[{i}]"
        if not isinstance(o, dict):
            raise ValueError(f"{where}: expected a dict with 'id', 'class' and 'mask', got {type(o).__name__}")
        missing = [k for k in ("id", "class", "mask") if k not in o]
        if missing:
            raise ValueError(f"{where}: has no {missing[0]!r} (an object has 'id', 'class' and 'mask')")
        m = o["mask"]
        if not isinstance(m, np.ndarray) or m.dtype != np.bool_ or m.ndim != 2:
            raise ValueError(f"{where}['mask']: expected an (H, W) bool mask, got {_shape_of(m)}")
        if shape is not None and m.shape != shape:
            raise ValueError(f"{where}['mask']: shape {m.shape} does not match the image shape {shape}")


def check_sample(sample, name: str = "sample", keys=("rgb", "depth", "K")) -> dict:
    """A sample dict (docs/conventions.md, "A sample"), returned as is, or ValueError naming ``name`` and the key.

    Every key in ``keys`` must be present.  Each present key of the
    convention is checked: ``rgb`` (``check_rgb``), ``depth`` and
    ``depth_true`` (``check_depth``, with the rgb's shape), ``K``,
    ``grasps`` and ``neg_grasps`` (``check_grasps``), ``objects`` (a list of
    dicts with ``id``, ``class`` and an (H, W) bool ``mask``), ``events``
    (``check_events``, with ``meta['sensor_size']`` when present),
    ``t_window_us`` ((t0, t1) ints, t0 <= t1) and ``meta`` (a dict).  Other
    keys pass unchecked.  Nothing is converted: callers convert with the
    single validators.

    >>> s = {"rgb": np.zeros((2, 2, 3), np.uint8), "depth": np.zeros((2, 2), np.float32),
    ...      "K": np.eye(3)}
    >>> check_sample(s) is s
    True
    >>> check_sample({"rgb": s["rgb"]})
    Traceback (most recent call last):
    ...
    ValueError: sample: has no 'depth' (expected keys ('rgb', 'depth', 'K'))
    """
    if not isinstance(sample, dict):
        raise ValueError(f"{name}: expected a sample dict, got {type(sample).__name__}")
    keys = tuple(keys)
    for k in keys:
        if k not in sample:
            raise ValueError(f"{name}: has no {k!r} (expected keys {keys})")
    shape = None
    if "rgb" in sample:
        shape = check_rgb(sample["rgb"], f"{name}['rgb']").shape[:2]
    for k in ("depth", "depth_true"):
        if k in sample:
            d = check_depth(sample[k], f"{name}[{k!r}]", shape=shape)
            shape = d.shape if shape is None else shape
    if "K" in sample:
        check_K(sample["K"], f"{name}['K']")
    for k in ("grasps", "neg_grasps"):
        if k in sample:
            check_grasps(sample[k], f"{name}[{k!r}]")
    if "objects" in sample:
        _check_objects(sample["objects"], f"{name}['objects']", shape)
    meta = sample.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{name}['meta']: expected a dict, got {type(meta).__name__}")
    if "events" in sample:
        size = meta.get("sensor_size")
        check_events(sample["events"], f"{name}['events']",
                     sensor_size=None if size is None else check_sensor_size(size, f"{name}['meta']['sensor_size']"))
    if "t_window_us" in sample:
        _check_window(sample["t_window_us"], f"{name}['t_window_us']")
    return sample


def check_position(i, length: int, owner: str, item: str) -> int:
    """A dataset's ``__getitem__`` position: an integer in [-length, length) (negative counts from the end).

    owner: the class name for the TypeError; item: what is indexed ('scene',
    'sample') for the IndexError.  Returns the position as given (not wrapped).

    >>> check_position(-1, 3, "Dataset", "scene")
    -1
    """
    try:
        pos = operator.index(i)
    except TypeError:
        raise TypeError(f"{owner} indices must be integers, not {type(i).__name__}") from None
    if not -length <= pos < length:
        raise IndexError(f"{item} position {pos} out of range for {length} {item}s")
    return pos
