"""Tests of course_lib.datasets.jacquard: the grasp file, LZW depth TIFFs and the sample round trip."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image

from course_lib.datasets import jacquard
from course_lib.grasp import normalize_angle, to_corners


def write_scene(prefix, shape=(16, 16), grasps="8;8;30;6;2\n", seed=0):
    """Jacquard files written with foreign writers: PIL for the LZW float TIFFs, cv2 for the PNGs."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    perfect = rng.uniform(1.0, 1.5, shape).astype(np.float32)
    stereo = perfect.copy()
    stereo[0, :4] = -1.0
    mask = np.zeros(shape, np.uint8)
    mask[4:10, 5:12] = 255
    cv2.imwrite(f"{prefix}_RGB.png", rgb[..., ::-1])
    Image.fromarray(perfect).save(f"{prefix}_perfect_depth.tiff", compression="tiff_lzw")
    Image.fromarray(stereo).save(f"{prefix}_stereo_depth.tiff", compression="tiff_lzw")
    cv2.imwrite(f"{prefix}_mask.png", mask)
    with open(f"{prefix}_grasps.txt", "w") as fh:
        fh.write(grasps)
    return rgb, perfect, stereo, mask


def test_load_sample_lzw_float_tiffs(tmp_path):
    """Depth files are LZW-compressed float32 (as in Jacquard); both kinds read exactly, stereo -1 -> 0.0."""
    prefix = tmp_path / "0_1a2b3c"
    rgb, perfect, stereo, mask = write_scene(prefix)
    with tifffile.TiffFile(f"{prefix}_perfect_depth.tiff") as tf:
        assert tf.pages[0].compression == 5 and tf.pages[0].dtype == np.float32  # the fixture really is LZW
    s = jacquard.load_sample(prefix)
    assert np.array_equal(s["rgb"], rgb)
    assert s["depth"].dtype == np.float32 and np.array_equal(s["depth"], perfect)
    st = jacquard.load_sample(prefix, depth="stereo")
    expected = stereo.copy()
    expected[0, :4] = 0.0
    assert np.array_equal(st["depth"], expected)
    assert len(s["objects"]) == 1 and np.array_equal(s["objects"][0]["mask"], mask > 0)
    assert s["meta"]["source"] == "jacquard" and s["meta"]["scene"] == 0 and s["meta"]["model_id"] == "1a2b3c"
    assert np.array_equal(s["K"], jacquard.JACQUARD_K) and "neg_grasps" not in s


def test_default_K():
    """60 degree horizontal field of view on 1024 px: f = 512 / tan(30 deg) = 886.81 px, centre 511.5."""
    K = jacquard.JACQUARD_K
    assert K[0, 0] == pytest.approx(886.81, abs=0.01) and K[0, 0] == K[1, 1]
    assert (K[0, 2], K[1, 2]) == (511.5, 511.5)


def test_load_grasps_golden(tmp_path):
    """Angles are mirrored: Jacquard's 30 deg is our -30 deg = -pi/6.

    With theta = -pi/6 the opening direction on screen is (cos, -sin) =
    (0.866, 0.5): to the right and down.  90 and -90 deg both give -pi/2
    after normalising (a grasp is symmetric under pi).
    """
    p = tmp_path / "0_x_grasps.txt"
    p.write_text("100;200;30;40;10\n\n50.5;60;90;8;4\n50.5;60;-90;8;4\n")
    g = jacquard.load_grasps(p)
    np.testing.assert_allclose(g[0], [100, 200, 40, 10, -np.pi / 6])
    np.testing.assert_allclose(g[1:, 4], [-np.pi / 2, -np.pi / 2])
    c = to_corners(g[:1])[0]
    np.testing.assert_allclose((c[1] - c[0]) / 40, [np.cos(np.pi / 6), 0.5])


@pytest.mark.parametrize("line, n", [("1;2;3;4\n", 1), ("1;2;3;4;5\n1;2;x;4;5\n", 2), ("1;2;3;4;5\n\n1;2;nan;4;5\n", 3)])
def test_load_grasps_malformed_line(tmp_path, line, n):
    p = tmp_path / "0_x_grasps.txt"
    p.write_text(line)
    with pytest.raises(ValueError, match=rf"0_x_grasps\.txt, line {n}"):
        jacquard.load_grasps(p)


