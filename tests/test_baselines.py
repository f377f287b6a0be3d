"""Tests for course_lib.baselines: the mask-centre baseline and the mean grasp size."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import metrics
from course_lib.baselines import MaskCentreBaseline, mean_grasp_size


def _mask(shape, y0, y1, x0, x1):
    m = np.zeros(shape, bool)
    m[y0:y1, x0:x1] = True
    return m


def test_mean_grasp_size_by_hand():
    """Grasps w = 10, 20, 30 and h = 2, 4, 6 over two samples: means 20 and 4."""
    samples = [
        {"grasps": np.array([[0, 0, 10, 2, 0.0], [0, 0, 20, 4, 1.0]])},
        {"grasps": np.array([[5, 5, 30, 6, -1.0]])},
        {"grasps": np.zeros((0, 5))},
    ]
    assert mean_grasp_size(samples) == (20.0, 4.0)
    with pytest.raises(ValueError, match="no grasps"):
        mean_grasp_size([{"grasps": np.zeros((0, 5))}])
    with pytest.raises(ValueError, match="sample 0"):
        mean_grasp_size([{"rgb": None}])


def test_predict_centroids_sorted_by_area():
    """Box rows 10..19, cols 20..39 has centroid (29.5, 14.5) and area 200 of 60*80 = 4800 px."""
    shape = (60, 80)
    small = _mask(shape, 40, 44, 60, 64)  # 16 px, centroid (61.5, 41.5)
    big = _mask(shape, 10, 20, 20, 40)
    sample = {"objects": [
        {"id": 1, "class": "a", "mask": small},
        {"id": 2, "class": "b", "mask": big},
        {"id": 3, "class": "c", "mask": np.zeros(shape, bool)},
    ]}
    out = MaskCentreBaseline(12.0, 5.0, theta=0.3).predict(sample)
    assert out.shape == (2, 6)
    np.testing.assert_allclose(out[0], [29.5, 14.5, 12.0, 5.0, 0.3, 200 / 4800])
    np.testing.assert_allclose(out[1], [61.5, 41.5, 12.0, 5.0, 0.3, 16 / 4800])
    assert np.all(np.diff(out[:, 5]) <= 0)


def test_predict_empty_and_bad_input():
    b = MaskCentreBaseline(10.0, 4.0)
    assert b.predict({"objects": []}).shape == (0, 6)
    with pytest.raises(ValueError, match="objects"):
        b.predict({"rgb": np.zeros((2, 2, 3), np.uint8)})
    with pytest.raises(ValueError, match="w"):
        MaskCentreBaseline(0.0, 4.0)
    with pytest.raises(ValueError, match="h"):
        MaskCentreBaseline(4.0, np.nan)


@settings(max_examples=20, deadline=None)
@given(y0=st.integers(0, 30), x0=st.integers(0, 50), hh=st.integers(1, 20), ww=st.integers(1, 20))
def test_prediction_on_a_box_mask_is_correct_for_a_matching_gt(y0, x0, hh, ww):
    """A gt centred on the box with the baseline's size and angle is matched exactly (IoU 1)."""
    shape = (64, 80)
    mask = _mask(shape, y0, y0 + hh, x0, x0 + ww)
    cx, cy = x0 + (min(ww, 80 - x0) - 1) / 2, y0 + (min(hh, 64 - y0) - 1) / 2
    gts = np.array([[cx, cy, 14.0, 6.0, 0.0]])
    base = MaskCentreBaseline.from_samples([{"grasps": gts}])
    pred = base.predict({"objects": [{"id": 0, "class": "box", "mask": mask}]})
    assert metrics.iou(pred, gts)[0, 0] == pytest.approx(1.0)
    assert metrics.evaluate([pred], [gts])["accuracy"] == 1.0


def test_checkpoint_round_trip(tmp_path):
    b = MaskCentreBaseline(11.5, 3.25, theta=-0.5)
    path = b.save(tmp_path / "baseline.pt")
    back = MaskCentreBaseline.from_checkpoint(path)
    assert (back.w, back.h, back.theta) == (11.5, 3.25, -0.5)
    with pytest.raises(FileExistsError):
        b.save(path)
    b.save(path, overwrite=True)
    with pytest.raises(FileNotFoundError):
        MaskCentreBaseline.from_checkpoint(tmp_path / "missing.pt")


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned",))


def test_checkpoint_refuses_pickles_damage_and_bad_values(tmp_path):
    import torch

    evil = tmp_path / "evil.pt"
    torch.save({"kind": "MaskCentreBaseline", "w": 1.0, "h": 1.0, "theta": _Evil()}, evil)
    with pytest.raises(ValueError, match="evil.pt: .*refused") as err:
        MaskCentreBaseline.from_checkpoint(evil)
    assert "weights_only=False" not in str(err.value)
    for name, state in [("nan", {"w": float("nan"), "h": 1.0, "theta": 0.0}), ("word", {"w": "8", "h": 1.0, "theta": 0.0}),
                        ("negative", {"w": -8.0, "h": 1.0, "theta": 0.0}), ("missing", {"w": 8.0})]:
        path = tmp_path / f"{name}.pt"
        torch.save({"kind": "MaskCentreBaseline", **state}, path)
        with pytest.raises(ValueError, match=f"{name}.pt"):
            MaskCentreBaseline.from_checkpoint(path)
    good = MaskCentreBaseline(8.0, 3.0).save(tmp_path / "good.pt")
    raw = bytearray(good.read_bytes())
    raw[len(raw) // 3] ^= 0x5A
    flipped = tmp_path / "flipped.pt"
    flipped.write_bytes(bytes(raw))
    try:
        back = MaskCentreBaseline.from_checkpoint(flipped)
    except ValueError as e:
        assert "flipped.pt" in str(e)
    else:  # a byte zip and torch both ignore (alignment padding): the same values
        assert (back.w, back.h) == (8.0, 3.0)
