"""Tests of course_lib.dvs: the DVS pixel model, its noise sources and upsample."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from course_lib.dvs import PRESETS, DVSEmulator, lin_log, upsample
from course_lib.eventtypes import EVENT_DTYPE, as_events


def _ramp_frames(i0, dlog, n_frames, dt_us, shape=(1, 1)):
    """Frames whose log intensity rises by ``dlog`` linearly over the sequence (exact: I = i0 * exp(...))."""
    t = np.arange(n_frames, dtype=np.int64) * dt_us
    frac = t / t[-1]
    frames = i0 * np.exp(dlog * frac)[:, None, None] * np.ones((1,) + shape)
    return frames, t


def _moving_pattern(n_frames=40, shape=(16, 20), dt_us=1000, speed_px_s=400.0, seed=0):
    """A smooth random pattern sliding right, frames (T, H, W) float in 10..250 DN."""
    rng = np.random.default_rng(seed)
    h, w = shape
    k = rng.uniform(0.1, 0.6, (6, 2))
    ph = rng.uniform(0, 2 * np.pi, 6)
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    t = np.arange(n_frames, dtype=np.int64) * dt_us
    frames = []
    for ti in t:
        u = xx - speed_px_s * ti * 1e-6
        v = sum(np.sin(k[j, 0] * u + k[j, 1] * yy + ph[j]) for j in range(6)) / 6
        frames.append(130 + 120 * v)
    return np.clip(np.array(frames), 10, 250), t


# ----------------------------------------------------------------- the pixel model
@settings(max_examples=40, deadline=None)
@given(c=st.floats(0.05, 0.5), dlog=st.floats(0.1, 3.0), n_frames=st.integers(2, 60),
       dt_us=st.integers(50, 5000), i0=st.floats(25.0, 200.0), falling=st.booleans())
def test_single_pixel_ramp_gives_floor_count_at_analytic_times(c, dlog, n_frames, dt_us, i0, falling):
    """A pixel whose log intensity moves by D linearly in time crosses its threshold C floor(|D|/C) times.

    With sigma_thres = 0 and the memorised level starting at the first
    frame's log intensity, the k-th crossing is where D * t / T = k * C, so
    t_k = k * C / |D| * T exactly (ESIM-style interpolation is exact on a log-linear
    ramp); timestamps are rounded to the microsecond, hence +-1 us.
    """
    ratio = dlog / c
    assume(1e-6 < ratio - math.floor(ratio) < 1 - 1e-6)  # stay off the floor() boundaries of float rounding
    d = -dlog if falling else dlog
    frames, t = _ramp_frames(i0 if not falling else i0 * math.exp(dlog), d, n_frames, dt_us)
    emu = DVSEmulator(pos_thres=c, neg_thres=c, sigma_thres=0.0)
    ev = emu.emulate(frames, t)
    n = math.floor(ratio)
    assert len(ev) == n
    assert np.all(ev["p"] == (-1 if falling else 1))
    expected = np.arange(1, n + 1) * c / dlog * t[-1]
    np.testing.assert_allclose(ev["t"], expected, atol=1.0)


def test_ramp_golden_values():
    """Golden, by hand: the log signal goes 0 -> +0.5 -> -0.05 at 0, 1000, 2000 us, C = 0.2.

    Up: floor(0.5 / 0.2) = 2 ON events where the signal is 0.2 and 0.4, at 400 and 800 us; the
    level is then 0.4.  Down (0.55 in 1000 us): OFF crossings where the signal is 0.2 and 0.0,
    at 1000 + 0.3 / 0.55 * 1000 = 1545.45 -> 1545 us and 1000 + 0.5 / 0.55 * 1000 = 1909.09 -> 1909 us.
    """
    emu = DVSEmulator(sigma_thres=0.0)
    frames = 100.0 * np.exp(np.array([0.0, 0.5, -0.05]))[:, None, None]
    ev = emu.emulate(frames, np.array([0, 1000, 2000]))
    assert ev["t"].tolist() == [400, 800, 1545, 1909]
    assert ev["p"].tolist() == [1, 1, -1, -1]


def test_static_scene_gives_no_events_with_noise_off():
    frames, t = _moving_pattern(n_frames=2)
    static = np.repeat(frames[:1], 50, axis=0)
    emu = DVSEmulator(sigma_thres=0.05, cutoff_hz=200.0)
    assert len(emu.emulate(static, np.arange(50) * 1000)) == 0
    # and the same emulator does fire once the scene moves (the test can fail)
    moving, t2 = _moving_pattern(n_frames=20)
    assert len(emu.emulate(moving, 100_000 + t2)) > 0


def test_output_dtype_sorted_polarity_and_positions():
    frames, t = _moving_pattern()
    ev = DVSEmulator.from_preset("noisy", seed=3).emulate(frames, t)
    assert ev.dtype == EVENT_DTYPE and len(ev) > 100
    as_events(ev)  # sorted, p in {-1, +1}
    assert set(np.unique(ev["p"]).tolist()) == {-1, 1}
    assert ev["x"].max() < 20 and ev["y"].max() < 16
    assert ev["t"].min() >= t[0] and ev["t"].max() <= t[-1]


def test_tie_order_is_t_then_y_then_x():
    """A uniform step fires every pixel at the same microsecond: the order is then y, then x."""
    frames = np.stack([np.full((3, 4), 50.0), np.full((3, 4), 50.0 * math.exp(0.3))])
    ev = DVSEmulator(sigma_thres=0.0).emulate(frames, np.array([0, 1000]))
    assert len(ev) == 12 and np.all(ev["t"] == ev["t"][0])
    assert ev["y"].tolist() == np.repeat(np.arange(3), 4).tolist()
    assert ev["x"].tolist() == np.tile(np.arange(4), 3).tolist()


# ----------------------------------------------------------------- chunking and seeds
NOISE_UP = dict(shot_noise_rate_hz=400.0, leak_rate_hz=30.0)  # enough noise events in 40 ms of 16 x 20 pixels


@settings(max_examples=15, deadline=None)
@given(cuts=st.lists(st.integers(1, 39), max_size=6, unique=True),
       preset=st.sampled_from(["clean", "noisy", "davis346"]), seed=st.integers(0, 2**32 - 1))
def test_chunked_equals_whole(cuts, preset, seed):
    """Feeding the stream in chunks gives exactly the events of one call, noise included.

    The noise rates are raised (400 Hz shot noise, 30 Hz leak: about 320 px * 0.039 s *
    (400 * 0.62 + 30) = 310 + 370 noise events) so that the noise streams really are exercised; 'clean' keeps them off.
    """
    frames, t = _moving_pattern(n_frames=40, seed=seed % 7)
    kw = {} if preset == "clean" else NOISE_UP
    whole = DVSEmulator.from_preset(preset, seed=seed, **kw).emulate(frames, t)
    emu = DVSEmulator.from_preset(preset, seed=seed, **kw)
    bounds = [0] + sorted(cuts) + [40]
    parts = [emu.emulate(frames[a:b], t[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    chunked = np.concatenate(parts)
    assert len(whole) > 0
    np.testing.assert_array_equal(chunked, whole)


def test_noise_sources_add_events():
    """The raised noise rates of the chunking test do add events (so that test covers them)."""
    frames, t = _moving_pattern(n_frames=40)
    quiet = DVSEmulator.from_preset("noisy", seed=1, shot_noise_rate_hz=0.0, leak_rate_hz=0.0).emulate(frames, t)
    loud = DVSEmulator.from_preset("noisy", seed=1, **NOISE_UP).emulate(frames, t)
    assert len(loud) > len(quiet) + 300


def test_chunked_uint8_and_single_frames():
    frames, t = _moving_pattern(n_frames=12)
    frames = frames.astype(np.uint8)
    whole = DVSEmulator.from_preset("davis346", seed=5).emulate(frames, t)
    emu = DVSEmulator.from_preset("davis346", seed=5)
    one_by_one = np.concatenate([emu.emulate(frames[i:i + 1], t[i:i + 1]) for i in range(12)])
    np.testing.assert_array_equal(one_by_one, whole)


def test_same_seed_same_events_different_seed_differs():
    frames, t = _moving_pattern()
    a = DVSEmulator.from_preset("noisy", seed=1).emulate(frames, t)
    b = DVSEmulator.from_preset("noisy", seed=1).emulate(frames, t)
    c = DVSEmulator.from_preset("noisy", seed=2).emulate(frames, t)
    np.testing.assert_array_equal(a, b)
    assert len(a) != len(c) or not np.array_equal(a, c)


def test_reset_starts_again_with_the_same_patterns():
    frames, t = _moving_pattern(n_frames=10)
    emu = DVSEmulator.from_preset("noisy", seed=4)
    first = emu.emulate(frames, t)
    emu.reset()
    assert emu.sensor_size is None
    np.testing.assert_array_equal(emu.emulate(frames, t), first)
    assert emu.sensor_size == (16, 20)


# ----------------------------------------------------------------- thresholds
def test_threshold_mismatch_std_and_clamp():
    """Over 300 x 300 pixels the sample std of N(0.2, 0.03) is within 3% of 0.03 (its standard
    error is 0.03 / sqrt(2 * 90000) = 0.24%).  With a nominal 0.02 and sigma 0.03, a fraction
    Phi((0.01 - 0.02) / 0.03) = Phi(-1/3) = 0.369 of the pixels is clamped to 0.01."""
    emu = DVSEmulator(pos_thres=0.2, neg_thres=0.3, sigma_thres=0.03, seed=7)
    emu.emulate(np.full((1, 300, 300), 100.0), np.array([0]))
    on, off = emu.thresholds
    assert on.shape == (300, 300)
    assert abs(on.std() - 0.03) < 0.03 * 0.03 and abs(off.std() - 0.03) < 0.03 * 0.03
    assert abs(on.mean() - 0.2) < 1e-3 and abs(off.mean() - 0.3) < 1e-3
    assert not np.array_equal(on, off)
    low = DVSEmulator(pos_thres=0.02, neg_thres=0.02, sigma_thres=0.03, seed=7)
    low.emulate(np.full((1, 300, 300), 100.0), np.array([0]))
    on, _ = low.thresholds
    assert on.min() == 0.01
    assert abs(np.mean(on == 0.01) - 0.3694) < 0.01


def test_mismatch_spreads_event_counts():
    """With mismatch, pixels of one uniform ramp fire different numbers of events; without, the same."""
    frames, t = _ramp_frames(50.0, 1.5, 20, 1000, shape=(20, 20))
    counts = []
    for sigma in (0.0, 0.05):
        ev = DVSEmulator(sigma_thres=sigma).emulate(frames, t)
        counts.append(np.bincount(ev["y"].astype(int) * 20 + ev["x"], minlength=400))
    assert np.all(counts[0] == 7)  # floor(1.5 / 0.2)
    assert counts[1].std() > 0.5


# ----------------------------------------------------------------- noise rates
def test_leak_rate_matches_setting():
    """A static 100 x 100 scene for 10 s at 100 Hz with leak 0.1 Hz: about 1e4 * 10 * 0.1 = 1e4 ON
    events; the Poisson std of that count is 100, so allow 3 sigma = 300."""
    emu = DVSEmulator(sigma_thres=0.03, leak_rate_hz=0.1, seed=11)
    frames = np.full((1001, 100, 100), 120, dtype=np.uint8)
    ev = emu.emulate(frames, np.arange(1001, dtype=np.int64) * 10_000)
    assert abs(len(ev) - 10_000) < 300
    assert np.all(ev["p"] == 1)
    # the leak events are spread in time, not synchronised
    hist = np.histogram(ev["t"], bins=10)[0]
    assert hist.min() > 0.8 * hist.mean()


def test_shot_noise_rate_matches_law():
    """Shot noise at 1 Hz on 100 x 100 pixels for 10 s: the left half black (rate 1 Hz), the right
    half at 255 DN (rate 0.25 Hz): expected 5000 * 10 * (1 + 0.25) = 62500 events, Poisson std
    250; allow 3 sigma.  ON and OFF are equally likely (binomial std 125 on half the count)."""
    frame = np.zeros((100, 100), np.uint8)
    frame[:, 50:] = 255
    emu = DVSEmulator(sigma_thres=0.0, shot_noise_rate_hz=1.0, seed=12)
    ev = emu.emulate(np.repeat(frame[None], 1001, axis=0), np.arange(1001, dtype=np.int64) * 10_000)
    assert abs(len(ev) - 62_500) < 3 * 250
    dark, bright = np.sum(ev["x"] < 50), np.sum(ev["x"] >= 50)
    assert abs(dark - 50_000) < 3 * math.sqrt(50_000) and abs(bright - 12_500) < 3 * math.sqrt(12_500)
    assert abs(np.sum(ev["p"] == 1) - len(ev) / 2) < 3 * math.sqrt(len(ev)) / 2


# ----------------------------------------------------------------- refractory
@pytest.mark.parametrize("preset", ["davis346", "noisy"])
def test_refractory_spacing_holds(preset):
    """No two events of one pixel are closer than refractory_us, noise events included."""
    frames, t = _moving_pattern(n_frames=60, speed_px_s=3000.0)
    r = 3000
    ev = DVSEmulator.from_preset(preset, seed=2, refractory_us=r, shot_noise_rate_hz=200.0).emulate(frames, t)
    free = DVSEmulator.from_preset(preset, seed=2, refractory_us=0, shot_noise_rate_hz=200.0).emulate(frames, t)
    assert len(ev) > 100 and len(free) > len(ev)
    pix = ev["y"].astype(np.int64) * 20 + ev["x"]
    order = np.lexsort((ev["t"], pix))
    same = pix[order][1:] == pix[order][:-1]
    gaps = np.diff(ev["t"][order])[same]
    assert gaps.min() >= r
    pix_f = free["y"].astype(np.int64) * 20 + free["x"]
    order = np.lexsort((free["t"], pix_f))
    assert np.diff(free["t"][order])[pix_f[order][1:] == pix_f[order][:-1]].min() < r  # the test can fail


def test_refractory_suppressed_change_is_lost():
    """A +2.1 log step in 1 ms (10 crossings of C = 0.2) with a 50 ms refractory period gives one ON
    event; the memorised level still moves past the 9 suppressed crossings, so nothing fires later
    while the scene is static, and a fall of 0.3 then fires one OFF event at once: the level sits
    at +2.0 (0.1 below the signal), so the first OFF crossing is 0.1 + 0.2 = 0.3 below."""
    i = np.array([100.0, 100 * math.exp(2.1)] + [100 * math.exp(2.1)] * 100 + [100 * math.exp(1.8)])
    t = np.arange(i.size, dtype=np.int64) * 1000
    ev = DVSEmulator(sigma_thres=0.0, refractory_us=50_000).emulate(i[:, None, None], t)
    assert ev["p"].tolist() == [1, -1]
    assert ev["t"][0] <= 1000 and ev["t"][1] == t[-1]


# ----------------------------------------------------------------- low-pass and lin-log
def test_lowpass_dark_step_is_later_and_fewer():
    """The same x2 step (0.69 in log, 3 events of C = 0.2) at 25->50 DN and at 100->200 DN.  With
    cutoff 100 Hz the bright pixel's bandwidth is 100 * 220/275 = 80 Hz (tau 2 ms), the dark one's
    100 * 70/275 = 25 Hz (tau 6.3 ms): the dark pixel's events are later, and fewer within 3 ms.
    Without the filter both fire at the same instants."""
    t = np.arange(31, dtype=np.int64) * 1000
    step = np.ones(31)
    step[0] = 0.5
    frames = np.stack([np.full((1, 1), 50.0) * s for s in step])  # dark
    bright = frames * 4
    res = {}
    for cutoff in (0.0, 100.0):
        dark_ev = DVSEmulator(sigma_thres=0.0, cutoff_hz=cutoff).emulate(frames, t)
        bright_ev = DVSEmulator(sigma_thres=0.0, cutoff_hz=cutoff).emulate(bright, t)
        res[cutoff] = dark_ev, bright_ev
    d0, b0 = res[0.0]
    np.testing.assert_array_equal(d0["t"], b0["t"])
    d1, b1 = res[100.0]
    assert len(b1) == 3 and len(d1) <= 3
    assert d1["t"][0] > b1["t"][0] and d1["t"].mean() > b1["t"].mean()
    assert np.sum(d1["t"] <= 3000) < np.sum(b1["t"] <= 3000)


def test_lowpass_is_stable_for_long_intervals():
    """A 1 s interval with cutoff 300 Hz must not overshoot: the filter reaches the input, no more."""
    frames = np.array([50.0, 100.0, 100.0])[:, None, None]
    ev = DVSEmulator(sigma_thres=0.0, cutoff_hz=300.0).emulate(frames, np.array([0, 1_000_000, 2_000_000]))
    assert len(ev) == 3 and np.all(ev["p"] == 1)  # floor(ln 2 / 0.2) = 3, no ringing back


def test_lin_log_finite_continuous_and_smooth():
    """At 0 the response is ln(20) - 1 (finite); at the joint (20 DN) the value and the slope 1/20 match."""
    assert lin_log(0.0) == pytest.approx(math.log(20) - 1)
    assert np.all(np.isfinite(lin_log(np.array([0.0, 1e-300, 5.0]))))
    eps = 1e-7
    assert lin_log(20 - eps) == pytest.approx(lin_log(20 + eps), abs=1e-7)
    slope_below = (lin_log(20.0) - lin_log(20 - 1e-4)) / 1e-4
    slope_above = (lin_log(20 + 1e-4) - lin_log(20.0)) / 1e-4
    assert slope_below == pytest.approx(0.05, rel=1e-3) and slope_above == pytest.approx(0.05, rel=1e-3)
    assert lin_log(100.0) == pytest.approx(math.log(100.0))
    assert lin_log(10.0, lin_log_dn=5.0) == pytest.approx(math.log(10.0))


def test_black_frames_give_finite_state_and_few_events():
    """0 -> 10 DN is 10/20 = 0.5 in the linear segment: floor(0.5 / 0.2) = 2 events, not a log blow-up."""
    frames = np.array([0, 10], np.uint8)[:, None, None]
    ev = DVSEmulator(sigma_thres=0.0).emulate(frames, np.array([0, 1000]))
    assert len(ev) == 2


# ----------------------------------------------------------------- bad input and presets
def test_bad_input_raises_value_error_naming_the_argument():
    emu = DVSEmulator()
    good = np.full((3, 4, 5), 10.0)
    t = np.array([0, 10, 20])
    with pytest.raises(ValueError, match="frames"):
        emu.emulate(good[0], t[:1])
    with pytest.raises(ValueError, match="t_us"):
        emu.emulate(good, t[:2])
    with pytest.raises(ValueError, match="t_us"):
        emu.emulate(good, np.array([0, 10, 10]))
    with pytest.raises(ValueError, match="t_us"):
        emu.emulate(good, np.array([0.0, 10.5, 20.0]))
    bad = good.copy()
    bad[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match="frames"):
        emu.emulate(bad, t)
    with pytest.raises(ValueError, match="frames"):
        emu.emulate(-good, t)
    assert emu.sensor_size is None  # nothing was initialised by the failed calls
    emu.emulate(good, t)
    with pytest.raises(ValueError, match="frames"):
        emu.emulate(np.full((2, 5, 4), 10.0), np.array([30, 40]))
    with pytest.raises(ValueError, match="t_us"):
        emu.emulate(good[:2], np.array([20, 30]))  # not after the last frame seen
    for name, kw in [("pos_thres", dict(pos_thres=0)), ("sigma_thres", dict(sigma_thres=-1)),
                     ("refractory_us", dict(refractory_us=1.5)), ("seed", dict(seed=-1)),
                     ("cutoff_hz", dict(cutoff_hz=float("nan")))]:
        with pytest.raises(ValueError, match=name):
            DVSEmulator(**kw)
    with pytest.raises(ValueError, match="name"):
        DVSEmulator.from_preset("nope")


def test_presets_build_and_override():
    assert set(PRESETS) >= {"clean", "noisy", "davis346"}
    emu = DVSEmulator.from_preset("davis346", seed=3, cutoff_hz=10.0)
    assert emu.cutoff_hz == 10.0 and emu.seed == 3 and emu.refractory_us == PRESETS["davis346"]["refractory_us"]
    assert DVSEmulator.from_preset("clean").shot_noise_rate_hz == 0


def test_parameters_are_fixed_and_params_round_trip():
    """The fixed patterns come from the parameters, so they cannot be changed on a live emulator."""
    emu = DVSEmulator.from_preset("noisy", seed=9)
    with pytest.raises(AttributeError, match="leak_rate_hz"):
        emu.leak_rate_hz = 1.0
    twin = DVSEmulator(**emu.params)
    frames, t = _moving_pattern(n_frames=10)
    np.testing.assert_array_equal(twin.emulate(frames, t), emu.emulate(frames, t))
    assert "seed=9" in repr(emu)


# ----------------------------------------------------------------- upsample
def _textured_edge(t_us, shape=(48, 96), speed_px_s=120.0):
    """A textured bright object whose left part fills the frame, its edge sliding right over a dark table."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    out = []
    for ti in np.asarray(t_us):
        u = xx - 20.0 - speed_px_s * ti * 1e-6
        tex = (150 + 30 * np.sin(0.13 * u + 0.07 * yy + 1) + 25 * np.sin(0.09 * u - 0.16 * yy + 2)
               + 20 * np.sin(0.21 * u + 0.11 * yy))  # periods >= 26 px: no aliasing at 4 px/frame
        edge = 1 / (1 + np.exp(u / 1.2))
        out.append(30 + (tex - 30) * edge)
    return np.array(out)


