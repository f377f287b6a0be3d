"""Tests for event drawing (course_lib.viz), the event views (course_lib.views.dvs and .events), the re-timing
models (course_lib.dvs.timing, alias course_lib.event_timing) and the two event widgets.

Widgets are driven the way a student drives them: by setting a control's
``.value``; the tests read ``.image.value`` (PNG bytes) and ``.report.value``
(HTML), never an Output widget.
"""

from __future__ import annotations

import io
import re

import matplotlib

matplotlib.use("Agg")

import ipywidgets as W
import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from PIL import Image

from course_lib.dvs import timing as T
from course_lib import events as E
from course_lib import viz, widgets
from course_lib.views import dvs as D
from course_lib.views import events as V
from course_lib.dvs import DVSEmulator, lin_log
from course_lib.eventtypes import EVENT_DTYPE

ON = list(viz.ON_COLOR)
OFF = list(viz.OFF_COLOR)
WHITE = [255, 255, 255]


def _ev(rows):
    return np.array(rows, dtype=EVENT_DTYPE)


def _random_events(rng, n, hw=(6, 8), t_max=10_000):
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["y"] = rng.integers(0, hw[0], n)
    ev["x"] = rng.integers(0, hw[1], n)
    ev["p"] = rng.choice([-1, 1], n)
    return ev


def _decode(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _n_events(html: str) -> int:
    found = re.findall(r'class="n-events">(\d+)<', html)
    assert len(found) == 1, html
    return int(found[0])


def _moving_edge(T=21, hw=(12, 16), speed_px_per_frame=0.5, lo=40.0, hi=160.0):
    """A vertical bright/dark edge moving right: (T, H, W) float32 luminance and 1 kHz times."""
    x = np.arange(hw[1], dtype=np.float32)
    frames = np.empty((T,) + hw, np.float32)
    for k in range(T):
        edge = 3.0 + speed_px_per_frame * k
        frames[k] = np.where(x[None, :] < edge, hi, lo)
        frac = np.clip(edge - x, 0, 1)  # anti-aliased edge pixel
        frames[k] = lo + (hi - lo) * frac[None, :]
    return frames, np.arange(T, dtype=np.int64) * 1000


# ----------------------------------------------------------------------------- viz.draw_events


def test_draw_events_colours_by_net_polarity_on_white():
    """(0,0): one ON; (0,1): OFF twice, ON once (net -1); (1,2): one ON, one OFF (a tie: the mean colour)."""
    ev = _ev([(0, 0, 0, 1), (1, 1, 0, -1), (2, 1, 0, 1), (3, 1, 0, -1), (4, 2, 1, 1), (5, 2, 1, -1)])
    img = viz.draw_events(ev, (2, 3))
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    assert img[0, 0].tolist() == ON and img[0, 1].tolist() == OFF
    assert img[1, 2].tolist() == np.round((np.array(ON) + np.array(OFF)) / 2).astype(int).tolist()
    assert img[0, 2].tolist() == WHITE and img[1, 0].tolist() == WHITE


def test_draw_events_window_is_half_open_and_background_dimmed():
    ev = _ev([(10, 0, 0, 1), (20, 1, 0, -1)])
    assert viz.draw_events(ev, (1, 2), t0=10, t1=20)[0].tolist() == [ON, WHITE]  # t = 20 not in [10, 20)
    assert viz.draw_events(ev, (1, 2), t0=11)[0].tolist() == [WHITE, OFF]
    bg = np.full((1, 2, 3), 200, np.uint8)
    out = viz.draw_events(ev, (1, 2), t0=15, background=bg, dim=0.5)
    assert out[0, 0].tolist() == [100, 100, 100] and out[0, 1].tolist() == OFF
    assert bg.max() == 200  # the background is not changed
    grey = viz.draw_events(ev[:0], (1, 2), background=np.full((1, 2), 90, np.uint8), dim=1.0)
    assert grey.tolist() == [[[90, 90, 90], [90, 90, 90]]]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 60))
