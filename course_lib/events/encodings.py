"""Event encodings: one window of a DVS stream as a frame a network can read.

Every encoding is one pure numpy function (numpy in, numpy out), in the
spirit of tonic's ``functional`` modules but without its weak spots:

* counts are int64, so a busy pixel never wraps (tonic's frames are int16);
* the voxel grid never drops the event at the end time;
* time differences are taken exactly (no int64 wrap near 2^63);
* every public function checks its input once, with
  :func:`course_lib.checks.check_events` and ``check_sensor_size``, and
  raises ValueError naming the argument and the first offending event.

Channel order for two-polarity outputs: channel 0 is ON (p = +1, brighter),
channel 1 is OFF (p = -1, darker).

The work is vectorised (``np.add.at``, ``np.maximum.at``, unbuffered, so
repeated pixels all count) over chunks of 65536 events: memory stays
bounded for long streams and there is no Python loop over events, except in
:func:`frequency_encoding_reference`, the paper's formula written plainly
for reading, which the tests hold the fast encoding to.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from course_lib.checks import check_choice, check_events, check_float, check_int, check_sensor_size
from course_lib.events.slicing import INT64_MIN, check_time, index_range, slice_time, window_args

__all__ = [
    "count_frame",
    "neurograsp_sigmoid",
    "frequency_encoding",
    "frequency_encoding_reference",
    "to_uint8",
    "time_surface",
    "voxel_grid",
]

# Events are encoded in chunks this long: large enough that the per-chunk Python
# overhead is negligible, small enough that a chunk's index buffer stays in cache.
_CHUNK = 1 << 16


class _Window(NamedTuple):
    """What an encoding needs after the checks: the events, the window's index range [i0, i1), the sensor."""

    ev: np.ndarray
    i0: int
    i1: int
    H: int
    W: int

    def pieces(self):
        """(lo, hi) index ranges of at most _CHUNK events covering [i0, i1)."""
        for lo in range(self.i0, self.i1, _CHUNK):
            yield lo, min(lo + _CHUNK, self.i1)


def _prepare(ev, sensor_size, a: int | None, b: int | None) -> _Window:
    """Check the sensor and the events (course_lib.checks), and find the window [a, b) by two searchsorted."""
    H, W = check_sensor_size(sensor_size)
    ev = check_events(ev, "ev", sensor_size=(H, W))
    i0, i1 = index_range(ev["t"], a, b)
    return _Window(ev, i0, i1, H, W)


def _pixel_index(x: np.ndarray, y: np.ndarray, W: int, out: np.ndarray) -> np.ndarray:
    """out[:] = y * W + x (intp), without int64 temporaries."""
    np.multiply(y, W, out=out, dtype=np.intp, casting="unsafe")
    np.add(out, x, out=out, casting="unsafe")
    return out


def _counts(win: _Window, split: bool) -> np.ndarray:
    """Event counts per pixel: (H*W,) int64, or (2*H*W,) ON then OFF when ``split``."""
    HW = win.H * win.W
    total = np.zeros(2 * HW if split else HW, dtype=np.int64)
    x, y, p = win.ev["x"], win.ev["y"], win.ev["p"]
    buf = np.empty(_CHUNK, dtype=np.intp)
    for lo, hi in win.pieces():
        idx = _pixel_index(x[lo:hi], y[lo:hi], win.W, buf[: hi - lo])
        if split:
            # OFF events (p = -1) go to the second half: idx += HW * (p < 0)
            idx += (p[lo:hi] < 0) * HW
        np.add.at(total, idx, 1)  # unbuffered: repeated pixels all count
    return total