def test_upsample_translating_edge_at_30hz():
    """An edge at 4 px per frame (30 Hz): upsampled, the events come close to those of 3 kHz truth
    (count within 15%, first-event times per pixel much closer than without upsampling), and
    their timestamps spread over each interval instead of sitting on a few instants."""
    t30 = np.arange(8, dtype=np.int64) * 33_333
    f30 = _textured_edge(t30)
    up, t_up = upsample(f30, t30, max_px_per_step=1.0)
    assert np.all(np.diff(t_up) > 0) and set(t30.tolist()) <= set(t_up.tolist())
    assert len(t_up) >= 4 * 7  # >= 4 sub-steps per 4-px interval
    np.testing.assert_array_equal(up[np.isin(t_up, t30)], f30.astype(np.float32))

    t_true = np.arange(0, t30[-1] + 1, 333, dtype=np.int64)
    truth = DVSEmulator(sigma_thres=0.0).emulate(_textured_edge(t_true), t_true)
    ours = DVSEmulator(sigma_thres=0.0).emulate(up, t_up)
    raw = DVSEmulator(sigma_thres=0.0).emulate(f30, t30)
    assert abs(len(ours) - len(truth)) < 0.15 * len(truth)

    def first_times(ev):
        pix = ev["y"].astype(np.int64) * 96 + ev["x"]
        first = np.full(48 * 96, -1, np.int64)
        first[pix[::-1]] = ev["t"][::-1]  # the first event of each pixel wins
        return first

    ft, fo, fr = first_times(truth), first_times(ours), first_times(raw)
    both = (ft >= 0) & (fo >= 0) & (fr >= 0)
    err_up = np.mean(np.abs(fo[both] - ft[both]))
    err_raw = np.mean(np.abs(fr[both] - ft[both]))
    assert err_up < 0.6 * err_raw
    phase = (ours["t"] % 33_333) / 33_333
    assert np.histogram(phase, bins=10, range=(0, 1))[0].min() > 0.03 * len(ours)


