"""Interactive apps for the notebooks: thin ipywidgets shells over the pure views.

The rule (docs/conventions.md): a widget callback makes ONE call into a view of
:mod:`course_lib.views` and sets an ``ipywidgets.Image`` or ``HTML`` value;
the factory functions check their arguments there too (each view has an
``explorer_settings``-style function).  So everything a widget shows can be
tested by setting a control's ``.value`` and reading ``.image.value`` (PNG
bytes) or ``.report.value`` (HTML); the numbers behind a report come from
the library through a property (``MetricExplorer.prediction``,
``DVSExplorer.events``, ``RansacExplorer.fit``, ...), never by parsing the HTML.
The module is over 500 lines because it holds the seven explorers, each a
control panel with its docstring and nothing else.
"""

from __future__ import annotations

import ipywidgets as W
import numpy as np

from course_lib.views import dvs as dvs_views
from course_lib.views import events as event_views
from course_lib.views import ransac as ransac_views
from course_lib.views.metric import explorer_start, metric_view
from course_lib.views.ransac import RANSAC_ITERATION_STEPS

__all__ = ["MetricExplorer", "metric_explorer", "DVSExplorer", "dvs_explorer", "EventWindowExplorer",
           "event_window_explorer", "RansacExplorer", "ransac_explorer", "RANSAC_ITERATION_STEPS",
           "WhiteningExplorer", "whitening_explorer", "HeatmapExplorer", "heatmap_explorer", "HEATMAP_ANGLES_DEG"]

#: Image and controls side by side where the page is wide enough, the controls below the image where not
#: (so no slider or readout is cut off).
_WRAP = W.Layout(flex_flow="row wrap")


