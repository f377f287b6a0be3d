"""Notebook 02's figures and numbers: the DVS emulator, as pure functions.

The DVS explorer (:mod:`course_lib.widgets`) makes one call per change into
:func:`dvs_view`: it runs a fresh :class:`course_lib.dvs.DVSEmulator` with
the sliders' parameters on a short sequence and returns ``(png, html)``: the
event image of the last window beside the events per time bin
(:func:`draw_event_rate`), and a summary (event count, ON/OFF ratio, events
per pixel per second).  :func:`explorer_settings` checks the explorer's
arguments.

The one-pixel view is :func:`pixel_trace` (data) plus
:func:`pixel_trace_figure` (plot).  The re-timing models it compares against
(frame-time and v2e-style stamps, a long exposure) are in
:mod:`course_lib.dvs.timing`.
"""

from __future__ import annotations

import cv2
import numpy as np

from course_lib import viz
from course_lib.checks import check_float, check_seed, check_sensor_size
from course_lib.dvs import DVSEmulator, lin_log
from course_lib.eventtypes import as_events
from course_lib.viz import OFF_COLOR, ON_COLOR
from course_lib.views.events import event_summary, rate_per_bin, summary_html, window_bounds

__all__ = [
    "DVS_PARAMS",
    "DVS_DEFAULTS",
    "DARK_GAIN",
    "light_and_dark",
    "dvs_events",
    "dvs_view",
    "explorer_settings",
    "draw_event_rate",
    "pixel_trace",
    "pixel_trace_figure",
    "joint_split",
]

#: The DVSEmulator arguments :func:`dvs_view` accepts in ``params``.
DVS_PARAMS = ("pos_thres", "neg_thres", "sigma_thres", "cutoff_hz", "leak_rate_hz", "shot_noise_rate_hz",
              "refractory_us", "seed")
#: :func:`light_and_dark`'s dimming of a lit sequence (the synthetic scenes' dark
#: gain is 0.15-0.3 against 0.85-1.1 lit).
DARK_GAIN = 0.2

# ----------------------------------------------------------------------------- the DVS explorer


def light_and_dark(frames, gain: float = DARK_GAIN) -> dict:
    """Two conditions of one lit sequence: ``{'light': frames, 'dark': frames * gain}``.

    frames: (T, H, W) linear luminance (DN).  Dimming linear luminance is
    what less light does to the sensor's input (``synthetic.render_sequence``
    with ``light='dark'`` renders the same scene with a gain of 0.15-0.3
    instead of 0.85-1.1).  Returns float32 arrays.

    >>> d = light_and_dark(np.full((2, 1, 1), 100.0))
    >>> float(d["dark"][0, 0, 0])
    20.0
    """
    seq = np.asarray(frames, dtype=np.float32)
    if seq.ndim != 3:
        raise ValueError(f"frames: expected (T, H, W) luminance frames, got shape {seq.shape}")
    if not (np.isfinite(gain) and gain > 0):
        raise ValueError(f"gain: expected a positive number, got {gain!r}")
    return {"light": seq, "dark": seq * np.float32(gain)}


def _condition_frames(frames, light) -> np.ndarray:
    """The (T, H, W) frames of one condition: ``frames[light]`` of a dict, or an array itself (light None)."""
    if isinstance(frames, dict):
        if light is None:
            light = "light"
        if light not in frames:
            raise ValueError(f"light: {light!r} is not one of the conditions in frames, {sorted(frames)}")
        out = np.asarray(frames[light])
    else:
        if light is not None:
            raise ValueError(f"light: {light!r} names a condition, but frames is one array; "
                             "pass a dict such as light_and_dark(frames), or light=None")
        out = np.asarray(frames)
    if out.ndim != 3:
        raise ValueError(f"frames: expected (T, H, W) luminance frames, got shape {out.shape}")
    return out


