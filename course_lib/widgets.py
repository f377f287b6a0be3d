"""Interactive apps for the notebooks: thin ipywidgets shells over pure functions.

The rule (DESIGN.md): a widget callback makes ONE call into a pure
``course_lib`` function and sets an ``ipywidgets.Image`` or ``HTML`` value.
So everything a widget shows can be tested by setting a control's ``.value``
and reading ``.image.value`` (PNG bytes) or ``.report.value`` (HTML).
"""

from __future__ import annotations

import ipywidgets as W
import numpy as np

from course_lib import event_view, ransac_view
from course_lib.events import check_events
from course_lib.eventtypes import as_events
from course_lib.grasp import as_grasps, normalize_angle
from course_lib.metric_view import metric_view

__all__ = ["MetricExplorer", "metric_explorer", "DVSExplorer", "dvs_explorer", "EventWindowExplorer",
           "event_window_explorer", "RansacExplorer", "ransac_explorer", "RANSAC_ITERATION_STEPS",
           "WhiteningExplorer", "whitening_explorer", "HeatmapExplorer", "heatmap_explorer", "HEATMAP_ANGLES_DEG"]


class MetricExplorer(W.VBox):
    """Move a predicted grasp with sliders and watch the rectangle metric.

    Controls: ``.x``, ``.y`` (centre, pixels), ``.theta`` (degrees, -90..90,
    counter-clockwise on screen), ``.w`` (opening, pixels) and ``.h`` (jaw
    size, pixels).  Outputs: ``.image`` (an ``ipywidgets.Image`` with the gts in
    green and the prediction in red/blue) and ``.report`` (an
    ``ipywidgets.HTML`` with IoU, angle difference and PASS/FAIL).  Each
    slider change calls :func:`course_lib.metric_view.metric_view` once.

    Build it with :func:`metric_explorer`.
    """

    def __init__(self, rgb: np.ndarray, gts: np.ndarray, start: np.ndarray):
        self._rgb = rgb
        self._gts = gts
        hgt, wid = rgb.shape[:2]
        size = float(max(hgt, wid))
        style = {"description_width": "70px"}
        self.x = W.FloatSlider(value=start[0], min=0.0, max=float(wid), step=0.5, description="x (px)", style=style)
        self.y = W.FloatSlider(value=start[1], min=0.0, max=float(hgt), step=0.5, description="y (px)", style=style)
        self.theta = W.FloatSlider(value=float(np.degrees(start[4])), min=-90.0, max=90.0, step=1.0,
                                   description="theta (°)", style=style)
        self.w = W.FloatSlider(value=start[2], min=1.0, max=max(size, start[2]), step=0.5,
                               description="w (px)", style=style)
        self.h = W.FloatSlider(value=start[3], min=1.0, max=max(size, start[3]), step=0.5,
                               description="h (px)", style=style)
        # small frames (a DAVIS346 is 346 px wide) are shown at twice their size
        self.image = W.Image(format="png", width=str(wid * (2 if wid < 480 else 1)))
        self.report = W.HTML()
        for s in (self.x, self.y, self.theta, self.w, self.h):
            s.observe(self._update, names="value")
        controls = W.VBox([self.x, self.y, self.theta, self.w, self.h, self.report])
        super().__init__([W.HBox([self.image, controls])])
        self._update()

    @property
    def prediction(self) -> np.ndarray:
        """The grasp the sliders describe: (1, 5) ``[x, y, w, h, theta]``, theta in radians."""
        return np.array([[self.x.value, self.y.value, self.w.value, self.h.value, np.radians(self.theta.value)]])

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = metric_view(self._rgb, self.prediction, self._gts)


