"""Tests of course_lib.events: slicing, windows, the encodings and the tonic converters.

They do not need tonic (CI does not install it): tonic's layout is written
out by hand below, as read from tonic 1.7.0 (``tonic/io.py``, events_struct).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import events as E
from course_lib.events import encodings as ENC
from course_lib.events.slicing import INT64_MAX, INT64_MIN, check_time
from course_lib.eventtypes import EVENT_DTYPE

SETTINGS = settings(max_examples=60, deadline=None)


def events(rows):
    """An EVENT_DTYPE array from (t, x, y, p) rows."""
    return np.array([tuple(r) for r in rows], dtype=EVENT_DTYPE)


def random_events(seed, n, sensor, t_span):
    """n sorted random events on sensor (H, W) with t in [0, t_span) (small spans give many ties)."""
    rng = np.random.default_rng(seed)
    ev = np.empty(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_span, n))
    ev["x"] = rng.integers(0, sensor[1], n)
    ev["y"] = rng.integers(0, sensor[0], n)
    ev["p"] = rng.choice(np.array([-1, 1], dtype=np.int8), n)
    return ev


@st.composite
def streams(draw, max_n=150):
    sensor = (draw(st.integers(1, 6)), draw(st.integers(1, 7)))
    n = draw(st.integers(0, max_n))
    t_span = draw(st.sampled_from([1, 5, 100, 10_000]))
    return random_events(draw(st.integers(0, 2**32 - 1)), n, sensor, t_span), sensor


def window_strategy():
    """(t0, t1) drawn around the event times, either end possibly None."""
    end = st.one_of(st.none(), st.integers(-5, 10_005))
    return st.tuples(end, end).map(lambda ab: ab if None in ab or ab[0] <= ab[1] else (ab[1], ab[0]))


def in_window(ev, t0, t1):
    keep = np.ones(len(ev), dtype=bool)
    if t0 is not None:
        keep &= ev["t"] >= t0
    if t1 is not None:
        keep &= ev["t"] < t1
    return ev[keep]


def sigma(n):
    """NeuroGrasp eq. (4) written literally: 255 * 2 * (1 / (1 + e^-n) - 0.5)."""
    return 255.0 * 2.0 * (1.0 / (1.0 + np.exp(-np.asarray(n, dtype=np.float64))) - 0.5)


# ---------------------------------------------------------------- golden values

GOLDEN = events([(0, 0, 0, 1), (1000, 1, 0, -1), (1000, 1, 0, 1), (2000, 0, 0, -1), (2000, 2, 1, 1)])
"""Five events on a 2 x 3 sensor: pixel (y=0, x=0) ON at 0 and OFF at 2000;
(0, 1) OFF and ON at 1000; (1, 2) ON at 2000."""


def test_count_frame_golden():
    """Per pixel by hand: (0,0): 1 ON + 1 OFF; (0,1): 1 ON + 1 OFF; (1,2): 1 ON."""
    split = E.count_frame(GOLDEN, (2, 3))
    assert split.shape == (2, 2, 3) and split.dtype == np.int64
    assert split[0].tolist() == [[1, 1, 0], [0, 0, 1]]  # channel 0 = ON
    assert split[1].tolist() == [[1, 1, 0], [0, 0, 0]]  # channel 1 = OFF
    assert E.count_frame(GOLDEN, (2, 3), polarity="sum").tolist() == [[2, 2, 0], [0, 0, 1]]
    assert E.count_frame(GOLDEN, (2, 3), polarity="signed").tolist() == [[0, 0, 0], [0, 0, 1]]
    # window [1000, 2000): only the two events at t = 1000 (t = 2000 is excluded: half-open)
    assert E.count_frame(GOLDEN, (2, 3), 1000, 2000, polarity="sum").tolist() == [[0, 2, 0], [0, 0, 0]]


def test_frequency_encoding_golden():
    """sigma(1) = 510 * (1 / (1 + e^-1) - 0.5) = 510 * 0.231059 = 117.840;
    sigma(2) = 510 * (0.880797 - 0.5) = 194.207; sigma(0) = 0.
    Counts (both polarities) are [[2, 2, 0], [0, 0, 1]]."""
    f = E.frequency_encoding(GOLDEN, (2, 3))
    assert f.shape == (2, 3) and f.dtype == np.float32
    np.testing.assert_allclose(f, [[194.207, 194.207, 0.0], [0.0, 0.0, 117.840]], atol=1e-3)
    # only [0, 1000): one event at (0, 0)
    np.testing.assert_allclose(E.frequency_encoding(GOLDEN, (2, 3), 0, 1000), [[117.840, 0, 0], [0, 0, 0]], atol=1e-3)


def test_frequency_encoding_saturates():
    """sigma(n) -> 255: 1 - tanh(n/2) < 2^-25 from n = 19 (float32 rounds to 255.0); never above 255."""
    ev = events([(i, 0, 0, 1) for i in range(19)] + [(100, 1, 0, 1)] * 18)
    f = E.frequency_encoding(ev, (1, 3))
    assert f[0, 0] == np.float32(255.0)
    assert 254.99 < f[0, 1] < 255.0
    assert f[0, 2] == 0.0


def test_frequency_encoding_table_is_the_formula():
    """The 20-entry lookup equals eq. (4) in float32 for every count, also far past 19 (where both are 255.0),
    and equals 255 * tanh(n / 2), the same function (2 / (1 + e^-n) - 1 = tanh(n / 2))."""
    n = np.concatenate([np.arange(0, 2000), [10**6, 2**40]])
    table = ENC._SIGMOID_TABLE[np.minimum(n, ENC._SIGMOID_TABLE.size - 1)]
    formula = np.array([E.neurograsp_sigmoid(int(k)) for k in n], dtype=np.float32)
    np.testing.assert_array_equal(table, formula)
    np.testing.assert_array_equal(table, (255.0 * np.tanh(0.5 * n.astype(np.float64))).astype(np.float32))
    np.testing.assert_allclose(formula, sigma(n), rtol=1e-6)
    assert ENC._SIGMOID_TABLE.size == 20 and formula[18] < 255.0 == formula[19]


def test_to_uint8():
    """rint then clip: 117.84 -> 118, 194.21 -> 194, 254.6 -> 255, -3 -> 0, 300 -> 255."""
    out = E.to_uint8(np.array([117.84, 194.21, 254.6, -3.0, 300.0]))
    assert out.dtype == np.uint8 and out.tolist() == [118, 194, 255, 0, 255]
    assert E.to_uint8(E.frequency_encoding(GOLDEN, (2, 3))).tolist() == [[194, 194, 0], [0, 0, 118]]


def test_time_surface_golden():
    """tau = 1000 us, t_ref = 2000 (the last event).
    ON: (0,0) last ON at 0 -> e^-2 = 0.135335; (0,1) ON at 1000 -> e^-1 = 0.367879; (1,2) ON at 2000 -> 1.
    OFF: (0,0) OFF at 2000 -> 1; (0,1) OFF at 1000 -> 0.367879.
    merged: (0,0) latest at 2000 -> 1; (0,1) 1000 -> 0.367879; (1,2) -> 1; no event -> 0."""
    ts = E.time_surface(GOLDEN, (2, 3), tau_us=1000)
    assert ts.shape == (2, 2, 3) and ts.dtype == np.float32
    e1, e2 = math.exp(-1), math.exp(-2)
    np.testing.assert_allclose(ts[0], [[e2, e1, 0], [0, 0, 1]], rtol=1e-6)
    np.testing.assert_allclose(ts[1], [[1, e1, 0], [0, 0, 0]], rtol=1e-6)
    np.testing.assert_allclose(E.time_surface(GOLDEN, (2, 3), tau_us=1000, polarity="merged"), [[1, e1, 0], [0, 0, 1]], rtol=1e-6)
    # t_ref = 1500: events after 1500 are ignored; (0,0): ON at 0 -> e^-1.5; (0,1): 1000 -> e^-0.5
    m = E.time_surface(GOLDEN, (2, 3), t_ref=1500, tau_us=1000, polarity="merged")
    np.testing.assert_allclose(m, [[math.exp(-1.5), math.exp(-0.5), 0], [0, 0, 0]], rtol=1e-6)
    # t0 = 500 drops the event at 0: (0,0) has no ON event left in [500, 1500]
    m = E.time_surface(GOLDEN, (2, 3), t_ref=1500, tau_us=1000, polarity="merged", t0=500)
    np.testing.assert_allclose(m, [[0, math.exp(-0.5), 0], [0, 0, 0]], rtol=1e-6)


def test_voxel_grid_golden():
    """n_bins = 3 over [0, 2000] (first to last event): tau = 2 * t / 2000 = t / 1000.
    t = 0 -> bin 0; t = 1000 -> bin 1 (both (0,1) events, -1 + 1 = 0); t = 2000 -> bin 2 (the end:
    kept, not dropped).  Event at t = 500 added below: tau = 0.5 -> half to bin 0, half to bin 1."""
    v = E.voxel_grid(GOLDEN, (2, 3), n_bins=3)
    assert v.shape == (3, 2, 3) and v.dtype == np.float32
    assert v[0].tolist() == [[1, 0, 0], [0, 0, 0]]
    assert v[1].tolist() == [[0, 0, 0], [0, 0, 0]]
    assert v[2].tolist() == [[-1, 0, 0], [0, 0, 1]]
    ev = np.sort(np.concatenate([GOLDEN, events([(500, 2, 0, -1)])]), order="t", kind="stable")
    v = E.voxel_grid(ev, (2, 3), n_bins=3)
    assert v[0, 0, 2] == -0.5 and v[1, 0, 2] == -0.5 and v[2, 0, 2] == 0
    # polarity=False counts: (0,1) gets 2 events in bin 1
    assert E.voxel_grid(GOLDEN, (2, 3), n_bins=3, polarity=False)[1].tolist() == [[0, 2, 0], [0, 0, 0]]


def test_voxel_grid_explicit_window():
    """t0 = 0, t1 = 4000, n_bins = 5: tau = 4 * t / 4000 = t / 1000 (t1 itself would be bin 4).
    The event at 1000 goes to bin 1; 2000 to bin 2; the event at 0 to bin 0."""
    v = E.voxel_grid(GOLDEN, (2, 3), n_bins=5, t0=0, t1=4000)
    assert v[0, 0, 0] == 1 and v[1, 0, 1] == 0 and v[2, 0, 0] == -1 and v[2, 1, 2] == 1
    assert v[3:].sum() == 0 and v[4].sum() == 0
    # n_bins = 1, and a single event (b == a): everything in bin 0
    assert E.voxel_grid(GOLDEN, (2, 3), n_bins=1)[0].tolist() == E.count_frame(GOLDEN, (2, 3), polarity="signed").tolist()
    assert E.voxel_grid(GOLDEN[:1], (2, 3), n_bins=4)[0, 0, 0] == 1


def test_voxel_grid_end_time_rounding():
    """(b - a) * ((n_bins - 1) / (b - a)) rounds above n_bins - 1 for e.g. n_bins = 4 and b - a = 187
    (3 / 187 * 187 = 3.0000000000000004): the event at b must still land fully in the last bin."""
    for n_bins, span in ((4, 187), (4, 273), (7, 1000), (5, 3)):
        ev = events([(0, 0, 0, 1), (span, 1, 0, -1)])
        v = E.voxel_grid(ev, (1, 2), n_bins=n_bins)
        assert v[0, 0, 0] == 1 and v[-1, 0, 1] == -1 and np.count_nonzero(v) == 2


def test_windows_golden():
    """Events at 0, 50, 100 us, duration 50: [0,50), [50,100), [100,150) - the event at
    t_end = 100 is in the third window (a [0,50), [50,100) split loses it)."""
    ev = events([(0, 0, 0, 1), (50, 0, 0, 1), (100, 0, 0, -1)])
    ws = E.windows(ev, duration_us=50)
    assert [(w.t0, w.t1, w.events["t"].tolist()) for w in ws] == [(0, 50, [0]), (50, 100, [50]), (100, 150, [100])]
    # explicit t1 = 120: the last window is cut at 120; t1 = 100 excludes the event at 100
    assert [(w.t0, w.t1) for w in E.windows(ev, duration_us=50, t1=120)] == [(0, 50), (50, 100), (100, 120)]
    assert sum(len(w.events) for w in E.windows(ev, duration_us=50, t1=100)) == 2
    # empty windows are kept when t0 and t1 are given: [-100, -50), [-50, 0), [0, 50)
    assert [len(w.events) for w in E.windows(ev, duration_us=50, t0=-100, t1=50)] == [0, 0, 1]
    # overlap 25: starts every 25 us while the start <= 100
    assert [(w.t0, w.t1, len(w.events)) for w in E.windows(ev, duration_us=50, overlap_us=25)] == [
        (0, 50, 1), (25, 75, 1), (50, 100, 1), (75, 125, 1), (100, 150, 1)
    ]
    # by count: the last, partial window is kept; times are the events' span (last + 1)
    assert [(w.t0, w.t1, len(w.events)) for w in E.windows(ev, count=2)] == [(0, 51, 2), (100, 101, 1)]
    a, b, w = E.windows(ev, count=3)[0]  # tuple unpacking works
    assert (a, b, len(w)) == (0, 101, 3)
    assert E.windows(ev[:0], duration_us=10) == [] and E.windows(ev[:0], count=3) == []


def test_slice_time_is_a_view():
    s = E.slice_time(GOLDEN, 1000, 2000)
    assert s["t"].tolist() == [1000, 1000]
    assert np.shares_memory(s, GOLDEN)
    assert len(E.slice_time(GOLDEN, None, None)) == 5 and len(E.slice_time(GOLDEN, 5, 5)) == 0
    assert E.slice_time(GOLDEN, 1000, 2001, check=False)["t"].tolist() == [1000, 1000, 2000, 2000]


# ---------------------------------------------------------------- overflow, empty windows

def test_counts_do_not_overflow():
    """45000 events on one pixel: int16 (tonic's ToFrame) wraps to 45000 - 65536 = -20536; ours is exact."""
    n = 45_000
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.arange(n)
    ev["x"], ev["y"], ev["p"] = 3, 1, 1
    ev["p"][::3] = -1  # 15000 OFF, 30000 ON
    split = E.count_frame(ev, (2, 4))
    assert split[0, 1, 3] == 30_000 and split[1, 1, 3] == 15_000
    assert E.count_frame(ev, (2, 4), polarity="sum")[1, 3] == n
    assert E.count_frame(ev, (2, 4), polarity="signed")[1, 3] == 15_000
    assert E.frequency_encoding(ev, (2, 4))[1, 3] == np.float32(255.0)
    assert E.voxel_grid(ev, (2, 4), n_bins=2, polarity=False).sum() == n


@pytest.mark.parametrize(
    "encode, shape, dtype",
    [
        (lambda ev, **k: E.frequency_encoding(ev, (4, 5), **k), (4, 5), np.float32),
        (lambda ev, **k: E.count_frame(ev, (4, 5), **k), (2, 4, 5), np.int64),
        (lambda ev, **k: E.count_frame(ev, (4, 5), polarity="sum", **k), (4, 5), np.int64),
        (lambda ev, **k: E.count_frame(ev, (4, 5), polarity="signed", **k), (4, 5), np.int64),
        (lambda ev, **k: E.voxel_grid(ev, (4, 5), n_bins=3, **k), (3, 4, 5), np.float32),
        (lambda ev, **k: E.time_surface(ev, (4, 5), t0=k.get("t0")), (2, 4, 5), np.float32),
        (lambda ev, **k: E.time_surface(ev, (4, 5), polarity="merged", t0=k.get("t0")), (4, 5), np.float32),
    ],
)
def test_empty_windows_give_zero_frames(encode, shape, dtype):
    """No events at all, and a window that holds none, both give an all-zero frame of the usual shape."""
    ev = random_events(1, 50, (4, 5), 1000)
    for out in (encode(ev[:0]), encode(ev, t0=5000, t1=6000)):
        assert out.shape == shape and out.dtype == dtype
        assert not out.any()
    assert encode(ev).any()  # the same call on the events is not zero


# ---------------------------------------------------------------- properties

@SETTINGS
@given(streams(), window_strategy())
def test_slice_time_matches_a_mask(stream, window):
    ev, _ = stream
    t0, t1 = window
    assert np.array_equal(E.slice_time(ev, t0, t1), in_window(ev, t0, t1))


@SETTINGS
@given(streams(), window_strategy())
def test_frequency_encoding_is_the_formula_of_the_counts(stream, window):
    """sigma applied (in float64, written as in the paper) to count_frame(..., 'sum'); range [0, 255]."""
    ev, sensor = stream
    f = E.frequency_encoding(ev, sensor, *window)
    n = E.count_frame(ev, sensor, *window, polarity="sum")
    np.testing.assert_allclose(f, sigma(n), rtol=1e-6, atol=1e-4)
    assert f.min() >= 0 and f.max() <= 255
    assert np.array_equal(f == 0, n == 0)
    # monotone in the count: sorting pixels by count sorts their values
    order = np.argsort(n, axis=None, kind="stable")
    assert np.all(np.diff(f.ravel()[order]) >= 0)


@SETTINGS
@given(streams(), window_strategy())
def test_frequency_encoding_equals_the_plain_formula_pixel_by_pixel(stream, window):
    """The table-driven encoding equals frequency_encoding_reference, eq. (4) written plainly, to the last bit."""
    ev, sensor = stream
    fast = E.frequency_encoding(ev, sensor, *window)
    ref = E.frequency_encoding_reference(ev, sensor, *window)
    assert ref.dtype == fast.dtype == np.float32 and ref.shape == fast.shape == sensor
    np.testing.assert_array_equal(fast, ref)


def test_frequency_encoding_reference_golden_and_busy_pixel():
    """Counts [[2, 2, 0], [0, 0, 1]] give sigma 194.207, 194.207, 0 / 0, 0, 117.840; 25 events on one pixel give 255."""
    np.testing.assert_allclose(E.frequency_encoding_reference(GOLDEN, (2, 3)), [[194.207, 194.207, 0.0], [0.0, 0.0, 117.840]],
                               atol=1e-3)
    busy = events([(k, 1, 0, 1) for k in range(25)])
    assert E.frequency_encoding_reference(busy, (1, 2)).tolist() == [[0.0, 255.0]]
    with pytest.raises(ValueError, match=r"^ev\['x'\]"):
        E.frequency_encoding_reference(GOLDEN, (2, 2))


@SETTINGS
@given(st.lists(st.integers(0, 30), min_size=1, max_size=12))
def test_frequency_encoding_is_monotone_and_below_255(counts):
    """One pixel per count: values rise with the count; below 255 up to n = 18 (float32 gives 255.0 from 19)."""
    ev = events([(0, x, 0, 1) for x, c in enumerate(counts) for _ in range(c)])
    f = E.frequency_encoding(ev, (1, len(counts)))[0]
    c = np.array(counts)
    for i in range(len(c)):
        assert np.all(f[c > c[i]] >= f[i]) and np.all(f[c < c[i]] <= f[i])
        # strictly while float32 can tell the values apart (up to n = 17; 17, 18 round alike)
        assert np.all(f[(c > c[i]) & (c <= 17)] > f[i])
    assert np.all(f[c < 19] < 255)
    assert np.array_equal(f > 0, c > 0)


@SETTINGS
@given(streams(), window_strategy())
def test_count_frame_matches_add_at(stream, window):
    """Against np.add.at on (channel, y, x); totals equal the number of events in the window."""
    ev, (H, W) = stream
    sel = in_window(ev, *window)
    ref = np.zeros((2, H, W), dtype=np.int64)
    np.add.at(ref, ((sel["p"] < 0).astype(int), sel["y"], sel["x"]), 1)
    split = E.count_frame(ev, (H, W), *window)
    assert np.array_equal(split, ref)
    assert split.sum() == len(sel)
    assert np.array_equal(E.count_frame(ev, (H, W), *window, polarity="sum"), ref.sum(0))
    assert np.array_equal(E.count_frame(ev, (H, W), *window, polarity="signed"), ref[0] - ref[1])


def voxel_reference(ev, sensor, n_bins, t0, t1, polarity):
    """Event by event in plain Python: the definition, independent of the vectorised code."""
    H, W = sensor
    grid = np.zeros((n_bins, H, W))
    sel = in_window(ev, t0, t1)
    if len(sel) == 0:
        return grid
    a = sel["t"][0] if t0 is None else t0
    b = sel["t"][-1] if t1 is None else t1
    for t, x, y, p in sel.tolist():
        tau = (n_bins - 1) * (t - a) / (b - a) if b > a else 0.0
        k = min(int(math.floor(tau)), n_bins - 1)
        frac = tau - k
        v = p if polarity else 1
        grid[k, y, x] += v * (1 - frac)
        if frac > 0:
            grid[k + 1, y, x] += v * frac
    return grid


@SETTINGS
@given(streams(), window_strategy(), st.integers(1, 6), st.booleans())
def test_voxel_grid_against_reference(stream, window, n_bins, polarity):
    """Matches the per-event definition; sums to the polarity sum (or count); nothing dropped at t_end."""
    ev, sensor = stream
    v = E.voxel_grid(ev, sensor, n_bins, *window, polarity=polarity)
    np.testing.assert_allclose(v, voxel_reference(ev, sensor, n_bins, *window, polarity), atol=1e-5)
    sel = in_window(ev, *window)
    expected = int(sel["p"].astype(int).sum()) if polarity else len(sel)
    assert abs(float(v.sum(dtype=np.float64)) - expected) < 1e-4 * max(1, len(sel))
    if window[1] is None and len(sel) and sel["t"][-1] > sel["t"][0]:
        # the events at the last time land fully in the last bin (count grid: at least that many)
        last = sel[sel["t"] == sel["t"][-1]]
        w = E.voxel_grid(ev, sensor, n_bins, *window, polarity=False)
        for y, x in {(int(y), int(x)) for y, x in zip(last["y"], last["x"])}:
            assert w[-1, y, x] >= np.sum((last["y"] == y) & (last["x"] == x)) - 1e-5


@SETTINGS
@given(streams(), st.one_of(st.none(), st.integers(-10, 10_010)), st.sampled_from([1, 30, 5000]), st.sampled_from(["split", "merged"]))
def test_time_surface_against_reference(stream, t_ref, tau, polarity):
    """Latest event per pixel (and polarity) with t <= t_ref, decayed; zero where there is none."""
    ev, (H, W) = stream
    ts = E.time_surface(ev, (H, W), t_ref=t_ref, tau_us=tau, polarity=polarity)
    ref_t = (int(ev["t"][-1]) if len(ev) else 0) if t_ref is None else t_ref
    last = {}
    for t, x, y, p in ev.tolist():
        if t <= ref_t:
            key = (0 if p > 0 else 1, y, x) if polarity == "split" else (y, x)
            last[key] = max(last.get(key, t), t)
    ref = np.zeros((2, H, W) if polarity == "split" else (H, W))
    for key, t in last.items():
        ref[key] = math.exp(-(ref_t - t) / tau)
    np.testing.assert_allclose(ts, ref, rtol=1e-6, atol=1e-30)
    assert ts.min() >= 0 and ts.max() <= 1


@SETTINGS
@given(streams(), st.integers(1, 3000), st.one_of(st.none(), st.integers(-20, 100)))
def test_windows_by_duration_partition(stream, duration, t0):
    """Concatenated windows equal the events from t0 on (none lost or doubled); each is its slice."""
    ev, _ = stream
    ws = E.windows(ev, duration_us=duration, t0=t0)
    expected = in_window(ev, t0, None)
    got = np.concatenate([w.events for w in ws]) if ws else ev[:0]
    assert np.array_equal(got, expected)
    for k, w in enumerate(ws):
        assert w.t1 - w.t0 == duration
        assert np.array_equal(w.events, in_window(ev, w.t0, w.t1))
        if k:
            assert w.t0 == ws[k - 1].t1
    if ws:
        assert ws[-1].t0 <= ev["t"][-1] < ws[-1].t1  # the last event is in the last window


@SETTINGS
@given(streams(), st.integers(1, 40), window_strategy())
def test_windows_by_count_partition(stream, count, window):
    ev, _ = stream
    ws = E.windows(ev, count=count, t0=window[0], t1=window[1])
    expected = in_window(ev, *window)
    got = np.concatenate([w.events for w in ws]) if ws else ev[:0]
    assert np.array_equal(got, expected)
    assert [len(w.events) for w in ws[:-1]] == [count] * (len(ws) - 1)
    assert all(0 < len(w.events) <= count for w in ws)
    assert all(w.t0 == w.events["t"][0] and w.t1 == w.events["t"][-1] + 1 for w in ws)


@SETTINGS
@given(streams(), st.integers(0, 500), st.integers(100, 2000))
def test_windows_with_t1_cover_the_interval(stream, t0, length):
    """With t0 and t1: windows tile [t0, t1) exactly (the last one cut), empty ones included."""
    ev, _ = stream
    t1 = t0 + length
    ws = E.windows(ev, duration_us=300, t0=t0, t1=t1)
    assert ws[0].t0 == t0 and ws[-1].t1 == t1
    assert all(ws[k].t1 == ws[k + 1].t0 for k in range(len(ws) - 1))
    got = np.concatenate([w.events for w in ws])
    assert np.array_equal(got, in_window(ev, t0, t1))


# ---------------------------------------------------------------- the ends of the int64 time range

def _near(base, offsets, xs=None):
    """Events at base + offsets (sorted), on pixels xs of a 1 x 4 sensor, alternating polarity."""
    xs = [k % 4 for k in range(len(offsets))] if xs is None else xs
    return events([(base + o, x, 0, 1 if k % 2 == 0 else -1) for k, (o, x) in enumerate(zip(offsets, xs))])


def test_windows_near_the_int64_limits_do_not_wrap():
    """Windows whose ends pass 2^63 - 1 (or start at -2^63) are exact Python ints; nothing wraps
    to a negative time, no event is lost or doubled, each window is its half-open slice."""
    ev = _near(INT64_MAX - 100, [0, 10, 50, 99, 100])  # the last event at 2^63 - 1 itself
    ws = E.windows(ev, duration_us=30)
    assert [(w.t0 - (INT64_MAX - 100), w.t1 - (INT64_MAX - 100), len(w.events)) for w in ws] == [
        (0, 30, 2), (30, 60, 1), (60, 90, 0), (90, 120, 2)]
    assert ws[-1].t1 == INT64_MAX + 20 and isinstance(ws[-1].t1, int)
    assert np.array_equal(np.concatenate([w.events for w in ws]), ev)
    ws = E.windows(ev, duration_us=2**62, overlap_us=2**62 - 7)  # stride 7 near the top, huge ends
    assert all(w.t1 - w.t0 == 2**62 for w in ws) and ws[-1].events["t"][-1] == INT64_MAX
    ws = E.windows(ev, duration_us=40, t0=INT64_MAX - 100, t1=INT64_MAX)  # t1 excludes the event at the limit
    assert [len(w.events) for w in ws] == [2, 1, 1] and ws[-1].t1 == INT64_MAX
    low = _near(INT64_MIN, [0, 1, 5, 40])
    ws = E.windows(low, duration_us=INT64_MAX)  # the longest window: [-2^63, -1)
    assert [(w.t0, w.t1, len(w.events)) for w in ws] == [(INT64_MIN, -1, 4)]
    both = events([(INT64_MIN, 0, 0, 1), (INT64_MAX, 1, 0, -1)])  # a span of 2^64 - 1 us
    ws = E.windows(both, duration_us=INT64_MAX)
    assert [(w.t0, w.t1, len(w.events)) for w in ws] == [
        (INT64_MIN, -1, 1), (-1, INT64_MAX - 1, 0), (INT64_MAX - 1, 2**64 - 3, 1)]
    assert [len(w.events) for w in E.windows(both, count=1)] == [1, 1]
    assert E.windows(both, count=1)[-1].t1 == 2**63


def test_time_surface_near_the_int64_limits():
    """t_ref - t_last is taken exactly: an event 2^64 - 2 us before t_ref has decayed to 0 (int64
    subtraction wrapped it to +2 us, i.e. e^(+2/tau), above 1); t_ref = 2^63 - 1 works, and an event
    at -2^63 itself counts."""
    both = events([(INT64_MIN + 1, 0, 0, 1), (INT64_MAX - 1, 1, 0, 1)])
    ts = E.time_surface(both, (1, 3), t_ref=INT64_MAX - 1, tau_us=1000, polarity="merged")
    assert ts.tolist() == [[0.0, 1.0, 0.0]]
    ts = E.time_surface(both, (1, 3), t_ref=INT64_MAX, tau_us=1000, polarity="merged")
    np.testing.assert_allclose(ts, [[0.0, math.exp(-1 / 1000), 0.0]], rtol=1e-6)
    at_min = events([(INT64_MIN, 2, 0, -1)])
    ts = E.time_surface(at_min, (1, 3), tau_us=1000)
    assert ts[1].tolist() == [[0.0, 0.0, 1.0]] and not ts[0].any()
    ts = E.time_surface(at_min, (1, 3), t_ref=INT64_MIN + 1000, tau_us=1000, polarity="merged")
    np.testing.assert_allclose(ts, [[0.0, 0.0, math.exp(-1)]], rtol=1e-6)
    huge_tau = E.time_surface(both, (1, 3), t_ref=INT64_MAX, tau_us=2.0**64, polarity="merged")
    assert 0.3 < huge_tau[0, 0] < 0.4 and huge_tau[0, 1] == pytest.approx(1.0)  # e^-(2^64 - 2) / 2^64 ~ e^-1


def test_voxel_grid_near_the_int64_limits():
    """t - a is taken exactly: events spanning 2^64 - 1 us from t0 = -2^63 land in the first and last bins
    (int64 wrap put the last one at a negative time, out of the grid)."""
    both = events([(INT64_MIN, 0, 0, 1), (0, 1, 0, 1), (INT64_MAX, 2, 0, -1)])
    v = E.voxel_grid(both, (1, 3), n_bins=3)
    assert v[:, 0, :].tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    v = E.voxel_grid(both, (1, 3), n_bins=3, t0=INT64_MIN, t1=INT64_MAX)  # t1 leaves the last event out
    assert v.sum() == 2 and v[0, 0, 0] == 1 and v[1, 0, 1] == pytest.approx(1.0)
    top = _near(INT64_MAX - 4, [0, 2, 4])
    v = E.voxel_grid(top, (1, 4), n_bins=3, t0=INT64_MAX - 4)
    assert v[:, 0, :3].tolist() == [[1, 0, 0], [0, -1, 0], [0, 0, 1]]


@pytest.mark.parametrize("call", [
    lambda: E.slice_time(GOLDEN, 2**63, None),
    lambda: E.slice_time(GOLDEN, None, -(2**63) - 1),
    lambda: E.windows(GOLDEN, duration_us=10, t0=-(2**70)),
    lambda: E.count_frame(GOLDEN, (2, 3), t1=2**64),
    lambda: E.time_surface(GOLDEN, (2, 3), t_ref=2**63),
    lambda: E.voxel_grid(GOLDEN, (2, 3), t0=float(2**64)),
    lambda: E.windows(GOLDEN, duration_us=2**63),
])
def test_times_outside_int64_are_refused(call):
    """Event times are int64 microseconds: a time argument outside [-2^63, 2^63 - 1] is a clear ValueError
    naming it (numpy raised OverflowError or compared it as a float)."""
    with pytest.raises(ValueError, match=r"^(t0|t1|t_ref|duration_us): "):
        call()


def test_too_many_windows_are_refused_at_once():
    """duration_us=1 over a 20-minute recording asks for 1.2e9 windows (minutes of work and hundreds of GB
    of Window tuples): a ValueError naming duration_us and MAX_WINDOWS, before anything is made."""
    long = events([(0, 0, 0, 1), (1_200_000_000, 1, 0, -1)])
    with pytest.raises(ValueError, match=r"^duration_us = 1 .* 1200000001 windows, more than MAX_WINDOWS = 1,000,000"):
        E.windows(long, duration_us=1)
    with pytest.raises(ValueError, match=r"^duration_us = 1 .*MAX_WINDOWS"):
        E.windows(GOLDEN, duration_us=1, t0=0, t1=10**12)  # empty windows count too
    with pytest.raises(ValueError, match=r"^duration_us = 10 \(stride 1\)"):
        E.windows(long, duration_us=10, overlap_us=9)
    many = np.zeros(E.MAX_WINDOWS + 1, EVENT_DTYPE)
    many["p"] = 1
    with pytest.raises(ValueError, match=r"^count = 1 over 1000001 events .*MAX_WINDOWS"):
        E.windows(many, count=1)


def test_the_window_limit_is_inclusive(monkeypatch):
    """Exactly MAX_WINDOWS windows are made, one more is refused (the limit lowered to 10 for the test)."""
    from course_lib.events import slicing

    monkeypatch.setattr(slicing, "MAX_WINDOWS", 10)
    ten = events([(0, 0, 0, 1), (9, 0, 0, 1)])
    ws = E.windows(ten, duration_us=1)
    assert len(ws) == 10 and ws[-1].t0 == 9 and len(ws[-1].events) == 1
    assert len(E.windows(ten, duration_us=1, t0=0, t1=10)) == 10 and len(E.windows(events([(0, 0, 0, 1)] * 10), count=1)) == 10
    for call in (lambda: E.windows(ten, duration_us=1, t1=11, t0=0), lambda: E.windows(events([(0, 0, 0, 1)] * 11), count=1),
                 lambda: E.windows(events([(0, 0, 0, 1), (10, 0, 0, 1)]), duration_us=1)):
        with pytest.raises(ValueError, match=r"11 windows, more than MAX_WINDOWS = 10"):
            call()


@pytest.mark.parametrize("encode", [E.count_frame, E.frequency_encoding, E.frequency_encoding_reference,
                                    E.time_surface, E.voxel_grid])
def test_huge_sensors_are_refused_at_once(encode):
    """A 100,000 x 100,000 sensor would ask for 80 GB a frame: ValueError naming sensor_size and the limit 4096."""
    with pytest.raises(ValueError, match=r"^sensor_size: .*1\.\.4096"):
        encode(GOLDEN, (100_000, 100_000))
    with pytest.raises(ValueError, match=r"^sensor_size"):
        E.to_tonic_sensor_size((260, 5000))
    with pytest.raises(ValueError, match=r"^sensor_size"):
        E.from_tonic_sensor_size((100_000, 260, 2))


# ---------------------------------------------------------------- tonic layout

TONIC_LAYOUT = [("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "|b1")]
"""tonic 1.7.0, tonic/io.py: events_struct = [("x", int16), ("y", int16), ("t", int64), ("p", bool)]."""


@SETTINGS
@given(streams())
def test_tonic_round_trip(stream):
    ev, sensor = stream
    tn = E.to_tonic(ev)
    assert tn.dtype.descr == TONIC_LAYOUT
    assert np.array_equal(tn["p"], ev["p"] > 0) and np.array_equal(tn["t"], ev["t"])
    assert np.array_equal(E.from_tonic(tn), ev)
    assert E.from_tonic_sensor_size(E.to_tonic_sensor_size(sensor)) == sensor


def test_from_tonic_polarity_conventions():
    """bool True/False, ints 1/0 and ints +1/-1 all read as +1/-1; x, y, t of any integer type."""
    want = events([(5, 1, 2, 1), (6, 3, 4, -1)])
    for ptype, pvals in ((bool, [True, False]), ("<i8", [1, 0]), ("<i4", [1, -1])):
        arr = np.array([(1, 2, 5, pvals[0]), (3, 4, 6, pvals[1])], dtype=[("x", "<i8"), ("y", "<i8"), ("t", "<u8"), ("p", ptype)])
        assert np.array_equal(E.from_tonic(arr), want)
    assert E.to_tonic_sensor_size((260, 346)) == (346, 260, 2)
    assert E.from_tonic_sensor_size((346, 260, 2)) == (260, 346)


# ---------------------------------------------------------------- bad input

UNSORTED = events([(0, 0, 0, 1), (5, 0, 0, 1), (3, 0, 0, 1)])
BAD_P = events([(0, 0, 0, 1), (1, 0, 0, 1)])
BAD_P["p"][1] = 0
FLOAT_T = np.array([(1, 2, 0.5, True)], dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<f8"), ("p", "?")])
MIXED_P = np.array([(1, 2, 0, 0), (1, 2, 1, -1)], dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i8")])
BIG_X = events([(0, 40000, 0, 1)])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: E.check_events(np.zeros(3)), r"^ev: .*structured"),
        (lambda: E.check_events(np.zeros(3, [("t", "<i8"), ("x", "<u2"), ("y", "<u2")])), r"^ev: expected dtype EVENT_DTYPE"),
        (lambda: E.check_events(np.zeros(3, [("t", "<f8"), ("x", "<u2"), ("y", "<u2"), ("p", "i1")])), r"^ev: expected dtype EVENT_DTYPE"),
        (lambda: E.check_events(np.zeros((2, 2), EVENT_DTYPE)), r"^ev: expected a 1-D"),
        (lambda: E.check_events(UNSORTED, name="stream"), r"^stream: not sorted by t: stream\['t'\]\[2\] = 3"),
        (lambda: E.check_events(BAD_P), r"^ev\['p'\]\[1\] = 0"),
        (lambda: E.check_events(GOLDEN, (2, 2)), r"^ev\['x'\]\[4\] = 2 is outside the sensor"),
        (lambda: E.check_events(GOLDEN, (1, 3)), r"^ev\['y'\]\[4\] = 1 is outside the sensor"),
        (lambda: E.frequency_encoding(GOLDEN, (346, 260, 2)), r"^sensor_size: .*from_tonic_sensor_size"),
        (lambda: E.frequency_encoding(GOLDEN, (0, 3)), r"^sensor_size"),
        (lambda: E.frequency_encoding(GOLDEN, (2.5, 3)), r"^sensor_size"),
        (lambda: E.frequency_encoding(UNSORTED, (2, 3)), r"^ev: not sorted"),
        (lambda: E.frequency_encoding(GOLDEN, (2, 3), t0=10, t1=5), r"^t1: must be >= t0"),
        (lambda: E.frequency_encoding(GOLDEN, (2, 3), t0=1.5), r"^t0: expected whole microseconds"),
        (lambda: E.frequency_encoding(GOLDEN, (2, 3), t1="end"), r"^t1: expected whole microseconds"),
        (lambda: E.count_frame(GOLDEN, (2, 3), polarity="on"), r"^polarity"),
        (lambda: E.count_frame(BAD_P, (2, 3)), r"^ev\['p'\]\[1\]"),
        (lambda: E.time_surface(GOLDEN, (2, 3), tau_us=0), r"^tau_us"),
        (lambda: E.time_surface(GOLDEN, (2, 3), polarity="sum"), r"^polarity"),
        (lambda: E.time_surface(GOLDEN, (2, 3), t_ref=float("nan")), r"^t_ref"),
        (lambda: E.time_surface(GOLDEN, (1, 3)), r"^ev\['y'\]"),
        (lambda: E.time_surface(GOLDEN, (2, 3), t_ref=5, t0=10), r"^t_ref: must be >= t0"),
        (lambda: E.voxel_grid(GOLDEN, (2, 3), n_bins=0), r"^n_bins"),
        (lambda: E.voxel_grid(GOLDEN, (2, 3), polarity="split"), r"^polarity"),
        (lambda: E.voxel_grid(GOLDEN, (2, 2)), r"^ev\['x'\]"),
        (lambda: E.slice_time(UNSORTED, 0, 4), r"^ev: not sorted"),
        (lambda: E.slice_time(GOLDEN, 4, 0), r"^t1: must be >= t0"),
        (lambda: E.slice_time(np.zeros(3), 0, 1, check=False), r"^ev: expected"),
        (lambda: E.windows(GOLDEN), r"^duration_us, count: give exactly one"),
        (lambda: E.windows(GOLDEN, duration_us=10, count=2), r"^duration_us, count"),
        (lambda: E.windows(GOLDEN, duration_us=0), r"^duration_us"),
        (lambda: E.windows(GOLDEN, count=-1), r"^count"),
        (lambda: E.windows(GOLDEN, duration_us=10, overlap_us=10), r"^overlap_us"),
        (lambda: E.windows(GOLDEN, count=2, overlap_us=1), r"^overlap_us"),
        (lambda: E.windows(UNSORTED, count=2), r"^ev: not sorted"),
        (lambda: E.to_tonic(BIG_X), r"^ev\['x'\]\[0\] = 40000 does not fit"),
        (lambda: E.from_tonic(FLOAT_T), r"^arr\['t'\]: expected integers"),
        (lambda: E.from_tonic(MIXED_P), r"^arr\['p'\]\[1\] = -1 mixes"),
        (lambda: E.from_tonic(np.zeros(2, [("x", "<i2"), ("y", "<i2"), ("t", "<i8")])), r"^arr: expected a structured array"),
        (lambda: E.from_tonic(np.array([(-1, 0, 0, True)], dtype=TONIC_LAYOUT)), r"^arr\['x'\]\[0\] = -1"),
        (lambda: E.from_tonic(np.array([(0, 0, 5, True), (0, 0, 4, True)], dtype=TONIC_LAYOUT)), r"^arr: not sorted"),
        (lambda: E.from_tonic_sensor_size((260, 346)), r"^sensor_size: expected tonic's"),
        (lambda: E.from_tonic_sensor_size((346, 260, 3)), r"^sensor_size"),
        (lambda: E.to_tonic_sensor_size((346, 260, 2)), r"^sensor_size"),
        (lambda: E.to_uint8(np.array([np.nan])), r"^frame: contains NaN"),
    ],
)
def test_bad_input_raises_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_check_events_passes_good_input_through():
    """The same object back (no copy), with or without a sensor size; an empty array is fine."""
    assert E.check_events(GOLDEN, (2, 3)) is GOLDEN
    assert E.check_events(GOLDEN) is GOLDEN
    assert len(E.check_events(GOLDEN[:0], (1, 1))) == 0


def test_check_events_finds_errors_past_the_first_chunk():
    """The checks and the encodings run chunk by chunk (65536 events): a fault near the end, or across
    a chunk border, is still found, by every encoding."""
    chunk = ENC._CHUNK
    n = 3 * chunk + 7
    ev = random_events(3, n, (10, 10), 10**9)
    bad = ev.copy()
    bad["t"][chunk] = bad["t"][chunk - 1] - 1  # earlier than its predecessor, in the next chunk
    with pytest.raises(ValueError, match=rf"ev\['t'\]\[{chunk}\]"):
        E.check_events(bad)
    bad = ev.copy()
    bad["y"][n - 1] = 10
    with pytest.raises(ValueError, match=rf"ev\['y'\]\[{n - 1}\] = 10"):
        E.check_events(bad, (10, 10))
    bad = ev.copy()
    bad["p"][2 * chunk + 1] = 2
    for encode in (E.count_frame, E.frequency_encoding, E.time_surface, E.voxel_grid):
        with pytest.raises(ValueError, match=rf"ev\['p'\]\[{2 * chunk + 1}\] = 2"):
            encode(bad, (10, 10))
    # a window that leaves the bad event out still checks the whole stream
    with pytest.raises(ValueError, match=rf"ev\['p'\]\[{2 * chunk + 1}\]"):
        E.count_frame(bad, (10, 10), t0=0, t1=int(bad["t"][10]))
    # and the long stream itself passes, with counts equal to a reference
    ref = np.zeros((10, 10), np.int64)
    np.add.at(ref, (ev["y"], ev["x"]), 1)
    assert np.array_equal(E.count_frame(ev, (10, 10), polarity="sum"), ref)


def test_as_events_converts_and_checks_by_the_one_rule():
    """eventtypes.as_events converts other integer layouts to EVENT_DTYPE; the order and polarity rule is
    checks.check_events', with its message (the first offending event by index)."""
    from course_lib.checks import check_events
    from course_lib.eventtypes import as_events

    other = np.array([(0, 1, 2, 1), (5, 3, 4, -1)], dtype=[("t", "<i4"), ("x", "<i8"), ("y", "<i8"), ("p", "<i4")])
    out = as_events(other)
    assert out.dtype == EVENT_DTYPE and out.tolist() == [(0, 1, 2, 1), (5, 3, 4, -1)]
    assert as_events(GOLDEN) is GOLDEN
    for bad in (UNSORTED, BAD_P):
        with pytest.raises(ValueError) as rule:
            check_events(bad, "stream")
        with pytest.raises(ValueError) as ours:
            as_events(bad, "stream")
        assert str(ours.value) == str(rule.value) and str(ours.value).startswith("stream")
    assert as_events(UNSORTED, check_sorted=False) is UNSORTED
    with pytest.raises(ValueError, match=r"^ev\['p'\]\[1\] = 0"):
        as_events(BAD_P, check_sorted=False)


# ------------------------------------------- from the mutation run (issue 9, section 4b)
# Each test below pins down a behaviour a surviving mutant of course_lib/events/ changed.
# The 49 survivors left are equivalent (same output for every valid input):
# * OFF offset `idx -= HW * (p < 0)` (negative indices wrap to the same slot in ufunc.at and in
#   fancy assignment) and `p <= 0` / `p < 1` for `p < 0` (p is only -1 or +1); `frac / p` for `frac * p`;
#   `p >= 0` for `p > 0` in to_tonic (same reason);
# * dtype=None where numpy infers the same dtype (int64 for INT64_MIN and arange, float64 for zeros and
#   astype), casting="unsafe" dropped where the cast is safe anyway (uint16 into intp), `split=None` or
#   `check=None` (falsy like False), allow_none=None, side="left" dropped (the default), check_events
#   without "ev" (the default name), counts in float64 in the reference (exact below 2^53);
# * _duration_windows: a changed test of which path to take (the int64 path and the exact Python-int
#   path give the same windows); time_surface's `k + i0` buffer (i0 is always 0 when t[i0] == -2^63);
# * voxel_grid: a bigger spare bin, `a = b = 1` or `scale = 1.0` where every t - a is 0, and the clip
#   of tau to n_bins - 1 removed or loosened (tau exceeds it by a few ulps at most: invisible in float32);
# * from_tonic: np.asarray on an ndarray (returns it), 2 * p - 1 in float64 (exact, stored as int8);
#   to_uint8's isnan test on integer dtypes (all False).

TONIC_INT_P = [("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i2")]


def test_time_surface_default_tau_and_inclusive_t_ref():
    """The default tau is 50 000 µs: an event 50 000 µs before t_ref decays to exp(-1) = 0.36788 exactly
    (in float32).  t_ref is inclusive and nothing after it counts: with events at 0 and 1 on one pixel
    and t_ref = 0 the pixel is exp(0) = 1 (the event at 1 is ignored).  t_ref == t0 is allowed."""
    ev = events([(0, 0, 0, 1), (1, 0, 0, 1)])
    assert E.time_surface(ev[:1], (1, 1), t_ref=50_000, polarity="merged")[0, 0] == np.float32(math.exp(-1))
    assert E.time_surface(ev, (1, 1), t_ref=0, polarity="merged")[0, 0] == 1.0
    assert E.time_surface(ev, (1, 1), t_ref=1, t0=1, polarity="merged")[0, 0] == 1.0
    assert E.time_surface(ev, (1, 1), t_ref=0, t0=0, polarity="merged")[0, 0] == 1.0


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: E.time_surface(GOLDEN, (2, 3), tau_us="slow"), r"^tau_us"),
        (lambda: E.time_surface(GOLDEN, (2, 3), t0=1.5), r"^t0: expected whole microseconds"),
        (lambda: E.windows(GOLDEN, duration_us=10, overlap_us=1.5), r"^overlap_us: expected whole"),
        (lambda: E.windows(GOLDEN, duration_us=10, overlap_us=None), r"^overlap_us: expected whole"),
        (lambda: E.slice_time(np.zeros(3), 0, 1, check=False), r"^ev: expected .* got float64$"),
        (lambda: E.slice_time([1, 2], 0, 1, check=False), r"^ev: expected .* got <class 'list'>$"),
        (lambda: E.to_uint8(np.array([1 + 2j])), r"^frame: expected a real numeric array, got dtype complex128"),
        (lambda: E.to_uint8(np.array(["a"])), r"^frame: expected a real numeric array"),
        (lambda: E.to_uint8(np.array([np.nan], dtype=np.float32)), r"^frame: contains NaN"),
        (lambda: E.from_tonic(np.zeros((2, 2), TONIC_LAYOUT)), r"^arr: expected a 1-D event array, got shape \(2, 2\)"),
        (lambda: E.from_tonic(np.zeros(2, [("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<f4")])),
         r"^arr\['p'\]: expected bool or integer polarities, got float32"),
        (lambda: E.from_tonic(np.array([(0, 0, 0, 0), (0, 0, 1, 1), (0, 0, 2, 5)], TONIC_INT_P)),
         r"^arr\['p'\]\[2\] = 5 is not a polarity"),
        (lambda: E.from_tonic(np.array([(0, 0, 0, 1), (0, 0, 1, 7), (0, 0, 2, -1)], TONIC_INT_P)),
         r"^arr\['p'\]\[1\] = 7 is not a polarity"),
        (lambda: E.from_tonic(np.array([(65536, 0, 0, True)], [("x", "<i4"), ("y", "<i2"), ("t", "<i8"), ("p", "?")])),
         r"^arr\['x'\]\[0\] = 65536 is outside \[0, 65535\]"),
        (lambda: E.from_tonic_sensor_size(5), r"^sensor_size: expected tonic's \(W, H, P\), got 5"),
        (lambda: E.from_tonic_sensor_size((346.0, 260, 2)), r"^sensor_size: expected tonic's \(W, H, P\), three"),
        (lambda: E.to_tonic(events([(0, 32768, 0, 1)])), r"^ev\['x'\]\[0\] = 32768 does not fit"),
        (lambda: E.to_tonic(events([(0, 32767, 0, 1), (1, 40000, 0, 1)])), r"^ev\['x'\]\[1\] = 40000 does not fit"),
    ],
)
def test_bad_input_messages_name_the_argument_and_the_value(call, match):
    """The argument, and where it applies the first offending index and value, in the message."""
    with pytest.raises(ValueError, match=match):
        call()