def count_frame(ev, sensor_size, t0=None, t1=None, polarity: str = "split") -> np.ndarray:
    """Per-pixel event counts in the window ``[t0, t1)`` (None: all events).

    polarity:

    * ``'split'``: (2, H, W) int64, channel 0 = ON events (p = +1), channel 1
      = OFF events (p = -1);
    * ``'sum'``: (H, W) int64, events of both polarities;
    * ``'signed'``: (H, W) int64, ON minus OFF (the sum of p).

    Counts are int64 and cannot wrap (tonic's ToFrame uses int16, which turns
    32768 events on one pixel into -32768).  An empty window gives zeros.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 1, 0, 1), (1, 1, 0, -1), (2, 1, 0, -1)], dtype=EVENT_DTYPE)
    >>> count_frame(ev, (1, 2))
    array([[[0, 1]],
    <BLANKLINE>
           [[0, 2]]])
    >>> count_frame(ev, (1, 2), polarity="signed")
    array([[ 0, -1]])
    """
    polarity = check_choice(polarity, "polarity", ("split", "sum", "signed"))
    win = _prepare(ev, sensor_size, *window_args(t0, t1))
    H, W = win.H, win.W
    if polarity == "sum":
        return _counts(win, split=False).reshape(H, W)
    split = _counts(win, split=True).reshape(2, H, W)
    if polarity == "split":
        return split
    return split[0] - split[1]


def neurograsp_sigmoid(n: int) -> float:
    """NeuroGrasp eq. (4) for one pixel that saw n >= 0 events: 255 * 2 * (1 / (1 + e^-n) - 0.5).

    >>> round(neurograsp_sigmoid(1), 3), round(neurograsp_sigmoid(2), 3), neurograsp_sigmoid(0)
    (117.84, 194.207, 0.0)
    """
    return 255 * 2 * (1 / (1 + math.exp(-n)) - 0.5)  # eq. (4)


# n is a whole count and eq. (4) rounds to 255.0 in float32 from n = 19 on, so it
# takes only 20 float32 values: the fast encoding looks them up instead of an exp per pixel.
_SIGMOID_TABLE = np.array([neurograsp_sigmoid(n) for n in range(20)], dtype=np.float32)
assert _SIGMOID_TABLE[-1] == 255.0 and _SIGMOID_TABLE[-2] < 255.0


def frequency_encoding(ev, sensor_size, t0=None, t1=None) -> np.ndarray:
    """NeuroGrasp's event frequency image: (H, W) float32 in [0, 255].

    Each pixel holds sigma(n) = 255 * 2 * (1 / (1 + exp(-n)) - 0.5) (eq. (4)
    of the NeuroGrasp paper, :func:`neurograsp_sigmoid`), n being the number
    of events of BOTH polarities at that pixel in the window ``[t0, t1)``
    (None: all events).  sigma(0) = 0, sigma(1) = 117.8, sigma(2) = 194.2,
    and sigma rises to 255: mathematically it stays below 255, in float32 it
    reaches 255.0 from n = 19 on, so the counts are looked up in a table of
    those 20 values.  :func:`frequency_encoding_reference` computes the same
    image pixel by pixel, straight from the formula.  An empty window gives
    zeros.  Use ``to_uint8`` for an 8-bit image to display.

    ev: sorted ``EVENT_DTYPE`` array; sensor_size: (H, W); t0, t1: µs.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (5, 1, 0, -1), (9, 1, 0, 1)], dtype=EVENT_DTYPE)
    >>> frequency_encoding(ev, (1, 3)).round(1)
    array([[117.8, 194.2,   0. ]], dtype=float32)
    """
    win = _prepare(ev, sensor_size, *window_args(t0, t1))
    n = _counts(win, split=False)
    return _SIGMOID_TABLE[np.minimum(n, _SIGMOID_TABLE.size - 1)].reshape(win.H, win.W)


def frequency_encoding_reference(ev, sensor_size, t0=None, t1=None) -> np.ndarray:
    """The frequency image of :func:`frequency_encoding`, pixel by pixel from eq. (4): the readable reference.

    Count each pixel's events in ``[t0, t1)``, then put sigma(count) =
    255 * 2 * (1 / (1 + e^-count) - 0.5) at the pixel.  A Python loop over
    the events, for reading and for the tests; use frequency_encoding.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (5, 1, 0, -1), (9, 1, 0, 1)], dtype=EVENT_DTYPE)
    >>> frequency_encoding_reference(ev, (1, 3)).round(1)
    array([[117.8, 194.2,   0. ]], dtype=float32)
    """
    H, W = check_sensor_size(sensor_size)
    ev = check_events(ev, "ev", sensor_size=(H, W))
    counts = np.zeros((H, W), dtype=np.int64)
    for _, x, y, _ in slice_time(ev, t0, t1, check=False).tolist():
        counts[y, x] += 1  # both polarities
    image = np.zeros((H, W), dtype=np.float32)
    for y in range(H):
        for x in range(W):
            image[y, x] = 255 * 2 * (1 / (1 + math.exp(-counts[y, x])) - 0.5)  # eq. (4)
    return image


