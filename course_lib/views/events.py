"""Notebook 03's figures and numbers: event windows and their encodings, as pure functions.

The event-window explorer (:mod:`course_lib.widgets`) makes one call per
change into :func:`encoding_view`, which returns ``(png, html)`` for one
encoding of the window ``[t_end - window, t_end)`` of a stream
(NeuroGrasp's frequency encoding, polarity counts, a time surface or a voxel
grid, from :mod:`course_lib.events`).  It only uses numpy and OpenCV, so it
keeps up with a slider on a million events.  :func:`encoding_to_rgb`
colours any encoding, with black where there were no events.

The summaries (:func:`event_summary`, :func:`summary_html`,
:func:`rate_per_bin`) and the edge band (:func:`near_boundary`,
:func:`isolated_pixels`) serve notebooks 02 and 03 alike.

Windows: ``t_end`` and ``window_us`` give the half-open window
``t_end - window_us <= t < t_end``, the convention of the whole library
(``events.slice_time``, the encodings' t0/t1, the samples' ``t_window_us``
from ``datasets.neurograsp.load_sequence`` and ``synthetic.render_event_sample``).
"""

from __future__ import annotations

import html as _html

import cv2
import numpy as np

from course_lib import events as E
from course_lib import viz
from course_lib.checks import check_choice, check_events, check_float, check_int, check_sensor_size
from course_lib.eventtypes import as_events
from course_lib.viz import OFF_COLOR, ON_COLOR

__all__ = [
    "ENCODINGS",
    "ENCODING_KINDS",
    "window_bounds",
    "encode_window",
    "encoding_image",
    "encoding_view",
    "window_explorer_settings",
    "encoding_to_rgb",
    "event_summary",
    "summary_html",
    "rate_per_bin",
    "near_boundary",
    "isolated_pixels",
]

#: The encodings :func:`encoding_view` offers, in the order the widget lists them.
ENCODINGS = ("frequency", "count", "time_surface", "voxel_grid")

# ----------------------------------------------------------------------------- windows and encodings


def window_bounds(t_end_us, window_us) -> tuple[int, int]:
    """The half-open ``[t0, t1)`` (integer µs) of the window of length ``window`` that ends at ``t_end``.

    t_end_us: integer microseconds.  window_us: a positive integer number of
    microseconds.  Returns ``(t_end - window, t_end)``, the bounds
    ``events.slice_time`` takes: an event at exactly ``t_end`` belongs to the
    next window.

    >>> window_bounds(10_000, 5_000)
    (5000, 10000)
    """
    if int(t_end_us) != t_end_us:
        raise ValueError(f"t_end_us: expected an integer number of microseconds, got {t_end_us!r}")
    if int(window_us) != window_us or window_us < 1:
        raise ValueError(f"window_us: expected a positive integer number of microseconds, got {window_us!r}")
    return int(t_end_us) - int(window_us), int(t_end_us)


def _check_encoding(encoding: str) -> str:
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding: expected one of {list(ENCODINGS)}, got {encoding!r}")
    return encoding


def encode_window(ev, sensor_size, t_end_us, window_us, encoding: str, n_bins: int = 5, tau_us=None) -> np.ndarray:
    """One encoding of the events with ``t_end - window <= t < t_end``, from :mod:`course_lib.events`.

    ev: ``EVENT_DTYPE`` (sorted by t).  sensor_size: (H, W).  encoding:

    * ``'frequency'``: ``events.frequency_encoding``, (H, W) float32 in
      [0, 255]: NeuroGrasp's 255 * 2 * (sigmoid(n) - 0.5) of the count n;
    * ``'count'``: ``events.count_frame(..., polarity='split')``, (2, H, W)
      int64 counts, channel 0 ON and 1 OFF;
    * ``'time_surface'``: ``events.time_surface`` at ``t_ref = t_end`` of the
      window's events only, (H, W) in [0, 1]; ``tau_us`` the decay time
      (default: a third of the window, so an event at the window's start
      shows at exp(-3) = 0.05);
    * ``'voxel_grid'``: ``events.voxel_grid`` with ``n_bins`` bins spanning
      the window, (n_bins, H, W) float32.

    Returns that array (an empty window gives zeros).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(10, 0, 0, 1), (11, 1, 0, -1), (20, 1, 0, -1)], dtype=EVENT_DTYPE)
    >>> encode_window(ev, (1, 2), 20, 10, "count")[:, 0].tolist()   # [10, 20): the event at 20 is out
    [[1, 0], [0, 1]]
    """
    return _encode(as_events(ev, "ev"), sensor_size, t_end_us, window_us, encoding, n_bins, tau_us)


