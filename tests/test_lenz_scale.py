"""Metric scale (course_lib.lenz.scale): the scene's pixels per metre, the resampling rule, the round trip."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from course_lib.datasets import synthetic
from course_lib.lenz import scale


def _flat(z, fx=300.0, shape=(60, 80)):
    H, W = shape
    return {"rgb": np.zeros((H, W, 3), np.uint8), "depth": np.full(shape, z, np.float32),
            "K": np.array([[fx, 0, W / 2], [0, fx, H / 2], [0, 0, 1.0]]),
            "grasps": np.array([[40.0, 30.0, 20.0, 8.0, 0.3]]), "objects": []}


def test_px_per_m_is_fx_over_the_median_valid_depth():
    """Golden: fx 300 px, depth 0.5 m on the valid half (zeros are missing) -> 600 px/m."""
    s = _flat(0.5)
    s["depth"][:, :40] = 0.0
    assert scale.px_per_m(s) == pytest.approx(600.0)
    s["depth"][:] = 0.0
    with pytest.raises(ValueError, match="no valid reading"):
        scale.px_per_m(s)


@given(z=st.floats(0.15, 2.0), ref=st.floats(200.0, 1500.0), band=st.floats(1.0, 3.0))
@settings(max_examples=60, deadline=None)
def test_rescale_factor_is_one_inside_the_band_and_the_ratio_outside(z, ref, band):
    s = _flat(z)
    f = scale.rescale_factor(s, ref, band)
    ratio = ref / (300.0 / z)
    if 1 / band <= ratio <= band:
        assert f == 1.0
    else:
        assert f == pytest.approx(ratio, rel=1e-5)
    assert scale.rescale_factor(s, None, band) == 1.0


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="reference_px_per_m"):
        scale.rescale_factor(_flat(0.5), -1.0)
    with pytest.raises(ValueError, match="band"):
        scale.rescale_factor(_flat(0.5), 500.0, 0.5)


@given(f=st.floats(0.3, 2.5), x=st.floats(5, 75), y=st.floats(5, 55), theta=st.floats(-1.5, 1.5))
@settings(max_examples=40, deadline=None)
def test_grasps_found_on_the_resampled_scene_map_back_to_the_scene(f, x, y, theta):
    """A grasp resampled with the scene and mapped back lands where it was (to rounding of the output size)."""
    s = _flat(0.5)
    s["grasps"] = np.array([[x, y, 20.0, 8.0, theta]])
    t = scale.to_scale(s, f)
    assert t["depth"].shape == (max(16, round(60 * f)), max(16, round(80 * f)))
    back = scale.grasps_to_original(np.c_[t["grasps"], [1.0]], s["depth"].shape, t["depth"].shape)
    assert np.allclose(back[0, :2], [x, y], atol=1e-6)
    assert back[0, 2] == pytest.approx(20.0, rel=0.1)
    assert scale.to_scale(s, 1.0) is s


def test_a_close_scene_is_resampled_towards_the_training_scale():
    """A 'close' framing (camera about 0.2-0.5 m up) has two to four times the pixels per metre of the
    table framing; with a training scale of 500 px/m it is resampled down, a table scene is not."""
    close = synthetic.render_scene(8, framing="close")
    table = synthetic.render_scene(8, framing="table")
    f_close = scale.rescale_factor(close, 500.0, 1.5)
    assert f_close < 1 / 1.5
    assert scale.rescale_factor(table, 500.0, 1.5) == 1.0
    t = scale.to_scale(close, f_close)
    assert scale.px_per_m(t) == pytest.approx(500.0, rel=0.1)
    assert len(t["grasps"]) == len(close["grasps"])
