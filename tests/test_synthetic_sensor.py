"""The synthetic cameras (datasets/synthetic/sensor.py): sRGB colour with exposure and white balance, and a
structured-light depth camera (disparity steps, correlated noise, projector shadows, weak returns)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from course_lib.datasets import synthetic as sy
from course_lib.datasets.synthetic import sensor

K_SMALL = np.array([[300.0, 0.0, 29.5], [0.0, 300.0, 29.5], [0.0, 0.0, 1.0]])  # a 60 x 60 image, f = 300 px
BOX = [{"family": "box", "pose": (0.0, 0.0, 0.0), "size_m": (0.12, 0.08), "height_m": 0.1}]


# --------------------------------------------------------------------------
# colour: sRGB, exposure, white balance


@pytest.mark.parametrize("linear, code", [(0.0, 0), (0.001, 3), (0.0031308, 10), (0.18, 118), (0.5, 188), (1.0, 255)])
def test_srgb_golden_codes(linear, code):
    """By hand from IEC 61966-2-1: 255 * 12.92 * 0.001 = 3.29 -> 3; 0.0031308 -> 0.04045 * 255 = 10.3 -> 10;
    mid-grey 0.18 -> 1.055 * 0.18**(1/2.4) - 0.055 = 0.4614 -> 117.6 -> 118; 0.5 -> 0.7354 -> 187.5 -> 188."""
    assert round(255 * float(sensor.srgb_encode(linear))) == code
    assert int(sensor.srgb8(np.float32([linear]))[0]) == code


def test_srgb_curve_is_continuous_at_its_joint_and_decode_inverts_it():
    lo, hi = 0.0031308 * (1 - 1e-9), 0.0031308 * (1 + 1e-9)
    assert float(sensor.srgb_encode(lo)) == pytest.approx(float(sensor.srgb_encode(hi)), abs=1e-6)
    x = np.linspace(0, 1, 10001)
    np.testing.assert_allclose(sensor.srgb_decode(sensor.srgb_encode(x)), x, atol=1e-12)
    assert np.all(np.diff(sensor.srgb_encode(x)) > 0)


@settings(max_examples=30, deadline=None)
@given(arrays(np.float32, (64,), elements=st.floats(-0.5, 1.5, width=32)))
def test_the_fast_srgb8_table_is_the_formula_within_one_code(x):
    exact = np.rint(255 * sensor.srgb_encode(x)).astype(int)
    fast = sensor.srgb8(x).astype(int)
    assert fast.dtype == int and np.abs(fast - exact).max() <= 1


def test_the_fast_table_agrees_exactly_almost_everywhere():
    x = np.random.default_rng(0).random(200_000, dtype=np.float32)
    assert np.mean(sensor.srgb8(x) == np.rint(255 * sensor.srgb_encode(x))) > 0.998


def test_develop_encodes_mid_grey_and_applies_exposure_then_white_balance():
    """Mid-grey (linear 0.18 of full scale): code 118 on average (only shot noise, 0.7 DN, is left).  +1 EV
    doubles the linear signal (0.36 -> 161.7); a red gain of 1.1 on top gives 0.396 -> 168.9."""
    flat = np.full((200, 200, 3), 0.18 * 255, np.float32)
    rng = np.random.default_rng(0)
    out = sensor.develop(flat, sensor.ColourResponse(0.0, (1.0, 1.0, 1.0)), 0.0, rng)
    assert out.dtype == np.uint8 and out.shape == flat.shape
    assert out.mean() == pytest.approx(117.6, abs=0.3)
    out = sensor.develop(flat, sensor.ColourResponse(1.0, (1.1, 1.0, 1.0)), 0.0, rng)
    assert out[..., 0].mean() == pytest.approx(255 * float(sensor.srgb_encode(0.396)), abs=0.3)
    assert out[..., 1:].mean() == pytest.approx(255 * float(sensor.srgb_encode(0.36)), abs=0.3)


def test_rendered_rgb_is_srgb_and_the_event_frames_stay_linear():
    """The decoded rgb's luminance is the linear luminance frame (what the DVS sees) times 2**exposure_ev; had
    rgb stayed linear (the old generator), decoding it would give about half that."""
    q = sy.render_sequence(7, duration_s=0.002, speed_mm_s=20)
    ev = sensor.camera_response(7).exposure_ev
    lin = 255 * sensor.srgb_decode(q["rgb_frames"][0] / 255.0) @ sensor.LUMA
    frame = q["frames"][0] * 2.0**ev
    ok = (frame > 20) & (frame < 200)
    ratio = np.median(lin[ok] / frame[ok])
    assert 0.95 < ratio < 1.05


def test_the_camera_response_reaches_rgb_but_not_the_event_frames(monkeypatch):
    """+1 EV (forced) doubles the decoded rgb of mid-tones and leaves the luminance frames byte-identical."""
    base = sy.render_sequence(3, duration_s=0.002, speed_mm_s=20)
    monkeypatch.setattr(sensor, "camera_response", lambda seed: sensor.ColourResponse(1.0, (1.0, 1.0, 1.0)))
    bright = sy.render_sequence(3, duration_s=0.002, speed_mm_s=20)
    assert np.array_equal(base["frames"], bright["frames"])
    monkeypatch.undo()
    ev = sensor.camera_response(3).exposure_ev
    lin0 = sensor.srgb_decode(base["rgb_frames"][0] / 255.0) @ sensor.LUMA
    lin1 = sensor.srgb_decode(bright["rgb_frames"][0] / 255.0) @ sensor.LUMA
    ok = (lin1 > 0.05) & (lin1 < 0.8)
    assert np.median(lin1[ok] / lin0[ok]) == pytest.approx(2.0 ** (1.0 - ev), rel=0.06)


def test_exposure_and_white_balance_vary_with_the_seed_and_are_in_meta():
    metas = [sy.render_scene(seed, n_objects=1)["meta"] for seed in range(6)]
    evs = [m["exposure_ev"] for m in metas]
    wbs = np.array([m["white_balance"] for m in metas])
    assert len(set(evs)) == 6 and all(sensor.EXPOSURE_EV[0] <= e <= sensor.EXPOSURE_EV[1] for e in evs)
    assert np.ptp(wbs[:, 0]) > 0.02 and np.ptp(wbs[:, 2]) > 0.02
    np.testing.assert_allclose(wbs @ sensor.LUMA, 1.0)  # white balance changes colour, not brightness
    assert all(m["rgb_encoding"] == "srgb" and m["depth_sensor"]["model"] == "structured_light" for m in metas)
    dark = sy.render_scene(2, light="dark", n_objects=1)["meta"]
    assert dark["exposure_ev"] == evs[2] and dark["white_balance"] == metas[2]["white_balance"]
    assert sensor.camera_meta(4) == {k: metas[4][k] for k in sensor.camera_meta(4)}


def test_camera_response_is_seeded_and_reads_no_global_state():
    np.random.seed(0)
    a = sensor.camera_response(11)
    np.random.seed(1)
    assert sensor.camera_response(11) == a and sensor.camera_response(12) != a


# --------------------------------------------------------------------------
# depth: disparity steps and noise


def test_depth_steps_grow_with_z_squared():
    """A plane sweeping through each depth: the readings are fb / (k / 8), so neighbouring readings differ by
    about Z**2 / (8 fb): 0.72 mm at 0.5 m, 2.87 mm at 1 m (fb = 43.5 px m), four times as much."""
    steps = []
    for z0 in (0.5, 1.0):
        z = np.linspace(0.97 * z0, 1.03 * z0, 60 * 60, dtype=np.float32).reshape(60, 60)
        d = sensor.sense_depth(z, K_SMALL, np.random.default_rng(0))
        levels = np.unique(d[d > 0])
        step = np.median(np.diff(levels))
        assert step == pytest.approx(z0**2 * sensor.DEPTH_DISPARITY_STEP_PX / sensor.DEPTH_FB_PX_M, rel=0.05)
        steps.append(step)
    assert steps[1] / steps[0] == pytest.approx(4.0, rel=0.1)


def test_depth_error_grows_with_z_squared():
    """The table's error std at 0.8 m is about 4x that at 0.4 m (the old per-pixel model gave 2x)."""
    def spread(height):
        s = sy.render_scene(9, camera_height_m=height, tilt_deg=10.0, n_objects=1)
        ok = (s["instances"] == 0) & (s["depth"] > 0)
        return np.std(s["depth"][ok] - s["depth_true"][ok])

    near, far = spread(0.4), spread(0.8)
    assert 3.2 < far / near < 5.0
    assert 0.0005 < far < 0.002  # about K&E's 1.6 mm x Z**2


