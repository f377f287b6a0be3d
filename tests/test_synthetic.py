"""Tests of the synthetic scene generator (course_lib.datasets.synthetic)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from build_helpers import assert_same_files, kill_on_call
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets import synthetic as sy
from course_lib.datasets.synthetic import arguments
from course_lib.datasets.synthetic import layout as layout_mod
from course_lib.datasets.synthetic import render as R_
from course_lib.datasets.synthetic import scene as scene_model
from course_lib.datasets.synthetic import sensor
from course_lib.datasets.synthetic import shapes as S
from course_lib.grasp import normalize_angle

H, W = sy.SHAPES["davis"]
PRISMS = tuple(f for f in sy.FAMILIES if f not in sy.CURVED)  # the tests of the analytic prism caster use these


def _scene_and_sample(seed, **opts):
    """The internal scene and the public sample of one seed with the same options."""
    sample = sy.render_scene(seed, **opts)
    size = opts.pop("size", "davis")
    light, shadows = opts.pop("light", "light"), opts.pop("shadows", False)
    layout = opts.pop("layout", None)
    shape, kw = arguments.scene_args(size, None, light, shadows, **{**arguments.SCENE_DEFAULTS, **opts})
    return scene_model.make_scene(seed, shape, layout=layout_mod.check_layout(layout), **kw), sample


def _backproject(sample):
    """Table-frame points (H, W, 3) of depth_true, from K and the camera pose in meta."""
    K = sample["K"]
    Rot, C = np.array(sample["meta"]["camera_R"]), np.array(sample["meta"]["camera_C"])
    v, u = np.mgrid[0:H, 0:W].astype(float)
    z = sample["depth_true"].astype(float)
    pc = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    return pc @ Rot + C  # = R.T @ pc + C per pixel


def _grow(prims, eps):
    """The primitives grown (eps > 0) or shrunk (eps < 0) by eps metres, for boundary tolerance."""
    out = []
    for p in prims:
        if p.kind == "annulus":
            out.append(p._replace(a=p.a + eps, b=max(p.b - eps, 1e-9)))
        else:
            out.append(p._replace(a=p.a + eps, b=p.b + eps if p.kind == "rect" else p.b))
    return out


def _angle_gap(a, b):
    d = np.abs(normalize_angle(a - b))
    return np.minimum(d, np.pi - d)


# --------------------------------------------------------------------------
# determinism, shapes


def test_same_seed_gives_identical_samples_and_different_seeds_differ():
    a, b, c = sy.render_scene(5, shadows=True), sy.render_scene(5, shadows=True), sy.render_scene(6, shadows=True)
    for key in ("rgb", "depth", "depth_true", "K", "grasps", "neg_grasps", "instances"):
        assert a[key].tobytes() == b[key].tobytes(), key
    assert a["meta"] == b["meta"] and a["neg_kinds"] == b["neg_kinds"]
    assert [o["mask"].tobytes() for o in a["objects"]] == [o["mask"].tobytes() for o in b["objects"]]
    assert not np.array_equal(a["rgb"], c["rgb"])
    assert not np.array_equal(a["depth_true"], c["depth_true"])


def test_shapes_dtypes_and_intrinsics():
    s = sy.render_scene(1)
    assert s["rgb"].shape == (H, W, 3) and s["rgb"].dtype == np.uint8
    assert s["depth"].shape == (H, W) and s["depth"].dtype == np.float32
    assert s["depth_true"].dtype == np.float32 and s["instances"].dtype == np.uint16
    assert s["K"].dtype == np.float64 and s["K"].shape == (3, 3)
    assert s["K"][0, 0] == s["K"][1, 1] == 300.0
    assert (s["K"][0, 2], s["K"][1, 2]) == ((W - 1) / 2, (H - 1) / 2)
    for key in ("grasps", "neg_grasps"):
        assert s[key].ndim == 2 and s[key].shape[1] == 5 and s[key].dtype == np.float64
    assert len(s["grasp_ids"]) == len(s["grasps"]) and len(s["neg_kinds"]) == len(s["neg_grasps"])
    ids = [o["id"] for o in s["objects"]]
    assert ids == list(range(1, len(ids) + 1))
    for o in s["objects"]:
        assert o["mask"].shape == (H, W) and o["mask"].dtype == bool and o["mask"].any()
        assert np.array_equal(o["mask"], s["instances"] == o["id"])
        assert 0.005 < o["height_m"] <= 0.08 and o["class"] in sy.FAMILIES
    m = s["meta"]
    assert m["source"] == "synthetic" and m["seed"] == 1 and m["light"] == "light"
    assert 0.4 <= m["camera_height_m"] <= 0.8 and 0 <= m["tilt_deg"] <= 4


def test_cornell_size_and_custom_shape():
    s = sy.render_scene(2, size="cornell")
    assert s["rgb"].shape == (480, 640, 3) and s["depth"].shape == (480, 640)
    assert s["K"][0, 0] == pytest.approx(300 * 480 / 260) and s["K"][0, 2] == 319.5
    t = sy.render_scene(2, shape=(120, 160))
    assert t["rgb"].shape == (120, 160, 3) and t["K"][0, 0] == pytest.approx(300 * 120 / 260)


# --------------------------------------------------------------------------
# depth


def test_table_depth_is_the_ray_plane_intersection():
    """A table pixel's depth is Z = -d / (n . r) for the ray r = K^-1 (u, v, 1) and the plane (n, d) in meta."""
    s = sy.render_scene(3, tilt_deg=(3.0, 4.0))
    a, b, c, d = s["meta"]["table_plane"]
    assert d > 0 and np.isclose(np.hypot(np.hypot(a, b), c), 1.0)
    K = s["K"]
    v, u = np.mgrid[0:H, 0:W].astype(float)
    expected = -d / (a * (u - K[0, 2]) / K[0, 0] + b * (v - K[1, 2]) / K[1, 1] + c)
    table = s["instances"] == 0
    assert table.mean() > 0.5
    np.testing.assert_allclose(s["depth_true"][table], expected[table], rtol=1e-6)
    assert s["meta"]["tilt_deg"] >= 3.0 and expected.max() - expected.min() > 0.01  # the tilt shows