def _encode(arr: np.ndarray, sensor_size, t_end_us, window_us, encoding: str, n_bins: int, tau_us) -> np.ndarray:
    """encode_window on an already checked (sorted) EVENT_DTYPE array."""
    enc = _check_encoding(encoding)
    t0, t1 = window_bounds(t_end_us, window_us)
    lo, hi = np.searchsorted(arr["t"], [t0, t1], side="left")
    win = arr[lo:hi]
    if enc == "frequency":
        return E.frequency_encoding(win, sensor_size, t0=t0, t1=t1)
    if enc == "count":
        return E.count_frame(win, sensor_size, t0=t0, t1=t1, polarity="split")
    if enc == "time_surface":
        tau = max(int(window_us) / 3.0, 1.0) if tau_us is None else tau_us
        return E.time_surface(win, sensor_size, t_ref=int(t_end_us), tau_us=tau, polarity="merged")
    if int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins: expected a positive integer, got {n_bins!r}")
    return E.voxel_grid(win, sensor_size, n_bins=int(n_bins), t0=t0, t1=t1)


def encoding_image(ev, sensor_size, t_end_us, window_us, encoding: str, n_bins: int = 5, tau_us=None) -> np.ndarray:
    """:func:`encode_window` coloured by :func:`encoding_to_rgb`: (H, W', 3) uint8.

    Black means no events, for every encoding (W' = W, or n_bins * W plus
    gaps for the voxel grid).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(100, 1, 0, 1)], dtype=EVENT_DTYPE)
    >>> encoding_image(ev, (2, 3), 1000, 1000, "frequency")[0, 1].tolist()   # one event: 255*2*(sigmoid(1)-1/2)
    [118, 118, 118]
    """
    return _colour(_encode(as_events(ev, "ev"), sensor_size, t_end_us, window_us, encoding, n_bins, tau_us), encoding)


def _colour(values: np.ndarray, encoding: str) -> np.ndarray:
    return encoding_to_rgb(values, encoding)  # the kinds use the same names


_ENCODING_NAMES = {
    "frequency": "frequency encoding 255·2·(σ(n) − ½)",
    "count": "event count per polarity (ON red, OFF blue)",
    "time_surface": "time surface exp(−(t_end − t_last)/τ)",
    "voxel_grid": "voxel grid (time bins left to right, + red, − blue)",
}


def encoding_view(ev, sensor_size, t_end_us, window_us, encoding: str, n_bins: int = 5, tau_us=None) -> tuple[bytes, str]:
    """Picture and caption of one encoding of the window ``[t_end - window, t_end)``.

    Arguments as :func:`encode_window`.  Returns ``(png_bytes, html)``: the
    PNG of :func:`encoding_image` (an ``ipywidgets.Image`` value) and an HTML
    caption with the window in ms, the number of events in it (in a
    ``<span class="n-events">``) and the encoding's name.  Only numpy and
    OpenCV run here (no matplotlib), so one call on a million events takes
    well under the 150 ms a slider needs (``python -m benchmarks widgets``).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> png, caption = encoding_view(np.array([(5, 0, 0, 1)], dtype=EVENT_DTYPE), (2, 2), 10, 10, "count")
    >>> png[:4], 'class="n-events">1<' in caption
    (b'\\x89PNG', True)
    """
    arr = as_events(ev, "ev")  # checked once: sorted, polarities +-1
    img = _colour(_encode(arr, sensor_size, t_end_us, window_us, encoding, n_bins, tau_us), encoding)
    t0, t1 = window_bounds(t_end_us, window_us)
    n = int(np.searchsorted(arr["t"], t1, side="left") - np.searchsorted(arr["t"], t0, side="left"))
    caption = (f"<div><b>{_html.escape(_ENCODING_NAMES[encoding])}</b><br>"
               f"window [{t0 / 1000.0:.1f}, {t1 / 1000.0:.1f}) ms: "
               f'<span class="n-events">{n}</span> events</div>')
    return viz.to_png(img), caption