def test_draw_events_marks_exactly_the_pixels_with_events(seed, n):
    rng = np.random.default_rng(seed)
    ev = _random_events(rng, n)
    img = viz.draw_events(ev, (6, 8))
    net = E.count_frame(ev, (6, 8), polarity="signed")
    hit = E.count_frame(ev, (6, 8), polarity="sum") > 0
    assert np.array_equal(np.any(img != 255, axis=2), hit)
    assert np.all(img[net > 0] == ON) and np.all(img[net < 0] == OFF)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"sensor_size": (1, 1)}, "ev"),  # x = 1 is outside a 1-pixel sensor
        ({"sensor_size": (2,)}, "sensor_size"),
        ({"sensor_size": (2, 2), "background": np.zeros((3, 3, 3), np.uint8)}, "background"),
        ({"sensor_size": (2, 2), "background": np.zeros((2, 2, 3), np.uint8), "dim": 2.0}, "dim"),
        ({"sensor_size": (2, 2), "t0": 5, "t1": 1}, "t0"),
        ({"sensor_size": (2, 2), "on_color": (300, 0, 0)}, "on_color"),
    ],
)
def test_draw_events_bad_input_names_argument(kwargs, word):
    with pytest.raises(ValueError, match=word):
        viz.draw_events(_ev([(0, 1, 0, 1)]), **kwargs)


def test_draw_events_rejects_unsorted_events():
    with pytest.raises(ValueError, match="sorted"):
        viz.draw_events(_ev([(5, 0, 0, 1), (1, 0, 0, 1)]), (1, 1))


# ----------------------------------------------------------------------------- V.encoding_to_rgb


def test_encoding_to_rgb_frequency_is_grey_levels():
    """One event gives 255 * tanh(1/2) = 117.8 -> grey 118; two give 194.2 -> 194."""
    freq = E.frequency_encoding(_ev([(0, 1, 0, 1), (1, 2, 0, -1), (2, 2, 0, 1)]), (1, 3))
    out = V.encoding_to_rgb(freq, "frequency")
    assert out[0].tolist() == [[0, 0, 0], [118, 118, 118], [194, 194, 194]]


def test_encoding_to_rgb_count_split_channels_on_red_off_blue():
    counts = E.count_frame(_ev([(0, 0, 0, 1), (1, 1, 0, -1), (2, 1, 0, -1)]), (1, 3), polarity="split")
    out = V.encoding_to_rgb(counts, "count", vmax=1)
    assert out[0].tolist() == [ON, OFF, [0, 0, 0]]
    half = V.encoding_to_rgb(counts, "count", vmax=2)  # pixel 0 at half scale, pixel 1 (2 OFF) full
    assert half[0, 0].tolist() == np.rint(np.array(ON) / 2).astype(int).tolist()
    assert half[0, 1].tolist() == OFF


def test_encoding_to_rgb_zero_is_black_for_every_kind():
    hw = (3, 4)
    for kind, arr in [("frequency", np.zeros(hw)), ("count", np.zeros((2,) + hw)), ("count", np.zeros(hw)),
                      ("time_surface", np.zeros(hw)), ("time_surface", np.zeros((2,) + hw)),
                      ("voxel_grid", np.zeros((3,) + hw)), ("signed", np.zeros(hw)), ("gray", np.zeros(hw))]:
        out = V.encoding_to_rgb(arr, kind)
        if kind == "voxel_grid":
            assert out.shape == (3, 3 * 4 + 2 * 2, 3)
            bins = [out[:, j * 6 : j * 6 + 4] for j in range(3)]
            assert all(not b.any() for b in bins) and np.all(out[:, 4:6] == 128)  # pad columns grey
        else:
            assert out.shape == hw + (3,) and not out.any(), kind


def test_encoding_to_rgb_voxel_and_signed_colours():
    vox = np.zeros((2, 1, 2), np.float32)
    vox[0, 0, 0], vox[1, 0, 1] = 1.0, -1.0
    out = V.encoding_to_rgb(vox, "voxel_grid", pad=1)
    assert out.shape == (1, 5, 3)
    assert out[0, 0].tolist() == ON and out[0, 4].tolist() == OFF and out[0, 1].tolist() == [0, 0, 0]
    signed = V.encoding_to_rgb(np.array([[2.0, -4.0, 0.0]]), "signed", vmax=4.0)
    assert signed[0, 0].tolist() == np.rint(np.array(ON) / 2).astype(int).tolist()
    assert signed[0, 1].tolist() == OFF and signed[0, 2].tolist() == [0, 0, 0]


