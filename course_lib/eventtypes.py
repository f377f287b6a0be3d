"""The event record type shared by the emulator, the encodings and the loaders.

An event stream is a 1-D numpy structured array of ``EVENT_DTYPE``:

* ``t``: int64 timestamp in microseconds;
* ``x``, ``y``: uint16 pixel column and row (x right, y down);
* ``p``: int8 polarity, +1 (brighter) or -1 (darker);

sorted by ``t`` (ties in any order).  ``sensor_size`` is (H, W).

>>> ev = empty_events(2)
>>> ev.dtype.names
('t', 'x', 'y', 'p')
>>> ev.shape
(2,)
"""

from __future__ import annotations

import numpy as np

__all__ = ["EVENT_DTYPE", "empty_events", "as_events"]

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "i1")])


def empty_events(n: int = 0) -> np.ndarray:
    """A zero-filled event array of length ``n`` (t = 0, x = y = 0, p = 0: fill it in)."""
    return np.zeros(int(n), dtype=EVENT_DTYPE)


def as_events(ev, name: str = "ev", check_sorted: bool = True) -> np.ndarray:
    """Check an event array and return it as ``EVENT_DTYPE`` (a copy only when the dtype differs).

    ev: a 1-D structured array with fields t, x, y, p (any integer types that
    fit).  Raises ValueError naming ``name`` when a field is missing, a value
    does not fit, p is not +1/-1, or (``check_sorted``) t decreases; the
    last two are the rule of ``course_lib.checks.check_events``, which
    checks the converted array.

    >>> ev = np.array([(0, 1, 2, 1), (5, 3, 4, -1)], dtype=EVENT_DTYPE)
    >>> as_events(ev) is ev
    True
    """
    arr = np.asarray(ev)
    if arr.ndim != 1 or arr.dtype.names is None or not {"t", "x", "y", "p"} <= set(arr.dtype.names):
        raise ValueError(f"{name}: expected a 1-D structured array with fields t, x, y, p (EVENT_DTYPE), got dtype {arr.dtype}")
    if arr.dtype != EVENT_DTYPE:
        for field, lo, hi in (("x", 0, 65535), ("y", 0, 65535), ("p", -1, 1)):
            col = arr[field]
            if col.size and (not np.issubdtype(col.dtype, np.integer) or col.min() < lo or col.max() > hi):
                raise ValueError(f"{name}['{field}']: expected integers in [{lo}, {hi}]")
        if arr["t"].size and not np.issubdtype(arr["t"].dtype, np.integer):
            raise ValueError(f"{name}['t']: expected integer microseconds, got {arr['t'].dtype}")
        out = np.empty(arr.shape, dtype=EVENT_DTYPE)
        for field in ("t", "x", "y", "p"):
            out[field] = arr[field]
        arr = out
    if check_sorted:
        from course_lib.checks import check_events  # here: checks itself imports EVENT_DTYPE from this module

        return check_events(arr, name)
    bad = np.flatnonzero(np.abs(arr["p"]) != 1)
    if bad.size:
        raise ValueError(f"{name}['p'][{bad[0]}] = {int(arr['p'][bad[0]])}: polarity must be +1 or -1")
    return arr