def to_uint8(frame) -> np.ndarray:
    """A frame as uint8 for display: rounded to the nearest integer, clipped to [0, 255].

    frame: any real array, e.g. ``frequency_encoding``'s output (already in
    [0, 255]).  Raises ValueError on NaN.

    >>> to_uint8(np.array([0.4, 117.9, 254.6, 300.0]))
    array([  0, 118, 255, 255], dtype=uint8)
    """
    arr = np.asarray(frame)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"frame: expected a real numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and np.isnan(arr).any():
        raise ValueError("frame: contains NaN")
    return np.clip(np.rint(arr), 0, 255).astype(np.uint8)


def _elapsed(later: int, times: np.ndarray) -> np.ndarray:
    """``later - times`` exactly, as uint64, for int64 ``times`` <= ``later`` (int64 arithmetic would wrap
    once the difference passes 2^63 - 1; modulo 2^64 it is exact, and it lies in [0, 2^64))."""
    return (np.int64(later) - times).view(np.uint64)


def time_surface(
    ev, sensor_size, t_ref=None, tau_us=50_000, polarity: str = "split", t0=None
) -> np.ndarray:
    """Exponentially decaying time surface at time ``t_ref``: float32 in [0, 1].

    Each pixel holds exp(-(t_ref - t_last) / tau_us), t_last being the time
    of its latest event with ``t0 <= t <= t_ref`` (t0 None: from the start;
    later events are ignored), and 0 where it has no such event.  An event
    at exactly t_ref gives 1.  t_ref - t_last is taken exactly, also when it
    passes 2^63 µs.

    t_ref: µs, default the time of the last event (an empty stream then
    gives zeros).  For a window from ``windows``, pass ``t_ref=w.t1``.
    tau_us: the decay constant in µs (> 0).
    polarity: ``'split'``: (2, H, W), channel 0 = ON, 1 = OFF, each from the
    latest event of that polarity; ``'merged'``: (H, W), the latest event of
    either polarity.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (1000, 1, 0, -1)], dtype=EVENT_DTYPE)
    >>> time_surface(ev, (1, 3), tau_us=1000, polarity="merged").round(4)
    array([[0.3679, 1.    , 0.    ]], dtype=float32)
    """
    polarity = check_choice(polarity, "polarity", ("split", "merged"))
    tau = check_float(tau_us, "tau_us")
    if not tau > 0:
        raise ValueError(f"tau_us: expected a positive number of microseconds, got {tau_us!r}")
    ref = check_time(t_ref, "t_ref")
    start = check_time(t0, "t0")
    if ref is not None and start is not None and ref < start:
        raise ValueError(f"t_ref: must be >= t0, got t0 = {start}, t_ref = {ref}")
    win = _prepare(ev, sensor_size, start, None if ref is None else ref + 1)  # ref + 1 may pass 2^63: exact
    ev, H, W = win.ev, win.H, win.W
    HW = H * W
    split = polarity == "split"
    # latest time per pixel: a max, so it does not depend on the order of ties
    last = np.full(2 * HW if split else HW, INT64_MIN, dtype=np.int64)
    t, x, y, p = ev["t"], ev["x"], ev["y"], ev["p"]
    buf = np.empty(_CHUNK, dtype=np.intp)
    tbuf = np.empty(_CHUNK, dtype=np.int64)
    for lo, hi in win.pieces():
        idx = _pixel_index(x[lo:hi], y[lo:hi], W, buf[: hi - lo])
        if split:
            idx += (p[lo:hi] < 0) * HW
        # a contiguous copy of the piece's t keeps ufunc.at on its fast path
        tc = tbuf[: hi - lo]
        np.copyto(tc, t[lo:hi])
        np.maximum.at(last, idx, tc)
    out = np.zeros(last.shape, dtype=np.float32)
    if win.i1 > win.i0:
        if ref is None:
            ref = int(t[win.i1 - 1])
        seen = last != INT64_MIN
        if t[win.i0] == INT64_MIN:  # events at -2^63 itself look like "never": mark their pixels by hand
            k = win.i0 + int(np.searchsorted(t[win.i0:win.i1], INT64_MIN, side="right"))
            idx = _pixel_index(x[win.i0:k], y[win.i0:k], W, np.empty(k - win.i0, dtype=np.intp))
            if split:
                idx += (p[win.i0:k] < 0) * HW
            seen[idx] = True
        out[seen] = np.exp(-_elapsed(ref, last[seen]).astype(np.float64) / tau)
    return out.reshape((2, H, W) if split else (H, W))