def test_encoding_to_rgb_time_surface_colour_map():
    ts = np.array([[0.0, 0.25, 1.0]])
    out = V.encoding_to_rgb(ts, "time_surface")
    assert out[0, 0].tolist() == [0, 0, 0]
    lum = out[0].astype(int).sum(axis=1)
    assert 0 < lum[1] < lum[2]  # inferno gets brighter with the value


def test_encoding_to_rgb_robust_scale_ignores_a_hot_pixel():
    """99 pixels with 1 event and one with 1000: the default scale is the 99th percentile (1), not 1000."""
    counts = np.ones((10, 10), np.int64)
    counts[0, 0] = 1000
    out = V.encoding_to_rgb(counts, "gray")
    assert out[5, 5, 0] == 255 and out[0, 0, 0] == 255


@pytest.mark.parametrize(
    "arr, kind, word",
    [
        (np.zeros((2, 2)), "sigmoid", "kind"),
        (np.full((2, 2), 300.0), "frequency", "frequency"),
        (np.zeros((3, 2, 2)), "count", "count"),
        (np.full((2, 2), 2.0), "time_surface", "time surface"),
        (np.array([[np.nan, 0.0]]), "gray", "NaN"),
        (np.zeros((2, 2)), "voxel_grid", "voxel_grid"),
        (np.array([[-1.0, 0.0]]), "gray", "signed"),
    ],
)
def test_encoding_to_rgb_bad_input(arr, kind, word):
    with pytest.raises(ValueError, match=word):
        V.encoding_to_rgb(arr, kind)


# ----------------------------------------------------------------------------- D.draw_event_rate, pixel_trace_figure


def test_draw_event_rate_on_bars_up_off_bars_down():
    img = D.draw_event_rate([0, 1000, 2000], [10, 0], [0, 10], size=(100, 200))
    assert img.shape == (100, 200, 3)
    mid = (17 + 83) // 2
    on_px = np.all(img == ON, axis=2)
    off_px = np.all(img == OFF, axis=2)
    ys, xs = np.nonzero(on_px)
    assert ys.size and ys.max() < mid and xs.max() < 100  # first bin, above the axis
    ys, xs = np.nonzero(off_px)
    assert ys.size and ys.min() > mid and xs.min() >= 100  # second bin, below
    with pytest.raises(ValueError, match="edges_us"):
        D.draw_event_rate([0], [], [])
    with pytest.raises(ValueError, match="off_counts"):
        D.draw_event_rate([0, 1, 2], [1, 1], [1])


def test_pixel_trace_figure_draws_and_checks_keys():
    tr = {"t_us": np.array([0, 1000, 2000]), "log": np.array([0.0, 0.3, 0.5]), "ev_t": np.array([666, 1500]),
          "ev_p": np.array([1, 1]), "ref_t": np.array([0, 666, 1500]), "ref": np.array([0.0, 0.2, 0.4]),
          "pos_thres": 0.2, "neg_thres": 0.2}
    fig = D.pixel_trace_figure(tr, stamps={"at frames": np.array([1000, 2000])}, title="px")
    try:
        ax = fig.axes[0]
        assert ax.get_title() == "px" and ax.get_xlabel() == "time (ms)"
        assert len(ax.get_legend().get_texts()) == 4
        assert any(t.get_text().strip() == "at frames" for t in ax.texts)
    finally:
        plt.close(fig)
    with pytest.raises(ValueError, match="stamps"):
        D.pixel_trace_figure(tr, stamps={"bad": np.array([1])})
    with pytest.raises(ValueError, match="missing"):
        D.pixel_trace_figure({k: v for k, v in tr.items() if k != "ref"})


# ----------------------------------------------------------------------------- event_view: windows and encodings


def test_window_bounds_and_errors():
    assert V.window_bounds(10, 10) == (0, 10)
    with pytest.raises(ValueError, match="window_us"):
        V.window_bounds(10, 0)
    with pytest.raises(ValueError, match="t_end_us"):
        V.window_bounds(1.5, 10)


