"""tonic's event layout: conversions for the benchmarks and for users who come from tonic.

tonic itself is never imported (it is GPL): ``TONIC_DTYPE`` is its
``tonic.io.events_struct`` (tonic 1.7.0) written out, and its sensor size is
(W, H, P) where course_lib's is (H, W).
"""

from __future__ import annotations

import numbers

import numpy as np

from course_lib.checks import check_events, check_sensor_size
from course_lib.eventtypes import EVENT_DTYPE

__all__ = ["TONIC_DTYPE", "to_tonic", "from_tonic", "to_tonic_sensor_size", "from_tonic_sensor_size"]

# tonic.io.events_struct (tonic 1.7.0): x, y int16; t int64; p bool (True = ON).
TONIC_DTYPE = np.dtype([("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "?")])


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def to_tonic(ev) -> np.ndarray:
    """Convert to tonic's event layout: a new ``TONIC_DTYPE`` array.

    ``TONIC_DTYPE`` is tonic.io.events_struct (tonic 1.7.0): fields x, y
    (int16), t (int64, µs), p (bool, True = ON), in that order.  Raises
    ValueError when x or y exceeds int16 (32767).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> to_tonic(np.array([(7, 1, 2, -1)], dtype=EVENT_DTYPE))
    array([(1, 2, 7, False)],
          dtype=[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '?')])
    """
    ev = check_events(ev)
    out = np.empty(ev.shape[0], dtype=TONIC_DTYPE)
    for field in ("x", "y"):
        if ev.shape[0] and int(ev[field].max()) > 32767:
            k = _first(ev[field] > 32767)
            raise ValueError(f"ev['{field}'][{k}] = {int(ev[field][k])} does not fit tonic's int16 {field}")
        out[field] = ev[field]
    out["t"] = ev["t"]
    out["p"] = ev["p"] > 0
    return out


def from_tonic(arr, name: str = "arr") -> np.ndarray:
    """Convert tonic-style events (fields x, y, t, p, any order) to a new ``EVENT_DTYPE`` array.

    x, y: integers in [0, 65535]; t: integer microseconds (floats are
    refused: convert their unit explicitly); p: bool (True = ON -> +1,
    False -> -1), or integers that are all 0/1 (1 -> +1, 0 -> -1) or all
    -1/+1 (kept).  The result must be sorted by t (tonic's datasets are);
    otherwise ValueError, as for every bad value, naming ``name``.

    >>> from_tonic(to_tonic(np.array([(7, 1, 2, -1)], dtype=EVENT_DTYPE)))
    array([(7, 1, 2, -1)],
          dtype=[('t', '<i8'), ('x', '<u2'), ('y', '<u2'), ('p', 'i1')])
    """
    src = arr if isinstance(arr, np.ndarray) else np.asarray(arr)
    names = src.dtype.names
    if names is None or not {"x", "y", "t", "p"} <= set(names):
        raise ValueError(f"{name}: expected a structured array with fields x, y, t, p, got dtype {src.dtype}")
    if src.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D event array, got shape {src.shape}")
    out = np.empty(src.shape[0], dtype=EVENT_DTYPE)
    for field in ("x", "y", "t"):
        col = src[field]
        if not np.issubdtype(col.dtype, np.integer) or col.dtype == np.bool_:
            raise ValueError(f"{name}['{field}']: expected integers, got {col.dtype}")
        if field != "t" and col.size:
            bad = (col < 0) | (col > 65535)
            if bad.any():
                k = _first(bad)
                raise ValueError(f"{name}['{field}'][{k}] = {int(col[k])} is outside [0, 65535]")
        out[field] = col
    p = src["p"]
    if p.dtype == np.bool_:
        out["p"] = np.where(p, 1, -1)
    elif np.issubdtype(p.dtype, np.integer):
        zero_one = (p == 0) | (p == 1)
        plus_minus = (p == 1) | (p == -1)
        if zero_one.all():
            out["p"] = 2 * p.astype(np.int8) - 1
        elif plus_minus.all():
            out["p"] = p
        else:
            valid = zero_one | plus_minus
            k = _first(~valid) if not valid.all() else _first(p == -1)
            why = "is not a polarity" if not valid.all() else "mixes the 0/1 and -1/+1 conventions"
            raise ValueError(f"{name}['p'][{k}] = {int(p[k])} {why}: expected all 0/1, all -1/+1, or bool")
    else:
        raise ValueError(f"{name}['p']: expected bool or integer polarities, got {p.dtype}")
    return check_events(out, name)


def to_tonic_sensor_size(sensor_size) -> tuple[int, int, int]:
    """(H, W) -> tonic's (W, H, 2) (two polarities).

    >>> to_tonic_sensor_size((260, 346))
    (346, 260, 2)
    """
    H, W = check_sensor_size(sensor_size)
    return (W, H, 2)


def from_tonic_sensor_size(sensor_size) -> tuple[int, int]:
    """tonic's (W, H, P) -> (H, W); P must be 1 or 2, and (H, W) pass ``check_sensor_size``.

    >>> from_tonic_sensor_size((346, 260, 2))
    (260, 346)
    """
    try:
        vals = tuple(sensor_size)
    except TypeError:
        raise ValueError(f"sensor_size: expected tonic's (W, H, P), got {sensor_size!r}") from None
    if len(vals) != 3 or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in vals):
        raise ValueError(f"sensor_size: expected tonic's (W, H, P), three integers, got {sensor_size!r}")
    W, H, P = (int(v) for v in vals)
    if P not in (1, 2):
        raise ValueError(f"sensor_size: expected tonic's (W, H, P) with P in (1, 2), got {vals!r}")
    return check_sensor_size((H, W))