def test_upsample_static_and_brightness_change_are_log_blended():
    """No motion: one sub-step is enough, so nothing is inserted; a global brightness ramp in the
    frames passes through unchanged."""
    f = np.full((3, 32, 32), 80.0)
    f[2] *= 2
    up, t = upsample(f, np.array([0, 1000, 2000]))
    assert len(t) == 3
    np.testing.assert_allclose(up, f, rtol=1e-6)
    with pytest.raises(ValueError, match="t_us"):
        upsample(f, np.array([0, 5, 5]))
    with pytest.raises(ValueError, match="frames"):
        upsample(f[0], np.array([0]))
    with pytest.raises(ValueError, match="max_px_per_step"):
        upsample(f, np.array([0, 1, 2]), max_px_per_step=0)


def test_the_package_exports_designs_names():
    """course_lib.dvs keeps the public names of docs/conventions.md after the split into emulator and upsample modules."""
    from course_lib import dvs

    for name in ("DVSEmulator", "PRESETS", "from_preset", "lin_log", "upsample"):
        assert name in dvs.__all__ and hasattr(dvs, name)
    emu = dvs.from_preset("noisy", seed=4)
    assert isinstance(emu, DVSEmulator) and emu.params == DVSEmulator(**{**PRESETS["noisy"], "seed": 4}).params