def test_encode_window_is_half_open():
    """Window [t_end - 10, t_end) with t_end = 21 holds t = 11..20: the event at 10 is out, the one at 20 in,
    the one at 21 (= t_end) out, as events.slice_time cuts it."""
    ev = _ev([(10, 0, 0, 1), (11, 1, 0, 1), (20, 2, 0, -1), (21, 3, 0, 1)])
    counts = V.encode_window(ev, (1, 4), 21, 10, "count")
    assert counts.sum(axis=0)[0].tolist() == [0, 1, 1, 0]
    assert counts[0, 0, 1] == 1 and counts[1, 0, 2] == 1  # channel 0 ON, channel 1 OFF
    freq = V.encode_window(ev, (1, 4), 21, 10, "frequency")
    np.testing.assert_allclose(freq, 255.0 * 2.0 * (1.0 / (1.0 + np.exp(-counts.sum(axis=0))) - 0.5), rtol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 80), st.integers(1, 6_000), st.integers(0, 10_000))
def test_encode_window_matches_encodings_of_the_sliced_events(seed, n, window, t_end):
    rng = np.random.default_rng(seed)
    ev = _random_events(rng, n)
    inside = ev[(ev["t"] >= t_end - window) & (ev["t"] < t_end)]
    freq = V.encode_window(ev, (6, 8), t_end, window, "frequency")
    assert np.allclose(freq, E.frequency_encoding(inside, (6, 8)))
    vox = V.encode_window(ev, (6, 8), t_end, window, "voxel_grid", n_bins=4)
    assert vox.shape == (4, 6, 8)
    assert np.isclose(vox.sum(), inside["p"].sum(), atol=1e-3)  # the voxel grid keeps the polarity sum
    ts = V.encode_window(ev, (6, 8), t_end, window, "time_surface")
    hit = E.count_frame(inside, (6, 8), polarity="sum") > 0
    assert np.array_equal(ts > 0, hit) and ts.max() <= 1.0


def test_encoding_view_png_is_the_encoding_image_and_caption_counts():
    rng = np.random.default_rng(3)
    ev = _random_events(rng, 200)
    for enc in V.ENCODINGS:
        png, caption = V.encoding_view(ev, (6, 8), 8000, 4000, enc)
        assert np.array_equal(_decode(png), V.encoding_image(ev, (6, 8), 8000, 4000, enc))
        expect = int(np.count_nonzero((ev["t"] > 4000) & (ev["t"] <= 8000)))
        assert _n_events(caption) == expect
    empty_png, caption = V.encoding_view(ev, (6, 8), -1, 1000, "count")
    assert not _decode(empty_png).any() and _n_events(caption) == 0
    with pytest.raises(ValueError, match="encoding"):
        V.encoding_view(ev, (6, 8), 100, 100, "sigmoid")


# ----------------------------------------------------------------------------- event_view: summaries


def test_event_summary_and_html():
    """3 events over 0.5 s on 2 pixels: 6 events/s, 3 events/pixel/s; 1 ON / 2 OFF = 0.5."""
    ev = _ev([(0, 0, 0, -1), (1, 1, 0, 1), (2, 1, 0, -1)])
    s = V.event_summary(ev, (1, 2), 500_000)
    assert (s["n"], s["n_on"], s["n_off"]) == (3, 1, 2)
    assert s["on_off_ratio"] == 0.5 and s["rate_hz"] == 6.0 and s["rate_per_pixel_hz"] == 3.0
    html = V.summary_html(s)
    assert _n_events(html) == 3 and "0.50" in html
    none = V.event_summary(ev[:0], (1, 2), 1000)
    assert none["n"] == 0 and np.isnan(none["on_off_ratio"]) and "–" in V.summary_html(none)
    assert V.event_summary(ev[1:2], (1, 2), 1000)["on_off_ratio"] == np.inf
    with pytest.raises(ValueError, match="duration_us"):
        V.event_summary(ev, (1, 2), 0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 100), st.integers(1, 3000))
def test_rate_per_bin_counts_every_event_in_range_once(seed, n, bin_us):
    ev = _random_events(np.random.default_rng(seed), n)
    edges, on, off = V.rate_per_bin(ev, 1000, 9000, bin_us)
    assert edges[0] == 1000 and edges[-1] == 9000 and np.all(np.diff(edges) > 0)
    inside = ev[(ev["t"] >= 1000) & (ev["t"] < 9000)]
    assert on.sum() == np.count_nonzero(inside["p"] > 0) and off.sum() == np.count_nonzero(inside["p"] < 0)
    k = 2 if len(on) > 2 else 0
    sel = inside[(inside["t"] >= edges[k]) & (inside["t"] < edges[k + 1])]
    assert on[k] == np.count_nonzero(sel["p"] > 0)