def test_load_grasps_empty(tmp_path):
    p = tmp_path / "g.txt"
    p.write_text("")
    assert jacquard.load_grasps(p).shape == (0, 5)


def make_sample(seed=0, shape=(12, 14)):
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, bool)
    mask[2:8, 3:9] = True
    depth = rng.uniform(0.5, 1.5, shape).astype(np.float32)
    depth[0, 0] = 0.0
    n = 5
    g = np.column_stack([rng.uniform(0, 14, n), rng.uniform(0, 12, n), rng.uniform(2, 10, n), rng.uniform(1, 5, n),
                         rng.uniform(-np.pi / 2, np.pi / 2, n)])
    return {"rgb": rng.integers(0, 256, shape + (3,), dtype=np.uint8), "depth": depth, "grasps": g,
            "objects": [{"id": 1, "class": "mug", "mask": mask}]}


@pytest.mark.parametrize("kind", ["perfect", "stereo"])
def test_save_load_round_trip(tmp_path, kind):
    s = make_sample(seed=1)
    paths = jacquard.save_sample(tmp_path / "3_abc", s, depth=kind)
    with tifffile.TiffFile(paths[kind]) as tf:
        assert tf.pages[0].compression == 5
    if kind == "stereo":
        assert cv2.imread(str(paths[kind]), cv2.IMREAD_UNCHANGED)[0, 0] == -1.0  # invalid written as -1
    back = jacquard.load_sample(tmp_path / "3_abc", depth=kind)
    assert np.array_equal(back["rgb"], s["rgb"]) and np.array_equal(back["depth"], s["depth"])
    assert np.array_equal(back["objects"][0]["mask"], s["objects"][0]["mask"])
    np.testing.assert_allclose(back["grasps"][:, :4], s["grasps"][:, :4], atol=1e-4)
    d = np.abs(normalize_angle(back["grasps"][:, 4] - s["grasps"][:, 4]))
    assert np.all(np.minimum(d, np.pi - d) < 1e-5)


def test_save_refuses_to_overwrite(tmp_path):
    s = make_sample()
    jacquard.save_sample(tmp_path / "0_a", s)
    with pytest.raises(FileExistsError, match="0_a_"):
        jacquard.save_sample(tmp_path / "0_a", s)
    jacquard.save_sample(tmp_path / "0_a", s, overwrite=True)


def test_save_bad_input(tmp_path):
    s = make_sample()
    s["objects"].append(dict(s["objects"][0], id=2))
    with pytest.raises(ValueError, match="one object"):
        jacquard.save_sample(tmp_path / "0_a", s)
    with pytest.raises(ValueError, match="depth"):
        jacquard.save_sample(tmp_path / "0_a", make_sample(), depth="fake")


def test_missing_file_and_wrong_shape(tmp_path):
    prefix = tmp_path / "1_m"
    write_scene(prefix)
    (tmp_path / "1_m_stereo_depth.tiff").unlink()
    with pytest.raises(FileNotFoundError, match="1_m_stereo_depth.tiff"):
        jacquard.load_sample(prefix, depth="stereo")
    cv2.imwrite(str(tmp_path / "1_m_perfect_depth.tiff"), np.ones((16, 15), np.float32))
    with pytest.raises(ValueError, match=r"1_m_perfect_depth\.tiff: depth shape \(16, 15\)"):
        jacquard.load_sample(prefix)
    with pytest.raises(ValueError, match="depth"):
        jacquard.load_sample(prefix, depth="both")


# --------------------------------------------------------------------------- sanity checks (issue 9, section 3)


@pytest.mark.parametrize(
    "line, why",
    [
        ("8;8;30;-6;2", r"the opening \(width\) must be > 0"),  # a negative width loaded silently before
        ("8;8;30;0;2", r"the opening \(width\) must be > 0"),
        ("8;8;30;6;-2", "the jaw size must be > 0"),
        ("8;1e300;30;6;2", "x, y, opening and jaw must be within 1e\\+06 px"),
        ("8;8;1e300;6;2", r"theta must be an angle in degrees within \[-360, 360\]"),
        ("8;8;30;inf;2", "NaN or inf"),
    ],
)
def test_load_grasps_refuses_bad_lines_naming_file_and_line(tmp_path, line, why):
    p = tmp_path / "0_x_grasps.txt"
    p.write_text("8;8;30;6;2\n\n" + line + "\n")
    with pytest.raises(ValueError, match=rf"0_x_grasps\.txt, line 3: {why}"):
        jacquard.load_grasps(p)