def test_depth_noise_is_spatially_correlated():
    """Neighbouring table pixels share most of their error (the old per-pixel noise: about 0)."""
    s = sy.render_scene(4, camera_height_m=0.7, tilt_deg=5.0, n_objects=1)
    err = np.where((s["instances"] == 0) & (s["depth"] > 0), s["depth"] - s["depth_true"], np.nan)
    for a, b in ((err[:, :-1], err[:, 1:]), (err[:-1], err[1:])):
        ok = np.isfinite(a) & np.isfinite(b)
        assert np.corrcoef(a[ok], b[ok])[0, 1] > 0.5


def test_smooth_noise_has_unit_std_and_its_correlation_length():
    g = sensor.smooth_gaussian(np.random.default_rng(0), (300, 300), 1.5)
    assert g.dtype == np.float32 and abs(float(g.std()) - 1.0) < 0.05 and abs(float(g.mean())) < 0.05
    rho = np.corrcoef(g[:, :-1].ravel(), g[:, 1:].ravel())[0, 1]
    assert rho == pytest.approx(np.exp(-1 / (4 * 1.5**2)), abs=0.03)


def test_depth_output_conventions():
    s = sy.render_scene(1)
    d, dt = s["depth"], s["depth_true"]
    assert d.dtype == np.float32 and dt.dtype == np.float32 and np.all(dt > 0)
    ok = d > 0
    assert np.all(np.isclose(d[ok] / sensor.DEPTH_UNIT_M, np.rint(d[ok] / sensor.DEPTH_UNIT_M)))
    assert np.abs(d[ok] - dt[ok]).max() < 0.01
    assert 0.0005 < np.mean(~ok) < 0.1  # a Kinect-like hole rate, not half the image