def test_straight_down_golden_depths_and_grasp_widths():
    """Camera straight down at H = 0.5 m over a single can of height h and radius R.

    By hand: every table pixel is at depth 0.5 exactly; the pixel under the
    can's centre sees its top, at 0.5 - h; a grasp across the can opens
    2 R + 2 * margin at depth 0.5 - h, so it is f * (2 R + 0.01) / (0.5 - h)
    pixels wide and f * jaw / (0.5 - h) high, with f = 300.
    """
    scene, s = _scene_and_sample(4, families=["can"], n_objects=1, camera_height_m=0.5, tilt_deg=0.0)
    ob = scene.objects[0]
    h, radius = ob.spec.height_m, ob.spec.prims[0].a
    assert np.all(s["depth_true"][s["instances"] == 0] == np.float32(0.5))
    x, y, _ = s["objects"][0]["pose"]
    col, row = int(round(W / 2 - 0.5 + 300 * x / 0.5)), int(round(H / 2 - 0.5 - 300 * y / 0.5))
    assert s["depth_true"][row, col] == pytest.approx(0.5 - h, abs=1e-6)
    assert len(s["grasps"]) >= 3
    np.testing.assert_allclose(s["grasps"][:, 2], 300 * (2 * radius + 0.01) / (0.5 - h), rtol=1e-9)
    np.testing.assert_allclose(s["grasps"][:, 3], 300 * 0.018 / (0.5 - h), rtol=1e-9)


def test_object_pixels_lie_on_their_object_and_nothing_is_in_front():
    """Back-project every pixel with depth_true: an object's pixel is on that prism's surface
    (footprint, 0 <= z <= h), a table pixel is at z = 0 outside every footprint, and points on
    the ray in front of it are outside every prism -- so occlusion (the taller wins) is exact."""
    scene, s = _scene_and_sample(11, touching=True, n_objects=5, shadows=True, families=PRISMS)
    P = _backproject(s)
    owner = s["instances"]
    heights = {ob.id: ob.spec.height_m for ob in scene.objects}
    for ob in scene.objects:
        sel = owner == ob.id
        px, py, pz = P[sel].T
        assert np.all(pz > -1e-6) and np.all(pz < heights[ob.id] + 1e-6)
        assert np.all(S.inside(_grow(ob.prims, 1e-6), px, py))
        # the top face is seen: some pixels sit exactly at the object's height
        assert np.mean(np.abs(pz - heights[ob.id]) < 1e-6) > 0.3
    tx, ty, tz = P[owner == 0].T
    assert np.all(np.abs(tz) < 1e-6)
    all_shrunk = [p for ob in scene.objects for p in _grow(ob.prims, -1e-6)]
    assert not np.any(S.inside(all_shrunk, tx, ty))
    C = np.array(s["meta"]["camera_C"])
    pts = P[::2, ::2].reshape(-1, 3)
    for frac in (0.3, 0.6, 0.9, 0.97, 0.995):
        q = C + frac * (pts - C)
        for ob in scene.objects:
            assert not np.any((q[:, 2] < heights[ob.id] - 1e-6) & S.inside(_grow(ob.prims, -1e-6), q[:, 0], q[:, 1]))


def test_wall_normals_face_the_camera():
    """A ray enters a prism through a wall whose outward normal points back towards the camera."""
    scene, _ = _scene_and_sample(14, n_objects=5, camera_height_m=0.4, tilt_deg=(2.0, 4.0), families=PRISMS)
    view = R_.cast(scene.objects, scene.K, scene.R, scene.C0, scene.rays)
    x, y, _ = view.points()
    w = view.wall
    assert w.sum() > 100
    np.testing.assert_allclose(np.hypot(view.nx[w], view.ny[w]), 1.0, rtol=1e-9)
    facing = view.nx[w] * (scene.C0[0] - x[w]) + view.ny[w] * (scene.C0[1] - y[w])
    assert np.all(facing > -1e-9)
    # and it is the normal of the face that was hit: a step along it leaves the solid, a step back enters it
    eps = 2e-4
    for ob in scene.objects:
        sel = w & (view.owner == ob.id)
        px, py, nx, ny = x[sel], y[sel], view.nx[sel], view.ny[sel]
        assert np.mean(~S.inside(ob.prims, px + eps * nx, py + eps * ny)) > 0.99
        assert np.mean(S.inside(ob.prims, px - eps * nx, py - eps * ny)) > 0.99


def test_masks_are_closer_than_the_table():
    s = sy.render_scene(8, n_objects=4)
    a, b, c, d = s["meta"]["table_plane"]
    K = s["K"]
    v, u = np.mgrid[0:H, 0:W].astype(float)
    table = -d / (a * (u - K[0, 2]) / K[0, 0] + b * (v - K[1, 2]) / K[1, 1] + c)
    for o in s["objects"]:
        gap = table[o["mask"]] - s["depth_true"][o["mask"]]
        assert np.all(gap > -1e-6)
        assert np.median(gap) > 0.5 * o["height_m"]


def test_depth_noise_missing_readings_and_quantisation():
    fracs = []
    for seed in range(8):
        s = sy.render_scene(seed, framing="table")  # the bounds below hold for tables 0.4-0.8 m away
        d, dt = s["depth"], s["depth_true"]
        assert np.all(dt > 0)
        missing = d == 0
        fracs.append(missing.mean())
        err = np.abs(d[~missing] - dt[~missing])
        assert err.max() < 0.013  # 4.3 sigma at 0.8 m plus one disparity step
        assert 0 < np.std(d[~missing] - dt[~missing]) < 0.004
        assert np.all(np.isclose(d[~missing] * 4096, np.rint(d[~missing] * 4096)))
    assert min(fracs) > 0 and max(fracs) < 0.15