class MetricExplorer(W.VBox):
    """Move a predicted grasp with sliders and watch the rectangle metric.

    Controls: ``.x``, ``.y`` (centre, pixels), ``.theta`` (degrees, -90..90,
    counter-clockwise on screen), ``.w`` (opening, pixels) and ``.h`` (jaw
    size, pixels).  Outputs: ``.image`` (an ``ipywidgets.Image`` with the gts in
    green and the prediction in red/blue) and ``.report`` (an
    ``ipywidgets.HTML`` with IoU, angle difference and PASS/FAIL).  Each
    slider change calls :func:`course_lib.views.metric.metric_view` once.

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
    starting prediction is near it (and usually passes); see
    :func:`course_lib.views.metric.explorer_start`.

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
    return MetricExplorer(*explorer_start(sample, gt_index, offset))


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
    :func:`course_lib.views.dvs.dvs_view` once, with a fresh emulator; the
    events it showed are ``.events``.  The sliders update when released
    (``continuous_update=False``).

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

    @property
    def events(self) -> np.ndarray:
        """The events the explorer shows now (``views.dvs.dvs_events`` with the controls' parameters)."""
        return dvs_views.dvs_events(self._frames, self._t_us, self.params, light=self.light.value)

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = dvs_views.dvs_view(
            self._frames, self._t_us, self.params, light=self.light.value, window_us=self._window_us)


def dvs_explorer(frames, t_us, window_ms: float | None = None, seed: int = 0, light: str = "light",
                 **start) -> DVSExplorer:
    """An explorer of the DVS emulator's parameters on a short sequence.

    frames: (T, H, W) linear luminance (DN, 0..255) of a lit scene, then its
    'dark' condition is :func:`course_lib.views.dvs.light_and_dark`'s; or a
    dict ``{'light': ..., 'dark': ...}`` of two renders of the same scene
    (either key may be missing; the toggle offers those present).  Keep it
    short (tens of ms at 1 kHz): the emulator runs on every change.
    t_us: (T,) int64 µs.  window_ms: the event image shows the last
    window_ms of the sequence (default 10 ms, or all of it if shorter).
    seed: the emulator's seed (mismatch and noise patterns).  light: the
    condition shown first.  start: starting parameters, any of
    ``pos_thres`` (the threshold slider), ``sigma_thres``, ``cutoff_hz``,
    ``leak_rate_hz``, ``shot_noise_rate_hz``, ``refractory_us``; by default
    the ``DVSEmulator`` defaults (0.2, 0.03, then all off).  The arguments
    are checked by :func:`course_lib.views.dvs.explorer_settings`.

    Returns a :class:`DVSExplorer` (an ``ipywidgets.VBox``): display it, or
    set ``.threshold.value`` etc. and read ``.report.value`` or ``.events``.
    """
    s = dvs_views.explorer_settings(frames, t_us, window_ms, seed, light, start)
    return DVSExplorer(s["conditions"], s["t_us"], s["start"], s["window_us"], s["seed"], s["light"])


# ----------------------------------------------------------------------------- event windows and encodings


class EventWindowExplorer(W.VBox):
    """Slide a time window through an event stream and see it encoded.

    Controls: ``.window`` (window length, ms), ``.t_end`` (the window's end,
    µs: the window is ``[t_end - window, t_end)``), ``.play`` (an
    ``ipywidgets.Play`` linked to ``.t_end``, to run through the stream) and
    ``.encoding`` (frequency, count, time surface or voxel grid).  Outputs:
    ``.image`` (``ipywidgets.Image``) and ``.report`` (``ipywidgets.HTML``:
    the window and its number of events; the number itself is
    ``.n_events``).  Every change calls
    :func:`course_lib.views.events.encoding_view` once.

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

    @property
    def n_events(self) -> int:
        """The number of events in the window shown, ``[t_end - window, t_end)``."""
        t0, t1 = event_views.window_bounds(int(self.t_end.value), self.window_us)
        return int(np.searchsorted(self._ev["t"], t1, side="left") - np.searchsorted(self._ev["t"], t0, side="left"))

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = event_views.encoding_view(
            self._ev, self._sensor_size, int(self.t_end.value), self.window_us, self.encoding.value,
            n_bins=self._n_bins)


def event_window_explorer(ev, sensor_size, window_ms: float = 10.0, t_end_us=None, encoding: str = "frequency",
                          n_bins: int = 5) -> EventWindowExplorer:
    """An explorer of event windows and their encodings.

    ev: an ``EVENT_DTYPE`` stream (sorted; checked here once).  sensor_size:
    (H, W).  window_ms: the starting window length.  t_end_us: the starting
    window end (default: one µs after the last event, so the window holds
    it).  encoding: the starting encoding, one of ``views.events.ENCODINGS``.
    n_bins: the voxel grid's bins.  The end-time slider runs from the first
    event's time (an empty window: windows are half-open, ``[t_end - window,
    t_end)``) to one µs past the last event.  The arguments are checked by
    :func:`course_lib.views.events.window_explorer_settings`.

    Returns an :class:`EventWindowExplorer` (an ``ipywidgets.VBox``).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(1000, 1, 1, 1), (2000, 2, 1, -1)], dtype=EVENT_DTYPE)
    >>> app = event_window_explorer(ev, (4, 4), window_ms=5.0)
    >>> app.n_events, 'class="n-events">2<' in app.report.value
    (2, True)
    >>> app.t_end.value = app.t_end.min
    >>> app.n_events
    0
    """
    s = event_views.window_explorer_settings(ev, sensor_size, window_ms, t_end_us, encoding, n_bins)
    return EventWindowExplorer(s["ev"], s["sensor_size"], s["window_ms"], s["t_end_us"], s["encoding"], s["n_bins"])


# ----------------------------------------------------------------------------- RANSAC


class RansacExplorer(W.VBox):
    """Fit the table plane of one sample with RANSAC as its threshold, iteration cap and seed move.

    Controls: ``.threshold`` (the inlier distance, mm), ``.iterations``
    (the most hypotheses to draw, one of ``RANSAC_ITERATION_STEPS``; the
    stopping rule usually stops sooner) and ``.seed``, each with its value
    shown beside it.  Outputs: ``.image`` (``ipywidgets.Image``: the inliers
    tinted over the image) and ``.report`` (``ipywidgets.HTML``: hypotheses
    drawn, inlier count and fraction, the normal, the angle to the true
    table; see :func:`course_lib.views.ransac.ransac_view`); ``.fit`` gives
    the same numbers as a dict (``views.ransac.fit_table_plane``).  Every
    change makes one call into ``ransac_view``.  The sliders update when
    released.

    Build it with :func:`ransac_explorer`.
    """

    def __init__(self, sample: dict, threshold_mm: float, iterations: int, seed: int, probability: float):
        self._sample = sample
        self._probability = probability
        style = {"description_width": "110px"}
        layout = W.Layout(width="420px", min_width="420px")
        self.threshold = W.FloatSlider(value=threshold_mm, min=0.5, max=50.0, step=0.5, description="threshold (mm)",
                                       style=style, layout=layout, continuous_update=False, readout=True,
                                       readout_format=".1f")
        self.iterations = W.SelectionSlider(options=list(RANSAC_ITERATION_STEPS), value=iterations,
                                            description="max iterations", style=style, layout=layout,
                                            continuous_update=False, readout=True)
        self.seed = W.IntSlider(value=seed, min=0, max=max(50, seed), step=1, description="seed", style=style,
                                layout=layout, continuous_update=False, readout=True)
        wid = np.asarray(sample["rgb"]).shape[1]
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        if wid < 480:
            self.image.width = str(2 * wid)  # small frames (346 px) at twice their size
        self.report = W.HTML()
        for c in (self.threshold, self.iterations, self.seed):
            c.observe(self._update, names="value")
        controls = W.VBox([self.threshold, self.iterations, self.seed, self.report])
        super().__init__([W.HBox([self.image, controls], layout=_WRAP)])
        self._update()

    @property
    def threshold_m(self) -> float:
        """The threshold slider in metres."""
        return float(self.threshold.value) / 1000.0

    @property
    def settings(self) -> dict:
        """The ``fit_plane_ransac`` arguments the controls describe."""
        return {"threshold_m": self.threshold_m, "iterations": int(self.iterations.value),
                "seed": int(self.seed.value), "probability": self._probability}

    @property
    def fit(self) -> dict:
        """The fit the explorer shows, as numbers: ``views.ransac.fit_table_plane`` with the controls' settings."""
        return ransac_views.fit_table_plane(self._sample, **self.settings)

    def _update(self, change=None) -> None:
        self.image.value, self.report.value = ransac_views.ransac_view(self._sample, **self.settings)


