"""Time slicing: the events of a half-open window ``[t0, t1)``, and a stream cut into windows.

Times are whole microseconds (int64, like ``EVENT_DTYPE``'s ``t``), and every
time argument must lie in int64's range.  All arithmetic on times is exact:
window starts and ends near the ends of that range are Python integers, never
int64 values that wrap (a window end past 2^63 - 1 simply lies after every
event).  A request for more than ``MAX_WINDOWS`` windows is refused at once,
before anything is allocated.

>>> from course_lib.eventtypes import EVENT_DTYPE
>>> ev = np.zeros(3, dtype=EVENT_DTYPE); ev["t"] = [0, 50, 100]; ev["p"] = 1
>>> slice_time(ev, 0, 100)["t"]
array([ 0, 50])
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np

from course_lib.checks import check_events, check_float, check_int
from course_lib.eventtypes import EVENT_DTYPE

__all__ = ["slice_time", "Window", "windows", "MAX_WINDOWS", "INT64_MIN", "INT64_MAX", "check_time", "index_range"]

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1

MAX_WINDOWS = 1_000_000
"""The most windows one ``windows`` call makes (1 µs windows over a second); more is refused, at once."""


def check_time(value, name: str, allow_none: bool = True) -> int | None:
    """A time in whole microseconds as a Python int in int64's range (None passes when allowed).

    Integers pass; a float passes when it is whole (1000.0); bool, NaN,
    fractions, strings and times outside [-2^63, 2^63 - 1] raise ValueError
    naming ``name``.

    >>> check_time(1000.0, "t0")
    1000
    >>> check_time(2**63, "t1")
    Traceback (most recent call last):
    ...
    ValueError: t1: expected an integer in [-9223372036854775808, 9223372036854775807], got 9223372036854775808
    """
    if value is None and allow_none:
        return None
    if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
        return check_int(value, name, low=INT64_MIN, high=INT64_MAX)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected whole microseconds (an integer), got {value!r:.60}")
    f = float(value)
    if not np.isfinite(f) or f != np.floor(f):
        raise ValueError(f"{name}: expected whole microseconds (an integer), got {value!r}")
    return check_int(int(f), name, low=INT64_MIN, high=INT64_MAX)


def window_args(t0, t1) -> tuple[int | None, int | None]:
    """(t0, t1) checked by :func:`check_time`, with t1 >= t0 when both are given."""
    a, b = check_time(t0, "t0"), check_time(t1, "t1")
    if a is not None and b is not None and b < a:
        raise ValueError(f"t1: must be >= t0, got t0 = {a}, t1 = {b}")
    return a, b


def _index(t: np.ndarray, value: int) -> int:
    """``np.searchsorted(t, value, 'left')`` for a Python int of any size (beyond int64: past every event)."""
    if value > INT64_MAX:
        return int(t.shape[0])
    return int(np.searchsorted(t, max(value, INT64_MIN), side="left"))


def index_range(t: np.ndarray, t0: int | None, t1: int | None) -> tuple[int, int]:
    """Index range [i0, i1) of the events with t0 <= t < t1 (None: open end) in sorted times ``t``."""
    i0 = 0 if t0 is None else _index(t, t0)
    i1 = t.shape[0] if t1 is None else _index(t, t1)
    return i0, max(i0, i1)


def slice_time(ev, t0, t1, check: bool = True) -> np.ndarray:
    """The events with ``t0 <= t < t1`` (half-open), as a view of ``ev``.

    ev: sorted ``EVENT_DTYPE`` array; t0, t1: whole microseconds (either may
    be None for an open end; t1 >= t0).  The cut is two ``np.searchsorted``
    calls, O(log n), and the result is a slice (a view, no copy).

    check: validate ``ev`` in full first (``course_lib.checks.check_events``,
    O(n)).  Pass ``check=False`` only for an array you have already checked,
    e.g. when slicing one stream many times; then the whole call is O(log n).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (10, 0, 0, 1), (20, 0, 0, -1)], dtype=EVENT_DTYPE)
    >>> slice_time(ev, 0, 20)["t"]
    array([ 0, 10])
    >>> slice_time(ev, 10, None)["t"]
    array([10, 20])
    """
    a, b = window_args(t0, t1)
    if check:
        ev = check_events(ev)
    elif not isinstance(ev, np.ndarray) or ev.dtype != EVENT_DTYPE or ev.ndim != 1:
        raise ValueError(f"ev: expected a 1-D array of EVENT_DTYPE, got {getattr(ev, 'dtype', type(ev))}")
    i0, i1 = index_range(ev["t"], a, b)
    return ev[i0:i1]


class Window(NamedTuple):
    """One window of a stream: events with ``t0 <= t < t1`` (a view of the input)."""

    t0: int
    t1: int
    events: np.ndarray


def _check_window_count(n_win: int, what: str) -> None:
    if n_win > MAX_WINDOWS:
        raise ValueError(f"{what} gives {n_win} windows, more than MAX_WINDOWS = {MAX_WINDOWS:,}; "
                         "use longer windows or a shorter span (t0, t1)")


def windows(ev, duration_us=None, count=None, t0=None, t1=None, overlap_us=0) -> list[Window]:
    """Split a stream into consecutive windows, by duration or by event count.

    Exactly one of ``duration_us`` or ``count`` is given.  Returns a list of
    ``Window(t0, t1, events)`` named tuples (``for a, b, w in windows(...)``
    works); ``events`` is a view of ``ev``.

    By duration (µs, a positive integer): window k is the half-open interval
    ``[s_k, s_k + duration_us)`` with ``s_k = t0 + k * (duration_us - overlap_us)``,
    and its ``events`` are exactly ``slice_time(ev, w.t0, w.t1)``.
    ``t0`` defaults to the first event's time.  With ``t1`` None the windows
    go on until one holds the last event, so nothing is dropped at the end:
    events at 0..100 µs with ``duration_us=50`` give [0, 50), [50, 100),
    [100, 150), and the last window holds the event at t = 100 that a
    ``[0, 50), [50, 100)`` split (tonic's) loses.  With ``t1`` given the
    windows cover ``[t0, t1)`` and the last one is cut at ``t1``; windows with
    no event are kept (they encode to zero frames).  ``0 <= overlap_us <
    duration_us``; with ``overlap_us=0`` the windows partition the events.
    The times are exact Python ints, also where an end passes 2^63 - 1.

    By count: consecutive runs of ``count`` events of
    ``slice_time(ev, t0, t1)``, the last one holding the remainder (never
    dropped).  A window's (t0, t1) is then (t of its first event, t of its
    last event + 1); events that share a timestamp may fall into two
    neighbouring windows, so here ``events`` is exact and the times are the
    span.  ``overlap_us`` must be 0.

    An empty stream gives [] unless both t0 and t1 are given (by duration).
    Raises ValueError naming the argument for bad arguments or events, and
    when the call would make more than ``MAX_WINDOWS`` (1,000,000) windows
    (``duration_us=1`` over a 20-minute recording asks for 1.2e9), before
    making any.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.zeros(3, dtype=EVENT_DTYPE); ev["t"] = [0, 50, 100]; ev["p"] = 1
    >>> [(w.t0, w.t1, len(w.events)) for w in windows(ev, duration_us=50)]
    [(0, 50, 1), (50, 100, 1), (100, 150, 1)]
    >>> [(w.t0, w.t1, len(w.events)) for w in windows(ev, count=2)]
    [(0, 51, 2), (100, 101, 1)]
    """
    if (duration_us is None) == (count is None):
        raise ValueError("duration_us, count: give exactly one of them")
    a, b = window_args(t0, t1)
    overlap = check_time(overlap_us, "overlap_us", allow_none=False)
    if count is not None:
        count = check_int(count, "count", low=1)
        if overlap != 0:
            raise ValueError("overlap_us: only for windows by duration (count windows do not overlap)")
    else:
        d = check_int(duration_us, "duration_us", low=1, high=INT64_MAX)
        if not 0 <= overlap < d:
            raise ValueError(f"overlap_us: expected 0 <= overlap_us < duration_us = {d}, got {overlap}")
    ev = check_events(ev)
    t = ev["t"]
    if count is not None:
        i0, i1 = index_range(t, a, b)
        _check_window_count(-(-(i1 - i0) // count), f"count = {count} over {i1 - i0} events")
        starts = np.arange(i0, i1, count)
        ends = np.minimum(starts + count, i1)
        return [Window(int(t[s]), int(t[e - 1]) + 1, ev[s:e]) for s, e in zip(starts.tolist(), ends.tolist())]
    stride = d - overlap
    if a is None:
        if t.shape[0] == 0:
            return []
        a = int(t[0])
    if b is None:
        if t.shape[0] == 0 or int(t[-1]) < a:
            return []
        n_win = (int(t[-1]) - a) // stride + 1  # the last start is <= the last event
    else:
        n_win = -(-(b - a) // stride)  # ceil: the starts before t1
    _check_window_count(n_win, f"duration_us = {d} (stride {stride}) over [{a}, {int(t[-1]) + 1 if b is None else b})")
    return [Window(s, e, ev[i:j]) for s, e, i, j in zip(*_duration_windows(t, a, b, d, stride, n_win))]


def _duration_windows(t: np.ndarray, a: int, b: int | None, d: int, stride: int, n_win: int):
    """(starts, ends, lo, hi) lists of Python ints for n_win windows of duration d every stride µs from a.

    In int64 when every start and end fits (the usual case, vectorised);
    otherwise in exact Python integers, so nothing wraps near 2^63.
    """
    last_end = a + stride * (n_win - 1) + d
    if n_win == 0 or (stride * (n_win - 1) <= INT64_MAX and last_end <= INT64_MAX):
        starts = a + stride * np.arange(n_win, dtype=np.int64)
        ends = starts + d if b is None else np.minimum(starts + d, b)
        lo = np.searchsorted(t, starts, side="left")
        hi = np.searchsorted(t, ends, side="left")
        return starts.tolist(), ends.tolist(), lo.tolist(), hi.tolist()
    starts = [a + stride * k for k in range(n_win)]
    ends = [s + d if b is None else min(s + d, b) for s in starts]
    return starts, ends, [_index(t, s) for s in starts], [_index(t, e) for e in ends]