def test_depth_noise_grows_with_distance():
    """The structured-light error grows about as Z**2: (0.8 / 0.4)**2 = 4 between the two heights."""
    near = sy.render_scene(9, camera_height_m=0.4, tilt_deg=0.0, n_objects=1)
    far = sy.render_scene(9, camera_height_m=0.8, tilt_deg=0.0, n_objects=1)

    def spread(s):
        ok = (s["instances"] == 0) & (s["depth"] > 0)
        return np.std(s["depth"][ok] - s["depth_true"][ok])

    assert 2.5 < spread(far) / spread(near) < 6  # about Z**2 (the depth model is sensor's: test_synthetic_sensor)


# --------------------------------------------------------------------------
# objects


def test_every_family_appears_across_seeds():
    seen = {o["class"] for seed in range(30) for o in sy.render_scene(seed)["objects"]}
    assert seen == set(sy.FAMILIES)
    assert len(sy.FAMILIES) >= 8


@pytest.mark.parametrize("family", sy.FAMILIES)
def test_families_can_be_forced(family):
    s = sy.render_scene(20, families=[family], n_objects=2)
    assert s["objects"] and all(o["class"] == family for o in s["objects"])


def test_touching_scenes_touch_and_apart_scenes_do_not():
    touching = [sy.render_scene(seed, touching=True, n_objects=3)["meta"]["touching"] for seed in range(6)]
    apart = [sy.render_scene(seed, touching=False, n_objects=3)["meta"]["touching"] for seed in range(6)]
    assert sum(touching) >= 3 and not any(apart)


# --------------------------------------------------------------------------
# grasps


def test_positive_grasps_lie_on_their_objects_and_fit_the_gripper():
    """w_px <= f * (max_opening + 2 margin) / Z at the grasp's surface depth Z (5 % for the tilt)."""
    for seed in range(10):
        s = sy.render_scene(seed)
        f = s["K"][0, 0]
        g, ids = s["grasps"], s["grasp_ids"]
        col, row = np.rint(g[:, 0]).astype(int), np.rint(g[:, 1]).astype(int)
        assert np.array_equal(s["instances"][row, col], ids)
        z = s["depth_true"][row, col]
        assert np.all(g[:, 2] <= f * (0.08 + 0.01) / z * 1.05)


def test_smaller_gripper_gives_narrower_positives():
    for seed in range(5):
        s = sy.render_scene(seed, max_opening_m=0.03, tilt_deg=0.0)
        g = s["grasps"]
        z = s["depth_true"][np.rint(g[:, 1]).astype(int), np.rint(g[:, 0]).astype(int)]
        assert np.all(g[:, 2] <= s["K"][0, 0] * (0.03 + 0.01) / z + 1e-9)


def test_negatives_are_too_wide_off_object_or_turned():
    kinds = set()
    for seed in range(10):
        s = sy.render_scene(seed, tilt_deg=0.0)
        f, neg, inst = s["K"][0, 0], s["neg_grasps"], s["instances"]
        col, row = np.rint(neg[:, 0]).astype(int), np.rint(neg[:, 1]).astype(int)
        for j, kind in enumerate(s["neg_kinds"]):
            kinds.add(kind)
            on = inst[row[j], col[j]]
            if kind == "too_wide":
                assert on == s["neg_grasp_ids"][j] > 0
                assert neg[j, 2] > f * 0.08 / s["depth_true"][row[j], col[j]]
            elif kind == "off_object":
                assert on == 0 and s["neg_grasp_ids"][j] == 0
            else:
                assert kind == "wrong_angle" and on == s["neg_grasp_ids"][j]
                same = (s["grasp_ids"] == on) & (np.hypot(*(s["grasps"][:, :2] - neg[j, :2]).T) < 1e-6)
                assert same.any()
                gap = _angle_gap(s["grasps"][same, 4], neg[j, 4])
                assert np.all((gap > np.radians(45) - 1e-9) & (gap < np.radians(90) + 1e-9))
    assert kinds == {"too_wide", "off_object", "wrong_angle"}


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), light=st.sampled_from(["light", "dark"]), shadows=st.booleans())
def test_all_grasps_are_valid_rectangles(seed, light, shadows):
    s = sy.render_scene(seed, light=light, shadows=shadows)
    for g in (s["grasps"], s["neg_grasps"]):
        assert np.all(np.isfinite(g))
        assert np.all(g[:, 2] > 0) and np.all(g[:, 3] > 0)
        assert np.all(g[:, 4] >= -np.pi / 2) and np.all(g[:, 4] < np.pi / 2)


# --------------------------------------------------------------------------
# geometry helpers


@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(["rect", "disc", "annulus"]), size=st.floats(0.01, 0.1), ratio=st.floats(0.2, 0.9),
       angle=st.floats(-3.2, 3.2), ox=st.floats(-0.2, 0.2), oy=st.floats(-0.2, 0.2), phi=st.floats(-3.2, 3.2))
def test_line_intervals_agree_with_point_tests(kind, size, ratio, angle, ox, oy, phi):
    """Points of the line strictly inside an interval are inside the primitive; points away from all are outside."""
    prim = {"rect": S.rect(0.01, -0.02, size, size * ratio, angle), "disc": S.disc(0.01, -0.02, size),
            "annulus": S.annulus(0.01, -0.02, size, size * ratio)}[kind]
    dx, dy = np.cos(phi), np.sin(phi)
    s = np.linspace(-0.5, 0.5, 2001)
    ivs = S.line_intervals(prim, np.full_like(s, ox), np.full_like(s, oy), dx, dy)
    lo, hi = ivs[0][0][0], ivs[0][1][0]
    inside_ivs = np.zeros_like(s, bool)
    margin = np.full_like(s, np.inf)
    for lo, hi, _, _ in ivs:
        lo, hi = lo[0], hi[0]
        if lo <= hi:
            inside_ivs |= (s >= lo) & (s <= hi)
            margin = np.minimum(margin, np.minimum(np.abs(s - lo), np.abs(s - hi)))
    truth = S.inside([prim], ox + s * dx, oy + s * dy)
    clear = margin > 1e-6
    assert np.array_equal(truth[clear], inside_ivs[clear])