def test_load_sample_depth_rule(tmp_path):
    """Stereo's -1 and NaN are missing (0.0, counted); any other negative, or 1e30 m, is an error naming the file."""
    prefix = tmp_path / "2_q"
    _, perfect, stereo, _ = write_scene(prefix)
    s = jacquard.load_sample(prefix, depth="stereo")
    assert s["meta"]["depth_missing"] == 4 and np.all(s["depth"][0, :4] == 0)
    assert jacquard.load_sample(prefix)["meta"]["depth_missing"] == 0
    for bad, kind in ((-0.5, "stereo"), (1e30, "perfect"), (np.nan, "perfect")):
        d = (stereo if kind == "stereo" else perfect).copy()
        d[3, 3] = bad
        Image.fromarray(d).save(f"{prefix}_{kind}_depth.tiff", compression="tiff_lzw")
        if np.isnan(bad):
            assert jacquard.load_sample(prefix, depth=kind)["meta"]["depth_missing"] == 1
            continue
        with pytest.raises(ValueError, match=rf"2_q_{kind}_depth\.tiff: depth .* at \(row 3, col 3\).*0 <= d <= 10\.0 m"):
            jacquard.load_sample(prefix, depth=kind)


# --------------------------------------------------------------------------- a folder of scenes (issue 10)


def test_jacquard_dataset_over_a_real_layout_folder(tmp_path):
    """Scenes found at any depth in sorted order, one object each, model ids for object-wise folds, K recorded."""
    from real_folders import write_jacquard

    prefixes = write_jacquard(tmp_path, n_models=2, per_model=2, shape=(64, 64))
    (tmp_path / "notes_grasps.txt").write_text("")  # a grasps file without its RGB is not a scene
    ds = jacquard.JacquardDataset(tmp_path)
    assert len(ds) == 4 and ds.prefixes == sorted(prefixes)
    assert ds.object_ids() == ["00a1b2c3d4", "00a1b2c3d4", "01a1b2c3d4", "01a1b2c3d4"]
    s = ds[2]
    assert s["meta"]["K_source"] == jacquard.K_SOURCE and np.array_equal(s["K"], jacquard.JACQUARD_K)
    assert len(s["objects"]) == 1 and len(s["grasps"]) == 5
    st = jacquard.JacquardDataset(tmp_path, split=[3, 1], depth="stereo")
    assert len(st) == 2 and st[0]["meta"]["depth_missing"] == 9 and st.prefixes[0] == ds.prefixes[1]
    with pytest.raises(ValueError, match="split"):
        jacquard.JacquardDataset(tmp_path, split=[4])
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no Jacquard scenes"):
        jacquard.JacquardDataset(tmp_path / "empty")


def test_jacquard_sample_to_the_model_geometry_keeps_grasps_on_the_object(tmp_path):
    """A 1024 x 1024 Jacquard scene to 260 x 346: the grasps' corners and the mask move together, K is A K."""
    from course_lib.datasets import crop_resize
    from real_folders import write_jacquard

    (prefix,) = write_jacquard(tmp_path, n_models=1, per_model=1, shape=(1024, 1024))
    s = jacquard.load_sample(prefix)
    out = crop_resize.to_geometry(s, (260, 346))
    box = out["meta"]["crop_resize"]["box"]
    assert box == [0, 127, 1024, 769]
    A = crop_resize.pixel_map(box, (260, 346))
    np.testing.assert_allclose(out["K"], A @ jacquard.JACQUARD_K)
    assert out["K"][0, 0] == pytest.approx(886.8 * 346 / 1024, rel=1e-3)  # about the synthetic 300 px
    mask = out["objects"][0]["mask"]
    for x, y in out["grasps"][:, :2]:
        assert mask[int(round(y)), int(round(x))]
    assert len(out["grasps"]) == len(s["grasps"])
