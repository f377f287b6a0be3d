"""Training-time augmentation (datasets/augment.py): flips and rotations with exact grasps, colour jitter,
camera effects, determinism and the untouched input."""

from __future__ import annotations

import copy
import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import checks, datasets
from course_lib.datasets import augment as aug
from course_lib.eventtypes import EVENT_DTYPE
from course_lib.grasp import to_corners
from course_lib.metrics import angle_diff

N_SAMPLES = 6  # the first tiny scenes: 1-5 objects, ~12 positives each


@pytest.fixture(scope="module")
def samples():
    ds = datasets.load("tiny")
    return [ds[i] for i in range(N_SAMPLES)]


def _label_at(sample, xy):
    """Per point (N, 2): the bit set of the objects whose mask holds its nearest pixel (0: none)."""
    h, w = sample["rgb"].shape[:2]
    col = np.clip(np.floor(xy[:, 0] + 0.5), 0, w - 1).astype(int)
    row = np.clip(np.floor(xy[:, 1] + 0.5), 0, h - 1).astype(int)
    out = np.zeros(len(xy), np.int64)
    for i, o in enumerate(sample["objects"]):
        out |= o["mask"][row, col].astype(np.int64) << i
    return out


def _same_grasps(a, b, atol=1e-6):
    """Rows equal, theta compared modulo pi."""
    assert a.shape == b.shape
    np.testing.assert_allclose(a[:, :4], b[:, :4], atol=atol)
    if len(a):
        assert np.all(np.diag(angle_diff(a, b)) < 1e-9)