def test_check_time_converts_whole_floats():
    """A whole float is a time (1000.0 -> 1000, -0.0 -> 0); one below -2^63 is refused like an int."""
    assert check_time(1000.0, "t0") == 1000 and type(check_time(1000.0, "t0")) is int
    assert check_time(-0.0, "t0") == 0
    with pytest.raises(ValueError, match=r"^t0"):
        check_time(-(2.0**64), "t0")
    with pytest.raises(ValueError, match=r"^t0: expected whole"):
        check_time(float("inf"), "t0")


def test_tonic_limits_are_inclusive():
    """to_tonic: x = 32767 (int16's max) fits, 32768 does not (above).  from_tonic: x, y up to 65535 pass,
    and t is not held to [0, 65535] (70 000 µs is a time); p = 1 alone (P = 1 sensors) passes."""
    assert E.to_tonic(events([(0, 32767, 32767, 1)]))[["x", "y"]].tolist() == [(32767, 32767)]
    big = np.array([(65535, 65535, 70_000, True)], [("x", "<i4"), ("y", "<i4"), ("t", "<i8"), ("p", "?")])
    assert E.from_tonic(big).tolist() == [(70_000, 65535, 65535, 1)]
    assert E.from_tonic_sensor_size((346, 260, 1)) == (260, 346)