def ransac_explorer(sample: dict, threshold_mm: float = 10.0, iterations: int = 1000, seed: int = 0,
                    probability: float = 0.999) -> RansacExplorer:
    """An explorer of RANSAC table fitting on one RGB-D sample.

    sample: a sample dict with ``rgb`` (H, W, 3) uint8, ``depth`` (H, W)
    metres and ``K``; ``meta['table_plane']`` and ``objects`` masks, where
    present, let the report score the fit.  threshold_mm: the starting
    inlier distance, in [0.5, 50] mm.  iterations: the starting cap, one of
    ``RANSAC_ITERATION_STEPS``.  seed: the starting seed (a non-negative
    int).  probability: the stopping rule's success probability (fixed).
    The arguments are checked by :func:`course_lib.views.ransac.explorer_settings`.

    Returns a :class:`RansacExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.threshold.value`` etc. and read ``.fit`` or ``.report.value``.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> app = ransac_explorer(render_scene(0))
    >>> 'class="threshold">10.0 mm<' in app.report.value
    True
    >>> app.iterations.value = 1
    >>> app.fit["iterations"], 'class="iterations">1 (at most 1)<' in app.report.value
    (1, True)
    """
    s = ransac_views.explorer_settings(sample, threshold_mm, iterations, seed, probability)
    return RansacExplorer(s["sample"], s["threshold_mm"], s["iterations"], s["seed"], s["probability"])


# ----------------------------------------------------------------------------- the Lenz detector (notebook 05)
# course_lib.views.lenz imports torch (the SSAE); it is imported inside these functions, so that
# `import course_lib.widgets` stays quick for the notebooks that do not need it.