# ----------------------------------------------------------------------------- event_view: the emulator views


def test_dvs_view_static_scene_gives_no_events_and_threshold_lowers_count():
    frames, t = _moving_edge()
    static = np.repeat(frames[:1], len(t), axis=0)
    png, html = D.dvs_view(static, t, {"sigma_thres": 0.0})
    assert _n_events(html) == 0
    img = _decode(png)
    assert np.all(img[:, : frames.shape[2]] == 255)  # an empty event image
    counts = [_n_events(D.dvs_view(frames, t, {"pos_thres": c, "neg_thres": c})[1]) for c in (0.1, 0.2, 0.4)]
    assert counts[0] > counts[1] > counts[2] > 0


def test_dvs_view_conditions_and_errors():
    frames, t = _moving_edge()
    both = D.light_and_dark(frames)
    assert np.allclose(both["dark"], frames * D.DARK_GAIN)
    _, light_html = D.dvs_view(both, t, {}, light="light")
    _, dark_html = D.dvs_view(both, t, {}, light="dark")
    assert "light:" in light_html and "dark:" in dark_html
    # the same scene, 5x darker: the log response makes contrast (not brightness) count, so events remain
    assert _n_events(dark_html) > 0
    assert _n_events(D.dvs_view(frames, t, {})[1]) == _n_events(light_html)
    with pytest.raises(ValueError, match="light"):
        D.dvs_view(frames, t, {}, light="dark")
    with pytest.raises(ValueError, match="light"):
        D.dvs_view(both, t, {}, light="dusk")
    with pytest.raises(ValueError, match="params"):
        D.dvs_view(frames, t, {"threshold": 0.3})
    with pytest.raises(ValueError, match="t_us"):
        D.dvs_view(frames, t.astype(float), {})


def test_pixel_trace_reference_meets_the_log_at_each_event():
    """A pixel brightening and then darkening, linearly in log: with no mismatch, each event lies where the
    (linearly interpolated) log intensity reaches the memorised level, and the level steps by +-C."""
    log = np.log(50.0) + np.concatenate([np.linspace(0, 1.0, 11), np.linspace(1.0, 0.3, 8)[1:]])
    frames = np.exp(log)[:, None, None] * np.ones((1, 2, 3))
    t = np.arange(len(log), dtype=np.int64) * 1000
    ev = DVSEmulator(sigma_thres=0.0, pos_thres=0.2, neg_thres=0.15).emulate(frames, t)
    tr = D.pixel_trace(frames, t, 1, 1, ev, pos_thres=0.2, neg_thres=0.15)
    assert np.allclose(tr["log"], lin_log(frames[:, 1, 1]))
    assert tr["ev_p"].tolist() == [1] * 5 + [-1] * 4  # +1.0 / 0.2 = 5 ON, then -0.7 / 0.15 -> 4 OFF
    at_event = np.interp(tr["ev_t"], t, tr["log"])
    assert np.allclose(at_event, tr["ref"][1:], atol=2e-4)  # 1 us rounding at a slope of 1e-4 per us
    assert np.allclose(np.diff(tr["ref"]), np.where(tr["ev_p"] > 0, 0.2, -0.15))
    with pytest.raises(ValueError, match="x, y"):
        D.pixel_trace(frames, t, 3, 0, ev)


def test_restamp_at_frames_moves_events_to_the_next_frame_time():
    ev = _ev([(0, 0, 0, 1), (1, 0, 0, 1), (999, 1, 0, -1), (1000, 0, 0, 1), (1001, 1, 0, 1)])
    out = T.restamp_at_frames(ev, np.array([0, 1000, 2000]))
    assert out["t"].tolist() == [0, 1000, 1000, 1000, 2000]
    assert np.array_equal(out[["x", "y", "p"]], ev[["x", "y", "p"]])
    with pytest.raises(ValueError, match="ev"):
        T.restamp_at_frames(ev, np.array([0, 1000]))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 80))