def _assert_same_arrays(a, b):
    for key in ("rgb", "depth", "grasps", "neg_grasps"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert len(a["objects"]) == len(b["objects"])
    for oa, ob in zip(a["objects"], b["objects"]):
        np.testing.assert_array_equal(oa["mask"], ob["mask"])


def _square(n=5):
    return {"rgb": np.zeros((n, n, 3), np.uint8), "depth": np.zeros((n, n), np.float32), "K": np.eye(3)}


# --------------------------------------------------------------------------
# geometry: golden values and exact inverses


def test_a_quarter_turn_moves_a_pixel_and_a_grasp_as_the_conventions_say():
    """By hand: a 5 x 5 image turns about (2, 2).  A quarter turn counter-clockwise on screen (y down) takes the
    point right of the centre, (4, 2), to the point above it, (2, 0); the grasp there opening along +x (theta 0)
    then opens upwards on screen, theta pi/2, normalised to -pi/2."""
    s = _square()
    s["rgb"][2, 4] = 255
    s["depth"][2, 4] = 0.5
    s["grasps"] = np.array([[4.0, 2.0, 2.0, 1.0, 0.0]])
    out = aug.transform_sample(s, rotation_deg=90.0)
    assert out["rgb"][0, 2].tolist() == [255, 255, 255] and int(out["rgb"].sum()) == 3 * 255
    assert out["depth"][0, 2] == np.float32(0.5) and np.count_nonzero(out["depth"]) == 1
    _same_grasps(out["grasps"], np.array([[2.0, 0.0, 2.0, 1.0, -np.pi / 2]]))


def test_a_quarter_turn_of_a_square_image_is_numpys_rot90(samples):
    s = {k: samples[0][k] for k in ("rgb", "depth", "K")}
    s = {"rgb": s["rgb"][:200, :200].copy(), "depth": s["depth"][:200, :200].copy(), "K": s["K"]}
    out = aug.transform_sample(s, rotation_deg=90.0)
    np.testing.assert_array_equal(out["rgb"], np.rot90(s["rgb"]))  # rot90 turns counter-clockwise as displayed
    np.testing.assert_array_equal(out["depth"], np.rot90(s["depth"]))


@pytest.mark.parametrize("flip_h, flip_v, numpy_view", [
    (True, False, lambda a: a[:, ::-1]), (False, True, lambda a: a[::-1]), (True, True, lambda a: a[::-1, ::-1])])
def test_flips_are_numpys_flips_and_a_half_turn_is_both(samples, flip_h, flip_v, numpy_view):
    s = samples[1]
    out = aug.transform_sample(s, flip_h=flip_h, flip_v=flip_v)
    np.testing.assert_array_equal(out["rgb"], numpy_view(s["rgb"]))
    np.testing.assert_array_equal(out["depth"], numpy_view(s["depth"]))
    for o, m in zip(out["objects"], s["objects"]):
        np.testing.assert_array_equal(o["mask"], numpy_view(m["mask"]))
    if flip_h and flip_v:  # the warpAffine path (a rotation) puts pixels where the flip path does
        half = aug.transform_sample(s, rotation_deg=180.0)
        _assert_same_arrays({**half, "grasps": out["grasps"], "neg_grasps": out["neg_grasps"]}, out)
        _same_grasps(half["grasps"], out["grasps"], atol=1e-9)


@pytest.mark.parametrize("flip_h, flip_v", [(True, False), (False, True), (True, True)])
def test_flipping_twice_is_the_identity(samples, flip_h, flip_v):
    for s in samples:
        twice = aug.transform_sample(aug.transform_sample(s, flip_h, flip_v), flip_h, flip_v)
        for key in ("rgb", "depth"):
            np.testing.assert_array_equal(twice[key], s[key])
        for o, m in zip(twice["objects"], s["objects"]):
            np.testing.assert_array_equal(o["mask"], m["mask"])
        _same_grasps(twice["grasps"], s["grasps"])
        _same_grasps(twice["neg_grasps"], s["neg_grasps"])


def test_one_flip_mirrors_theta():
    """By hand: in a 3 x 5 image x -> 4 - x; a grasp at theta 0.5 mirrored left-right has theta -0.5, and so
    has one mirrored top-bottom (y -> 2 - y)."""
    g = np.array([[1.0, 1.0, 4.0, 2.0, 0.5]])
    _same_grasps(aug.transform_grasps(g, (3, 5), flip_h=True), np.array([[3.0, 1.0, 4.0, 2.0, -0.5]]))
    _same_grasps(aug.transform_grasps(g, (3, 5), flip_v=True), np.array([[1.0, 1.0, 4.0, 2.0, -0.5]]))
    _same_grasps(aug.transform_grasps(g, (3, 5), True, True), np.array([[3.0, 1.0, 4.0, 2.0, 0.5]]))


@settings(max_examples=25)
@given(i=st.integers(0, N_SAMPLES - 1), phi=st.floats(-180.0, 180.0), flip_h=st.booleans(), flip_v=st.booleans())
def test_rotating_by_phi_then_minus_phi_returns_the_grasps(samples, i, phi, flip_h, flip_v):
    s = samples[i]
    there = aug.transform_sample(s, flip_h=flip_h, flip_v=flip_v, rotation_deg=phi)
    back = aug.transform_sample(there, rotation_deg=-phi)
    back = aug.transform_sample(back, flip_h=flip_h, flip_v=flip_v)
    for key in ("grasps", "neg_grasps"):
        kept = np.array(there["meta"]["augment"][f"{key}_kept"], int)
        kept_back = np.array(back["meta"]["augment"]["previous"][f"{key}_kept"], int)
        original = s[key][kept[kept_back]]
        _same_grasps(back[key], original, atol=1e-6)  # within a pixel asked; the grasp map is exact
    # the images come back too, up to the resampling, where neither turn filled
    valid = (back["depth"] > 0) & (s["depth"] > 0)
    assert np.mean(back["depth"][valid] == s["depth"][valid]) > 0.9


@settings(max_examples=40)
@given(g=st.lists(st.tuples(st.floats(-50, 400), st.floats(-50, 300), st.floats(1, 90), st.floats(1, 40),
                            st.floats(-4, 4)), min_size=1, max_size=6),
       phi=st.floats(-180.0, 180.0), flip_h=st.booleans(), flip_v=st.booleans())
def test_the_corners_of_the_transformed_grasps_are_the_transformed_corners(g, phi, flip_h, flip_v):
    g = np.array(g)
    shape = (260, 346)
    A = aug.geometry_matrix(shape, flip_h, flip_v, phi)
    mapped = to_corners(g) @ A[:, :2].T + A[:, 2]
    corners = to_corners(aug.transform_grasps(g, shape, flip_h, flip_v, phi))
    d = np.linalg.norm(mapped[:, :, None, :] - corners[:, None, :, :], axis=-1)  # (N, 4, 4)
    assert np.all(d.min(axis=2) < 1e-6) and np.all(d.min(axis=1) < 1e-6)  # the same four points


# --------------------------------------------------------------------------
# grasps stay on their objects


@settings(max_examples=30)
@given(i=st.integers(0, N_SAMPLES - 1), seed=st.integers(0, 2**32 - 1))
def test_every_kept_grasp_sits_on_the_object_it_sat_on(samples, i, seed):
    s = samples[i]
    out = aug.augment(s, np.random.default_rng(seed))
    rec = out["meta"]["augment"]
    for key in ("grasps", "neg_grasps"):
        before = _label_at(s, s[key][:, :2])
        if key == "grasps":
            assert np.all(before > 0)  # the generator's rule: a positive's centre pixel shows its object
        kept = np.array(rec[f"{key}_kept"], int)
        after = _label_at(out, out[key][:, :2])
        np.testing.assert_array_equal(after, before[kept])
        h, w = out["rgb"].shape[:2]
        assert np.all((out[key][:, 0] >= -0.5) & (out[key][:, 0] < w - 0.5))
        assert np.all((out[key][:, 1] >= -0.5) & (out[key][:, 1] < h - 0.5))


def test_no_kept_grasp_leaves_its_object_over_every_tiny_scene():
    """The exhaustive version: every tiny scene at nine angles.  Nearest-neighbour resampling moves a mask's
    edge by up to a pixel, so without the drop rule about 1 kept grasp in 500 (those centred on an edge pixel)
    would land beside its object here; with it, none does, and few are dropped for it."""
    ds = datasets.load("tiny")
    n_kept = 0
    for i in range(len(ds)):
        s = ds[i]
        for phi in (-157.0, -120.5, -89.0, -45.3, -10.0, 7.7, 33.0, 91.0, 135.2):
            out = aug.transform_sample(s, flip_h=phi < 0, rotation_deg=phi)
            for key in ("grasps", "neg_grasps"):
                kept = np.array(out["meta"]["augment"][f"{key}_kept"], int)
                np.testing.assert_array_equal(_label_at(out, out[key][:, :2]), _label_at(s, s[key][:, :2])[kept])
                n_kept += len(kept)
    assert n_kept > 4000


@settings(max_examples=20)
@given(i=st.integers(0, N_SAMPLES - 1), phi=st.floats(-180.0, 180.0), flip_h=st.booleans())
def test_grasps_well_inside_their_object_and_the_image_are_kept(samples, i, phi, flip_h):
    """The drop rule only bites at mask edges: a centre 3 px inside its object (the nearest-neighbour
    resampling moves an edge by under 2 px) that lands 2 px inside the image is kept."""
    s = samples[i]
    out = aug.transform_sample(s, flip_h=flip_h, rotation_deg=phi)
    kept = set(out["meta"]["augment"]["grasps_kept"])
    label = _label_at(s, s["grasps"][:, :2])
    mapped = aug.transform_grasps(s["grasps"], s["rgb"].shape[:2], flip_h, False, phi)
    h, w = s["rgb"].shape[:2]
    for j, (g, lab) in enumerate(zip(s["grasps"], label)):
        k = int(np.log2(lab))
        inside = cv2.distanceTransform(s["objects"][k]["mask"].astype(np.uint8), cv2.DIST_L2, 5)
        deep = inside[int(round(g[1])), int(round(g[0]))] >= 3
        x, y = mapped[j, :2]
        in_image = 2 <= x <= w - 3 and 2 <= y <= h - 3
        if deep and in_image:
            assert j in kept


def test_grasps_leaving_the_image_are_dropped_and_the_lists_follow(samples):
    s = samples[0]
    out = aug.transform_sample(s, rotation_deg=90.0)  # a wide image turned: its left and right ends leave
    rec = out["meta"]["augment"]
    assert rec["grasps_dropped"] + len(out["grasps"]) == len(s["grasps"])
    ids = np.asarray(s["meta"]["grasp_ids"])
    assert list(out["meta"]["grasp_ids"]) == ids[rec["grasps_kept"]].tolist()
    assert list(out["meta"]["neg_kinds"]) == [s["meta"]["neg_kinds"][j] for j in rec["neg_grasps_kept"]]
    far = aug.transform_grasps(s["grasps"], s["rgb"].shape[:2], rotation_deg=90.0)
    outside = (far[:, 1] < -0.5) | (far[:, 1] >= s["rgb"].shape[0] - 0.5)
    assert not set(np.flatnonzero(outside)) & set(rec["grasps_kept"])


# --------------------------------------------------------------------------
# photometric


def test_colour_jitter_golden_values():
    """By hand: +120 degrees about the grey axis takes red to green; saturation 0 leaves each pixel's
    luminance (0.2126 * 200 + 0.7152 * 100 + 0.0722 * 50 = 117.65 -> 118) in all three channels; brightness 2
    doubles (and clips); contrast 0 gives the mean luminance everywhere."""
    red = np.zeros((1, 1, 3), np.uint8)
    red[..., 0] = 255
    assert aug.colour_jitter(red, hue_deg=120.0)[0, 0].tolist() == [0, 255, 0]
    px = np.array([[[200, 100, 50]]], np.uint8)
    assert aug.colour_jitter(px, saturation=0.0)[0, 0].tolist() == [118, 118, 118]
    assert aug.colour_jitter(px, brightness=2.0)[0, 0].tolist() == [255, 200, 100]
    two = np.array([[[0, 0, 0], [200, 200, 200]]], np.uint8)
    assert aug.colour_jitter(two, contrast=0.0).tolist() == [[[100, 100, 100], [100, 100, 100]]]


def test_camera_rgb_exposure_and_white_balance():
    """+1 EV doubles the linear signal: mid-grey code 118 (0.18) -> 0.36 -> 162 (the shot noise averages out);
    a red gain of 1.2 on 0.18 gives 0.216 -> 128 in the red channel only."""
    grey = np.full((100, 100, 3), 118, np.uint8)
    rng = np.random.default_rng(0)
    up = aug.camera_rgb(grey, rng, response=aug.sensor.ColourResponse(1.0, (1.0, 1.0, 1.0)))
    assert up.mean() == pytest.approx(162, abs=0.6)
    red = aug.camera_rgb(grey, rng, response=aug.sensor.ColourResponse(0.0, (1.2, 1.0, 1.0)))
    assert red[..., 0].mean() == pytest.approx(128, abs=0.6) and red[..., 1].mean() == pytest.approx(118, abs=0.6)


def test_camera_depth_noise_grows_with_depth_squared_and_holes_take_their_fraction():
    """The disparity noise is one std in pixels, so the depth error is Z**2 / fb times it: from 0.5 m to 1 m
    it grows four-fold (quantisation off, so only the noise counts)."""
    rng = np.random.default_rng(1)
    near, far = (aug.camera_depth(np.full((120, 160), z, np.float32), rng, noise_disparity_px=0.1, quantise=False)
                 for z in (0.5, 1.0))
    ratio = far[far > 0].std() / near[near > 0].std()
    assert 3.2 < ratio < 4.8
    holes = aug.camera_depth(np.full((260, 346), 0.7, np.float32), rng, hole_fraction=0.1)
    assert 0.05 < np.mean(holes == 0) < 0.15
    still = aug.camera_depth(np.full((260, 346), 0.7, np.float32), rng)  # no noise, no holes: requantised only
    assert np.mean(still == 0) < 0.01 and np.all(np.abs(still[still > 0] - 0.7) < 2 * aug.sensor.DEPTH_UNIT_M)


@settings(max_examples=15)
@given(i=st.integers(0, N_SAMPLES - 1), seed=st.integers(0, 2**32 - 1))
def test_photometric_changes_keep_dtype_shape_and_missing_readings(samples, i, seed):
    s = samples[i]
    out = aug.augment(s, np.random.default_rng(seed), flip=False, rotate=False)
    assert out["rgb"].dtype == np.uint8 and out["rgb"].shape == s["rgb"].shape
    assert not np.array_equal(out["rgb"], s["rgb"])
    checks.check_depth(out["depth"], shape=s["rgb"].shape[:2])
    assert out["depth"].dtype == np.float32
    assert np.all(out["depth"][s["depth"] == 0] == 0)  # a missing reading stays missing
    _assert_same_arrays({**out, "rgb": s["rgb"], "depth": s["depth"]}, s)  # and nothing geometric changed


# --------------------------------------------------------------------------
# the wrapper: identity, determinism, switches, the untouched input


def test_identity_settings_return_equal_arrays(samples):
    s = samples[2]
    out = aug.augment(s, np.random.default_rng(0), flip=False, rotate=False, jitter=False, camera=False)
    _assert_same_arrays(out, s)
    np.testing.assert_array_equal(out["K"], s["K"])
    _assert_same_arrays(aug.transform_sample(s), s)
    np.testing.assert_array_equal(aug.colour_jitter(s["rgb"]), s["rgb"])
    out = aug.augment(s, np.random.default_rng(0), max_rotation_deg=0.0, flip=False, jitter=False, camera=False)
    _assert_same_arrays(out, s)


@settings(max_examples=10)
@given(i=st.integers(0, N_SAMPLES - 1), seed=st.integers(0, 2**32 - 1))
def test_the_same_seed_gives_the_same_sample(samples, i, seed):
    a = aug.augment(samples[i], np.random.default_rng(seed))
    b = aug.augment(samples[i], np.random.default_rng(seed))
    _assert_same_arrays(a, b)
    assert a["meta"]["augment"] == b["meta"]["augment"]
    c = aug.augment(samples[i], np.random.default_rng(seed + 1))
    assert not np.array_equal(a["rgb"], c["rgb"])


def test_turning_one_part_off_leaves_the_other_draws(samples):
    s = samples[0]
    full = aug.augment(s, np.random.default_rng(3))["meta"]["augment"]
    no_jitter = aug.augment(s, np.random.default_rng(3), jitter=False)["meta"]["augment"]
    no_flip = aug.augment(s, np.random.default_rng(3), flip=False)["meta"]["augment"]
    assert no_jitter["jitter"] is None and no_jitter["camera"] == full["camera"]
    assert no_jitter["rotation_deg"] == full["rotation_deg"] == no_flip["rotation_deg"]
    assert no_flip["jitter"] == full["jitter"] and not no_flip["flip_h"] and not no_flip["flip_v"]


def test_the_input_sample_is_untouched_and_shares_no_memory(samples):
    s = samples[3]
    before = copy.deepcopy(s)
    out = aug.augment(s, np.random.default_rng(5))
    _assert_same_arrays(s, before)
    np.testing.assert_array_equal(s["K"], before["K"])
    assert s["meta"] == before["meta"] and "augment" not in s["meta"]
    arrays = [("rgb", "rgb"), ("depth", "depth"), ("K", "K"), ("grasps", "grasps"), ("neg_grasps", "neg_grasps")]
    for a, b in arrays:
        assert not np.shares_memory(out[a], s[b]), a
    for o, m in zip(out["objects"], s["objects"]):
        assert not np.shares_memory(o["mask"], m["mask"])
    out["meta"]["paths"]["rgb"] = "changed"
    assert s["meta"]["paths"]["rgb"] != "changed"
    # an identity run copies too
    same = aug.augment(s, np.random.default_rng(5), flip=False, rotate=False, jitter=False, camera=False)
    assert not np.shares_memory(same["rgb"], s["rgb"]) and not np.shares_memory(same["K"], s["K"])


def test_meta_records_the_draws_as_json(samples):
    out = aug.augment(samples[0], np.random.default_rng(11))
    rec = json.loads(json.dumps(out["meta"]["augment"]))
    assert set(rec) >= {"flip_h", "flip_v", "rotation_deg", "matrix", "grasps_kept", "grasps_dropped", "jitter",
                        "camera"}
    assert -180 <= rec["rotation_deg"] <= 180 and np.shape(rec["matrix"]) == (2, 3)
    assert set(rec["jitter"]) == {"brightness", "contrast", "saturation", "hue_deg"}
    again = aug.augment(out, np.random.default_rng(12))
    assert again["meta"]["augment"]["previous"] == out["meta"]["augment"]


def test_a_rendered_sample_keeps_its_top_level_lists_and_instances():
    from course_lib.datasets import synthetic

    s = synthetic.render_scene(3)
    out = aug.transform_sample(s, flip_h=True, rotation_deg=30.0)
    kept = out["meta"]["augment"]["grasps_kept"]
    np.testing.assert_array_equal(out["grasp_ids"], s["grasp_ids"][kept])
    assert len(out["neg_kinds"]) == len(out["neg_grasps"]) == len(out["neg_grasp_ids"])
    assert out["instances"].dtype == s["instances"].dtype
    for o in out["objects"]:
        np.testing.assert_array_equal(o["mask"], out["instances"] == o["id"])
    assert out["depth_true"].dtype == np.float32 and np.all(out["depth_true"][out["depth"] > 0] > 0)


def test_expand_keeps_the_originals_and_each_samples_versions_are_its_own(samples):
    two = aug.expand(samples[:2], factor=4, seed=1)
    assert len(two) == 8
    _assert_same_arrays(two[0], samples[0])
    assert "augment" not in two[0]["meta"] and "augment" in two[1]["meta"]
    one = aug.expand(samples[:1], factor=4, seed=1)
    for a, b in zip(one, two[:4]):
        _assert_same_arrays(a, b)
    other = aug.expand(samples[:1], factor=4, seed=2)
    assert not np.array_equal(other[1]["rgb"], one[1]["rgb"])
    flips = aug.expand(samples[:1], factor=3, rotate=False, jitter=False, camera=False)
    assert all(f["meta"]["augment"]["rotation_deg"] == 0.0 for f in flips[1:])


# --------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("kwargs, name", [
    ({"sample": "not a sample"}, "sample"),
    ({"rng": "seven"}, "rng"),
    ({"rng": np.random.RandomState(0)}, "rng"),
    ({"flip": 1}, "flip"),
    ({"rotate": "yes"}, "rotate"),
    ({"jitter": None}, "jitter"),
    ({"camera": 0.5}, "camera"),
    ({"max_rotation_deg": 270}, "max_rotation_deg"),
    ({"max_rotation_deg": float("nan")}, "max_rotation_deg"),
])
def test_bad_arguments_raise_naming_the_argument(samples, kwargs, name):
    args = {"sample": samples[0], "rng": np.random.default_rng(0), **kwargs}
    sample, rng = args.pop("sample"), args.pop("rng")
    with pytest.raises(ValueError, match=rf"^{name}"):
        aug.augment(sample, rng, **args)