class WhiteningExplorer(W.VBox):
    """One grasp patch before and after whitening, with Lenz's mask scaling on or off.

    Controls: ``.mask_scaling`` (``ipywidgets.ToggleButtons``, values True /
    False) and ``.grasp`` (an ``IntSlider`` over the sample's ground-truth
    grasps).  Outputs: ``.image`` (``ipywidgets.Image``: the scene, a close-up
    of the rectangle and the patch per channel, raw and whitened) and
    ``.report`` (``ipywidgets.HTML``: per channel the visible fraction and
    the scale factor 1/max(f, 0.6), in ``class="scale-<i>"``); ``.scale_factors``
    gives the factors as numbers.  Every change makes one call into
    :func:`course_lib.views.lenz.whitening_view`.

    Build it with :func:`whitening_explorer`.
    """

    def __init__(self, sample: dict, stats, grasps: np.ndarray, grasp_index: int, mask_scaling: bool, channels):
        from course_lib.views.lenz import grasp_channels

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

    @property
    def scale_factors(self) -> np.ndarray:
        """(C,) the factor each channel's visible entries get now: ``views.lenz.mask_scale_factors``, or 1 when off."""
        from course_lib.views.lenz import grasp_scale_factors

        return grasp_scale_factors(self._sample, self._grasps[int(self.grasp.value)], self._stats,
                                   bool(self.mask_scaling.value), channels=self._channels)

    def _update(self, change=None) -> None:
        from course_lib.views.lenz import whitening_view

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
    ``views.lenz.grasp_channels(sample, stats.kind)``, if already computed.
    The arguments are checked by
    :func:`course_lib.views.lenz.whitening_explorer_settings`.

    Returns a :class:`WhiteningExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.mask_scaling.value`` / ``.grasp.value`` and read ``.report.value``.

    >>> from course_lib.datasets.synthetic import render_scene
    >>> from course_lib.lenz.patches import extract_patches
    >>> from course_lib.views.lenz import grasp_channels
    >>> from course_lib.lenz.whitening import fit_whitening
    >>> s = render_scene(0)
    >>> ch, ok = grasp_channels(s)
    >>> stats = fit_whitening(*extract_patches(ch, s["grasps"], 24, valid=ok))
    >>> app = whitening_explorer(s, stats, channels=(ch, ok))
    >>> app.mask_scaling.value = False
    >>> app.scale_factors.tolist() == [1.0] * 7, 'class="scale-0">1.000<' in app.report.value
    (True, True)
    """
    from course_lib.views.lenz import whitening_explorer_settings

    grasps = whitening_explorer_settings(sample, stats, grasp_index)
    return WhiteningExplorer(sample, stats, grasps, int(grasp_index), bool(mask_scaling), channels)


class HeatmapExplorer(W.VBox):
    """The sliding window's scores over position, for one angle and size at a time.

    Controls: ``.theta`` (an ``IntSlider``, 0..165 degrees in steps of 15,
    Lenz's angles), ``.w`` (a ``SelectionSlider``: ``'all'``, the best of
    every size of the grid at each position, or one of the detector's
    openings, pixels) and ``.segment`` (a ``Dropdown`` of the segments).
    Outputs: ``.image`` (``ipywidgets.Image``: the heat map over the scene,
    the best rectangle in magenta) and ``.report`` (``ipywidgets.HTML``).
    Every change makes one call into :func:`course_lib.views.lenz.heatmap_view`.

    Build it with :func:`heatmap_explorer`.
    """

    def __init__(self, detector, sample: dict, settings: dict, step_px, net: str):
        self._detector = detector
        self._sample = sample
        self._segments = settings["segments"]
        self._h = settings["h"]
        self._step_px = step_px
        self._net = net
        self._channels = settings["channels"]
        style = {"description_width": "90px"}
        layout = W.Layout(width="420px")
        self.theta = W.IntSlider(value=settings["theta_deg"], min=0, max=165, step=15, description="θ (°)",
                                 style=style, layout=layout, continuous_update=False)
        self.w = W.SelectionSlider(options=[("all", "all")] + [(f"{v:g}", v) for v in settings["widths"]],
                                   value=settings["w"], description="w (px)", style=style, layout=layout,
                                   continuous_update=False)
        self.segment = W.Dropdown(options=[(lbl, i) for i, lbl in enumerate(settings["labels"])],
                                  value=settings["segment_index"], description="segment", style=style, layout=layout)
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
        from course_lib.views.lenz import heatmap_view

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
    The arguments are checked by
    :func:`course_lib.views.lenz.heatmap_explorer_settings`.

    Returns a :class:`HeatmapExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.theta.value`` / ``.w.value`` and read ``.image.value``.

    >>> m = np.zeros((60, 80), bool); m[20:40, 20:60] = True
    >>> app = heatmap_explorer(lambda g: np.sin(g[:, 4]) ** 2, {"rgb": np.zeros((60, 80, 3), np.uint8)},
    ...                        segments=[m])
    >>> app.theta.value = 90     # openings at 90 degrees score sin^2 = 1
    >>> 'class="best-score">1.000<' in app.report.value
    True
    """
    from course_lib.views.lenz import heatmap_explorer_settings

    settings = heatmap_explorer_settings(detector, sample, segment_index, segments, theta_deg, w, h)
    return HeatmapExplorer(detector, sample, settings, step_px, net)


def __getattr__(name: str):
    """``HEATMAP_ANGLES_DEG`` lives in :mod:`course_lib.views.lenz` (which imports torch): loaded on first use."""
    if name == "HEATMAP_ANGLES_DEG":
        from course_lib.views.lenz import HEATMAP_ANGLES_DEG

        return HEATMAP_ANGLES_DEG
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ----------------------------------------------------------------------------- oriented anchors (notebook 06)
# course_lib.views.rpn imports torch (the anchors are tensors); it is imported inside these functions too.


class AnchorExplorer(W.VBox):
    """The oriented anchors of one feature-map cell, for a scale set and an angle set.

    Controls: ``.scales`` (a ``Dropdown`` of ``views.rpn.SCALE_SETS``: the
    paper's (8, 16, 32), (4, 8, 16) and (4, 8, 16, 32)), ``.angles`` (a
    ``Dropdown`` of ``views.rpn.ANGLE_SETS``: the six angles or a subset),
    ``.x`` and ``.y`` (``IntSlider``s: the cell's column and row on the
    stride-8 map).  Outputs: ``.image`` (``ipywidgets.Image``: the image with
    the cell's anchors, coloured by scale, and a close-up) and ``.report``
    (``ipywidgets.HTML``: anchors per cell, on the map, their sizes); the
    anchors themselves are ``.anchors``.  Every change makes one call into
    :func:`course_lib.views.rpn.anchor_explorer_view`.

    Build it with :func:`anchor_explorer`.
    """

    def __init__(self, settings: dict):
        from course_lib.views.rpn import ANGLE_SETS, SCALE_SETS

        self._rgb = settings["rgb"]
        self._gts = settings["gts"]
        self._stride = settings["stride"]
        self._feature_hw = settings["feature_hw"]
        style = {"description_width": "90px"}
        layout = W.Layout(width="420px")
        self.scales = W.Dropdown(options=list(SCALE_SETS.items()), value=settings["scales"], description="scales",
                                 style=style, layout=layout)
        self.angles = W.Dropdown(options=list(ANGLE_SETS.items()), value=settings["angles"], description="angles",
                                 style=style, layout=layout)
        hf, wf = self._feature_hw
        col, row = settings["position"]
        self.x = W.IntSlider(value=col, min=0, max=wf - 1, step=1, description="cell column", style=style,
                             layout=layout, continuous_update=False)
        self.y = W.IntSlider(value=row, min=0, max=hf - 1, step=1, description="cell row", style=style,
                             layout=layout, continuous_update=False)
        self.image = W.Image(format="png", layout=W.Layout(max_width="100%"))
        self.report = W.HTML()
        for c in (self.scales, self.angles, self.x, self.y):
            c.observe(self._update, names="value")
        super().__init__([self.image, W.HBox([W.VBox([self.scales, self.angles, self.x, self.y]), self.report],
                                             layout=_WRAP)])
        self._update()

    @property
    def position(self) -> tuple[int, int]:
        """The cell the sliders pick: (column, row)."""
        return int(self.x.value), int(self.y.value)

    @property
    def anchors(self) -> np.ndarray:
        """(A, 5) the anchors shown: ``views.rpn.cell_anchors`` of the cell, scale set and angle set."""
        from course_lib.views.rpn import cell_anchors

        return cell_anchors(self._feature_hw, self.position, self.scales.value, self.angles.value,
                            stride=self._stride)

    def _update(self, change=None) -> None:
        from course_lib.views.rpn import anchor_explorer_view

        self.image.value, self.report.value = anchor_explorer_view(
            self._rgb, self.position, self.scales.value, self.angles.value, stride=self._stride, gts=self._gts)


def anchor_explorer(sample, scales=(4, 8, 16, 32), angles=None, position=None, stride: int = 8) -> AnchorExplorer:
    """An explorer of the oriented anchors of one cell of the RPN's feature map, on one image.

    sample: a sample dict with ``rgb`` (its ``grasps``, where present, are
    drawn thin in green to compare sizes) or an (H, W, 3) uint8 image.
    scales: the starting scale set, one of ``views.rpn.SCALE_SETS`` (a
    tuple, or its label).  angles: the starting angle set, one of
    ``views.rpn.ANGLE_SETS`` (None: the paper's six).  position: the
    starting cell (column, row); None: the cell under the first grasp's
    centre.  stride: image pixels per cell (the detector's 8).  The
    arguments are checked by :func:`course_lib.views.rpn.anchor_explorer_settings`.

    Returns an :class:`AnchorExplorer` (an ``ipywidgets.VBox``): display it,
    or set ``.scales.value`` / ``.x.value`` etc. and read ``.anchors`` or
    ``.report.value``.

    >>> app = anchor_explorer(np.zeros((260, 346, 3), np.uint8), position=(3, 2))
    >>> len(app.anchors), 'class="per-location">24<' in app.report.value
    (24, True)
    >>> app.scales.value = (8, 16, 32)
    >>> len(app.anchors), 'class="per-location">18<' in app.report.value
    (18, True)
    """
    from course_lib.views.rpn import ANGLES, anchor_explorer_settings

    return AnchorExplorer(anchor_explorer_settings(sample, scales, ANGLES if angles is None else angles, position,
                                                   stride))


__all__ += ["AnchorExplorer", "anchor_explorer"]