def test_restamp_like_v2e_keeps_events_in_their_interval_on_shared_substeps(seed, n):
    rng = np.random.default_rng(seed)
    t_frames = np.array([0, 1000, 2500, 4000, 10_000])
    ev = _random_events(rng, n, hw=(2, 3), t_max=10_001)
    ev["t"] = np.sort(np.maximum(ev["t"], 1))
    out = T.restamp_like_v2e(ev, t_frames)
    assert np.all(np.diff(out["t"]) >= 0) and out.size == ev.size
    k_in = np.searchsorted(t_frames, ev["t"], side="left")
    k_out = np.searchsorted(t_frames, out["t"], side="left")
    # each (interval, pixel, polarity) keeps its number of events
    key = lambda e, k: sorted(zip(k.tolist(), e["x"].tolist(), e["y"].tolist(), e["p"].tolist()))  # noqa: E731
    assert key(ev, k_in) == key(out, k_out)
    for k in np.unique(k_in):
        sel = k_in == k
        n_max = max(np.unique(np.stack([ev["x"][sel], ev["y"][sel], ev["p"][sel]]), axis=1, return_counts=True)[1])
        dt = t_frames[k] - t_frames[k - 1]
        sub = t_frames[k - 1] + np.rint(np.arange(1, n_max + 1) * dt / n_max)
        assert set(out["t"][k_out == k].tolist()) <= set(sub.astype(int).tolist())


def test_restamp_like_v2e_golden():
    """Interval (0, 1000]: pixel 1 fires 4 times, so n = 4 sub-steps of 250 us; the lone late event at 990
    (pixel 0) is stamped at the first sub-step, 250 us, 740 us early."""
    ev = _ev([(100, 1, 0, 1), (300, 1, 0, 1), (500, 1, 0, 1), (700, 1, 0, 1), (990, 0, 0, 1)])
    out = T.restamp_like_v2e(ev, np.array([0, 1000]))
    assert out[["t", "x"]].tolist() == [(250, 1), (250, 0), (500, 1), (750, 1), (1000, 1)]
    kept = T.restamp_like_v2e(ev, np.array([0, 1000]), sort=False)  # input order: per-event errors
    assert kept["t"].tolist() == [250, 500, 750, 1000, 250]
    assert np.array_equal(kept[["x", "y", "p"]], ev[["x", "y", "p"]])


def test_long_exposure_smears_a_moving_edge():
    frames, _ = _moving_edge(T=11, speed_px_per_frame=1.0)
    blur = T.long_exposure(frames)
    row = blur[0].astype(int)
    assert row[0] == 160 and row[-1] == 40
    assert np.count_nonzero((row > 45) & (row < 155)) >= 8  # a 10 px ramp instead of a 1 px edge
    with pytest.raises(ValueError, match="frames"):
        T.long_exposure(np.zeros((2, 2)))


def test_near_boundary_and_isolated_pixels():
    mask = np.zeros((9, 9), bool)
    mask[3:6, 3:6] = True
    band = V.near_boundary(mask, 1)
    assert band[3, 3] and band[2, 4] and band[6, 6] and not band[4, 4] and not band[0, 0]
    assert np.array_equal(V.near_boundary(mask, 0), np.zeros((9, 9), bool))
    counts = np.zeros((9, 9), np.int64)
    counts[0, 0] = 1  # alone in a corner
    counts[8, 8] = 3  # alone, however many events
    counts[4, 4] = counts[5, 5] = 1  # diagonal neighbours: not isolated
    iso = V.isolated_pixels(counts)
    assert iso[0, 0] and iso[8, 8] and not iso[4, 4] and not iso[5, 5] and iso.sum() == 2
    with pytest.raises(ValueError, match="radius_px"):
        V.near_boundary(mask, -1)
    with pytest.raises(ValueError, match="counts"):
        V.isolated_pixels(np.zeros(3))


# ----------------------------------------------------------------------------- widgets


def _stream():
    rng = np.random.default_rng(7)
    ev = _random_events(rng, 500, hw=(10, 12), t_max=50_000)
    ev["t"] += 5000  # the first event comes after 5 ms
    return np.sort(ev, order="t")


def test_event_window_explorer_structure_and_play_link():
    ev = _stream()
    app = widgets.event_window_explorer(ev, (10, 12), window_ms=10.0)
    assert isinstance(app, widgets.EventWindowExplorer) and isinstance(app, W.VBox)
    assert isinstance(app.play, W.Play) and isinstance(app.t_end, W.IntSlider)
    assert isinstance(app.image, W.Image) and isinstance(app.report, W.HTML)
    assert app.t_end.value == int(ev["t"][-1]) + 1 and app.t_end.min == int(ev["t"][0])
    expect = np.count_nonzero(ev["t"] > ev["t"][-1] - 10_000)
    assert _n_events(app.report.value) == expect
    app.play.value = 30_000  # the Play drives the end-time slider
    assert app.t_end.value == 30_000
    assert _n_events(app.report.value) == np.count_nonzero((ev["t"] > 20_000) & (ev["t"] <= 30_000))