def metric_explorer(sample: dict, gt_index: int = 0, offset=(3.0, 2.0, 5.0)) -> MetricExplorer:
    """An explorer of the rectangle metric on one sample.

    sample: a sample dict with ``rgb`` ((H, W, 3) uint8) and ``grasps``
    ((M, 5) ground truth, M >= 1).  gt_index: the gt the prediction starts
    from.  offset: (dx px, dy px, dtheta degrees) added to that gt, so the
    starting prediction is near it (and usually passes).

    Returns a :class:`MetricExplorer` (an ``ipywidgets.VBox``); display it in a
    notebook, or set ``.x.value`` etc. and read ``.report.value``.

    >>> rgb = np.zeros((80, 100, 3), np.uint8)
    >>> app = metric_explorer({"rgb": rgb, "grasps": np.array([[50, 40, 30, 12, 0.0]])})
    >>> "PASS" in app.report.value
    True
    >>> app.theta.value = 45.0
    >>> "FAIL" in app.report.value
    True
    """
    if not isinstance(sample, dict) or "rgb" not in sample or "grasps" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb' and 'grasps'")
    rgb = np.asarray(sample["rgb"])
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"sample: 'rgb' must be (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}")
    gts = as_grasps(sample["grasps"], "sample['grasps']")[:, :5]
    if gts.shape[0] == 0:
        raise ValueError("sample: 'grasps' is empty; the explorer needs at least one ground-truth grasp")
    if int(gt_index) != gt_index or not 0 <= gt_index < gts.shape[0]:
        raise ValueError(f"gt_index: expected an integer in [0, {gts.shape[0]}), got {gt_index!r}")
    off = np.asarray(offset, dtype=np.float64)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ValueError(f"offset: expected (dx_px, dy_px, dtheta_deg), got {offset!r}")
    start = gts[int(gt_index)].copy()
    hgt, wid = rgb.shape[:2]
    start[0] = np.clip(start[0] + off[0], 0.0, wid)
    start[1] = np.clip(start[1] + off[1], 0.0, hgt)
    start[4] = normalize_angle(start[4] + np.radians(off[2]))
    return MetricExplorer(rgb, gts, start)


# ----------------------------------------------------------------------------- the DVS emulator


class DVSExplorer(W.VBox):
    """Re-run the DVS emulator on a short sequence as its parameters move.

    Controls: ``.threshold`` (contrast threshold C, log units, used for both
    ON and OFF), ``.sigma`` (threshold mismatch, the std of C over pixels),
    ``.cutoff`` (photoreceptor bandwidth at full intensity, Hz; 0 = off),
    ``.leak`` (leak events, Hz per pixel), ``.shot_noise`` (shot noise,
    Hz per pixel), ``.refractory`` (µs) and ``.light`` ('light' / 'dark').
    Outputs: ``.image`` (``ipywidgets.Image``: the last window's events beside
    the events per ms) and ``.report`` (``ipywidgets.HTML``: event count,
    ON/OFF ratio, events per pixel per second).  Every change calls
    :func:`course_lib.event_view.dvs_view` once, with a fresh emulator.
    The sliders update when released (``continuous_update=False``).

    Build it with :func:`dvs_explorer`.
    """

    def __init__(self, conditions: dict, t_us: np.ndarray, start: dict, window_us, seed: int, light: str):
        self._frames = conditions
        self._t_us = t_us
        self._window_us = window_us
        self._seed = seed
        style = {"description_width": "120px"}
        layout = W.Layout(width="420px")

        def slider(cls, value, lo, hi, step, text, fmt=None):
            kw = {"readout_format": fmt} if fmt else {}
            return cls(value=value, min=lo, max=hi, step=step, description=text, style=style, layout=layout,
                       continuous_update=False, **kw)

        self.threshold = slider(W.FloatSlider, start["pos_thres"], 0.05, 1.0, 0.01, "threshold C", ".2f")
        self.sigma = slider(W.FloatSlider, start["sigma_thres"], 0.0, 0.2, 0.005, "mismatch σ_C", ".3f")
        self.cutoff = slider(W.FloatSlider, start["cutoff_hz"], 0.0, 1000.0, 10.0, "cutoff (Hz, 0 off)", ".0f")
        self.leak = slider(W.FloatSlider, start["leak_rate_hz"], 0.0, 20.0, 0.1, "leak (Hz)", ".1f")
        self.shot_noise = slider(W.FloatSlider, start["shot_noise_rate_hz"], 0.0, 50.0, 0.5, "shot noise (Hz)", ".1f")
        self.refractory = slider(W.IntSlider, start["refractory_us"], 0, 5000, 100, "refractory (µs)")
        self.light = W.ToggleButtons(options=[c for c in ("light", "dark") if c in conditions], value=light,
                                     description="light", style=style)
        wid = conditions[light].shape[2]
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        if wid < 240:
            self.image.width = str(2 * (wid + 4 + max(wid, 160)))
        self.report = W.HTML()
        controls = [self.threshold, self.sigma, self.cutoff, self.leak, self.shot_noise, self.refractory, self.light]
        for c in controls:
            c.observe(self._update, names="value")
        super().__init__([self.image, W.HBox([W.VBox(controls), self.report])])
        self._update()

    @property
    def params(self) -> dict:
        """The emulator parameters the controls describe (``DVSEmulator`` keyword arguments)."""
        return {"pos_thres": float(self.threshold.value), "neg_thres": float(self.threshold.value),
                "sigma_thres": float(self.sigma.value), "cutoff_hz": float(self.cutoff.value),
                "leak_rate_hz": float(self.leak.value), "shot_noise_rate_hz": float(self.shot_noise.value),
                "refractory_us": int(self.refractory.value), "seed": self._seed}

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = event_view.dvs_view(
            self._frames, self._t_us, self.params, light=self.light.value, window_us=self._window_us)