def dvs_events(frames, t_us, params: dict | None = None, light: str | None = None) -> np.ndarray:
    """The events a fresh emulator makes of a sequence: ``DVSEmulator(**params).emulate(frames, t_us)``.

    frames: (T, H, W) luminance 0..255 (float or uint8) with ``light=None``,
    or a dict of conditions such as ``{'light': ..., 'dark': ...}`` (the same
    scene twice, e.g. two ``synthetic.render_sequence`` calls, or
    :func:`light_and_dark`) with ``light`` naming one (None: 'light').
    t_us: (T,) int64 µs.  params: ``DVSEmulator`` keyword arguments (names in
    ``DVS_PARAMS``; missing ones keep the emulator's defaults).

    >>> frames = np.full((3, 1, 2), 50.0); frames[2, 0, 1] = 100.0   # ln 2 = 0.69: three crossings of 0.2
    >>> dvs_events(frames, np.array([0, 1000, 2000]), {"sigma_thres": 0.0})[["t", "x", "p"]].tolist()
    [(1289, 1, 1), (1577, 1, 1), (1866, 1, 1)]
    """
    params = dict(params or {})
    unknown = sorted(set(params) - set(DVS_PARAMS))
    if unknown:
        raise ValueError(f"params: unknown emulator parameters {unknown}; expected some of {list(DVS_PARAMS)}")
    seq = _condition_frames(frames, light)
    return DVSEmulator(**params).emulate(seq, np.asarray(t_us))


def joint_split(light_frames, dark_frames, t_us, lin_log_dn: float = 20.0, threshold: float = 0.2) -> dict:
    """Events per pixel of a lit and a dark sequence, split at the lin-log joint.

    light_frames, dark_frames: (T, H, W) linear luminance (DN) of the same
    scene and motion in the two light conditions; t_us: (T,) int64 µs.  A
    pixel is *below the joint* when its mean dark luminance is below
    ``lin_log_dn``.  Both sequences go through the ideal emulator
    (``DVSEmulator(threshold, threshold, sigma_thres=0, lin_log_dn=...)``,
    no noise), so the only differences are the light's.  Above the joint the
    response is ``ln I``: dimming by a gain g shifts it by ``ln g``, every
    change is the same, and so are the events.  Below it the response is
    linear, ``ln L + (I - L) / L``: a relative change dI/I moves it by
    ``(I / L) dI/I``, so the pixel needs ``L / I`` times the contrast per
    event and fires fewer.

    Returns a dict: ``fraction_below`` (of the pixels), ``light_above``,
    ``dark_above``, ``light_below``, ``dark_below`` (mean events per pixel of
    each set; NaN for an empty set) and ``mask_below`` (H, W) bool.

    >>> t = np.array([0, 1000, 2000])
    >>> lit = np.array([1.0, 1.0, 2.0])[:, None, None] * np.array([[100.0, 40.0]])  # both double: ln 2 = 0.69
    >>> s = joint_split(lit, lit * 0.25, t)   # dark: 25 -> 50 DN (log) and 10 -> 20 DN (linear: +0.5)
    >>> float(s["fraction_below"]), s["light_below"], s["dark_below"], s["light_above"], s["dark_above"]
    (0.5, 3.0, 2.0, 3.0, 3.0)
    """
    light = _condition_frames(light_frames, None)
    dark = _condition_frames(dark_frames, None)
    if light.shape != dark.shape:
        raise ValueError(f"dark_frames: shape {dark.shape} differs from light_frames {light.shape}")
    for name, value in (("lin_log_dn", lin_log_dn), ("threshold", threshold)):
        if not check_float(value, name, low=0) > 0:
            raise ValueError(f"{name}: expected a number > 0, got {value!r}")
    h, w = light.shape[1:]
    below = dark.mean(axis=0) < lin_log_dn

    def per_pixel(frames):
        emu = DVSEmulator(threshold, threshold, sigma_thres=0.0, lin_log_dn=lin_log_dn)
        ev = emu.emulate(frames, np.asarray(t_us))
        counts = np.bincount(ev["y"].astype(np.int64) * w + ev["x"], minlength=h * w).reshape(h, w)
        return (float(counts[~below].mean()) if (~below).any() else float("nan"),
                float(counts[below].mean()) if below.any() else float("nan"))

    light_above, light_below = per_pixel(light)
    dark_above, dark_below = per_pixel(dark)
    return {"fraction_below": float(below.mean()), "light_above": light_above, "dark_above": dark_above,
            "light_below": light_below, "dark_below": dark_below, "mask_below": below}