def test_chords_of_simple_shapes():
    """By hand: across a 10 x 2 cm bar the chord is 2 cm; through a disc's centre, the diameter;
    radially across a ring of radii 4 and 2.5 cm, 1.5 cm; along an L arm it runs into the other arm."""
    bar = [S.rect(0, 0, 0.10, 0.02)]
    lo, hi = S.chord(bar, 0.03, 0.0, 0.0, 1.0)
    assert (lo, hi) == pytest.approx((-0.01, 0.01))
    lo, hi = S.chord([S.disc(0, 0, 0.03)], 0.0, 0.0, np.cos(0.3), np.sin(0.3))
    assert hi - lo == pytest.approx(0.06)
    lo, hi = S.chord([S.annulus(0, 0, 0.04, 0.025)], 0.0, 0.03, 0.0, 1.0)
    assert (lo, hi) == pytest.approx((-0.005, 0.01))
    ell = [S.rect(0.05, 0.01, 0.10, 0.02), S.rect(0.01, 0.05, 0.10, 0.02, np.pi / 2)]
    lo, hi = S.chord(ell, 0.05, 0.01, -1.0, 0.0)
    assert (lo, hi) == pytest.approx((-0.05, 0.05))
    assert np.isnan(S.chord(bar, 0.0, 0.5, 1.0, 0.0)[0])


# --------------------------------------------------------------------------
# light


def _noise_sigma(img):
    """Immerkaer's noise estimate: the mean |Laplacian-like response| of a flat-ish image."""
    g = img.astype(float)
    r = (g[:-2, :-2] - 2 * g[:-2, 1:-1] + g[:-2, 2:] - 2 * g[1:-1, :-2] + 4 * g[1:-1, 1:-1] - 2 * g[1:-1, 2:]
         + g[2:, :-2] - 2 * g[2:, 1:-1] + g[2:, 2:])
    return np.sqrt(np.pi / 2) / 6 * np.mean(np.abs(r))


def test_dark_images_are_darker_and_relatively_noisier():
    for seed in (0, 12):
        light, dark = sy.render_scene(seed, light="light"), sy.render_scene(seed, light="dark")
        assert np.array_equal(light["instances"], dark["instances"])
        assert np.array_equal(light["grasps"], dark["grasps"])
        # rgb is sRGB-encoded: compare linear light
        lum_l, lum_d = (255 * sensor.srgb_decode(x["rgb"] / 255.0).mean(axis=2) for x in (light, dark))
        assert lum_d.mean() < 0.4 * lum_l.mean()
        rel_l, rel_d = _noise_sigma(lum_l) / lum_l.mean(), _noise_sigma(lum_d) / lum_d.mean()
        assert rel_d > 2 * rel_l
        assert 0.003 < rel_l < 0.05  # a few percent in good light
        assert dark["meta"]["light"] == "dark" and dark["meta"]["gain"] < 0.31


def test_shadows_darken_without_moving_anything():
    plain, shaded = sy.render_scene(13, shadows=False), sy.render_scene(13, shadows=True)
    assert np.array_equal(plain["depth_true"], shaded["depth_true"])
    diff = shaded["rgb"].astype(int).sum(axis=2) - plain["rgb"].astype(int).sum(axis=2)
    assert np.mean(diff < -30) > 0.002  # a visible shadow
    assert np.mean(diff > 30) < 0.0005  # nothing gets brighter beyond the noise


# --------------------------------------------------------------------------
# sequences


def test_sequence_timestamps_and_rgb_grid():
    q = sy.render_sequence(4, duration_s=0.05, rgb_rate_hz=100)
    t = q["t_us"]
    assert t.dtype == np.int64 and t[0] == 0 and len(t) == 51 and np.all(np.diff(t) == 1000)
    assert q["frames"].shape == (51, H, W) and q["frames"].dtype == np.float32
    assert q["frames"].min() >= 0 and q["frames"].max() <= 255
    assert q["rgb_t_us"].tolist() == [0, 10_000, 20_000, 30_000, 40_000, 50_000]
    assert np.array_equal(t[q["rgb_index"]], q["rgb_t_us"])
    assert q["rgb_frames"].shape == (6, H, W, 3) and q["rgb_frames"].dtype == np.uint8
    assert q["depth"].shape == (6, H, W) and len(q["labels"]) == 6 == len(q["objects_per_frame"])
    assert 10 <= q["meta"]["speed_mm_s"] <= 50


def test_sequence_labels_move_with_the_camera():
    """Straight down at height H, the camera moves by (vx, vy) dt; a grasp on a top at height h is at
    depth Z = H - h, so it moves by (-f vx dt / Z, +f vy dt / Z) px (image x is table x, image y is -y)."""
    q = sy.render_sequence(6, duration_s=0.2, rgb_rate_hz=10, speed_mm_s=50, direction_deg=30, tilt_deg=0.0)
    f, cam_h = q["K"][0, 0], q["meta"]["camera_height_m"]
    vx, vy = q["meta"]["velocity_m_s"]
    assert np.hypot(vx, vy) == pytest.approx(0.05)
    first, last = q["labels"][0], q["labels"][-1]
    common, i0, i1 = np.intersect1d(q["label_ids"][0], q["label_ids"][-1], return_indices=True)
    assert len(common) >= 3
    dt = (q["rgb_t_us"][-1] - q["rgb_t_us"][0]) * 1e-6
    heights = {o["id"]: o["height_m"] for o in q["objects_per_frame"][0]}
    owner = q["instances"][0][np.rint(first[i0, 1]).astype(int), np.rint(first[i0, 0]).astype(int)]
    z = cam_h - np.array([heights[k] for k in owner])
    np.testing.assert_allclose(last[i1, 0] - first[i0, 0], -f * vx * dt / z, atol=1e-6)
    np.testing.assert_allclose(last[i1, 1] - first[i0, 1], f * vy * dt / z, atol=1e-6)
    np.testing.assert_allclose(last[i1, 2:], first[i0, 2:], atol=1e-9)  # pure translation: same rectangle