# ----------------------------------------------------------------------------- found by mutation testing
# (`make mutants MUTANTS=dvs`): each test below fails on mutants that the tests above let live.
def _texture(shift_px: float, h: int = 128, w: int = 160) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(float)
    s = shift_px
    return 110 + 40 * np.sin((x - s) / 5) + 40 * np.sin(y / 4 + (x - s) / 9) + 20 * np.cos((x + y - s) / 13)


def test_upsample_pins_its_sub_steps_and_middle_frame():
    """A texture moving 6 px in 1/30 s: 13 sub-steps at t0 + floor(j * dt / 13), and the middle frame's
    statistics and five pixels as this implementation makes them (OpenCV's Farneback with the module's
    parameters; pinned to 1e-3 DN, so a change to the flow's settings, the 8-bit scaling or the blend
    shows up here; update the figures when such a change is meant)."""
    up, t = upsample(np.stack([_texture(0), _texture(6)]), np.array([0, 33333]))
    assert t.tolist() == [0, 2564, 5128, 7692, 10256, 12820, 15384, 17948, 20512, 23076, 25640, 28204, 30768, 33333]
    assert up.dtype == np.float32 and up.shape == (14, 128, 160)
    mid = up[7]
    pixels = [(10, 10), (40, 77), (64, 80), (100, 20), (120, 150)]
    np.testing.assert_allclose([mid[p] for p in pixels], [150.069, 102.612, 97.837, 122.982, 101.895], atol=2e-3)
    assert abs(float(mid.mean()) - 109.849) < 2e-3 and abs(float(mid.std()) - 41.901) < 2e-3