def window_explorer_settings(ev, sensor_size, window_ms: float = 10.0, t_end_us=None, encoding: str = "frequency",
                             n_bins: int = 5) -> dict:
    """The event-window explorer's arguments, checked: a dict of ``ev``, ``sensor_size``, ``window_ms``, ``t_end_us``, ``encoding``, ``n_bins``.

    ev: an ``EVENT_DTYPE`` stream (sorted, inside ``sensor_size``).
    sensor_size: (H, W).  window_ms: the starting window length, at least
    0.1 ms.  t_end_us: the starting window end, whole µs (None: one µs after
    the last event, so the window holds it).  encoding: one of
    ``ENCODINGS``.  n_bins: the voxel grid's bins (>= 1).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> s = window_explorer_settings(np.array([(1000, 1, 1, 1)], dtype=EVENT_DTYPE), (4, 4))
    >>> s["t_end_us"], s["sensor_size"]
    (1001, (4, 4))
    """
    hw = check_sensor_size(sensor_size)
    arr = check_events(as_events(ev, "ev"), "ev", sensor_size=hw)
    check_choice(encoding, "encoding", ENCODINGS)
    window_ms = check_float(window_ms, "window_ms", low=0.1)
    n_bins = check_int(n_bins, "n_bins", low=1)
    if t_end_us is None:
        t_end_us = int(arr["t"][-1]) + 1 if arr.size else 0
    elif int(t_end_us) != t_end_us:
        raise ValueError(f"t_end_us: expected whole microseconds, got {t_end_us!r}")
    return {"ev": arr, "sensor_size": hw, "window_ms": window_ms, "t_end_us": int(t_end_us), "encoding": encoding,
            "n_bins": n_bins}


# ----------------------------------------------------------------------------- summaries


def event_summary(ev, sensor_size, duration_us) -> dict:
    """Counts and rates of an event stream.

    ev: ``EVENT_DTYPE``.  sensor_size: (H, W).  duration_us: the time the
    stream covers, µs (> 0).  Returns a dict: ``n``, ``n_on``, ``n_off``
    (ints), ``on_off_ratio`` (n_on / n_off; inf when there are no OFF events
    but some ON, nan when there are none), ``rate_hz`` (events per second)
    and ``rate_per_pixel_hz`` (events per pixel per second).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (1, 0, 0, 1), (2, 1, 0, -1)], dtype=EVENT_DTYPE)
    >>> s = event_summary(ev, (1, 2), 1_000_000)
    >>> s["n"], s["on_off_ratio"], s["rate_per_pixel_hz"]
    (3, 2.0, 1.5)
    """
    arr = as_events(ev, "ev", check_sorted=False)
    hgt, wid = check_sensor_size(sensor_size)
    if not (np.isfinite(duration_us) and duration_us > 0):
        raise ValueError(f"duration_us: expected a positive duration in microseconds, got {duration_us!r}")
    n_on = int(np.count_nonzero(arr["p"] > 0))
    n_off = int(arr.size - n_on)
    if n_off:
        ratio = n_on / n_off
    else:
        ratio = float("inf") if n_on else float("nan")
    rate = arr.size / (float(duration_us) * 1e-6)
    return {"n": int(arr.size), "n_on": n_on, "n_off": n_off, "on_off_ratio": float(ratio),
            "rate_hz": float(rate), "rate_per_pixel_hz": float(rate / (hgt * wid))}