def test_sequence_frames_are_the_scene_and_its_luminance():
    q = sy.render_sequence(7, duration_s=0.02, speed_mm_s=20, shadows=True)
    s = sy.render_scene(7, shadows=True)
    assert np.array_equal(q["rgb_frames"][0], s["rgb"]) and np.array_equal(q["labels"][0], s["grasps"])
    # the rgb frame is sRGB after the exposure offset and white balance; the luminance frames are linear without them
    lin = 255 * sensor.srgb_decode(q["rgb_frames"][0] / 255.0) / 2 ** q["meta"]["exposure_ev"]
    luma = lin @ [0.2126, 0.7152, 0.0722]
    assert np.mean(np.abs(q["frames"][0] - luma)) < 3.0
    assert not np.array_equal(q["frames"][0], q["frames"][-1])


# --------------------------------------------------------------------------
# arguments


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(seed=-1), "seed"),
        (dict(seed=1.5), "seed"),
        (dict(seed=0, light="dim"), "light"),
        (dict(seed=0, size="huge"), "size"),
        (dict(seed=0, families=["spoon"]), "families"),
        (dict(seed=0, tilt_deg=(5, 1)), "tilt_deg"),
        (dict(seed=0, n_objects=0), "n_objects"),
        (dict(seed=0, max_opening_m=0), "max_opening_m"),
        (dict(seed=0, shadows="yes"), "shadows"),
        (dict(seed=True), "seed"),
        (dict(seed=0, light=None), "light"),
        (dict(seed=0, shape=(100_000, 100_000)), "size"),  # would ask for 10^10 rays at once
        (dict(seed=0, max_opening_m=float("nan")), "max_opening_m"),
        (dict(seed=0, jaw_m="wide"), "jaw_m"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        sy.render_scene(**kwargs)


def test_bad_sequence_arguments():
    with pytest.raises(ValueError, match="rgb_rate_hz"):
        sy.render_sequence(0, rate_hz=1000, rgb_rate_hz=2000)
    with pytest.raises(ValueError, match="duration_s"):
        sy.render_sequence(0, duration_s=0)
    with pytest.raises(ValueError, match="spoon"):
        sy.render_sequence(0, spoon=1)


@pytest.mark.parametrize("call", [
    lambda: sy.render_sequence(0, duration_s=1e12),
    lambda: sy.render_sequence(0, duration_s=1.0, rate_hz=1e9),
    lambda: sy.render_event_sample(0, window_ms=1e15),
    lambda: sy.render_event_sequence(0, n_rgb_frames=10**400),
    lambda: sy.render_event_sequence(0, n_rgb_frames=10**6),
])
def test_motion_requests_beyond_the_frame_limit_fail_at_once(call):
    """Absurd durations or counts are refused before any frame is rendered (they used to run for ever)."""
    from course_lib.datasets.synthetic.arguments import MAX_RENDERED_FRAMES

    with pytest.raises(ValueError, match=f"{MAX_RENDERED_FRAMES}"):
        call()


# --------------------------------------------------------------------------
# build


def _manifest(root):
    return json.loads((root / "manifest.json").read_text())


def test_build_writes_n_scenes_in_the_cornell_layout(tmp_path):
    from course_lib.datasets import cornell

    root = sy.build(tmp_path / "set", 3, seed=2, progress=False)
    ds = cornell.CornellDataset(root)
    assert ds.indices == [0, 1, 2]
    m = _manifest(root)
    assert (m["status"], m["n"], m["seed"], len(m["scenes"])) == ("complete", 3, 2, 3)
    entry = m["scenes"][1]
    assert entry["seed"] == sy.scene_seed(2, 1) == 2 * 1_000_003 + 1
    again = sy.render_scene(entry["seed"], light=entry["light"], shadows=entry["shadows"])
    loaded = ds[1]
    assert np.array_equal(loaded["rgb"], again["rgb"]) and np.array_equal(loaded["depth"], again["depth"])
    np.testing.assert_allclose(loaded["grasps"], again["grasps"], atol=2e-3)
    assert [o["class"] for o in loaded["objects"]] == [o["class"] for o in again["objects"]]
    assert loaded["meta"]["source"] == "synthetic" and loaded["meta"]["neg_kinds"] == again["neg_kinds"]
    assert not (tmp_path / ".set.partial").exists()


def test_build_refuses_a_foreign_directory_even_with_overwrite(tmp_path):
    """A non-empty folder that is not a GraspLab build is never written into, overwrite or not."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="not a GraspLab build") as err:
            sy.build(mine, 2, overwrite=overwrite, progress=False)
        assert str(mine) in str(err.value)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"] and (mine / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("doc", [b'{"generator": "someone else", "n": 2}\n', b"not json at all", b"[1, 2]"])
def test_overwrite_leaves_a_foreign_manifest_byte_identical(tmp_path, doc):
    """The reported case: ``data --overwrite`` into a folder with the user's own manifest.json replaced it."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "manifest.json").write_bytes(doc)
    with pytest.raises(ValueError, match="out_dir") as err:
        sy.build(mine, 1, overwrite=True, progress=False)
    assert str(mine) in str(err.value) and "overwrite" in str(err.value)
    assert (mine / "manifest.json").read_bytes() == doc and sorted(p.name for p in mine.iterdir()) == ["manifest.json"]


def test_overwrite_of_a_grasplab_build_leaves_the_users_files_alone(tmp_path):
    """Replacing a previous build (another seed, fewer scenes) removes only what that build wrote."""
    root = sy.build(tmp_path / "s", 3, seed=0, progress=False)
    (root / "notes.txt").write_text("mine")
    (root / "00" / "pcd0002my_drawing.png").write_bytes(b"mine too")  # not a file the build writes
    (root / "99").mkdir()
    (root / "99" / "pcd9900r.png").write_bytes(b"a stray scene file of the user's")
    sy.build(root, 1, seed=4, overwrite=True, progress=False)
    assert (root / "notes.txt").read_text() == "mine"
    assert (root / "00" / "pcd0002my_drawing.png").read_bytes() == b"mine too"
    assert (root / "99" / "pcd9900r.png").is_file()
    left = sorted(p.name for p in (root / "00").iterdir())
    assert [n for n in left if n.startswith(("pcd0001", "pcd0002"))] == ["pcd0002my_drawing.png"]
    assert _manifest(root)["seed"] == 4 and _manifest(root)["status"] == "complete"


def test_a_foreign_folder_where_build_stages_its_files_is_left_alone(tmp_path):
    """build stages in ``.<name>.partial`` beside out_dir and removes it at the end: never a user's folder."""
    theirs = tmp_path / ".set.partial"
    theirs.mkdir()
    (theirs / "draft.txt").write_text("mine")
    with pytest.raises(ValueError, match="set.partial"):
        sy.build(tmp_path / "set", 1, progress=False)
    assert (theirs / "draft.txt").read_text() == "mine" and not (tmp_path / "set").exists()


def test_check_build_raises_what_build_would_and_writes_nothing(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "manifest.json").write_text("{}")
    for kwargs in (dict(out_dir=mine, size=1, overwrite=True), dict(out_dir=tmp_path / "x", size=10**20),
                   dict(out_dir=tmp_path / "x", size=1, sequences=-1)):
        with pytest.raises(ValueError) as checked:
            sy.check_build(**kwargs)
        with pytest.raises(ValueError) as built:
            sy.build(**kwargs, progress=False)
        assert str(checked.value) == str(built.value)
    assert sy.check_build(tmp_path / "new", "tiny") is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_a_malformed_grasplab_manifest_is_refused_and_nothing_is_deleted(tmp_path):
    root = sy.build(tmp_path / "s", 1, seed=0, progress=False)
    doc = _manifest(root)
    doc["sequences"] = [{"index": 0, "path": "../../elsewhere", "n_frames": 1}]
    (root / "manifest.json").write_text(json.dumps(doc))
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    with pytest.raises(ValueError, match="manifest.json"):
        sy.build(root, 1, seed=3, overwrite=True, progress=False)
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


def test_build_refuses_another_seed_or_size(tmp_path):
    root = sy.build(tmp_path / "s", 2, seed=0, progress=False)
    with pytest.raises(ValueError, match="overwrite"):
        sy.build(root, 2, seed=1, progress=False)
    with pytest.raises(ValueError, match="overwrite"):
        sy.build(root, 3, seed=0, progress=False)
    sy.build(root, 1, seed=5, overwrite=True, progress=False)  # a smaller set replaces the old scenes
    assert sorted(p.name for p in (root / "00").iterdir() if p.name.startswith("pcd0001")) == []


def test_build_resumes_and_redoes_half_written_scenes(tmp_path):
    """Resuming keeps complete scenes as they are (a marked file survives) and redoes a scene whose
    meta.json, moved in last, is missing; resume=False rewrites everything."""
    root = sy.build(tmp_path / "r", 3, seed=1, progress=False)
    folder = root / "00"
    manifest = (root / "manifest.json").read_bytes()
    rgb0, rgb1 = (folder / "pcd0000r.png").read_bytes(), (folder / "pcd0001r.png").read_bytes()
    (folder / "pcd0000r.png").write_bytes(b"marked")  # a complete scene: resume must leave it alone
    (folder / "pcd0001meta.json").unlink()  # as if interrupted before its meta.json moved in
    (folder / "pcd0001r.png").write_bytes(b"half")
    sy.build(root, 3, seed=1, progress=False)
    assert (folder / "pcd0000r.png").read_bytes() == b"marked"
    assert (folder / "pcd0001r.png").read_bytes() == rgb1 and (folder / "pcd0001meta.json").is_file()
    assert (root / "manifest.json").read_bytes() == manifest  # a rebuild leaves no diff
    sy.build(root, 3, seed=1, resume=False, progress=False)
    assert (folder / "pcd0000r.png").read_bytes() == rgb0


@pytest.mark.parametrize("size", ["huge", 0, -3, 2.5, True, None, "32"])
def test_build_rejects_bad_sizes(tmp_path, size):
    with pytest.raises(ValueError, match="size"):
        sy.build(tmp_path / "x", size, progress=False)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("size", [99999999999999999999, sy.MAX_SCENES + 1, np.int64(2**62)])
def test_build_refuses_absurd_sizes_at_once_naming_the_maximum(tmp_path, size):
    """``--size 99999999999999999999`` used to hang; it must fail before anything is written."""
    with pytest.raises(ValueError, match=r"^size: .*100000") as err:
        sy.build(tmp_path / "x", size, progress=False)
    assert "MAX_SCENES" in str(err.value)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True])  # None: the size's own seed (builder.SIZE_SEEDS)