def test_upsample_of_two_frames_interpolates_and_of_one_returns_a_float32_copy():
    two, t = upsample(np.stack([_texture(0, 48, 64), _texture(4, 48, 64)]), np.array([0, 33333]))
    assert len(t) > 2 and two.shape[0] == len(t)
    one = np.full((1, 3, 4), 7, np.uint8)
    f, t1 = upsample(one, np.array([5]))
    assert f.dtype == np.float32 and f.shape == (1, 3, 4) and np.all(f == 7) and t1.tolist() == [5]


def test_upsample_checks_say_what_is_wrong():
    f = np.full((2, 4, 5), 10.0)
    t = np.array([0, 100])
    cases = [
        (dict(frames=f.astype(bool)), "^frames: expected uint8 or float luminance, got dtype bool$"),
        (dict(frames=f.astype(str)), "^frames: expected uint8 or float luminance, got dtype <U"),
        (dict(frames=np.where(f > 0, np.nan, f)), "^frames: contain NaN or infinite values$"),
        (dict(frames=-f), "^frames: luminance must be >= 0$"),
        (dict(t_us=np.array([0, 100, 200])), r"^t_us: expected \(2,\) integer microseconds, got int64 \(3,\)$"),
        (dict(t_us=np.array([[0, 100]])), r"^t_us: expected \(2,\) integer microseconds"),
        (dict(t_us=np.array([0.0, 100.0])), r"^t_us: expected \(2,\) integer microseconds, got float64"),
        (dict(t_us=np.array([100, 100])), "^t_us: must be strictly increasing$"),
        (dict(max_px_per_step=0), "^max_px_per_step: expected a finite number > 0, got 0$"),
        (dict(max_px_per_step=True), "^max_px_per_step: expected a finite number > 0, got True$"),
        (dict(max_px_per_step="1"), "^max_px_per_step: expected a finite number > 0, got '1'$"),
        (dict(max_px_per_step=float("inf")), "^max_px_per_step: expected a finite number > 0, got inf$"),
    ]
    for change, message in cases:
        args = {"frames": f, "t_us": t, **change}
        with pytest.raises(ValueError, match=message):
            upsample(**args)
    # the edges that pass: black frames (0 DN), integer frames, a fractional step
    black, tb = upsample(np.zeros((2, 4, 5), np.uint16), t, max_px_per_step=0.5)
    assert np.all(black == 0) and tb[0] == 0 and tb[-1] == 100


