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


# --------------------------------------------------------------------------- MaskPCABaseline (issue 10)


def _ellipse(shape, cx, cy, a, b, phi):
    """Mask of an ellipse with semi-axes a (major, at angle phi counter-clockwise on screen) and b."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]]
    dx, dy = u - cx, -(v - cy)  # y up, so phi turns counter-clockwise on screen
    p = dx * np.cos(phi) + dy * np.sin(phi)
    q = -dx * np.sin(phi) + dy * np.cos(phi)
    return (p / a) ** 2 + (q / b) ** 2 <= 1.0


def _angle_mod_pi(a, b):
    d = abs((a - b + np.pi / 2) % np.pi - np.pi / 2)
    return d


@settings(max_examples=40, deadline=None)
@given(phi=st.floats(-np.pi, np.pi), a=st.floats(16, 28), ratio=st.floats(0.3, 0.6),
       cx=st.floats(30, 50), cy=st.floats(30, 50))
def test_mask_pca_closes_along_an_ellipses_minor_axis(phi, a, ratio, cx, cy):
    """An ellipse whose major axis is at phi: theta is phi + 90 deg (the minor axis, mod 180 deg) within
    2 deg, the centre is the ellipse's within 0.5 px (pixelisation), and w is the minor extent 2 b (+- 1.5 px)
    times 1.2."""
    from course_lib.baselines import MaskPCABaseline

    b = a * ratio
    mask = _ellipse((80, 80), cx, cy, a, b, phi)
    out = MaskPCABaseline(h=5.0).predict({"objects": [{"id": 1, "class": "e", "mask": mask}]})
    assert out.shape == (1, 6)
    x, y, w, h, theta, score = out[0]
    assert abs(x - cx) < 0.5 and abs(y - cy) < 0.5
    assert np.degrees(_angle_mod_pi(theta, phi + np.pi / 2)) < 2.0
    assert abs(w / 1.2 - 2 * b) < 1.5
    assert h == 5.0 and score == pytest.approx(mask.sum() / mask.size)
    assert -np.pi / 2 <= theta < np.pi / 2


def test_mask_pca_by_hand_and_its_options():
    """A 4 x 16 bar (rows 8..11, cols 2..17): minor axis vertical, theta = -pi/2, minor extent 4 px, so
    w = 4 * 1.2 = 4.8; h None -> 0.5 * w = 2.4; margin 0 -> w = 4; two bars sort by area."""
    from course_lib.baselines import MaskPCABaseline, mask_axes

    bar = _mask((20, 40), 8, 12, 2, 18)
    small = _mask((20, 40), 2, 5, 30, 32)  # 3 tall, 2 wide: minor axis horizontal (theta 0), extent 2
    c, t, minor, major = mask_axes(bar)
    assert c.tolist() == [9.5, 9.5] and t == pytest.approx(-np.pi / 2) and (minor, major) == (4.0, 16.0)
    out = MaskPCABaseline().predict({"objects": [{"id": 1, "class": "s", "mask": small},
                                                 {"id": 2, "class": "b", "mask": bar}]})
    np.testing.assert_allclose(out[0], [9.5, 9.5, 4.8, 2.4, -np.pi / 2, 64 / 800])
    np.testing.assert_allclose(out[1], [30.5, 3.0, 2.4, 1.2, 0.0, 6 / 800], atol=1e-12)
    np.testing.assert_allclose(MaskPCABaseline(h=3, margin=0).predict({"objects": [{"id": 1, "mask": bar}]})[0, 2:4], [4, 3])


def test_mask_pca_bad_input_names_the_argument():
    from course_lib.baselines import MaskPCABaseline, mask_axes

    for kwargs, name in [({"h": 0.0}, "h"), ({"h_fraction": -1.0}, "h_fraction"), ({"margin": -0.1}, "margin"),
                         ({"min_w_px": np.nan}, "min_w_px")]:
        with pytest.raises(ValueError, match=name):
            MaskPCABaseline(**kwargs)
    with pytest.raises(ValueError, match="mask: is empty"):
        mask_axes(np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="no object masks"):
        MaskPCABaseline().predict({"objects": []})


def test_mask_pca_segments_when_there_are_no_masks():
    """Without ground-truth masks (a real Cornell image), the rule runs on segment_objects' segments: here a
    tiny-set scene whose objects are dropped still gets grasps, inside the image, one per segment."""
    from course_lib.baselines import MaskPCABaseline
    from course_lib.datasets import load

    s = load("tiny")[10]
    s = {**s, "objects": []}
    out = MaskPCABaseline(h=6.0).predict(s)
    H, W = s["rgb"].shape[:2]
    assert out.ndim == 2 and out.shape[1] == 6 and len(out) >= 1
    assert np.all((out[:, 0] >= 0) & (out[:, 0] < W) & (out[:, 1] >= 0) & (out[:, 1] < H))


def test_mask_pca_checkpoint_round_trip(tmp_path):
    import torch

    from course_lib.baselines import MaskPCABaseline

    b = MaskPCABaseline(h=7.5, margin=0.3)
    back = MaskPCABaseline.from_checkpoint(b.save(tmp_path / "pca.pt"))
    assert (back.h, back.margin, back.h_fraction) == (7.5, 0.3, 0.5)
    frac = MaskPCABaseline.from_checkpoint(MaskPCABaseline(h=None, h_fraction=0.4).save(tmp_path / "f.pt"))
    assert frac.h is None and frac.h_fraction == 0.4
    with pytest.raises(ValueError, match="not a MaskPCABaseline"):
        MaskPCABaseline.from_checkpoint(MaskCentreBaseline(8.0, 3.0).save(tmp_path / "centre.pt"))
    torch.save({"kind": "MaskPCABaseline", "h": 1.0, "h_fraction": 0.5, "margin": -1.0, "min_w_px": 2.0},
               tmp_path / "neg.pt")
    with pytest.raises(ValueError, match="neg.pt: margin"):
        MaskPCABaseline.from_checkpoint(tmp_path / "neg.pt")
    assert MaskPCABaseline.from_samples([{"grasps": np.array([[0, 0, 10, 4, 0], [0, 0, 20, 6, 1]])}]).h == 5.0