def test_build_rejects_bad_seeds(tmp_path, seed):
    with pytest.raises(ValueError, match="^seed"):
        sy.build(tmp_path / "x", 1, seed=seed, progress=False)
    assert not (tmp_path / "x").exists()


def test_an_interrupted_build_is_marked_incomplete_and_resumes_byte_identically(tmp_path, monkeypatch):
    """Kill the build after two scenes: the manifest says incomplete; the same call finishes it, and every
    file equals an uninterrupted build's."""
    from course_lib.datasets.synthetic import builder, manifest

    whole = sy.build(tmp_path / "whole", 4, seed=2, progress=False)
    real = builder.render_scene
    kill_on_call(monkeypatch, builder, "render_scene", 3)
    with pytest.raises(KeyboardInterrupt):
        sy.build(tmp_path / "cut", 4, seed=2, progress=False)
    cut = tmp_path / "cut"
    doc = _manifest(cut)
    assert doc["status"] == "incomplete" and not manifest.is_complete(doc)
    assert not (cut / "00" / "pcd0002meta.json").exists() and not builder.staging_folder(cut).exists()
    monkeypatch.setattr(builder, "render_scene", real)
    sy.build(cut, 4, seed=2, progress=False)
    assert manifest.is_complete(_manifest(cut))
    assert_same_files(whole, cut)