def test_inverse_lin_log_undoes_lin_log_on_both_sides_of_the_joint():
    """Below the joint (20 DN) lin_log is the tangent line, ln 20 + (I - 20) / 20, so its inverse is
    20 * (1 + y - ln 20): y = ln 20 - 0.5 gives 10 DN.  Far above, exp is clamped at e^700."""
    from course_lib.dvs.upsample import _inverse_lin_log

    y = np.array([math.log(20) - 0.5, math.log(20), math.log(100), 800])
    out = _inverse_lin_log(y)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out[:3], [10.0, 20.0, 100.0], rtol=1e-12)
    assert out[3] == np.exp(700.0)
    I = np.array([0.0, 5.0, 19.0, 20.0, 21.0, 250.0])
    np.testing.assert_allclose(_inverse_lin_log(lin_log(I)), I, atol=1e-9)
    assert _inverse_lin_log([1, 2]).dtype == np.float64  # lists and ints come in as float64


def test_repr_rebuilds_the_emulator():
    emu = DVSEmulator.from_preset("davis346", seed=5)
    text = repr(emu)
    assert text.startswith("DVSEmulator(pos_thres=0.25, neg_thres=0.35, ") and text.endswith(", lin_log_dn=20.0)")
    assert eval(text, {"DVSEmulator": DVSEmulator}).params == emu.params