def summary_html(summary: dict, title: str = "events") -> str:
    """An HTML table of :func:`event_summary`; the count is in ``<span class="n-events">``.

    >>> 'class="n-events">3<' in summary_html({"n": 3, "n_on": 2, "n_off": 1, "on_off_ratio": 2.0,
    ...                                        "rate_hz": 3.0, "rate_per_pixel_hz": 1.5})
    True
    """
    ratio = summary["on_off_ratio"]
    ratio_s = "–" if not np.isfinite(ratio) else f"{ratio:.2f}"
    rows = (
        f'<tr><td>events</td><td><span class="n-events">{summary["n"]}</span></td></tr>'
        f'<tr><td>ON / OFF</td><td>{summary["n_on"]} / {summary["n_off"]} '
        f'(ratio <span class="on-off-ratio">{ratio_s}</span>)</td></tr>'
        f'<tr><td>rate</td><td><span class="rate-per-pixel">{summary["rate_per_pixel_hz"]:.3g}</span> '
        f'events / pixel / s ({summary["rate_hz"] / 1e6:.3g} Mev/s)</td></tr>'
    )
    return f"<div><b>{_html.escape(title)}</b><table>{rows}</table></div>"


def rate_per_bin(ev, t0_us, t1_us, bin_us) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ON and OFF events per time bin over ``[t0, t1)``.

    ev: ``EVENT_DTYPE``.  t0_us < t1_us: integer µs.  bin_us: the bin width,
    a positive integer (the last bin may be shorter).  Returns ``(edges_us,
    on, off)``: (B + 1,) int64 edges from t0 to t1 and (B,) int64 counts;
    events outside ``[t0, t1)`` are not counted.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 0, 0, 1), (1500, 0, 0, -1), (2000, 0, 0, 1)], dtype=EVENT_DTYPE)
    >>> [a.tolist() for a in rate_per_bin(ev, 0, 2000, 1000)]
    [[0, 1000, 2000], [1, 0], [0, 1]]
    """
    arr = as_events(ev, "ev", check_sorted=False)
    if int(t0_us) != t0_us or int(t1_us) != t1_us or t1_us <= t0_us:
        raise ValueError(f"t0_us, t1_us: expected integers with t0 < t1, got {t0_us!r}, {t1_us!r}")
    if int(bin_us) != bin_us or bin_us < 1:
        raise ValueError(f"bin_us: expected a positive integer number of microseconds, got {bin_us!r}")
    t0, t1, b = int(t0_us), int(t1_us), int(bin_us)
    edges = np.append(np.arange(t0, t1, b, dtype=np.int64), np.int64(t1))
    inside = (arr["t"] >= t0) & (arr["t"] < t1)
    k = (arr["t"][inside] - t0) // b
    p = arr["p"][inside]
    nb = edges.size - 1
    on = np.bincount(k[p > 0], minlength=nb).astype(np.int64)
    off = np.bincount(k[p < 0], minlength=nb).astype(np.int64)
    return edges, on, off


# ----------------------------------------------------------------------------- colouring an encoding

#: The encodings :func:`encoding_to_rgb` knows, and what each expects.
ENCODING_KINDS = ("frequency", "count", "time_surface", "voxel_grid", "signed", "gray")

def _robust_max(values: np.ndarray, percentile: float = 99.0) -> float:
    """A scale for colour maps: the percentile of the non-zero magnitudes (1.0 when all are zero)."""
    mag = np.abs(values[values != 0])
    if mag.size == 0:
        return 1.0
    k = min(mag.size - 1, int(np.ceil(percentile / 100.0 * mag.size)) - 1)
    return max(float(np.partition(mag, k)[k]), 1e-12)


def _two_colour(on_level: np.ndarray, off_level: np.ndarray) -> np.ndarray:
    """Additive colours on black: ON level (0..1) times ON_COLOR plus OFF level times OFF_COLOR."""
    on = np.clip(on_level, 0.0, 1.0)[..., None] * np.asarray(ON_COLOR, np.float32)
    off = np.clip(off_level, 0.0, 1.0)[..., None] * np.asarray(OFF_COLOR, np.float32)
    return np.clip(np.rint(on + off), 0, 255).astype(np.uint8)


def _signed_rgb(v: np.ndarray, vmax: float) -> np.ndarray:
    scaled = v.astype(np.float32) / np.float32(vmax)
    return _two_colour(scaled, -scaled)


def _level_gray(v: np.ndarray, vmax: float) -> np.ndarray:
    level = np.clip(np.rint(v.astype(np.float32) * np.float32(255.0 / vmax)), 0, 255).astype(np.uint8)
    return np.repeat(level[:, :, None], 3, axis=2)


def _encoding_array(frame_or_channels, kind: str, vmax) -> np.ndarray:
    """The checked arguments of :func:`encoding_to_rgb`: a finite real (H, W) or (C, H, W) array."""
    arr = np.asarray(frame_or_channels)
    if kind not in ENCODING_KINDS:
        raise ValueError(f"kind: expected one of {list(ENCODING_KINDS)}, got {kind!r}")
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise ValueError(f"frame_or_channels: expected an (H, W) or (C, H, W) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"frame_or_channels: expected real numbers, got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("frame_or_channels: contains NaN or inf")
    if vmax is not None and not (np.isfinite(vmax) and vmax > 0):
        raise ValueError(f"vmax: expected a positive number or None, got {vmax!r}")
    return arr


def encoding_to_rgb(frame_or_channels, kind: str, vmax=None, cmap: str = "inferno", pad: int = 2) -> np.ndarray:
    """Colour an event encoding for display; no events always shows black.

    frame_or_channels: the encoding as numpy, (H, W) or (C, H, W).  kind:

    * ``'frequency'``: (H, W) values in [0, 255] (the NeuroGrasp sigmoid
      encoding) shown as grey levels, value v -> grey round(v);
    * ``'count'``: (2, H, W) per-polarity counts, channel 0 ON and channel 1
      OFF (``events.count_frame(..., polarity='split')``), shown ON red and
      OFF blue, added on black; an (H, W) frame of counts in grey, or of
      signed counts (any negative) as ``'signed'``;
    * ``'time_surface'``: (H, W) values in [0, 1] through the colour map
      ``cmap`` (an OpenCV map, see :func:`course_lib.viz.depth_to_rgb`; exact zeros black), or
      (2, H, W) per-polarity surfaces (ON, OFF) in red and blue like counts;
    * ``'voxel_grid'``: (B, H, W) signed bins, each shown as ``'signed'`` on one
      common scale, left to right (bin 0 first), ``pad`` grey pixels apart;
    * ``'signed'``: (H, W) signed values, positive red, negative blue;
    * ``'gray'``: (H, W) non-negative values in grey.

    vmax: the value shown at full colour for counts, signed values and gray
    (default: the 99th percentile of the non-zero magnitudes, so a few hot
    pixels do not wash out the rest); values above it saturate.  Ignored
    for 'frequency' (fixed 0..255) and 'time_surface' (fixed 0..1).

    Returns (H, W, 3) uint8 RGB ((H, B W + pad (B - 1), 3) for a voxel grid).

    >>> encoding_to_rgb(np.array([[0.0, 118.0]]), "frequency")[..., 0].tolist()
    [[0, 118]]
    >>> encoding_to_rgb(np.array([[[1, 0]], [[0, 2]]]), "count", vmax=1)[0].tolist()  # (2, 1, 2): ON, OFF
    [[215, 25, 28], [30, 90, 230]]
    """
    arr = _encoding_array(frame_or_channels, kind, vmax)

    def need(ndims, what):
        if arr.ndim not in ndims or (arr.ndim == 3 and what == "two" and arr.shape[0] != 2):
            raise ValueError(f"frame_or_channels: kind {kind!r} expects {what_shapes[kind]}, got shape {arr.shape}")

    what_shapes = {"frequency": "(H, W)", "count": "(2, H, W) or (H, W)", "time_surface": "(H, W) or (2, H, W)",
                   "voxel_grid": "(B, H, W)", "signed": "(H, W)", "gray": "(H, W)"}
    if kind == "frequency":
        need((2,), "")
        if arr.min() < 0 or arr.max() > 255:
            raise ValueError(f"frame_or_channels: a frequency encoding lies in [0, 255], got [{arr.min()}, {arr.max()}]")
        return _level_gray(arr, 255.0)
    if kind == "count":
        need((2, 3), "two")
        if arr.ndim == 3:
            if arr.min() < 0:
                raise ValueError("frame_or_channels: per-polarity counts must be non-negative")
            scale = float(vmax) if vmax is not None else _robust_max(arr)
            return _two_colour(arr[0] / np.float32(scale), arr[1] / np.float32(scale))
        kind = "signed" if arr.min() < 0 else "gray"
    if kind == "time_surface":
        need((2, 3), "two")
        if arr.min() < 0 or arr.max() > 1:
            raise ValueError(f"frame_or_channels: a time surface lies in [0, 1], got [{arr.min()}, {arr.max()}]")
        if arr.ndim == 3:
            return _two_colour(arr[0], arr[1])
        if cmap not in viz.CMAPS:
            raise ValueError(f"cmap: expected one of {sorted(viz.CMAPS)}, got {cmap!r}")
        level = np.clip(np.rint(arr.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)
        out = cv2.cvtColor(cv2.applyColorMap(level, viz.CMAPS[cmap]), cv2.COLOR_BGR2RGB)
        out[arr == 0] = 0
        return out
    if kind == "voxel_grid":
        need((3,), "")
        scale = float(vmax) if vmax is not None else _robust_max(arr)
        return viz.side_by_side(*[_signed_rgb(b, scale) for b in arr], pad=pad, pad_value=128)
    need((2,), "")
    scale = float(vmax) if vmax is not None else _robust_max(arr)
    if kind == "signed":
        return _signed_rgb(arr, scale)
    if arr.min() < 0:
        raise ValueError("frame_or_channels: kind 'gray' expects non-negative values; use 'signed'")
    return _level_gray(arr, scale)


# ----------------------------------------------------------------------------- where events should fall


def near_boundary(mask, radius_px: int = 2) -> np.ndarray:
    """The pixels within ``radius_px`` of a mask's boundary, inside or outside: (H, W) bool.

    mask: (H, W), nonzero = inside (e.g. the union of a sample's object
    masks).  radius_px: a non-negative integer; the band is the mask dilated
    minus the mask eroded by a (2 r + 1)-pixel square.  Moving edges make
    events, so this is where an event camera's events should fall.

    >>> m = np.zeros((1, 7), bool); m[0, 3:] = True
    >>> near_boundary(m, 1).astype(int).tolist()
    [[0, 0, 1, 1, 0, 0, 0]]
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask: expected an (H, W) mask, got shape {m.shape}")
    if int(radius_px) != radius_px or radius_px < 0:
        raise ValueError(f"radius_px: expected a non-negative integer, got {radius_px!r}")
    m8 = (m != 0).astype(np.uint8)
    kernel = np.ones((2 * int(radius_px) + 1,) * 2, np.uint8)
    grown = cv2.dilate(m8, kernel, borderType=cv2.BORDER_REPLICATE)
    shrunk = cv2.erode(m8, kernel, borderType=cv2.BORDER_REPLICATE)
    return grown.astype(bool) & ~shrunk.astype(bool)


def isolated_pixels(counts) -> np.ndarray:
    """Pixels with events whose eight neighbours have none: (H, W) bool.

    counts: (H, W) events per pixel in a window (``events.count_frame(...,
    polarity='sum')``).  A moving edge fires a line of neighbouring pixels,
    while shot noise fires lone pixels, so in a short window the isolated
    pixels are almost all noise.

    >>> c = np.zeros((3, 5), int); c[1, 0] = 1; c[1, 3] = c[1, 4] = 2
    >>> isolated_pixels(c).astype(int).tolist()
    [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 0, 0]]
    """
    c = np.asarray(counts)
    if c.ndim != 2 or not np.issubdtype(c.dtype, np.number):
        raise ValueError(f"counts: expected an (H, W) array of event counts, got {c.dtype} {c.shape}")
    hit = (c > 0).astype(np.float32)
    around = cv2.boxFilter(hit, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return (hit > 0) & (around < 1.5)  # the pixel itself and no neighbour