def test_named_sizes():
    assert sy.BUILD_SIZES == {"tiny": 32, "small": 1000, "full": 8753, "test": 240}


# --------------------------------------------------------------------------
# issue 10: framings (oblique, close, far), the 'cornell' preset, curved objects


def _table_hash(seeds) -> str:
    import hashlib

    h = hashlib.sha256()
    for seed in seeds:
        s = sy.render_scene(seed, shadows=seed % 2 == 1, framing="table", families=PRISMS)
        h.update(s["depth_true"].tobytes())
        h.update(s["instances"].tobytes())
    return h.hexdigest()


def test_table_framing_with_the_prism_families_draws_the_old_generators_geometry():
    """The digest is the old generator's (commit a4f6c33: ``render_scene(seed, shadows=seed % 2 == 1)``,
    seeds 0-5, depth_true and instances): the framings and curved objects add to it, the old scenes stay."""
    assert _table_hash(range(6)) == "afb303346f0c739ce75b73845a3ffd02d3b6f478d42fb0635c34349976602280"


def _corners_in_image(scene, sample):
    """Every object's footprint outline, at the table and at its height, projected into the image."""
    K, Rot, C = sample["K"], np.array(sample["meta"]["camera_R"]), np.array(sample["meta"]["camera_C"])
    h, w = sample["instances"].shape
    for ob in scene.objects:
        import shapely

        ring = shapely.get_coordinates(S.footprint_polygon(ob.prims, 48))
        for z in (0.0, ob.spec.height_m):
            uv, depth = R_.project(K, Rot, C, np.c_[ring, np.full(len(ring), z)])
            assert np.all(depth > 0)
            assert np.all((uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5)), ob.id


@pytest.mark.parametrize("seed", range(6))
def test_oblique_views_up_to_45_degrees_keep_objects_wholly_in_view(seed):
    scene, s = _scene_and_sample(seed, tilt_deg=(40.0, 45.0), n_objects=5)
    assert 40.0 <= s["meta"]["tilt_deg"] <= 45.0
    _corners_in_image(scene, s)
    scene, s = _scene_and_sample(seed, framing="oblique")
    assert 15.0 <= s["meta"]["tilt_deg"] <= 45.0 and s["meta"]["framing"] == "oblique"
    _corners_in_image(scene, s)


def test_oblique_grasps_project_onto_their_objects_at_their_depth():
    """Under a 30-45 deg tilt a positive's centre pixel shows its object, and depth_true there is the camera Z
    of the grasp's 3-D centre on the (flat) top (1 % for the pixel rounding across a tilted top)."""
    n = 0
    for seed in range(8):
        scene, s = _scene_and_sample(seed, tilt_deg=(30.0, 45.0), families=PRISMS, n_objects=3)
        Rot, C = scene.R, np.array(s["meta"]["camera_C"])
        g, ids = s["grasps"], s["grasp_ids"]
        col, row = np.rint(g[:, 0]).astype(int), np.rint(g[:, 1]).astype(int)
        assert np.array_equal(s["instances"][row, col], ids)
        _, keep = scene_model.project_grasps(scene.positives, scene.K, Rot, C, scene.jaw_m, s["instances"])
        _, z = R_.project(scene.K, Rot, C, scene.positives.centre[keep])
        np.testing.assert_allclose(s["depth_true"][row, col], z, rtol=0.01)
        n += len(g)
    assert n > 20


def test_tilt_beyond_the_limit_is_refused_by_name():
    with pytest.raises(ValueError, match="^tilt_deg"):
        sy.render_scene(0, tilt_deg=60.0)
    with pytest.raises(ValueError, match="^framing"):
        sy.render_scene(0, framing="sideways")
    with pytest.raises(ValueError, match="^preset"):
        sy.render_scene(0, preset="jacquard")


def test_close_framing_fills_10_to_40_percent_of_the_image():
    cover = []
    for seed in range(16):
        s = sy.render_scene(seed, framing="close")
        assert 1 <= len(s["objects"]) <= 2 and s["meta"]["framing"] == "close"
        cover.append(np.mean(s["instances"] > 0))
    cover = np.array(cover)
    assert 0.12 < np.median(cover) < 0.35
    assert np.mean((cover > 0.08) & (cover < 0.45)) >= 0.75


def test_default_mix_is_mostly_top_down_with_oblique_and_close_views():
    metas = [sy.render_scene(seed)["meta"] for seed in range(60)]
    kinds = [m["framing"] for m in metas]
    assert set(kinds) == {"table", "oblique", "close"}
    assert 0.45 < kinds.count("table") / len(kinds) < 0.75
    assert all(m["tilt_deg"] <= 4.0 for m in metas if m["framing"] == "table")


def test_cornell_preset_480x640_plain_table_far_oblique_and_close_views():
    metas, cover = [], {"far": [], "close": []}
    for seed in range(10):
        s = sy.render_scene(seed, preset="cornell")
        m = s["meta"]
        assert s["rgb"].shape == (480, 640, 3) and s["K"][0, 0] == pytest.approx(553.8, abs=0.1)
        assert m["table_pattern"] == "plain" and m["framing"] in cover
        cover[m["framing"]].append(np.mean(s["instances"] > 0))
        if m["framing"] == "far":
            assert 30.0 <= m["tilt_deg"] <= 45.0
            table = s["instances"] == 0
            col = s["depth_true"][:, 320][table[:, 320]]
            bottom, top = s["depth_true"][-1, 320], s["depth_true"][0, 320]
            assert 0.7 < bottom < 0.95 and 1.2 < top < 1.8 and col.size > 400  # Cornell: ~0.8 m to ~1.45 m
        metas.append(m)
    assert cover["far"] and cover["close"]
    assert max(cover["far"]) < 0.08 and np.median(cover["close"]) > 0.1
    assert sy.render_scene(3, preset="cornell", size=(240, 320))["rgb"].shape == (240, 320, 3)