def test_no_frames_give_no_events_and_leave_the_sensor_unset():
    emu = DVSEmulator()
    ev = emu.emulate(np.zeros((0, 4, 5)), np.zeros(0, np.int64))
    assert ev.size == 0 and ev.dtype.names == ("t", "x", "y", "p") and emu.sensor_size is None


PINNED_NOISE = [(5, 7, 0, 1), (24, 7, 5, 1), (27, 6, 5, 1), (29, 0, 1, 1), (34, 5, 0, 1), (88, 2, 2, -1),
                (107, 5, 1, 1), (116, 4, 3, -1)]


def test_shot_noise_stream_is_pinned():
    """The noise of interval k comes from SeedSequence(seed, spawn_key=(2, k)), thinned by the intensity
    law and stamped with round-half-up times: 114 events, whose first eight are pinned here."""
    frames = np.stack([np.full((6, 8), v, np.float64) for v in (0.0, 0.0, 400.0)])
    emu = DVSEmulator(shot_noise_rate_hz=2000.0, sigma_thres=0.0, pos_thres=50.0, neg_thres=50.0, seed=3)
    ev = emu.emulate(frames, np.array([0, 1000, 2000]))
    # interval 0 (black): the full rate; interval 1 (400 DN, clipped to 255): a quarter of it
    first, second = ev[ev["t"] <= 1000], ev[ev["t"] > 1000]
    assert len(first) > 2 * len(second) > 0 and ev.size == 114
    got = [(int(e["t"]), int(e["x"]), int(e["y"]), int(e["p"])) for e in ev[:8]]
    assert got == PINNED_NOISE, got


def test_the_low_pass_follows_its_law():
    """cutoff 100 Hz, one pixel stepping 50 -> 200 DN in 1 ms: f = 100 * (200 + 20) / (255 + 20) Hz,
    the filtered log signal moves by 1 - exp(-2 pi f dt) of ln(200/50); C = 0.1 gives floor of that / C
    events.  A cutoff below 1 Hz still filters."""
    f = 100.0 * (200 + 20) / (255 + 20)
    moved = (1 - math.exp(-2 * math.pi * f * 1e-3)) * math.log(200 / 50)
    emu = DVSEmulator(pos_thres=0.1, neg_thres=0.1, sigma_thres=0.0, cutoff_hz=100.0)
    ev = emu.emulate(np.array([[[50.0]], [[200.0]]]), np.array([0, 1000]))
    assert ev.size == math.floor(moved / 0.1) == 5
    slow = DVSEmulator(pos_thres=0.1, neg_thres=0.1, sigma_thres=0.0, cutoff_hz=0.5)
    assert slow.emulate(np.array([[[50.0]], [[200.0]]]), np.array([0, 1000])).size == 0


def test_a_change_of_exactly_one_threshold_fires():
    """d = C exactly fires (>=), ON and OFF; sigma 0 makes every threshold exactly C."""
    lut = lin_log(np.arange(256, dtype=np.float64))
    c = float(lut[5] - lut[0])
    emu = DVSEmulator(pos_thres=c, neg_thres=c, sigma_thres=0.0)
    ev = emu.emulate(np.array([[[0]], [[5]], [[0]]], np.uint8), np.array([0, 100, 200]))
    assert ev["p"].tolist() == [1, -1] and ev["t"].tolist() == [100, 200]


def test_a_crossing_at_the_start_of_an_interval_keeps_t0():
    """The level sits just under C; a huge step crosses it 0.1 us into the interval: stamped at t0."""
    emu = DVSEmulator(pos_thres=0.2, neg_thres=0.2, sigma_thres=0.0)
    i1 = 100.0 * math.exp(0.199)
    ev = emu.emulate(np.array([[[100.0]], [[i1]], [[i1 * math.exp(10.0)]]]), np.array([0, 1000, 2000]))
    assert ev["t"][0] == 1000 and ev.size == 50