def dvs_view(frames, t_us, params: dict | None = None, light: str | None = None, window_us=None,
             bin_us: int = 1000) -> tuple[bytes, str]:
    """Emulate a short sequence with the given parameters; picture and summary.

    frames, t_us, params, light: as :func:`dvs_events` (a fresh emulator each
    call, so the result depends only on the arguments).  window_us: the
    event image shows the last ``window_us`` of the sequence, up to and
    including the last frame's time t_end: ``[t_end + 1 - window, t_end + 1)``
    (default: 10 ms, or the whole sequence if shorter).
    bin_us: the bin width of the events-over-time chart.

    Returns ``(png_bytes, html)``: the event image (ON red, OFF blue, on
    white) beside a chart of ON / OFF events per bin over the whole
    sequence, and :func:`summary_html` of the whole sequence (its count in
    ``<span class="n-events">``).

    >>> frames = np.full((11, 8, 8), 50.0); frames[5:, :, 4:] = 100.0
    >>> png, report = dvs_view(frames, np.arange(11) * 1000, {"sigma_thres": 0.0})
    >>> png[:4], 'class="n-events">96<' in report   # 32 pixels brighten by ln 2: 3 ON events each
    (b'\x89PNG', True)
    """
    t = np.asarray(t_us)
    if t.ndim != 1 or t.size < 2 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"t_us: expected (T,) integer microseconds with T >= 2, got shape {t.shape} dtype {t.dtype}")
    ev = dvs_events(frames, t, params, light)
    seq = _condition_frames(frames, light)
    hw = seq.shape[1:]
    t_start, t_end = int(t[0]), int(t[-1])
    duration = t_end - t_start
    window = min(10_000, duration) if window_us is None else int(window_us)
    w0, w1 = window_bounds(t_end + 1, window)
    image = viz.draw_events(ev, hw, w0, w1)
    edges, on, off = rate_per_bin(ev, t_start, t_end + 1, bin_us)
    chart = draw_event_rate(edges, on, off, size=(hw[0], max(hw[1], 160)))
    summary = event_summary(ev, hw, duration)
    label = f"{light or 'light'}: " if isinstance(frames, dict) else ""
    title = f"{label}{summary['n']} events in {duration / 1000.0:.0f} ms (image: last {window / 1000.0:.1f} ms)"
    return viz.to_png(viz.side_by_side(image, chart)), summary_html(summary, title)


#: The DVS explorer's starting parameters when none are given (the DVSEmulator defaults).
DVS_DEFAULTS = {"pos_thres": 0.2, "sigma_thres": 0.03, "cutoff_hz": 0.0, "leak_rate_hz": 0.0,
                "shot_noise_rate_hz": 0.0, "refractory_us": 0}


def explorer_settings(frames, t_us, window_ms: float | None = None, seed: int = 0, light: str = "light",
                      start: dict | None = None) -> dict:
    """The DVS explorer's arguments, checked: a dict of ``conditions``, ``t_us``, ``start``, ``window_us``, ``seed``, ``light``.

    frames: (T, H, W) linear luminance of a lit scene (then 'dark' is
    :func:`light_and_dark`'s), or a dict ``{'light': ..., 'dark': ...}``
    of two renders of the same scene (either key may be missing).  t_us:
    (T,) integer µs, T >= 2.  window_ms: the event image's window (None:
    10 ms, or all of it).  seed: the emulator's seed.  light: the condition
    shown first.  start: starting parameters, some of ``DVS_DEFAULTS``'s
    keys; the others take the defaults.

    >>> s = explorer_settings(np.zeros((3, 2, 2)), np.array([0, 1000, 2000]), start={"pos_thres": 0.3})
    >>> sorted(s["conditions"]), s["start"]["pos_thres"], s["window_us"]
    (['dark', 'light'], 0.3, None)
    """
    if isinstance(frames, dict):
        conditions = {k: np.asarray(v) for k, v in frames.items() if k in ("light", "dark")}
        if not conditions or len(conditions) != len(frames):
            raise ValueError(f"frames: expected a dict with keys 'light' and/or 'dark', got {sorted(frames)}")
    else:
        conditions = light_and_dark(frames)
    shapes = {v.shape for v in conditions.values()}
    t = np.asarray(t_us)
    if len(shapes) != 1 or len(next(iter(shapes))) != 3:
        raise ValueError(f"frames: expected (T, H, W) frames, the same shape in every condition, got {shapes}")
    if t.shape != (next(iter(shapes))[0],) or not np.issubdtype(t.dtype, np.integer) or t.size < 2:
        raise ValueError(f"t_us: expected one integer time (µs) per frame, at least 2, got shape {t.shape}")
    if light not in conditions:
        raise ValueError(f"light: expected one of {sorted(conditions)}, got {light!r}")
    start = dict(start or {})
    unknown = sorted(set(start) - set(DVS_DEFAULTS))
    if unknown:
        raise ValueError(f"start: unknown parameters {unknown}; expected some of {sorted(DVS_DEFAULTS)}")
    window_us = None if window_ms is None else int(round(check_float(window_ms, "window_ms") * 1000))
    if window_us is not None and window_us < 1:
        raise ValueError(f"window_ms: expected a positive number of milliseconds, got {window_ms!r}")
    return {"conditions": conditions, "t_us": t, "start": {**DVS_DEFAULTS, **start}, "window_us": window_us,
            "seed": check_seed(seed), "light": light}