def test_from_tonic_accepts_array_likes():
    """Anything np.asarray turns into a structured array is accepted (here an object with __array__)."""

    class Wrapped:
        def __init__(self, a):
            self.a = a

        def __array__(self, dtype=None, copy=None):
            return self.a

    arr = np.array([(3, 4, 10, True), (1, 2, 20, False)], TONIC_LAYOUT)
    assert E.from_tonic(Wrapped(arr)).tolist() == [(10, 3, 4, 1), (20, 1, 2, -1)]


def test_voxel_grid_default_has_five_bins():
    assert E.voxel_grid(GOLDEN, (2, 3)).shape == (5, 2, 3)


def test_counts_on_a_sensor_wider_than_uint16_pixels():
    """y * W + x is taken in intp: on a 300 x 300 sensor pixel (299, 299) has flat index 89 999 > 65 535,
    which uint16 arithmetic would wrap to 24 463 (pixel (81, 163))."""
    ev = events([(0, 299, 299, 1), (1, 0, 299, -1)])
    frame = E.count_frame(ev, (300, 300), polarity="sum")
    assert frame[299, 299] == 1 and frame[299, 0] == 1 and frame.sum() == 2
    ts = E.time_surface(ev, (300, 300), t_ref=1, tau_us=1, polarity="merged")
    assert ts[299, 0] == 1.0 and ts[299, 299] == np.float32(math.exp(-1)) and np.count_nonzero(ts) == 2