def test_event_window_explorer_encoding_changes_image():
    app = widgets.event_window_explorer(_stream(), (10, 12), window_ms=20.0)
    seen = {}
    for enc in V.ENCODINGS:
        app.encoding.value = enc
        seen[enc] = app.image.value
        assert np.array_equal(_decode(app.image.value),
                              V.encoding_image(_stream(), (10, 12), app.t_end.value, 20_000, enc))
    assert len(set(seen.values())) == len(V.ENCODINGS)
    assert _decode(seen["voxel_grid"]).shape[1] == 5 * 12 + 4 * 2


def test_event_window_explorer_empty_window_is_black_and_window_slider_counts():
    ev = _stream()
    app = widgets.event_window_explorer(ev, (10, 12), window_ms=5.0, encoding="count")
    app.t_end.value = app.t_end.min  # before the first event
    assert _n_events(app.report.value) == 0
    for enc in V.ENCODINGS:
        app.encoding.value = enc
        img = _decode(app.image.value)
        if enc == "voxel_grid":  # five black bins, with grey gaps between them
            assert np.array_equal(img, V.encoding_to_rgb(np.zeros((5, 10, 12)), "voxel_grid"))
            img = img[:, :12]
        assert not img.any(), enc
    app.t_end.value = app.t_end.max
    small = _n_events(app.report.value)
    app.window.value = 40.0
    assert _n_events(app.report.value) > small


@pytest.mark.parametrize(
    "kwargs, word",
    [({"encoding": "sigmoid"}, "encoding"), ({"window_ms": 0.0}, "window_ms"), ({"n_bins": 0}, "n_bins"),
     ({"t_end_us": 1.5}, "t_end_us")],
)
def test_event_window_explorer_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        widgets.event_window_explorer(_stream(), (10, 12), **kwargs)
    with pytest.raises(ValueError, match="ev"):
        widgets.event_window_explorer(_stream(), (5, 5))  # events outside the sensor


def test_dvs_explorer_threshold_light_and_noise():
    frames, t = _moving_edge(T=31)
    app = widgets.dvs_explorer(frames, t)
    assert isinstance(app, widgets.DVSExplorer) and isinstance(app.image, W.Image)
    assert app.light.options == ("light", "dark")
    assert app.params["pos_thres"] == app.params["neg_thres"] == pytest.approx(0.2)
    base = _n_events(app.report.value)
    assert base == len(DVSEmulator(**app.params).emulate(frames, t))
    app.threshold.value = 0.6
    assert 0 < _n_events(app.report.value) < base
    before = app.image.value
    app.shot_noise.value = 20.0
    assert _n_events(app.report.value) > 0 and app.image.value != before
    app.shot_noise.value = 0.0
    app.refractory.value = 0
    lit = app.report.value
    app.light.value = "dark"
    assert "dark:" in app.report.value and app.report.value != lit


def test_dvs_explorer_dict_conditions_and_bad_input():
    frames, t = _moving_edge()
    app = widgets.dvs_explorer({"dark": frames * 0.2}, t, light="dark", pos_thres=0.3, refractory_us=500)
    assert app.light.options == ("dark",) and app.threshold.value == pytest.approx(0.3)
    assert app.refractory.value == 500
    with pytest.raises(ValueError, match="frames"):
        widgets.dvs_explorer({"dusk": frames}, t)
    with pytest.raises(ValueError, match="t_us"):
        widgets.dvs_explorer(frames, t[:-1])
    with pytest.raises(ValueError, match="start"):
        widgets.dvs_explorer(frames, t, threshold=0.3)
    with pytest.raises(ValueError, match="light"):
        widgets.dvs_explorer({"light": frames}, t, light="dark")


# ----------------------------------------------------------------------------- the explorers' numbers, from the library