def dvs_explorer(frames, t_us, window_ms: float | None = None, seed: int = 0, light: str = "light",
                 **start) -> DVSExplorer:
    """An explorer of the DVS emulator's parameters on a short sequence.

    frames: (T, H, W) linear luminance (DN, 0..255) of a lit scene, then its
    'dark' condition is :func:`course_lib.event_view.light_and_dark`'s; or a
    dict ``{'light': ..., 'dark': ...}`` of two renders of the same scene
    (either key may be missing; the toggle offers those present).  Keep it
    short (tens of ms at 1 kHz): the emulator runs on every change.
    t_us: (T,) int64 µs.  window_ms: the event image shows the last
    window_ms of the sequence (default 10 ms, or all of it if shorter).
    seed: the emulator's seed (mismatch and noise patterns).  light: the
    condition shown first.  start: starting parameters, any of
    ``pos_thres`` (the threshold slider), ``sigma_thres``, ``cutoff_hz``,
    ``leak_rate_hz``, ``shot_noise_rate_hz``, ``refractory_us``; by default
    the ``DVSEmulator`` defaults (0.2, 0.03, then all off).

    Returns a :class:`DVSExplorer` (an ``ipywidgets.VBox``): display it, or
    set ``.threshold.value`` etc. and read ``.report.value``.
    """
    if isinstance(frames, dict):
        conditions = {k: np.asarray(v) for k, v in frames.items() if k in ("light", "dark")}
        if not conditions or len(conditions) != len(frames):
            raise ValueError(f"frames: expected a dict with keys 'light' and/or 'dark', got {sorted(frames)}")
    else:
        conditions = event_view.light_and_dark(frames)
    shapes = {v.shape for v in conditions.values()}
    t = np.asarray(t_us)
    if len(shapes) != 1 or len(next(iter(shapes))) != 3:
        raise ValueError(f"frames: expected (T, H, W) frames, the same shape in every condition, got {shapes}")
    if t.shape != (next(iter(shapes))[0],) or not np.issubdtype(t.dtype, np.integer) or t.size < 2:
        raise ValueError(f"t_us: expected one integer time (µs) per frame, at least 2, got shape {t.shape}")
    if light not in conditions:
        raise ValueError(f"light: expected one of {sorted(conditions)}, got {light!r}")
    defaults = {"pos_thres": 0.2, "sigma_thres": 0.03, "cutoff_hz": 0.0, "leak_rate_hz": 0.0,
                "shot_noise_rate_hz": 0.0, "refractory_us": 0}
    unknown = sorted(set(start) - set(defaults))
    if unknown:
        raise ValueError(f"start: unknown parameters {unknown}; expected some of {sorted(defaults)}")
    window_us = None if window_ms is None else int(round(float(window_ms) * 1000))
    if window_us is not None and window_us < 1:
        raise ValueError(f"window_ms: expected a positive number of milliseconds, got {window_ms!r}")
    return DVSExplorer(conditions, t, {**defaults, **start}, window_us, int(seed), light)