def test_one_window_ending_past_int64_max():
    """A single duration window whose end passes 2^63 - 1 keeps its exact Python-int end (no wrap)."""
    T = INT64_MAX - 10
    ws = E.windows(events([(T, 0, 0, 1)]), duration_us=100)
    assert [(w.t0, w.t1, len(w.events)) for w in ws] == [(T, T + 100, 1)]


def test_windows_empty_stream_with_t0_only():
    """An empty stream with only t0 given makes no windows (nothing to hold)."""
    assert E.windows(GOLDEN[:0], duration_us=10, t0=5) == []


def test_window_limit_messages_and_count_after_t0():
    """The refusal names the span: events at 0 and 1 000 000 with 1 µs windows ask for 1 000 001 windows
    over [0, 1000001).  By count, the limit is on the events of [t0, t1) only: 500 002 events at
    t = 0..500 001 with t0 = 500 000 leave two events (two windows, not a refusal); 1 000 002 events
    with t0 = 1 leave 1 000 001 (refused, and the message says so)."""
    ev = events([(0, 0, 0, 1), (1_000_000, 0, 0, 1)])
    with pytest.raises(ValueError, match=r"^duration_us = 1 \(stride 1\) over \[0, 1000001\) gives 1000001 windows, "
                                         r"more than MAX_WINDOWS = 1,000,000; use longer windows or a shorter span"):
        E.windows(ev, duration_us=1)
    long = np.zeros(1_000_002, EVENT_DTYPE)
    long["t"] = np.arange(long.size)
    long["p"] = 1
    ws = E.windows(long[:500_002], count=1, t0=500_000)
    assert [(w.t0, w.t1) for w in ws] == [(500_000, 500_001), (500_001, 500_002)]
    with pytest.raises(ValueError, match=r"^count = 1 over 1000001 events gives 1000001 windows"):
        E.windows(long, count=1, t0=1)