def test_explorer_settings_are_pure_and_check_their_arguments():
    """The widgets' argument checks live in the views: the same errors without any widget."""
    frames, t = _moving_edge()
    s = D.explorer_settings(frames, t, window_ms=2.5, start={"pos_thres": 0.3})
    assert sorted(s["conditions"]) == ["dark", "light"] and s["window_us"] == 2500
    assert s["start"] == {**D.DVS_DEFAULTS, "pos_thres": 0.3} and s["seed"] == 0
    with pytest.raises(ValueError, match="^seed"):
        D.explorer_settings(frames, t, seed=-1)
    with pytest.raises(ValueError, match="^window_ms"):
        D.explorer_settings(frames, t, window_ms=float("nan"))
    ev = _stream()
    w = V.window_explorer_settings(ev, (10, 12), window_ms=3.0)
    assert w["t_end_us"] == int(ev["t"][-1]) + 1 and w["sensor_size"] == (10, 12) and w["ev"] is ev
    with pytest.raises(ValueError, match="^sensor_size"):
        V.window_explorer_settings(ev, "10x12")


def test_dvs_explorer_events_are_what_it_reports_and_counts():
    frames, t = _moving_edge(T=31)
    app = widgets.dvs_explorer(frames, t)
    ev = app.events
    assert np.array_equal(ev, D.dvs_events(D.light_and_dark(frames), t, app.params, light="light"))
    assert _n_events(app.report.value) == len(ev) > 0
    app.threshold.value = 0.6
    assert _n_events(app.report.value) == len(app.events) < len(ev)


def test_event_window_explorer_n_events_is_the_window_count():
    ev = _stream()
    app = widgets.event_window_explorer(ev, (10, 12), window_ms=10.0)
    for t_end in (app.t_end.min, 20_000, 30_000, app.t_end.max):
        app.t_end.value = t_end
        t0, t1 = V.window_bounds(app.t_end.value, app.window_us)
        assert app.n_events == _n_events(app.report.value) == np.count_nonzero((ev["t"] >= t0) & (ev["t"] < t1))


# ----------------------------------------------------------------- the lin-log joint (notebook 02)
@settings(max_examples=25, deadline=None)
@given(gain=st.floats(0.1, 0.3), dlog=st.floats(0.5, 1.0), n_dim=st.integers(0, 48), seed=st.integers(0, 2**16))
def test_joint_split_same_events_above_the_joint_fewer_below(gain, dlog, n_dim, seed):
    """48 pixels brightening by the same log step dlog, all lit above the 20 DN joint, dimmed by ``gain``:
    n_dim of them stay below the joint when dimmed, the others are above it from the start.  Above the
    joint a dimmed pixel sees the same log change, so it fires floor(dlog / C) events, lit or dimmed; below
    it the linear response turns dlog into a smaller change, (I1 - I0) / L < ln(I1 / I0): fewer events."""
    assume(0.01 < dlog / 0.2 % 1 < 0.99)  # off the floor() boundaries of float rounding
    rng = np.random.default_rng(seed)
    top = 20.0 / (gain * np.exp(dlog))  # dimmed pixels below it stay below the joint
    i0 = np.where(np.arange(48) < n_dim, rng.uniform(20.0, top, 48), rng.uniform(20.0 / gain, 250.0, 48))
    lit = np.stack([i0, i0, i0 * np.exp(dlog)]).reshape(3, 6, 8)
    s = D.joint_split(lit, lit * gain, np.array([0, 1000, 2000]))
    n = np.floor(dlog / 0.2)
    assert s["fraction_below"] == n_dim / 48 and s["mask_below"].sum() == n_dim
    if n_dim < 48:
        assert s["light_above"] == s["dark_above"] == n
    if n_dim > 0:
        assert s["light_below"] == n and s["dark_below"] < n
    else:
        assert np.isnan(s["dark_below"]) and np.isnan(s["light_below"])


def test_joint_split_checks_its_arguments():
    f = np.full((2, 2, 3), 50.0)
    t = np.array([0, 1000])
    with pytest.raises(ValueError, match="dark_frames"):
        D.joint_split(f, f[:, :1], t)
    with pytest.raises(ValueError, match="lin_log_dn"):
        D.joint_split(f, f, t, lin_log_dn=0)
    with pytest.raises(ValueError, match="threshold"):
        D.joint_split(f, f, t, threshold=-1)


def test_event_timing_is_an_alias_of_dvs_timing():
    from course_lib import dvs, event_timing

    for name in T.__all__:
        assert getattr(event_timing, name) is getattr(T, name) is getattr(dvs.timing, name)