def test_curved_families_are_drawn_by_default():
    assert set(sy.CURVED) <= set(sy.FAMILIES)
    assert sy.FAMILIES[:10] == ("box", "book", "pen", "plate", "tape", "bracket", "t_tool", "scissors", "can",
                                "wrench")  # the old class ids stay
    seen = {o["class"] for seed in range(40) for o in sy.render_scene(seed)["objects"]}
    assert set(sy.CURVED) <= seen


@pytest.mark.parametrize("family", ["bottle", "marker"])
def test_a_lying_cylinder_has_a_circular_depth_profile_and_varying_normals(family):
    """Straight down from 0.4 m on a cylinder of radius r lying along image x: the surface at table
    offset v across it is z = r + sqrt(r^2 - v^2), so depth_true = 0.4 - z (a circle's profile)."""
    scene, s = _scene_and_sample(4, layout=[{"family": family, "pose": (0.0, 0.0, 0.0)}], camera_height_m=0.4,
                                 tilt_deg=0.0)
    ob = scene.objects[0]
    r = ob.spec.height_m / 2
    K = s["K"]
    body = ob.prims[0]  # the body's rect along x
    col = int(round(K[0, 2] + K[0, 0] * body.cx / 0.4))
    rows = np.flatnonzero(s["instances"][:, col] == 1)
    assert len(rows) > 8
    z = s["depth_true"][rows, col].astype(float)
    ys = -(rows - K[1, 2]) / K[1, 1] * z  # table y of each pixel's surface point
    inner = np.abs(ys) < 0.9 * r
    np.testing.assert_allclose(z[inner], 0.4 - (r + np.sqrt(r * r - ys[inner] ** 2)), atol=2e-4)
    assert z.max() - z.min() > 0.4 * r  # not a flat top
    view = R_.cast(scene.objects, scene.K, scene.R, scene.C0, scene.rays)
    n = view.normal()[view.owner == 1]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)
    assert np.ptp(n[:, 2]) > 0.5 and np.ptp(n[:, 1]) > 1.0  # normals turn across the width
    assert np.array_equal(s["objects"][0]["mask"], s["instances"] == 1)


def test_bowls_and_mugs_are_open_with_a_rim():
    """Looking straight down into a bowl (a mug): the middle is deeper than the rim, the rim is the highest
    ring, a mug's handle shows beside it; masks, instances and depth agree."""
    for family in ("bowl", "mug"):
        scene, s = _scene_and_sample(2, layout=[{"family": family, "pose": (0.0, 0.0, 0.0)}], camera_height_m=0.45,
                                     tilt_deg=0.0)
        ob = scene.objects[0]
        K, d = s["K"], s["depth_true"]
        r0, c0 = int(round(K[1, 2])), int(round(K[0, 2]))
        rim = ob.prims[0]  # annulus: a outer, b inner radius
        mid = (rim.a + rim.b) / 2
        c_rim = int(round(c0 - K[0, 0] * mid / (0.45 - ob.spec.height_m)))  # the rim on the side away from +x
        assert d[r0, c0] > d[r0, c_rim] + 0.5 * (ob.spec.height_m - 0.012)
        assert d[r0, c_rim] == pytest.approx(0.45 - ob.spec.height_m, abs=2e-3)
        mask = s["objects"][0]["mask"]
        assert np.array_equal(mask, s["instances"] == 1) and np.all(d[mask] < 0.45 - 1e-4)
        if family == "mug":  # the handle along +x, lower than the rim
            c_handle = int(round(c0 + K[0, 0] * (rim.a + 0.008) / 0.4))
            assert s["instances"][r0, c_handle] == 1 and d[r0, c_handle] > d[r0, c_rim]


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), family=st.sampled_from(sy.CURVED), tilt=st.floats(0.0, 45.0))
def test_curved_object_pixels_lie_on_their_surface(seed, family, tilt):
    """Back-projected depth_true on a curved object is on its height field, or on a wall (its column's vertical
    side, a mug's inner wall: flagged in the view), never above it; table pixels are at z = 0."""
    scene, s = _scene_and_sample(seed, families=[family], n_objects=2, tilt_deg=tilt)
    P = _backproject_any(s)
    owner = s["instances"]
    view = R_.cast(scene.objects, scene.K, scene.R, scene.C0, scene.rays)
    assert np.all(np.abs(P[owner == 0][:, 2]) < 1e-5)
    for ob in scene.objects:
        px, py, pz = P[owner == ob.id].T
        if not len(px):
            continue
        walls = view.wall[owner == ob.id]
        f = S.surface_height(ob.pieces, px, py)
        f_out = np.max([S.surface_height(ob.pieces, px + dx, py + dy) for dx, dy in
                        ((1e-4, 0), (-1e-4, 0), (0, 1e-4), (0, -1e-4))], axis=0)
        assert np.all(pz <= f_out + 2e-4)  # not above the surface (a wall: below the surface beside it)
        on = np.abs(pz - f) < 2e-4
        assert np.mean(on) > 0.02 and np.mean(walls[~on]) > 0.95  # on it, or on a wall (a mug seen from the side)


def _backproject_any(sample):
    K = sample["K"]
    h, w = sample["depth_true"].shape
    Rot, C = np.array(sample["meta"]["camera_R"]), np.array(sample["meta"]["camera_C"])
    v, u = np.mgrid[0:h, 0:w].astype(float)
    z = sample["depth_true"].astype(float)
    pc = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    return pc @ Rot + C


def test_curved_objects_get_grasps_that_fit_and_shade_unevenly():
    for family in sy.CURVED:
        n = 0
        for seed in range(4):
            s = sy.render_scene(seed, families=[family], n_objects=2, framing="table")
            n += len(s["grasps"])
            for o in s["objects"]:
                lum = s["rgb"][o["mask"]].astype(float).mean(axis=1)
                assert o["mask"].sum() < 80 or np.std(lum) > 2.0
        assert n >= 4, family
