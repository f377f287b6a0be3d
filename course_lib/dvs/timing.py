"""Re-timing models for an event stream: how simpler emulators and frame cameras stamp what a DVS sees.

(``course_lib.dvs.timing``; ``course_lib.event_timing`` is an alias of it.)

:class:`course_lib.dvs.DVSEmulator` gives every event its own time,
interpolated between two frames.  Notebook 02 compares that with

* :func:`restamp_at_frames`: every crossing between two frames stamped at
  the later frame (a frame-by-frame emulator);
* :func:`restamp_like_v2e`: the sub-steps v2e (Hu, Liu & Delbruck 2021)
  shares over the whole sensor;
* :func:`long_exposure`: what a frame camera with one long exposure sees
  (motion blur).

Times are integer microseconds; events are ``EVENT_DTYPE`` arrays
(:mod:`course_lib.eventtypes`).
"""

from __future__ import annotations

import numpy as np

from course_lib.eventtypes import as_events

__all__ = ["restamp_at_frames", "restamp_like_v2e", "long_exposure"]


def _frame_interval(ev: np.ndarray, t_us) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_us)
    if t.ndim != 1 or t.size < 2 or not np.issubdtype(t.dtype, np.integer) or np.any(np.diff(t) <= 0):
        raise ValueError("t_us: expected (T,) strictly increasing integer microseconds, T >= 2")
    if ev.size and (ev["t"].min() < t[0] or ev["t"].max() > t[-1]):
        raise ValueError(f"ev: event times must lie within the frame times [{t[0]}, {t[-1]}] µs")
    return t.astype(np.int64), np.searchsorted(t, ev["t"], side="left")


def restamp_at_frames(ev, t_us) -> np.ndarray:
    """The events re-timed to the frame at which a frame-by-frame emulator would see them.

    ev: ``EVENT_DTYPE`` with times in ``[t_us[0], t_us[-1]]``.  t_us: (T,)
    frame times, µs, increasing.  Each event with ``t_{k-1} < t <= t_k`` gets
    time ``t_k``: all the crossings between two frames land on the later
    frame, as in an emulator that emits a frame's events at its timestamp.
    Returns a new array, still sorted (the order within a frame is kept).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(300, 0, 0, 1), (1000, 0, 0, 1), (1700, 0, 0, 1)], dtype=EVENT_DTYPE)
    >>> restamp_at_frames(ev, np.array([0, 1000, 2000]))["t"].tolist()
    [1000, 1000, 2000]
    """
    arr = as_events(ev, "ev")
    t, k = _frame_interval(arr, t_us)
    out = arr.copy()
    out["t"] = t[k]
    return out


def restamp_like_v2e(ev, t_us, sort: bool = True) -> np.ndarray:
    """The events re-timed the way v2e (Hu, Liu & Delbruck 2021) stamps them.

    v2e counts each pixel's threshold crossings between two frames, takes
    the largest count n over the whole sensor, and splits the interval
    ``(t_{k-1}, t_k]`` into n equal sub-steps; a pixel's j-th event of a
    polarity (j = 1, 2, ...) gets the j-th sub-step ``t_{k-1} + j (t_k -
    t_{k-1}) / n``, whatever the pixel's own brightness did.  So a pixel
    that crosses once, late in the interval, is stamped early whenever some
    other pixel crosses many times (v2e's answer is to upsample the frames
    first).

    ev: ``EVENT_DTYPE`` with times in ``[t_us[0], t_us[-1]]``; t_us: (T,)
    increasing frame times.  Events at exactly ``t_us[0]`` keep their time.
    Returns a new array sorted by the new times (rounded to whole µs); with
    ``sort=False`` the events stay in their input order, so ``out["t"] -
    ev["t"]`` is each event's timing error (but the times are then not
    sorted: not a valid stream).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(100, 0, 0, 1), (200, 1, 0, 1), (300, 1, 0, 1), (900, 2, 0, 1)], dtype=EVENT_DTYPE)
    >>> restamp_like_v2e(ev, np.array([0, 1000]))[["t", "x"]].tolist()   # pixel 1 fires twice: n = 2
    [(500, 0), (500, 1), (500, 2), (1000, 1)]
    """
    arr = as_events(ev, "ev")
    t, k = _frame_interval(arr, t_us)
    out = arr.copy()
    if arr.size == 0:
        return out
    # rank of each event among the earlier events of its (interval, pixel, polarity)
    key = ((k.astype(np.int64) * 65536 + arr["y"]) * 65536 + arr["x"]) * 2 + (arr["p"] > 0)
    order = np.argsort(key, kind="stable")  # stable: time order within a group
    sorted_key = key[order]
    starts = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    group_len = np.diff(np.r_[starts, sorted_key.size])
    rank = np.empty(arr.size, np.int64)
    rank[order] = np.arange(arr.size) - np.repeat(starts, group_len)
    n_sub = np.zeros(t.size, np.int64)
    np.maximum.at(n_sub, k, rank + 1)
    inner = k > 0
    kk = k[inner]
    dt = (t[kk] - t[kk - 1]).astype(np.float64)
    out["t"][inner] = np.rint(t[kk - 1] + (rank[inner] + 1) * dt / n_sub[kk]).astype(np.int64)
    return out[np.argsort(out["t"], kind="stable")] if sort else out


def long_exposure(frames, gain: float = 1.0) -> np.ndarray:
    """What a frame camera with one long exposure sees: the mean of the frames, (H, W) uint8.

    frames: (T, H, W) luminance 0..255 at a high rate, covering the exposure.
    gain: multiplies the mean before it is clipped to 0..255 and rounded.
    A moving edge is smeared over the distance it travels.

    >>> f = np.zeros((2, 1, 2), np.float32); f[0, 0, 0] = f[1, 0, 1] = 200
    >>> long_exposure(f).tolist()
    [[100, 100]]
    """
    seq = np.asarray(frames, dtype=np.float64)
    if seq.ndim != 3 or seq.shape[0] == 0:
        raise ValueError(f"frames: expected (T, H, W) frames with T >= 1, got shape {seq.shape}")
    if not (np.isfinite(gain) and gain >= 0):
        raise ValueError(f"gain: expected a non-negative number, got {gain!r}")
    return np.clip(np.rint(seq.mean(axis=0) * float(gain)), 0, 255).astype(np.uint8)