# ----------------------------------------------------------------------------- one pixel


def pixel_trace(frames, t_us, x: int, y: int, events, pos_thres: float = 0.2, neg_thres: float = 0.2,
                response=None) -> dict:
    """One pixel's log intensity and events, and the memorised level they imply.

    frames: (T, H, W) luminance 0..255.  t_us: (T,) int64 µs.  x, y: the
    pixel (column, row).  events: the ``EVENT_DTYPE`` stream an emulator made
    of these frames.  pos_thres, neg_thres: the contrast thresholds it used
    (log units).  response: the luminance -> log intensity map (default: the
    emulator's lin-log response from :mod:`course_lib.dvs`).

    The memorised level starts at the first frame's log intensity and steps
    by +pos_thres at each ON event and -neg_thres at each OFF event, the
    ideal change detector.  It is exact for an emulator without threshold
    mismatch, leak, shot noise, low-pass filter or refractory period; with
    those the plot is a sketch.

    Returns the dict :func:`pixel_trace_figure` draws: ``t_us``,
    ``log`` (T,), ``ev_t``, ``ev_p`` (K,), ``ref_t``, ``ref`` (K + 1,),
    ``pos_thres``, ``neg_thres``, ``x``, ``y``.

    >>> from course_lib.dvs import DVSEmulator
    >>> frames = np.exp(np.linspace(4.0, 4.5, 3)).reshape(3, 1, 1)
    >>> t = np.array([0, 1000, 2000])
    >>> ev = DVSEmulator(sigma_thres=0.0).emulate(frames, t)
    >>> tr = pixel_trace(frames, t, 0, 0, ev)
    >>> tr["ev_t"].tolist(), tr["ref"].round(2).tolist()   # +0.5 in log: two ON events, the level steps by 0.2
    ([800, 1600], [4.0, 4.2, 4.4])
    """
    seq = np.asarray(frames)
    t = np.asarray(t_us)
    if seq.ndim != 3 or t.shape != (seq.shape[0],):
        raise ValueError(f"frames, t_us: expected (T, H, W) frames and (T,) times, got {seq.shape} and {t.shape}")
    hgt, wid = seq.shape[1:]
    if int(x) != x or int(y) != y or not (0 <= x < wid and 0 <= y < hgt):
        raise ValueError(f"x, y: expected a pixel inside the {wid} x {hgt} frames, got ({x!r}, {y!r})")
    for name, v in (("pos_thres", pos_thres), ("neg_thres", neg_thres)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: expected a positive threshold, got {v!r}")
    if response is None:
        response = lin_log
    arr = as_events(events, "events")
    mine = arr[(arr["x"] == x) & (arr["y"] == y)]
    log = np.asarray(response(seq[:, int(y), int(x)].astype(np.float64)), dtype=np.float64)
    steps = np.where(mine["p"] > 0, float(pos_thres), -float(neg_thres))
    ref = log[0] + np.concatenate([[0.0], np.cumsum(steps)])
    return {
        "t_us": t.astype(np.int64),
        "log": log,
        "ev_t": mine["t"].astype(np.int64),
        "ev_p": mine["p"].astype(np.int8),
        "ref_t": np.concatenate([[int(t[0])], mine["t"]]).astype(np.int64),
        "ref": ref,
        "pos_thres": float(pos_thres),
        "neg_thres": float(neg_thres),
        "x": int(x),
        "y": int(y),
    }

# ----------------------------------------------------------------------------- drawing


def draw_event_rate(edges_us, on_counts, off_counts, size=(260, 346)) -> np.ndarray:
    """A bar chart of events per time bin, drawn with OpenCV: ON up in red, OFF down in blue.

    edges_us: (B + 1,) increasing bin edges in microseconds.  on_counts,
    off_counts: (B,) non-negative event counts per bin.  size: (H, W) of the
    chart in pixels.  The vertical scale is symmetric, labelled with its
    largest count; the time axis is labelled in ms at both ends.

    Returns (H, W, 3) uint8 RGB on white.

    >>> img = draw_event_rate([0, 1000, 2000], [5, 0], [0, 3], size=(100, 160))
    >>> img.shape
    (100, 160, 3)
    """
    hgt, wid = check_sensor_size(size, "size")
    edges = np.asarray(edges_us, dtype=np.float64).reshape(-1)
    on = np.asarray(on_counts, dtype=np.float64).reshape(-1)
    off = np.asarray(off_counts, dtype=np.float64).reshape(-1)
    if edges.size < 2 or np.any(np.diff(edges) <= 0) or not np.all(np.isfinite(edges)):
        raise ValueError(f"edges_us: expected at least 2 increasing finite bin edges, got {edges.size}")
    nb = edges.size - 1
    for name, c in (("on_counts", on), ("off_counts", off)):
        if c.shape != (nb,) or np.any(c < 0) or not np.all(np.isfinite(c)):
            raise ValueError(f"{name}: expected {nb} non-negative counts (one per bin), got shape {c.shape}")
    out = np.full((hgt, wid, 3), 255, np.uint8)
    left, right, top, bottom = 4, wid - 4, 17, hgt - 17
    mid = (top + bottom) // 2
    half = max(mid - top, 1)
    peak = max(float(on.max()), float(off.max()), 1.0)
    x = left + (edges - edges[0]) / (edges[-1] - edges[0]) * (right - left)
    for k in range(nb):
        x0, x1 = int(round(x[k])), max(int(round(x[k + 1])) - 1, int(round(x[k])))
        up = int(round(on[k] / peak * half))
        down = int(round(off[k] / peak * half))
        if up:
            cv2.rectangle(out, (x0, mid - up), (x1, mid - 1), ON_COLOR, -1)
        if down:
            cv2.rectangle(out, (x0, mid + 1), (x1, mid + down), OFF_COLOR, -1)
    cv2.line(out, (left, mid), (right, mid), (0, 0, 0), 1)
    ink = (40, 40, 40)
    text = dict(fontFace=viz.FONT, fontScale=viz.LABEL_SCALE, color=ink, thickness=1, lineType=cv2.LINE_AA)
    cv2.putText(out, f"ON  (max {int(peak)}/bin)", (left, top - 4), **text)
    cv2.putText(out, "OFF", (left, bottom + 13), **text)
    t_end = f"{edges[-1] / 1000.0:.1f} ms"
    (tw, _), _ = cv2.getTextSize(t_end, viz.FONT, viz.LABEL_SCALE, 1)
    cv2.putText(out, t_end, (right - tw, bottom + 13), **text)
    cv2.putText(out, f"{edges[0] / 1000.0:.1f}", (left + 36, bottom + 13), **text)
    return out


def pixel_trace_figure(trace: dict, stamps: dict | None = None, title: str | None = None, figsize=(9.0, 4.0)):
    """One pixel's log intensity, its memorised level, the thresholds and its events; returns the Figure.

    trace: a dict as made by :func:`pixel_trace`:

    * ``t_us`` (T,) frame times, µs, and ``log`` (T,) the pixel's log
      intensity (the emulator's lin-log response) at those times;
    * ``ev_t`` (K,) event times, µs, and ``ev_p`` (K,) polarities +1/-1;
    * ``ref_t`` (K + 1,) and ``ref`` (K + 1,): the memorised level from each
      time on (first entry: the start of the trace; then one per event);
    * ``pos_thres``, ``neg_thres``: the contrast thresholds (log units).

    The plot shows the log intensity (black), the memorised level (grey
    steps), the ON level ``ref + pos_thres`` and OFF level ``ref - neg_thres``
    (dashed red and blue steps), the frame times (grey ticks at the bottom)
    and each event as a tick: red ON, blue OFF, at its own time.  stamps:
    optional ``{label: (K,) times in µs}``, other time stamps of the same
    events (e.g. :func:`course_lib.dvs.timing.restamp_at_frames`), drawn as
    extra rows of ticks under the trace, so their timing can be compared.

    >>> import numpy as np
    >>> tr = {"t_us": np.array([0, 1000]), "log": np.array([0.0, 0.5]), "ev_t": np.array([400, 800]),
    ...       "ev_p": np.array([1, 1]), "ref_t": np.array([0, 400, 800]), "ref": np.array([0.0, 0.2, 0.4]),
    ...       "pos_thres": 0.2, "neg_thres": 0.2}
    >>> fig = pixel_trace_figure(tr)
    >>> len(fig.axes)
    1
    """
    import matplotlib.pyplot as plt

    missing = [k for k in ("t_us", "log", "ev_t", "ev_p", "ref_t", "ref", "pos_thres", "neg_thres") if k not in trace]
    if missing:
        raise ValueError(f"trace: missing keys {missing} (see pixel_trace)")
    t_ms = np.asarray(trace["t_us"], dtype=np.float64) / 1000.0
    log = np.asarray(trace["log"], dtype=np.float64)
    ev_t = np.asarray(trace["ev_t"], dtype=np.float64) / 1000.0
    ev_p = np.asarray(trace["ev_p"])
    ref_t = np.asarray(trace["ref_t"], dtype=np.float64) / 1000.0
    ref = np.asarray(trace["ref"], dtype=np.float64)
    if t_ms.shape != log.shape or t_ms.ndim != 1 or t_ms.size < 2:
        raise ValueError(f"trace: 't_us' and 'log' must be (T,) with T >= 2, got {t_ms.shape} and {log.shape}")
    if ev_t.shape != ev_p.shape or ref_t.shape != ref.shape or ref.shape[0] != ev_t.shape[0] + 1:
        raise ValueError("trace: expected (K,) 'ev_t' and 'ev_p' and (K + 1,) 'ref_t' and 'ref'")
    stamps = dict(stamps or {})
    for name, ts in stamps.items():
        if np.shape(ts) != ev_t.shape:
            raise ValueError(f"stamps[{name!r}]: expected {ev_t.shape[0]} times (one per event), got {np.shape(ts)}")

    fig, ax = plt.subplots(figsize=figsize)
    step_t = np.append(ref_t, t_ms[-1])
    step_ref = np.append(ref, ref[-1])
    pos, neg = float(trace["pos_thres"]), float(trace["neg_thres"])
    on_c, off_c = np.asarray(ON_COLOR) / 255.0, np.asarray(OFF_COLOR) / 255.0
    ax.step(step_t, step_ref + pos, where="post", color=on_c, ls="--", lw=1, label="ON level (ref + θ_on)")
    ax.step(step_t, step_ref, where="post", color="0.55", lw=1.5, label="memorised level (ref)")
    ax.step(step_t, step_ref - neg, where="post", color=off_c, ls="--", lw=1, label="OFF level (ref − θ_off)")
    ax.plot(t_ms, log, color="k", lw=1.2, marker=".", ms=3, label="log intensity (frames)")
    lo = min(float(log.min()), float((ref - neg).min()))
    hi = max(float(log.max()), float((ref + pos).max()))
    span = max(hi - lo, 1e-6)
    row = 0.09 * span
    ax.vlines(t_ms, lo - 0.4 * row, lo - 0.1 * row, color="0.6", lw=0.6)
    ax.text(t_ms[-1], lo - 0.25 * row, "  frames", va="center", fontsize=8, color="0.4")
    rows = [("events (interpolated)", ev_t)] + [(name, np.asarray(ts, np.float64) / 1000.0) for name, ts in stamps.items()]
    for r, (name, ts) in enumerate(rows):
        y0 = lo - (r + 1.5) * row
        for sign, colour in ((1, on_c), (-1, off_c)):
            sel = ev_p == sign
            ax.vlines(ts[sel], y0 - 0.35 * row, y0 + 0.35 * row, color=colour, lw=1.2)
        ax.text(t_ms[-1], y0, "  " + name, va="center", fontsize=8)
    ax.set_ylim(lo - (len(rows) + 1.2) * row, hi + 0.1 * span)
    ax.set_xlim(t_ms[0], t_ms[-1])
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("log intensity")
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