def test_sense_depth_refuses_bad_input_by_name():
    z = np.full((8, 8), 0.5, np.float32)
    with pytest.raises(ValueError, match="depth_true"):
        sensor.sense_depth(np.full((8, 8), np.nan, np.float32), K_SMALL, np.random.default_rng(0))
    with pytest.raises(ValueError, match="K"):
        sensor.sense_depth(z, np.eye(2), np.random.default_rng(0))


# --------------------------------------------------------------------------
# depth: projector shadows, weak returns


@settings(max_examples=40, deadline=None)
@given(arrays(np.float32, (3, 24), elements=st.floats(0.25, 1.5, width=32)), st.floats(1.0, 40.0))
def test_the_vectorised_shadow_is_the_plain_loop(z, fb):
    assert np.array_equal(sensor.projector_shadow(z, fb), sensor.projector_shadow_loop(z, fb))


def test_shadow_band_is_left_of_a_nearer_surface_and_as_wide_as_the_geometry_says():
    """Table at 0.8 m, a block at 0.6 m in columns 30-39, fb = 22.5 px m: the band is
    22.5 (1/0.6 - 1/0.8) = 9.4 px wide, on the left (the projector is on the right)."""
    z = np.full((5, 60), 0.8, np.float32)
    z[:, 30:40] = 0.6
    shadow = sensor.projector_shadow(z, 22.5)
    assert shadow[:, 21:30].all() and not shadow[:, 40:].any() and not shadow[:, :20].any()
    assert not shadow[:, 30:40].any()


def test_rendered_holes_fall_on_the_projector_side_of_an_edge_and_not_the_other():
    """A box 10 cm tall under a camera 0.6 m up, straight down: a ~7.5 px band of holes left of it
    (22.5 (1/0.5 - 1/0.6)), none to its right.  The old model dropped pixels on both sides alike."""
    s = sy.render_scene(5, layout=BOX, tilt_deg=0.0, camera_height_m=0.6)
    mask = s["objects"][0]["mask"]
    ys, xs = np.nonzero(mask)
    rows = slice(ys.min() + 3, ys.max() - 2)
    missing = s["depth"] == 0
    assert missing[rows, xs.min() - 6:xs.min() - 1].mean() > 0.95
    assert missing[rows, xs.max() + 2:xs.max() + 7].mean() < 0.02
    assert missing[mask].mean() < 0.05  # the box's top is read


K_NARROW = np.array([[1000.0, 0.0, 29.5], [0.0, 1000.0, 29.5], [0.0, 0.0, 1.0]])  # 60 x 60, f = 1000 px


def _slanted_plane(deg: float) -> np.ndarray:
    """Z of the plane n . X = 0.6 cos t, n = (sin t, 0, cos t): its normal is ``deg`` from the central ray (f = 1000 px
    keeps every ray of the 60 x 60 image in front of the plane up to 87 deg)."""
    u = np.arange(60, dtype=np.float64)[None, :].repeat(60, axis=0)
    t = np.radians(deg)
    return (0.6 * np.cos(t) / (np.sin(t) * (u - 29.5) / 1000.0 + np.cos(t))).astype(np.float32)


def test_steep_surfaces_lose_more_readings():
    """Seen at 87 deg (cos 0.05) most of a plane is lost; facing the camera, none of it."""
    steep = _slanted_plane(87.0)
    assert float(np.median(sensor.incidence_cosine(steep, K_NARROW))) == pytest.approx(np.cos(np.radians(87)), abs=0.01)
    lost = [np.mean(sensor.sense_depth(z, K_NARROW, np.random.default_rng(1)) == 0)
            for z in (steep, _slanted_plane(0.0))]
    assert lost[0] > 0.5 and lost[1] < 0.01


def test_dark_surfaces_lose_readings_at_gentler_angles():
    """At 82 deg (cos 0.14) a dark half (albedo 0.02, IR 0.27) falls below the weak-return threshold, a light half
    (albedo 0.6, IR 0.7) mostly not; facing the camera both are read."""
    albedo = np.full((60, 60), 0.6, np.float32)
    albedo[:, :30] = 0.02
    for deg, dark_lost, light_lost in ((82.0, (0.6, 1.0), (0.0, 0.3)), (0.0, (0.0, 0.01), (0.0, 0.01))):
        d = sensor.sense_depth(_slanted_plane(deg), K_NARROW, np.random.default_rng(2), albedo=albedo)
        assert dark_lost[0] <= np.mean(d[:, :30] == 0) <= dark_lost[1]
        assert light_lost[0] <= np.mean(d[:, 30:] == 0) <= light_lost[1]


def test_incidence_cosine_ignores_depth_edges():
    z = np.full((20, 20), 0.8, np.float32)
    z[:, 10:] = 0.6
    assert np.all(sensor.incidence_cosine(z, K_SMALL) > 0.95)