# ----------------------------------------------------------------------------- event windows and encodings


class EventWindowExplorer(W.VBox):
    """Slide a time window through an event stream and see it encoded.

    Controls: ``.window`` (window length, ms), ``.t_end`` (the window's end,
    µs: the window is ``[t_end - window, t_end)``), ``.play`` (an
    ``ipywidgets.Play`` linked to ``.t_end``, to run through the stream) and
    ``.encoding`` (frequency, count, time surface or voxel grid).  Outputs:
    ``.image`` (``ipywidgets.Image``) and ``.report`` (``ipywidgets.HTML``:
    the window and its number of events).  Every change calls
    :func:`course_lib.event_view.encoding_view` once.

    Build it with :func:`event_window_explorer`.
    """

    def __init__(self, ev: np.ndarray, sensor_size: tuple[int, int], window_ms: float, t_end: int,
                 encoding: str, n_bins: int):
        self._ev = ev
        self._sensor_size = sensor_size
        self._n_bins = n_bins
        style = {"description_width": "90px"}
        t_first, t_last = (int(ev["t"][0]), int(ev["t"][-1])) if ev.size else (0, 1)
        span_ms = max((t_last - t_first) / 1000.0, 1.0)
        t_min = min(t_first, t_end)  # a window ending at the first event is empty
        step = max(1, (t_last - t_min) // 200)
        self.window = W.FloatSlider(value=window_ms, min=0.1, max=max(span_ms, window_ms), step=0.1,
                                    description="window (ms)", style=style, layout=W.Layout(width="420px"))
        self.t_end = W.IntSlider(value=t_end, min=t_min, max=max(t_last + 1, t_end), step=step,
                                 description="end (µs)", style=style, layout=W.Layout(width="420px"))
        self.play = W.Play(value=t_end, min=self.t_end.min, max=self.t_end.max, step=step, interval=150,
                           description="play")
        self._link = W.link((self.play, "value"), (self.t_end, "value"))
        self.encoding = W.ToggleButtons(
            options=[("frequency", "frequency"), ("count", "count"), ("time surface", "time_surface"),
                     ("voxel grid", "voxel_grid")], value=encoding, description="encoding", style=style)
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        self.report = W.HTML()
        for c in (self.window, self.t_end, self.encoding):
            c.observe(self._update, names="value")
        super().__init__([W.HBox([self.play, self.t_end]), self.window, self.encoding, self.image, self.report])
        self._update()

    @property
    def window_us(self) -> int:
        """The window length in whole microseconds (at least 1)."""
        return max(1, int(round(self.window.value * 1000)))

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = event_view.encoding_view(
            self._ev, self._sensor_size, int(self.t_end.value), self.window_us, self.encoding.value,
            n_bins=self._n_bins)


def event_window_explorer(ev, sensor_size, window_ms: float = 10.0, t_end_us=None, encoding: str = "frequency",
                          n_bins: int = 5) -> EventWindowExplorer:
    """An explorer of event windows and their encodings.

    ev: an ``EVENT_DTYPE`` stream (sorted; checked here once).  sensor_size:
    (H, W).  window_ms: the starting window length.  t_end_us: the starting
    window end (default: one µs after the last event, so the window holds
    it).  encoding: the starting encoding, one of ``event_view.ENCODINGS``.
    n_bins: the voxel grid's bins.  The end-time slider runs from the first
    event's time (an empty window: windows are half-open, ``[t_end - window,
    t_end)``) to one µs past the last event.

    Returns an :class:`EventWindowExplorer` (an ``ipywidgets.VBox``).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(1000, 1, 1, 1), (2000, 2, 1, -1)], dtype=EVENT_DTYPE)
    >>> app = event_window_explorer(ev, (4, 4), window_ms=5.0)
    >>> 'class="n-events">2<' in app.report.value
    True
    >>> app.t_end.value = app.t_end.min
    >>> 'class="n-events">0<' in app.report.value
    True
    """
    arr = check_events(as_events(ev, "ev"), sensor_size, name="ev")  # also checks sensor_size is (H, W)
    hw = (int(sensor_size[0]), int(sensor_size[1]))
    if encoding not in event_view.ENCODINGS:
        raise ValueError(f"encoding: expected one of {list(event_view.ENCODINGS)}, got {encoding!r}")
    if not (np.isfinite(window_ms) and window_ms >= 0.1):
        raise ValueError(f"window_ms: expected at least 0.1 ms, got {window_ms!r}")
    if int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins: expected a positive integer, got {n_bins!r}")
    if t_end_us is None:
        t_end_us = int(arr["t"][-1]) + 1 if arr.size else 0
    elif int(t_end_us) != t_end_us:
        raise ValueError(f"t_end_us: expected whole microseconds, got {t_end_us!r}")
    return EventWindowExplorer(arr, hw, float(window_ms), int(t_end_us), encoding, int(n_bins))


# ----------------------------------------------------------------------------- RANSAC


#: The iteration caps the RANSAC explorer offers (a log-spaced selection slider).
RANSAC_ITERATION_STEPS = (1, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000)


class RansacExplorer(W.VBox):
    """Fit the table plane of one sample with RANSAC as its threshold, iteration cap and seed move.

    Controls: ``.threshold`` (the inlier distance, mm), ``.iterations``
    (the most hypotheses to draw, one of ``RANSAC_ITERATION_STEPS``; the
    stopping rule usually stops sooner) and ``.seed``.  Outputs: ``.image``
    (``ipywidgets.Image``: the inliers tinted over the image) and
    ``.report`` (``ipywidgets.HTML``: hypotheses drawn, inlier count and
    fraction, the normal, the angle to the true table; see
    :func:`course_lib.ransac_view.ransac_view`).  Every change makes one
    call into ``ransac_view``.  The sliders update when released.

    Build it with :func:`ransac_explorer`.
    """

    def __init__(self, sample: dict, threshold_mm: float, iterations: int, seed: int, probability: float):
        self._sample = sample
        self._probability = probability
        style = {"description_width": "110px"}
        layout = W.Layout(width="420px")
        self.threshold = W.FloatSlider(value=threshold_mm, min=0.5, max=50.0, step=0.5, description="threshold (mm)",
                                       style=style, layout=layout, continuous_update=False, readout_format=".1f")
        self.iterations = W.SelectionSlider(options=list(RANSAC_ITERATION_STEPS), value=iterations,
                                            description="max iterations", style=style, layout=layout,
                                            continuous_update=False)
        self.seed = W.IntSlider(value=seed, min=0, max=max(50, seed), step=1, description="seed", style=style,
                                layout=layout, continuous_update=False)
        wid = np.asarray(sample["rgb"]).shape[1]
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        if wid < 480:
            self.image.width = str(2 * wid)  # small frames (346 px) at twice their size
        self.report = W.HTML()
        for c in (self.threshold, self.iterations, self.seed):
            c.observe(self._update, names="value")
        super().__init__([W.HBox([self.image, W.VBox([self.threshold, self.iterations, self.seed, self.report])])])
        self._update()

    @property
    def threshold_m(self) -> float:
        """The threshold slider in metres."""
        return float(self.threshold.value) / 1000.0

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = ransac_view.ransac_view(
            self._sample, threshold_m=self.threshold_m, iterations=int(self.iterations.value),
            seed=int(self.seed.value), probability=self._probability)


def ransac_explorer(sample: dict, threshold_mm: float = 10.0, iterations: int = 1000, seed: int = 0,
                    probability: float = 0.999) -> RansacExplorer:
    """An explorer of RANSAC table fitting on one RGB-D sample.

    sample: a sample dict with ``rgb`` (H, W, 3) uint8, ``depth`` (H, W)
    metres and ``K``; ``meta['table_plane']`` and ``objects`` masks, where
    present, let the report score the fit.  threshold_mm: the starting
    inlier distance, in [0.5, 50] mm.  iterations: the starting cap, one of
    ``RANSAC_ITERATION_STEPS``.  seed: the starting seed (a non-negative
    int).  probability: the stopping rule's success probability (fixed).

    Returns a :class:`RansacExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.threshold.value`` etc. and read ``.report.value``.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> app = ransac_explorer(render_scene(0))
    >>> 'class="threshold">10.0 mm<' in app.report.value
    True
    >>> app.iterations.value = 1
    >>> 'class="iterations">1 (at most 1)<' in app.report.value
    True
    """
    if not isinstance(sample, dict) or any(k not in sample for k in ("rgb", "depth", "K")):
        raise ValueError("sample: expected a sample dict with 'rgb', 'depth' and 'K'")
    rgb = np.asarray(sample["rgb"])
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"sample: 'rgb' must be (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}")
    if np.shape(sample["depth"]) != rgb.shape[:2]:
        raise ValueError(f"sample: 'depth' must be (H, W) = {rgb.shape[:2]}, got {np.shape(sample['depth'])}")
    if not (np.isfinite(threshold_mm) and 0.5 <= threshold_mm <= 50.0):
        raise ValueError(f"threshold_mm: expected a distance in [0.5, 50] mm, got {threshold_mm!r}")
    if iterations not in RANSAC_ITERATION_STEPS:
        raise ValueError(f"iterations: expected one of {list(RANSAC_ITERATION_STEPS)}, got {iterations!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    probability = float(probability)
    if not 0 < probability < 1:
        raise ValueError(f"probability: expected a number in (0, 1), got {probability!r}")
    return RansacExplorer(sample, float(threshold_mm), int(iterations), int(seed), probability)


# ----------------------------------------------------------------------------- the Lenz detector (notebook 05)
# course_lib.lenz.views imports torch (the SSAE); it is imported inside these functions, so that
# `import course_lib.widgets` stays quick for the notebooks that do not need it.


class WhiteningExplorer(W.VBox):
    """One grasp patch before and after whitening, with Lenz's mask scaling on or off.

    Controls: ``.mask_scaling`` (``ipywidgets.ToggleButtons``, values True /
    False) and ``.grasp`` (an ``IntSlider`` over the sample's ground-truth
    grasps).  Outputs: ``.image`` (``ipywidgets.Image``: the scene, a close-up
    of the rectangle and the patch per channel, raw and whitened) and
    ``.report`` (``ipywidgets.HTML``: per channel the visible fraction and
    the scale factor 1/max(f, 0.6), in ``class="scale-<i>"``).  Every change
    makes one call into :func:`course_lib.lenz.views.whitening_view`.

    Build it with :func:`whitening_explorer`.
    """

    def __init__(self, sample: dict, stats, grasps: np.ndarray, grasp_index: int, mask_scaling: bool, channels):
        from course_lib.lenz.views import grasp_channels

        self._sample = sample
        self._stats = stats
        self._grasps = grasps
        self._channels = grasp_channels(sample, stats.kind) if channels is None else channels
        style = {"description_width": "100px"}
        self.mask_scaling = W.ToggleButtons(options=[("on", True), ("off", False)], value=bool(mask_scaling),
                                            description="mask scaling", style=style)
        self.grasp = W.IntSlider(value=grasp_index, min=0, max=len(grasps) - 1, step=1, description="grasp",
                                 style=style, continuous_update=False)
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        self.report = W.HTML()
        for c in (self.mask_scaling, self.grasp):
            c.observe(self._update, names="value")
        super().__init__([W.HBox([self.mask_scaling, self.grasp]), self.image, self.report])
        self._update()

    def _update(self, change=None) -> None:
        from course_lib.lenz.views import whitening_view

        self.image.value, self.report.value = whitening_view(
            self._sample, self._grasps[int(self.grasp.value)], self._stats, bool(self.mask_scaling.value),
            channels=self._channels)


def whitening_explorer(sample: dict, stats, grasp_index: int = 0, mask_scaling: bool = True,
                       channels=None) -> WhiteningExplorer:
    """An explorer of Lenz's whitening and its mask scaling on one sample's grasps.

    sample: a sample dict with ``rgb``, ``depth``, ``K`` and ``grasps`` ((M, 5),
    M >= 1).  stats: fitted ``WhiteningStats`` (``fit_whitening``, or a
    detector's ``.whitening``).  grasp_index: the grasp shown first.
    mask_scaling: the toggle's first state.  channels: the sample's
    ``views.grasp_channels(sample, stats.kind)``, if already computed.

    Returns a :class:`WhiteningExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.mask_scaling.value`` / ``.grasp.value`` and read ``.report.value``.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> from course_lib.lenz.patches import extract_patches
    >>> from course_lib.lenz.views import grasp_channels
    >>> from course_lib.lenz.whitening import fit_whitening
    >>> s = render_scene(0)
    >>> ch, ok = grasp_channels(s)
    >>> stats = fit_whitening(*extract_patches(ch, s["grasps"], 24, valid=ok))
    >>> app = whitening_explorer(s, stats, channels=(ch, ok))
    >>> app.mask_scaling.value = False
    >>> 'class="scale-0">1.000<' in app.report.value
    True
    """
    from course_lib.lenz.whitening import WhiteningStats

    if not isinstance(sample, dict) or any(k not in sample for k in ("rgb", "depth", "K", "grasps")):
        raise ValueError("sample: expected a sample dict with 'rgb', 'depth', 'K' and 'grasps'")
    if not isinstance(stats, WhiteningStats):
        raise ValueError(f"stats: expected WhiteningStats (fit_whitening), got {type(stats).__name__}")
    grasps = as_grasps(sample["grasps"], "sample['grasps']")[:, :5]
    if len(grasps) == 0:
        raise ValueError("sample: 'grasps' is empty; the explorer needs at least one grasp")
    if isinstance(grasp_index, bool) or int(grasp_index) != grasp_index or not 0 <= grasp_index < len(grasps):
        raise ValueError(f"grasp_index: expected an integer in [0, {len(grasps)}), got {grasp_index!r}")
    return WhiteningExplorer(sample, stats, grasps, int(grasp_index), bool(mask_scaling), channels)


#: The heat-map explorer's angles: Lenz's 0, 15, ..., 165 degrees.
HEATMAP_ANGLES_DEG = tuple(range(0, 180, 15))


class HeatmapExplorer(W.VBox):
    """The sliding window's scores over position, for one angle and size at a time.

    Controls: ``.theta`` (an ``IntSlider``, 0..165 degrees in steps of 15,
    Lenz's angles), ``.w`` (a ``SelectionSlider``: ``'all'``, the best of
    every size of the grid at each position, or one of the detector's
    openings, pixels) and ``.segment`` (a ``Dropdown`` of the segments).
    Outputs: ``.image`` (``ipywidgets.Image``: the heat map over the scene,
    the best rectangle in magenta) and ``.report`` (``ipywidgets.HTML``).
    Every change makes one call into :func:`course_lib.lenz.views.heatmap_view`.

    Build it with :func:`heatmap_explorer`.
    """

    def __init__(self, detector, sample: dict, segments: list, labels: list[str], segment_index: int,
                 theta_deg: int, widths: list[float], w, h, step_px, net: str, channels):
        self._detector = detector
        self._sample = sample
        self._segments = segments
        self._h = h
        self._step_px = step_px
        self._net = net
        self._channels = channels
        style = {"description_width": "90px"}
        layout = W.Layout(width="420px")
        self.theta = W.IntSlider(value=theta_deg, min=0, max=165, step=15, description="θ (°)", style=style,
                                 layout=layout, continuous_update=False)
        self.w = W.SelectionSlider(options=[("all", "all")] + [(f"{v:g}", v) for v in widths], value=w,
                                   description="w (px)", style=style, layout=layout, continuous_update=False)
        self.segment = W.Dropdown(options=[(lbl, i) for i, lbl in enumerate(labels)], value=segment_index,
                                  description="segment", style=style, layout=layout)
        wid = np.asarray(sample["rgb"]).shape[1]
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        if wid < 480:
            self.image.width = str(2 * wid)
        self.report = W.HTML()
        for c in (self.theta, self.w, self.segment):
            c.observe(self._update, names="value")
        super().__init__([W.HBox([self.image, W.VBox([self.theta, self.w, self.segment, self.report])])])
        self._update()

    def _update(self, change=None) -> None:
        from course_lib.lenz.views import heatmap_view

        w = None if self.w.value == "all" else float(self.w.value)
        self.image.value, self.report.value = heatmap_view(
            self._detector, self._sample, self._segments[int(self.segment.value)], float(self.theta.value),
            w, self._h if w is not None else None, self._step_px, net=self._net, channels=self._channels)


def heatmap_explorer(detector, sample: dict, segment_index: int = 0, *, segments=None, theta_deg: int = 0,
                     w="all", h: float | None = None, step_px: float | None = None,
                     net: str = "large") -> HeatmapExplorer:
    """An explorer of the sliding window's score heat map on one sample.

    detector: a ``LenzDetector`` (its ``net`` network scores; its channels
    of the sample are computed once here) or a ``score_fn(grasps (N, 5)) ->
    (N,)``.  sample: a sample dict (``rgb``; ``depth`` and ``K`` for a
    detector).  segments: the segments to choose from (``Segment`` objects
    or (H, W) masks); None: ``detector.segments(sample)`` for a detector,
    the sample's object masks otherwise.  segment_index: the one shown
    first.  theta_deg: the starting angle, one of 0, 15, ..., 165.  w: the
    starting opening: 'all' (the best score over every size of the grid,
    at each position) or one of the detector's ``search['widths_px']`` (a
    score function uses ``search.DEFAULT_WIDTHS_PX``).  h: the jaw size
    with one opening (None: the smallest of the detector's; 'all' uses
    every jaw size).  step_px: the centre spacing (None: the detector's).

    Returns a :class:`HeatmapExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.theta.value`` / ``.w.value`` and read ``.image.value``.

    >>> m = np.zeros((60, 80), bool); m[20:40, 20:60] = True
    >>> app = heatmap_explorer(lambda g: np.sin(g[:, 4]) ** 2, {"rgb": np.zeros((60, 80, 3), np.uint8)},
    ...                        segments=[m])
    >>> app.theta.value = 90     # openings at 90 degrees score sin^2 = 1
    >>> 'class="best-score">1.000<' in app.report.value
    True
    """
    from course_lib.lenz import views
    from course_lib.lenz.search import DEFAULT_WIDTHS_PX

    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    is_detector = views._is_detector(detector)
    if not is_detector and not callable(detector):
        raise ValueError(f"detector: expected a LenzDetector or a callable score_fn, got {type(detector).__name__}")
    if segments is None:
        if is_detector:
            segments = detector.segments(sample)
        else:
            segments = [np.asarray(o["mask"], bool) for o in sample.get("objects", [])]
    segments = [s for s in segments if np.asarray(getattr(s, "mask", s)).any()]
    if not segments:
        raise ValueError("segments: no non-empty segment to search")
    if isinstance(segment_index, bool) or int(segment_index) != segment_index or not 0 <= segment_index < len(segments):
        raise ValueError(f"segment_index: expected an integer in [0, {len(segments)}), got {segment_index!r}")
    if theta_deg not in HEATMAP_ANGLES_DEG:
        raise ValueError(f"theta_deg: expected one of {list(HEATMAP_ANGLES_DEG)}, got {theta_deg!r}")
    widths = [float(v) for v in (views._search_setting(detector, "widths_px", DEFAULT_WIDTHS_PX))]
    if h is None:
        h = float(min(views._search_setting(detector, "heights_px", views.DEFAULT_HEIGHTS_PX)))
    widths = [v for v in widths if v >= h] or [float(h)]
    if isinstance(w, str) and w == "all":
        pass
    elif isinstance(w, (int, float, np.number)) and not isinstance(w, bool) and float(w) in widths:
        w = float(w)
    else:
        raise ValueError(f"w: expected 'all' or one of the widths {widths}, got {w!r}")
    labels = []
    for i, s in enumerate(segments):
        verdict = "" if not hasattr(s, "graspable") else (" (graspable)" if s.graspable else " (not graspable)")
        labels.append(f"segment {i}{verdict}, {int(np.count_nonzero(getattr(s, 'mask', s)))} px")
    channels = detector.channels(sample) if is_detector else None
    return HeatmapExplorer(detector, sample, list(segments), labels, int(segment_index), int(theta_deg), widths,
                           w, h, step_px, net, channels)