def voxel_grid(ev, sensor_size, n_bins: int = 5, t0=None, t1=None, polarity: bool = True) -> np.ndarray:
    """Event volume with bilinear interpolation in time (Zhu et al. 2019): (n_bins, H, W) float32.

    The events of ``[t0, t1)`` (None: all events) are placed on a time axis
    scaled so that ``a`` maps to bin 0 and ``b`` to bin n_bins - 1, with a =
    t0 (default: the first event's time) and b = t1 (default: the LAST
    event's time): tau = (n_bins - 1) * (t - a) / (b - a).  Each event adds
    its value (p = +1/-1 when ``polarity``, else 1) to bins floor(tau) and
    floor(tau) + 1 with weights 1 - frac and frac.  An event at a or at b
    goes fully into the end bin, so no event is dropped (tonic's
    ToVoxelGrid drops the last event) and the grid sums to the sum of the
    values (the polarity sum, or the event count).  When b == a (one event,
    or all at one time) everything goes into bin 0.  An empty window gives
    zeros.  t - a is taken exactly, also when it passes 2^63 µs.
    Accumulated in float64, returned as float32.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (5, 0, 0, -1), (10, 1, 0, 1)], dtype=EVENT_DTYPE)
    >>> voxel_grid(ev, (1, 2), n_bins=3)[:, 0, :]
    array([[ 1.,  0.],
           [-1.,  0.],
           [ 0.,  1.]], dtype=float32)
    """
    n_bins = check_int(n_bins, "n_bins", low=1)
    if not isinstance(polarity, (bool, np.bool_)):
        raise ValueError(f"polarity: expected True (weight p) or False (weight 1), got {polarity!r}")
    a0, b0 = window_args(t0, t1)
    win = _prepare(ev, sensor_size, a0, b0)
    ev, H, W = win.ev, win.H, win.W
    HW = H * W
    # one spare bin at the end: an event in the last bin sends its zero upper share there,
    # so the upper index needs no mask; the spare bin is dropped at the end
    grid = np.zeros((n_bins + 1) * HW, dtype=np.float64)
    t, x, y, p = ev["t"], ev["x"], ev["y"], ev["p"]
    if win.i1 > win.i0:
        a = int(t[win.i0]) if a0 is None else a0
        b = int(t[win.i1 - 1]) if b0 is None else b0
    else:
        a = b = 0
    scale = (n_bins - 1) / (b - a) if b > a else 0.0
    pix = np.empty(_CHUNK, dtype=np.intp)
    for lo, hi in win.pieces():
        idx = _pixel_index(x[lo:hi], y[lo:hi], W, pix[: hi - lo])
        tau = (t[lo:hi] - np.int64(a)).view(np.uint64) * scale  # t - a >= 0, exact modulo 2^64: no wrap
        # tau is in [0, n_bins - 1] up to rounding: (b - a) * ((n_bins - 1) / (b - a)) can exceed n_bins - 1
        np.minimum(tau, n_bins - 1, out=tau)
        lower = tau.astype(np.intp)  # tau >= 0, so astype floors
        frac = tau - lower  # the share of the upper bin; 0 in the last bin
        lower *= HW
        lower += idx  # flat index of (bin, y, x)
        if polarity:
            upper_share = frac * p[lo:hi]
            lower_share = p[lo:hi] - upper_share  # p * (1 - frac)
        else:
            upper_share, lower_share = frac, 1.0 - frac
        np.add.at(grid, lower, lower_share)
        lower += HW
        np.add.at(grid, lower, upper_share)
    grid = grid[: n_bins * HW]
    return grid.astype(np.float32).reshape(n_bins, H, W)