def test_refractory_keeps_what_it_allows_and_drops_what_it_must():
    one_c = 0.2 + 1e-9  # a step of just over one threshold: one event at the very end of its interval
    frames = np.array([[[100.0]], [[100.0 * math.exp(one_c)]], [[100.0 * math.exp(2 * one_c)]]])
    t = np.array([0, 100, 200])
    kw = dict(pos_thres=0.2, neg_thres=0.2, sigma_thres=0.0)
    assert DVSEmulator(**kw).emulate(frames, t)["t"].tolist() == [100, 200]
    assert DVSEmulator(refractory_us=100, **kw).emulate(frames, t)["t"].tolist() == [100, 200]  # 100 apart: allowed
    assert DVSEmulator(refractory_us=101, **kw).emulate(frames, t)["t"].tolist() == [100]
    # many crossings of one pixel in one interval: a short period keeps them all, 1 us keeps one a microsecond
    big = np.array([[[100.0]], [[100.0 * math.exp(1.01)]]])  # five crossings
    assert DVSEmulator(refractory_us=10, **kw).emulate(big, np.array([0, 1000])).size == 5
    # in 2 us they land at 0.4, 0.8, 1.2, 1.6, 2.0 us -> 0, 1, 1, 2, 2: 1 us apart keeps one per microsecond
    burst = DVSEmulator(refractory_us=1, **kw).emulate(big, np.array([0, 2]))
    assert burst["t"].tolist() == [0, 1, 2]


def test_input_checks_give_exact_messages():
    emu = DVSEmulator()
    f = np.full((3, 4, 5), 10.0)
    t = np.array([0, 10, 20])
    for frames, times, message in [
        (f.astype(bool), t, "^frames: expected uint8 or float luminance, got dtype bool$"),
        (f.astype(str), t, "^frames: expected uint8 or float luminance, got dtype <U"),
        (np.zeros((3, 0, 5)), t, r"^frames: frame size \(0, 5\) must be 1..65535 pixels each way$"),
        (np.zeros((3, 4, 0)), t, r"^frames: frame size \(4, 0\) must be 1..65535 pixels each way$"),
        (np.zeros((3, 1, 65536), np.uint8), t, r"^frames: frame size \(1, 65536\) must be 1..65535"),
        (f, t[:2], r"^t_us: expected shape \(3,\) to match frames, got \(2,\)$"),
        (f, np.array([0.0, np.nan, 20.0]), "^t_us: expected integer microseconds$"),
        (f, np.array(["0", "10", "20"]), "^t_us: expected integer microseconds, got dtype <U"),
        (f, np.array([0, 1, 1]), r"^t_us: must be strictly increasing \(t_us\[2\] = 1 <= t_us\[1\] = 1\)$"),
        (f[:2], np.array([10, 10]), r"^t_us: must be strictly increasing \(t_us\[1\] = 10 <= t_us\[0\] = 10\)$"),
        (np.where(f > 0, np.inf, f), t, "^frames: contain NaN or infinite values$"),
    ]:
        with pytest.raises(ValueError, match=message):
            emu.emulate(frames, times)
    assert emu.sensor_size is None
    # what passes at the edges: float microseconds, 1 us apart, and a 65535-pixel-wide frame
    ev = emu.emulate(f, np.array([0.0, 1.0, 2.0]))
    assert ev.size == 0 and emu.sensor_size == (4, 5)
    with pytest.raises(ValueError, match=r"^frames: frame size \(5, 4\) differs from the sensor size \(4, 5\) "
                                         r"of earlier calls \(call reset\(\) to start a new sensor\)$"):
        emu.emulate(np.full((2, 5, 4), 10.0), np.array([30, 40]))
    with pytest.raises(ValueError, match=r"^t_us: t_us\[0\] = 2 is not after the last frame of the previous call "
                                         r"\(2 us\)$"):
        emu.emulate(f[:2], np.array([2, 30]))
    wide = DVSEmulator().emulate(np.zeros((2, 1, 65535), np.uint8), np.array([0, 10]))
    assert wide.size == 0


@pytest.mark.parametrize("name, bad", [("pos_thres", 0.0), ("neg_thres", -0.1), ("sigma_thres", -1.0),
                                       ("cutoff_hz", float("inf")), ("leak_rate_hz", -1.0),
                                       ("shot_noise_rate_hz", float("nan")), ("refractory_us", -1), ("seed", 1.5),
                                       ("leak_jitter_frac", -0.1), ("lin_log_dn", 0.0)])
def test_each_parameter_is_named_in_its_error(name, bad):
    with pytest.raises(ValueError, match=f"^{name}: expected "):
        DVSEmulator(**{name: bad})


def test_threshold_pattern_is_the_seeds_own_stream():
    """Thresholds are max(N(C, sigma), 0.01) drawn from SeedSequence(seed, spawn_key=(0,)): ON first, then OFF."""
    emu = DVSEmulator(sigma_thres=0.05, seed=7)
    emu.emulate(np.full((1, 3, 4), 50.0), np.array([0]))
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(0,)))
    on, off = np.maximum(rng.normal(0.2, 0.05, 12), 0.01), np.maximum(rng.normal(0.2, 0.05, 12), 0.01)
    np.testing.assert_array_equal(emu.thresholds[0].ravel(), on)
    np.testing.assert_array_equal(emu.thresholds[1].ravel(), off)
    with pytest.raises(ValueError, match="^lin_log_dn: expected a finite number > 0"):
        lin_log(np.ones(3), lin_log_dn=0)