def test_bad_samples_and_other_arguments_raise(samples):
    s = samples[0]
    with pytest.raises(ValueError, match=r"^sample\['rgb'\]"):
        aug.augment({**s, "rgb": s["rgb"].astype(np.float32)}, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^sample\['events'\]"):
        aug.augment({**s, "events": np.zeros(0, EVENT_DTYPE)}, np.random.default_rng(0))
    with pytest.raises(ValueError, match="^factor"):
        aug.expand(samples[:1], factor=0)
    with pytest.raises(ValueError, match="^samples"):
        aug.expand(5)
    with pytest.raises(ValueError, match=r"^samples\[0\]"):
        aug.expand([{"rgb": 1}])
    with pytest.raises(ValueError, match="^hue_deg"):
        aug.colour_jitter(s["rgb"], hue_deg=float("inf"))
    with pytest.raises(ValueError, match="^hole_fraction"):
        aug.camera_depth(s["depth"], np.random.default_rng(0), hole_fraction=2.0)
    with pytest.raises(ValueError, match="^g"):
        aug.transform_grasps(np.zeros((2, 4)), (10, 10))


def test_a_grasp_whose_centre_pixel_comes_from_the_fill_is_dropped():
    """By hand: an 11 x 11 image turned 45 degrees about (5, 5).  A centre at (-0.4, 5), just inside the image,
    goes to (1.18, 8.82); its pixel (1, 9) comes from (-0.66, 5), outside the source: fill, so the grasp is
    dropped.  One at (0.4, 5) goes to (1.75, 8.25), pixel (2, 8) from (0.76, 5): kept."""
    s = _square(11)
    s["depth"][:] = 0.7
    s["grasps"] = np.array([[-0.4, 5.0, 3.0, 2.0, 0.0], [0.4, 5.0, 3.0, 2.0, 0.0]])
    out = aug.transform_sample(s, rotation_deg=45.0)
    assert out["meta"]["augment"]["grasps_kept"] == [1]
    assert out["depth"][9, 1] == 0.0 and out["depth"][8, 2] == np.float32(0.7)  # nearest: fill, and not


def test_events_pass_through_when_nothing_geometric_is_on(samples):
    ev = np.array([(0, 1, 2, 1), (5, 3, 0, -1)], dtype=EVENT_DTYPE)
    out = aug.augment({**samples[0], "events": ev}, np.random.default_rng(0), flip=False, rotate=False)
    np.testing.assert_array_equal(out["events"], ev)
    assert not np.shares_memory(out["events"], ev)
    with pytest.raises(ValueError, match="^shape"):
        aug.geometry_matrix((0, 5))
    with pytest.raises(ValueError, match="^flip_h"):
        aug.transform_sample(samples[0], flip_h="no")


def test_a_bare_sample_without_objects_or_meta_is_augmented():
    """A Cornell-like sample (rgb, depth, K, grasps only): only the in-image and fill rules apply."""
    rng = np.random.default_rng(0)
    s = {"rgb": rng.integers(0, 256, (60, 80, 3)).astype(np.uint8),
         "depth": np.full((60, 80), 0.6, np.float32), "K": np.eye(3),
         "grasps": np.array([[40.0, 30.0, 10.0, 5.0, 0.3], [1.0, 1.0, 10.0, 5.0, 0.0]])}
    out = aug.augment(s, np.random.default_rng(4), max_rotation_deg=30.0)
    assert set(out) == {"rgb", "depth", "K", "grasps", "meta"} and set(s) == {"rgb", "depth", "K", "grasps"}
    assert 0 in out["meta"]["augment"]["grasps_kept"]  # the central grasp stays
    assert out["depth"].dtype == np.float32 and out["rgb"].shape == (60, 80, 3)


@settings(max_examples=10)
@given(i=st.integers(0, N_SAMPLES - 1), seed=st.integers(0, 2**32 - 1))
def test_the_fill_stays_black_under_the_colour_jitter(samples, i, seed):
    s = samples[i]
    out = aug.augment(s, np.random.default_rng(seed), camera=False)
    rec = out["meta"]["augment"]
    ones = {"rgb": np.full_like(s["rgb"], 255), "depth": np.ones_like(s["depth"]), "K": s["K"]}
    fill = aug.transform_sample(ones, rec["flip_h"], rec["flip_v"], rec["rotation_deg"])["depth"] == 0
    assert np.all(out["depth"][fill] == 0)
    deep = cv2.erode(fill.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # bilinear rgb blends at the edge
    assert np.all(out["rgb"][deep] == 0)


@pytest.mark.parametrize("n_objects", [1, 17, 70])
def test_many_masks_are_packed_and_turned_alike(n_objects):
    """Masks travel as bits of uint16 planes, four planes a warp call: 17 needs two planes, 70 two calls.
    Each must come out as that mask alone, as uint8, under cv2.warpAffine with the nearest neighbour."""
    rng = np.random.default_rng(n_objects)
    s = _square(40)
    s["objects"] = [{"id": k + 1, "class": "box", "mask": rng.random((40, 40)) < 0.3} for k in range(n_objects)]
    out = aug.transform_sample(s, flip_h=True, rotation_deg=33.0)
    A = aug.geometry_matrix((40, 40), flip_h=True, rotation_deg=33.0)
    for o, m in zip(out["objects"], s["objects"]):
        alone = cv2.warpAffine(m["mask"].astype(np.uint8), A, (40, 40), flags=cv2.INTER_NEAREST) > 0
        np.testing.assert_array_equal(o["mask"], alone)
        assert o["mask"].dtype == bool and o["id"] == m["id"]
    assert out["objects"][-1]["mask"].sum() > 0
