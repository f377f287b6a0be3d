"""Tests of course_lib.datasets.cornell: corner files, PCD depth, the sample layout, the dataset."""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets import cornell
from course_lib.grasp import normalize_angle


def angle_mod_pi(a, b):
    """|a - b| modulo pi, in [0, pi/2]."""
    d = np.abs(normalize_angle(np.asarray(a) - np.asarray(b)))
    return np.minimum(d, np.pi - d)


def make_sample(seed=0, shape=(12, 16), n_grasps=3, n_objects=2):
    """A small random sample dict with non-overlapping object masks (vertical stripes)."""
    rng = np.random.default_rng(seed)
    H, W = shape
    objects = []
    for k in range(n_objects):
        mask = np.zeros(shape, bool)
        mask[1 : H - 1, 2 + 4 * k : 4 + 4 * k] = True
        objects.append({"id": 3 + 2 * k, "class": f"thing{k}", "mask": mask, "pose": np.arange(3.0) + k})
    grasps = np.column_stack(
        [rng.uniform(0, W, n_grasps), rng.uniform(0, H, n_grasps), rng.uniform(2, 9, n_grasps),
         rng.uniform(1, 4, n_grasps), rng.uniform(-np.pi / 2, np.pi / 2, n_grasps)]
    )
    depth = rng.uniform(0.4, 1.2, shape).astype(np.float32)
    depth[0, :3] = 0.0  # missing readings
    return {
        "rgb": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        "depth": depth,
        "K": np.array([[101.25, 0.0, 7.5], [0.0, 99.875, 5.5], [0.0, 0.0, 1.0]]),
        "grasps": grasps,
        "neg_grasps": grasps[:1] + np.array([1.0, 1.0, 0.0, 0.0, 0.3]),
        "objects": objects,
        "meta": {"light": "dark", "seed": seed, "source": "synthetic", "note": np.float32(0.5)},
    }


def assert_grasps_close(a, b, tol=2e-3):
    assert a.shape == b.shape
    np.testing.assert_allclose(a[:, :4], b[:, :4], atol=tol)
    assert np.all(angle_mod_pi(a[:, 4], b[:, 4]) < tol)


# --------------------------------------------------------------------------- corner files


def test_load_rects_real_file_quirks(tmp_path):
    """A cpos file with a NaN rectangle, both windings and 1-based coordinates.

    Rectangle 1 (1-based): (11,21) (15,21) (15,23) (11,23); minus 1 it is
    (10,20) (14,20) (14,22) (10,22): centre (12, 21), opening p0->p1 of 4 px
    along +x (theta 0), jaw p1->p2 of 2 px.  Rectangle 2 has a NaN line and is
    dropped.  Rectangle 3 lists (11,23) (15,23) (15,21) (11,21): the other
    winding (the jaw edge p1 -> p2 goes up, not down), the same grasp as
    rectangle 1.  Rectangle 4 opens
    upwards on screen: p0 (6,6) -> p1 (6,2) (0-based (5,5) -> (5,1)), so
    theta = atan2(4, 0) = pi/2, normalised to -pi/2; jaw 2 px; centre (6, 3).
    """
    text = (
        "11 21\n15 21\n15 23\n11 23\n"
        "NaN NaN\n3 4\n5 6\n7 8\n"
        "11 23\n15 23\n15 21\n11 21\n"
        "6 6\n6 2\n8 2\n8 6\n"
    )
    p = tmp_path / "pcd0100cpos.txt"
    p.write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = cornell.load_rects(p, one_based=True)
    assert len(caught) == 1
    assert "pcd0100cpos.txt" in str(caught[0].message) and "dropped 1 of 4" in str(caught[0].message)
    expected = np.array([[12, 21, 4, 2, 0], [12, 21, 4, 2, 0], [6, 3, 4, 2, -np.pi / 2]], float)
    np.testing.assert_allclose(g, expected, atol=1e-12)


def test_load_rects_zero_based_default(tmp_path):
    """Without one_based the same corners are not shifted: centre (13, 22)."""
    p = tmp_path / "r.txt"
    p.write_text("11 21\n15 21\n15 23\n11 23\n")
    np.testing.assert_allclose(cornell.load_rects(p), [[13, 22, 4, 2, 0]])


def test_load_rects_several_nan_rectangles_one_warning(tmp_path):
    p = tmp_path / "pcd0101cneg.txt"
    p.write_text("nan 1\n2 3\n4 5\n6 7\n1 1\n2 2\n3 3\nNaN NaN\n")
    with pytest.warns(UserWarning, match=r"pcd0101cneg\.txt: dropped 2 of 2") as rec:
        g = cornell.load_rects(p)
    assert len(rec) == 1
    assert g.shape == (0, 5)


def test_load_rects_empty_file(tmp_path):
    p = tmp_path / "pcd0000cneg.txt"
    p.write_text("")
    assert cornell.load_rects(p).shape == (0, 5)
    p.write_text("\n\n")
    assert cornell.load_rects(p).shape == (0, 5)


def test_load_rects_malformed_line_names_file_and_line(tmp_path):
    p = tmp_path / "pcd0102cpos.txt"
    p.write_text("1 2\n3 4\n5 six\n7 8\n")
    with pytest.raises(ValueError, match=r"pcd0102cpos\.txt, line 3"):
        cornell.load_rects(p)
    p.write_text("1 2\n3 4 5\n5 6\n7 8\n")
    with pytest.raises(ValueError, match=r"pcd0102cpos\.txt, line 2"):
        cornell.load_rects(p)


def test_load_rects_count_not_multiple_of_four(tmp_path):
    p = tmp_path / "pcd0103cpos.txt"
    p.write_text("1 2\n3 4\n5 6\n7 8\n9 10\n11 12\n")
    with pytest.raises(ValueError, match=r"pcd0103cpos\.txt: 6 corner lines"):
        cornell.load_rects(p)


def test_load_rects_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        cornell.load_rects(tmp_path / "nope.txt")


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0, 640), st.floats(0, 480), st.floats(2, 120), st.floats(1, 60),
            st.floats(-np.pi / 2, np.pi / 2, exclude_max=True),
        ),
        min_size=0, max_size=6,
    )
)
def test_save_load_rects_round_trip(rows):
    g = np.array(rows, float).reshape(-1, 5)
    with tempfile.TemporaryDirectory() as d:
        p = cornell.save_rects(Path(d) / "pcd0000cpos.txt", g)
        back = cornell.load_rects(p)
    assert_grasps_close(back, g)


def test_save_rects_writes_opening_edge_first(tmp_path):
    """theta = pi/4, w = 2*sqrt(2): p0 -> p1 is (+2, -2) on screen (up and to the right)."""
    p = cornell.save_rects(tmp_path / "a.txt", [[10, 10, 2 * np.sqrt(2), 1, np.pi / 4]])
    c = np.loadtxt(p)
    np.testing.assert_allclose(c[1] - c[0], [2, -2], atol=1e-3)


def test_save_rects_refuses_to_overwrite(tmp_path):
    p = tmp_path / "pcd0000cpos.txt"
    p.write_text("user data\n")
    with pytest.raises(FileExistsError, match="pcd0000cpos.txt"):
        cornell.save_rects(p, [[1, 2, 3, 4, 0]])
    assert p.read_text() == "user data\n"
    cornell.save_rects(p, [[1, 2, 3, 4, 0]], overwrite=True)
    np.testing.assert_allclose(cornell.load_rects(p), [[1, 2, 3, 4, 0]], atol=1e-3)


def test_save_rects_rejects_bad_grasps(tmp_path):
    with pytest.raises(ValueError, match="g"):
        cornell.save_rects(tmp_path / "a.txt", [[1, 2, 3]])
    with pytest.raises(ValueError, match="NaN"):
        cornell.save_rects(tmp_path / "b.txt", [[1, 2, 3, np.nan, 0]])


# --------------------------------------------------------------------------- PCD depth

PCD_HEADER = (
    "# .PCD v.7 - Point Cloud Data file format\n"
    "FIELDS x y z rgb index\n"
    "SIZE 4 4 4 4 4\n"
    "TYPE F F F F U\n"
    "COUNT 1 1 1 1 1\n"
    "WIDTH {n}\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS {n}\n"
    "DATA ascii\n"
)


def write_pcd(path, rows):
    path.write_text(PCD_HEADER.format(n=len(rows)) + "".join(" ".join(str(v) for v in r) + "\n" for r in rows))
    return path


def test_depth_from_pcd_golden(tmp_path):
    """A 2 x 3 image from three points (mm): value='range' gives |xyz| / 1000, the default 'z' gives z / 1000.

    index 0 -> (0, 0): (0, 0, 1000) -> range 1.0 m, Z 1.0 m; index 4 -> (1, 1):
    (300, 400, 1200) -> range 1.3 m, Z 1.2 m; index 5 -> (1, 2): (1000, 2000,
    2000) -> range 3.0 m, Z 2.0 m; the rgb column (4.2e+06 style floats) is
    ignored; the other pixels have no point: 0.0.
    """
    p = write_pcd(tmp_path / "pcd0100.txt", [(0, 0, 1000, 4.2108e06, 0), (300, 400, 1200, 0, 4), (1000, 2000, 2000, 0, 5)])
    d = cornell.depth_from_pcd(p, shape=(2, 3), inpaint=False, value="range")
    assert d.dtype == np.float32
    np.testing.assert_allclose(d, [[1.0, 0, 0], [0, 1.3, 3.0]], rtol=1e-6)
    z = cornell.depth_from_pcd(p, shape=(2, 3), inpaint=False)
    np.testing.assert_allclose(z, [[1.0, 0, 0], [0, 1.2, 2.0]], rtol=1e-6)
    with pytest.raises(ValueError, match="value"):
        cornell.depth_from_pcd(p, shape=(2, 3), value="depth")


def test_depth_from_pcd_inpaints_holes(tmp_path):
    """A flat 0.8 m Z with holes (also on the border) inpaints back to 0.8; measured pixels are unchanged."""
    H, W = 6, 8
    holes = {0, 9, 10, 27, 47}
    rows = [(0, 0, 800, 0, i) for i in range(H * W) if i not in holes]
    p = write_pcd(tmp_path / "pcd0100.txt", rows)
    raw = cornell.depth_from_pcd(p, shape=(H, W), inpaint=False)
    assert np.count_nonzero(raw == 0) == len(holes)
    filled = cornell.depth_from_pcd(p, shape=(H, W))
    np.testing.assert_allclose(filled, 0.8, rtol=1e-5)
    assert np.array_equal(filled[raw > 0], raw[raw > 0])


def test_depth_from_pcd_inpaint_stays_within_known_range(tmp_path):
    rng = np.random.default_rng(3)
    H, W = 10, 12
    keep = rng.random(H * W) > 0.3
    z = rng.uniform(500, 1500, H * W)
    rows = [(0, 0, round(z[i], 3), 0, i) for i in range(H * W) if keep[i]]
    filled = cornell.depth_from_pcd(write_pcd(tmp_path / "p.txt", rows), shape=(H, W))
    known = z[keep] / 1000
    assert np.all(filled > 0)
    assert filled.min() >= known.min() - 1e-4 and filled.max() <= known.max() + 1e-4


@pytest.mark.parametrize(
    "text, match",
    [
        ("FIELDS x y z rgb index\nDATA binary\n", r"line 2: only 'DATA ascii'"),
        ("FIELDS x y z rgb\nDATA ascii\n1 2 3 4\n", r"line 1: FIELDS lacks \['index'\]"),
        ("DATA ascii\n1 2 3 4 5\n", "no FIELDS"),
        ("FIELDS x y z rgb index\nCOLOURS 1\nDATA ascii\n", r"line 2: 'COLOURS' is not a PCD header keyword"),
        ("FIELDS x y z rgb index\n1 2 3 4 5\n", r"line 2: '1' is not a PCD header keyword"),
        ("FIELDS x y z rgb index\nCOUNT 1 1 1\nDATA ascii\n", "line 2: COUNT"),
        ("FIELDS x y z rgb index\nPOINTS 3\nDATA ascii\n0 0 1 0 0\n0 0 1 0 1\n", "POINTS 3 but there are 2"),
        ("# c\nFIELDS x y z rgb index\nDATA ascii\n0 0 1 0 0\n0 0 1 0\n", r"line 5: expected 5 fields, got 4"),
        ("FIELDS x y z rgb index\nDATA ascii\n0 0 1 0 0\n0 zero 1 0 1\n", r"line 4: expected 5 numbers"),
        ("FIELDS x y z rgb index\nDATA ascii\n0 0 1 0 0\n\n0 0 1 0 6\n", r"line 5: index 6 is not a pixel"),
        ("FIELDS x y z rgb index\nDATA ascii\n0 0 1 0 1.5\n", r"line 3: index 1\.5"),
    ],
)
def test_depth_from_pcd_bad_files(tmp_path, text, match):
    p = tmp_path / "pcd0999.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        cornell.depth_from_pcd(p, shape=(2, 3))
    assert "pcd0999.txt" in str(err.value)


def test_depth_from_pcd_count_field(tmp_path):
    """COUNT 2 for a field shifts the later columns: x y z normal(2) index -> index is column 5."""
    p = tmp_path / "c.txt"
    p.write_text("FIELDS x y z normal index\nCOUNT 1 1 1 2 1\nDATA ascii\n0 0 2000 9 9 1\n")
    np.testing.assert_allclose(cornell.depth_from_pcd(p, shape=(1, 2), inpaint=False), [[0, 2.0]])


def test_load_depth_maps_nan_and_inf_to_zero(tmp_path):
    d = np.array([[0.5, np.nan], [0.0, np.inf]], np.float32)
    p = tmp_path / "pcd0000d.tiff"
    tifffile.imwrite(p, d)
    np.testing.assert_array_equal(cornell.load_depth(p), [[0.5, 0], [0, 0]])


@pytest.mark.parametrize("bad", [-1.0, -1e-3, 10.5, 1e30, 5e29])
def test_load_depth_rejects_implausible_values(tmp_path, bad):
    """RULES decision 2: a finite depth outside 0-10 m in a file is corrupt or not metres (it used to become 0)."""
    d = np.array([[0.5, np.nan], [bad, 0.7]], np.float32)
    p = tmp_path / "pcd0000d.tiff"
    tifffile.imwrite(p, d)
    with pytest.raises(ValueError, match=r"pcd0000d\.tiff: depth .* at \(row 1, col 0\) .*0 <= d <= 10\.0 m"):
        cornell.load_depth(p)


def test_load_depth_rejects_integer_tiff(tmp_path):
    p = tmp_path / "pcd0000d.tiff"
    tifffile.imwrite(p, np.ones((3, 3), np.uint16))
    with pytest.raises(ValueError, match=r"pcd0000d\.tiff.*uint16"):
        cornell.load_depth(p)


# --------------------------------------------------------------------------- samples


def assert_samples_equal(back, s):
    assert np.array_equal(back["rgb"], s["rgb"]) and back["rgb"].dtype == np.uint8
    assert back["depth"].dtype == np.float32 and np.array_equal(back["depth"], s["depth"])
    assert back["K"].dtype == np.float64 and np.array_equal(back["K"], s["K"])
    assert_grasps_close(back["grasps"], np.asarray(s["grasps"], float).reshape(-1, 5))
    assert_grasps_close(back["neg_grasps"], np.asarray(s.get("neg_grasps", np.zeros((0, 5))), float).reshape(-1, 5))
    assert len(back["objects"]) == len(s["objects"])
    for a, b in zip(back["objects"], s["objects"]):
        assert a["id"] == b["id"] and a["class"] == b["class"]
        assert a["mask"].dtype == np.bool_ and np.array_equal(a["mask"], b["mask"])


def test_save_load_sample_round_trip(tmp_path):
    s = make_sample(seed=1)
    paths = cornell.save_sample(tmp_path, 123, s)
    assert paths["rgb"] == tmp_path / "01" / "pcd0123r.png"
    back = cornell.load_sample(tmp_path, 123)
    assert_samples_equal(back, s)
    assert back["objects"][0]["pose"] == [0.0, 1.0, 2.0]  # numpy arrays come back as lists
    m = back["meta"]
    assert (m["light"], m["seed"], m["source"], m["note"], m["index"]) == ("dark", 1, "synthetic", 0.5, 123)
    assert m["depth_source"] == "z_tiff" and Path(m["paths"]["cpos"]).name == "pcd0123cpos.txt"
    assert m["K_source"] == "meta_json"


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 9), st.integers(1, 9), st.integers(0, 4), st.integers(0, 2))
def test_save_load_sample_round_trip_property(seed, h, w, n_grasps, n_objects):
    s = make_sample(seed, shape=(h + 2, 4 * n_objects + w + 2), n_grasps=n_grasps, n_objects=n_objects)
    with tempfile.TemporaryDirectory() as d:
        cornell.save_sample(d, seed % 1000, s)
        back = cornell.load_sample(d, seed % 1000)
    assert_samples_equal(back, s)


def test_save_sample_writes_bgr_png_lzw_tiff_and_uint16_mask(tmp_path):
    """The PNG on disk is in OpenCV's BGR order (red pixel -> (0, 0, 255)), the depth TIFF is LZW float32,
    and the instance mask is a 16-bit PNG that holds ids above 255."""
    s = make_sample(seed=2, n_objects=1)
    s["rgb"][:] = 0
    s["rgb"][0, 0] = (255, 0, 0)
    s["objects"][0]["id"] = 1000
    paths = cornell.save_sample(tmp_path, 7, s)
    assert tuple(cv2.imread(str(paths["rgb"]), cv2.IMREAD_UNCHANGED)[0, 0]) == (0, 0, 255)
    with tifffile.TiffFile(paths["depth_tiff"]) as tf:
        assert tf.pages[0].compression == 5 and tf.pages[0].dtype == np.float32
    inst = cv2.imread(str(paths["mask"]), cv2.IMREAD_UNCHANGED)
    assert inst.dtype == np.uint16 and set(np.unique(inst)) == {0, 1000}
    doc = json.loads(paths["meta"].read_text())
    assert doc["K"] == s["K"].tolist() and "mask" not in doc["objects"][0]


def test_load_sample_depth_from_point_cloud(tmp_path):
    """Without d.tiff the depth comes from pcdXXXX.txt: its Z, 0.64 m (not the range 0.8 m), inpainted."""
    s = make_sample(seed=3, shape=(4, 5), n_objects=0)
    paths = cornell.save_sample(tmp_path, 100, s)
    paths["depth_tiff"].unlink()
    rows = [(0, 480, 640, 0, i) for i in range(20) if i != 7]
    write_pcd(paths["rgb"].parent / "pcd0100.txt", rows)
    back = cornell.load_sample(tmp_path, 100)
    assert back["meta"]["depth_source"] == "pointcloud" and back["meta"]["K_source"] == "meta_json"
    np.testing.assert_allclose(back["depth"], 0.64, rtol=1e-5)


def test_load_sample_no_depth(tmp_path):
    paths = cornell.save_sample(tmp_path, 5, make_sample(seed=4))
    paths["depth_tiff"].unlink()
    with pytest.raises(FileNotFoundError, match=r"pcd0005d\.tiff.*pcd0005\.txt"):
        cornell.load_sample(tmp_path, 5)


def test_load_sample_depth_of_wrong_shape(tmp_path):
    paths = cornell.save_sample(tmp_path, 6, make_sample(seed=5, shape=(12, 16)))
    tifffile.imwrite(paths["depth_tiff"], np.ones((12, 15), np.float32))
    with pytest.raises(ValueError, match=r"pcd0006d\.tiff: depth shape \(12, 15\) does not match"):
        cornell.load_sample(tmp_path, 6)


def test_load_sample_mask_of_wrong_shape(tmp_path):
    paths = cornell.save_sample(tmp_path, 6, make_sample(seed=5))
    cv2.imwrite(str(paths["mask"]), np.zeros((3, 3), np.uint16))
    with pytest.raises(ValueError, match=r"pcd0006mask\.png: mask shape"):
        cornell.load_sample(tmp_path, 6)


def test_load_sample_real_cornell_files(tmp_path):
    """Only rgb, cpos and the point cloud (no cneg, mask, meta): no objects, source 'cornell'; the points all lie
    on the optical axis, so no intrinsics can be fitted and K is the default."""
    folder = tmp_path / "03"
    folder.mkdir()
    rgb = np.zeros((2, 3, 3), np.uint8)
    cv2.imwrite(str(folder / "pcd0300r.png"), rgb)
    (folder / "pcd0300cpos.txt").write_text("0 0\n2 0\n2 1\n0 1\n")
    write_pcd(folder / "pcd0300.txt", [(0, 0, 1000, 0, i) for i in range(6)])
    s = cornell.load_sample(tmp_path, 300)
    assert np.array_equal(s["K"], cornell.CORNELL_K)
    assert s["objects"] == [] and s["neg_grasps"].shape == (0, 5)
    assert s["meta"]["source"] == "cornell" and s["meta"]["depth_source"] == "pointcloud"
    assert s["meta"]["K_source"] == "default"
    np.testing.assert_allclose(s["grasps"], [[1, 0.5, 2, 1, 0]])
    np.testing.assert_allclose(s["depth"], 1.0)


def test_load_sample_finds_files_in_any_folder(tmp_path):
    """The Kaggle repack keeps each kind in its own folder; files are found by name."""
    s = make_sample(seed=6)
    paths = cornell.save_sample(tmp_path / "flat", 150, s)
    root = tmp_path / "kaggle"
    for kind, sub in [("rgb", "image"), ("depth_tiff", "depth"), ("cpos", "pos_label"), ("cneg", "neg_label"),
                      ("mask", "mask"), ("meta", "meta")]:
        (root / sub).mkdir(parents=True)
        shutil.copy(paths[kind], root / sub / paths[kind].name)
    assert_samples_equal(cornell.load_sample(root, 150), s)


def test_load_sample_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        cornell.load_sample(tmp_path / "nowhere", 0)
    with pytest.raises(FileNotFoundError, match=r"pcd0042r\.png"):
        cornell.load_sample(tmp_path, 42)
    with pytest.raises(ValueError, match="index"):
        cornell.load_sample(tmp_path, -1)


def test_load_sample_mask_ids_not_in_meta(tmp_path):
    paths = cornell.save_sample(tmp_path, 8, make_sample(seed=7))
    inst = cv2.imread(str(paths["mask"]), cv2.IMREAD_UNCHANGED)
    inst[0, 0] = 77
    cv2.imwrite(str(paths["mask"]), inst)
    with pytest.raises(ValueError, match=r"pcd0008mask\.png: instance ids \[77\]"):
        cornell.load_sample(tmp_path, 8)


def test_load_sample_mask_without_meta(tmp_path):
    paths = cornell.save_sample(tmp_path, 9, make_sample(seed=8))
    paths["meta"].unlink()
    objs = cornell.load_sample(tmp_path, 9)["objects"]
    assert [o["id"] for o in objs] == [3, 5] and {o["class"] for o in objs} == {"unknown"}


def test_save_sample_refuses_to_overwrite(tmp_path):
    s = make_sample(seed=9)
    paths = cornell.save_sample(tmp_path, 10, s)
    before = paths["cpos"].read_text()
    s2 = make_sample(seed=10)
    with pytest.raises(FileExistsError, match="pcd0010"):
        cornell.save_sample(tmp_path, 10, s2)
    assert paths["cpos"].read_text() == before
    cornell.save_sample(tmp_path, 10, s2, overwrite=True)
    assert_samples_equal(cornell.load_sample(tmp_path, 10), s2)


def test_save_sample_refuses_duplicate_elsewhere(tmp_path):
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "pcd0011cpos.txt").write_text("")
    with pytest.raises(ValueError, match="outside"):
        cornell.save_sample(tmp_path, 11, make_sample(seed=11), overwrite=True)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda s: s.pop("K"), r"missing 'K'"),
        (lambda s: s.update(rgb=s["rgb"].astype(np.float32)), r"sample\['rgb'\]"),
        (lambda s: s.update(depth=s["depth"][:, :-1]), r"sample\['depth'\]: shape"),
        (lambda s: s["depth"].__setitem__((0, 0), np.nan), r"sample\['depth'\]: nan at \(row 0, col 0\)"),
        (lambda s: s.update(grasps=[[1, 2, 3]]), r"sample\['grasps'\]"),
        (lambda s: s["objects"][1].update(id=3), r"sample\['objects'\]\[1\]\['id'\]: id 3 is used twice"),
        (lambda s: s["objects"][0].update(id=0), r"sample\['objects'\]\[0\]\['id'\]: 0 is not in"),
        (lambda s: s["objects"][1].update(mask=s["objects"][0]["mask"]), r"sample\['objects'\]\[1\]\['mask'\]: overlaps"),
        (lambda s: s["objects"][0].update(mask=s["objects"][0]["mask"].astype(np.uint8)), r"\['mask'\]: expected"),
        (lambda s: s["meta"].update(bad=object()), r"sample\['meta'\]\['bad'\]"),
    ],
)
def test_save_sample_bad_input(tmp_path, change, match):
    s = make_sample(seed=12)
    change(s)
    with pytest.raises(ValueError, match=match):
        cornell.save_sample(tmp_path, 12, s)
    assert not any(tmp_path.rglob("*"))  # nothing written


def test_save_sample_warns_about_unstored_keys(tmp_path):
    s = make_sample(seed=13)
    s["events"] = np.zeros(3)
    with pytest.warns(UserWarning, match="events"):
        cornell.save_sample(tmp_path, 13, s)


def test_save_sample_then_resave_loaded_sample(tmp_path):
    """A loaded sample (with index/paths in meta) saves to a new index and loads back equal."""
    cornell.save_sample(tmp_path, 1, make_sample(seed=14))
    s = cornell.load_sample(tmp_path, 1)
    cornell.save_sample(tmp_path, 2, s)
    back = cornell.load_sample(tmp_path, 2)
    assert_samples_equal(back, s)
    assert back["meta"]["index"] == 2


# --------------------------------------------------------------------------- dataset


@pytest.fixture
def small_set(tmp_path):
    for i in (205, 3, 150, 7):
        cornell.save_sample(tmp_path, i, make_sample(seed=i))
    return tmp_path


def test_dataset_indices_len_getitem_iter(small_set):
    ds = cornell.CornellDataset(small_set)
    assert ds.indices == [3, 7, 150, 205] and len(ds) == 4
    assert ds[2]["meta"]["index"] == 150 and ds[-1]["meta"]["index"] == 205
    assert_samples_equal(ds[0], make_sample(seed=3))
    assert [s["meta"]["index"] for s in ds] == [3, 7, 150, 205]
    with pytest.raises(IndexError):
        ds[4]
    with pytest.raises(TypeError):
        ds["a"]


def test_dataset_split(small_set):
    ds = cornell.CornellDataset(small_set, split=np.array([205, 7]))
    assert ds.indices == [7, 205] and len(ds) == 2
    assert [s["meta"]["index"] for s in ds] == [7, 205]
    with pytest.raises(ValueError, match=r"split: indices \[4\]"):
        cornell.CornellDataset(small_set, split=[3, 4])
    with pytest.raises(ValueError, match="repeated"):
        cornell.CornellDataset(small_set, split=[3, 3])
    with pytest.raises(ValueError, match="split"):
        cornell.CornellDataset(small_set, split=[[3]])


def test_dataset_missing_or_empty_root(tmp_path):
    with pytest.raises(FileNotFoundError, match="absent"):
        cornell.CornellDataset(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="no Cornell samples"):
        cornell.CornellDataset(tmp_path)


def test_dataset_ignores_background_images(small_set):
    """Real Cornell has background images pcdb0001r.png; they are not samples."""
    cv2.imwrite(str(small_set / "pcdb0001r.png"), np.zeros((2, 2, 3), np.uint8))
    assert cornell.CornellDataset(small_set).indices == [3, 7, 150, 205]


def test_sample_folder():
    assert [cornell.sample_folder(i) for i in (0, 99, 100, 1034)] == ["00", "00", "01", "10"]


# --------------------------------------------------------------------------- sanity checks (issue 9, section 3)

RECT = "10 20\n14 20\n14 22\n10 22\n"  # a 4 x 2 rectangle, centre (12, 21)


def test_load_rects_zero_size_rectangles_are_dropped_and_counted(tmp_path):
    """Zero-size rectangles (a repeated corner, or all four the same) are a counted skip, like NaN rows."""
    p = tmp_path / "pcd0200cpos.txt"
    p.write_text(RECT + "5 5\n5 5\n5 5\n5 5\n" + "1 1\n1 1\n9 1\n9 1\n" + "nan nan\n1 1\n2 2\n3 3\n" + RECT)
    with pytest.warns(UserWarning, match=r"pcd0200cpos\.txt: dropped 3 of 5 rectangles: 1 with NaN corners and 2 of zero size"):
        g = cornell.load_rects(p)
    np.testing.assert_allclose(g, [[12, 21, 4, 2, 0]] * 2)


@pytest.mark.parametrize(
    "text, line, why",
    [
        (RECT + "0 0\n10 0\n10 5\n3 5\n", 5, "not a rectangle"),  # a trapezoid
        (RECT + "0 0\n10 0\n12 5\n2 5\n", 5, "not a rectangle"),  # a parallelogram, 22 deg off square
        (RECT + "0 0\n10 0\n10 5\n0 6.5\n", 5, "not a rectangle"),  # sides 5 and 6.5 px
        ("10 20\n14 20\n10 22\n14 22\n", 1, "not a rectangle"),  # corners out of order (a bow tie)
        (RECT + "0 0\n1e200 0\n1e200 5\n0 5\n", 5, "beyond 1e\\+06 px"),  # would give w = 1e200
        ("0 0\n1e300 0\n1e300 1e300\n0 1e300\n", 1, "beyond"),  # w*w overflows: an 'infinite' rectangle
        ("-2e6 0\n0 0\n0 1\n-2e6 1\n", 1, "beyond"),
    ],
)
def test_load_rects_refuses_what_is_not_a_rectangle(tmp_path, text, line, why):
    p = tmp_path / "pcd0201cpos.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=rf"pcd0201cpos\.txt, line {line}: .*{why}"):
        cornell.load_rects(p)


def test_load_rects_tolerance_edges(tmp_path):
    """Within tolerance: 3 deg off square and opposite sides 4 % apart load; the rule is documented in load_rects."""
    c = np.array([[0, 0], [100, 0], [100, 50], [0, 50]], float)
    c[2] = [100 + 50 * np.tan(np.radians(3)), 50]  # the right side leans 3 degrees
    c[3, 1] = 52  # the left side 52 px against 50
    p = tmp_path / "pcd0202cpos.txt"
    p.write_text("".join(f"{x} {y}\n" for x, y in c))
    assert cornell.load_rects(p).shape == (1, 5)
    c[2] = [100 + 50 * np.tan(np.radians(6)), 50]
    p.write_text("".join(f"{x} {y}\n" for x, y in c))
    with pytest.raises(ValueError, match="6.0 deg off square"):
        cornell.load_rects(p)


def test_load_rects_inf_corner_is_a_nan_row(tmp_path):
    p = tmp_path / "pcd0203cpos.txt"
    p.write_text(RECT + "inf 0\n1 0\n1 1\n0 1\n")
    with pytest.warns(UserWarning, match="dropped 1 of 2 rectangles: 1 with NaN corners"):
        assert cornell.load_rects(p).shape == (1, 5)


def test_depth_from_pcd_far_or_overflowing_points_are_refused(tmp_path):
    """A point 1e30 m away (or whose squares overflow) is a corrupt file or not millimetres: the line is named."""
    for far in ("1e33", "1e300", "20000"):
        p = tmp_path / "pcd0300.txt"
        p.write_text(f"FIELDS x y z rgb index\nDATA ascii\n0 0 1000 0 0\n0 0 {far} 0 1\n")
        with pytest.raises(ValueError, match=r"pcd0300\.txt, line 4: the point .* more than 10 m away"):
            cornell.depth_from_pcd(p, shape=(1, 2))


def test_load_sample_counts_missing_depth(tmp_path):
    """meta['depth_missing']: NaN/inf readings of the TIFF (now 0.0), or the point cloud's pixels with no valid point."""
    paths = cornell.save_sample(tmp_path, 1, make_sample(seed=1))
    d = cornell.load_depth(paths["depth_tiff"])
    d[2, :5] = np.nan
    d[3, 0] = np.inf
    paths["depth_tiff"].unlink()
    tifffile.imwrite(paths["depth_tiff"], d)
    s = cornell.load_sample(tmp_path, 1)
    assert s["meta"]["depth_missing"] == 6 and np.all(s["depth"][2, :5] == 0) and s["depth"][3, 0] == 0
    d[4, 4] = 5e29  # a corrupt TIFF
    paths["depth_tiff"].unlink()
    tifffile.imwrite(paths["depth_tiff"], d)
    with pytest.raises(ValueError, match=r"pcd0001d\.tiff: depth 5e\+29 at \(row 4, col 4\).*0 <= d <= 10\.0 m"):
        cornell.load_sample(tmp_path, 1)


def test_load_sample_counts_missing_point_cloud_pixels(tmp_path):
    rgb = np.zeros((2, 3, 3), np.uint8)
    cv2.imwrite(str(tmp_path / "pcd0400r.png"), rgb)
    (tmp_path / "pcd0400cpos.txt").write_text("0 0\n1 0\n1 1\n0 1\n")
    write_pcd(tmp_path / "pcd0400.txt", [(0, 0, 800, 0, 0), ("nan", "nan", "nan", 0, 1), (0, 0, 900, 0, 4)])
    s = cornell.load_sample(tmp_path, 400)
    assert s["meta"]["depth_missing"] == 4 and s["meta"]["depth_source"] == "pointcloud" and np.all(s["depth"] > 0)


def _sample_with_meta(tmp_path, text=None, data=None):
    paths = cornell.save_sample(tmp_path, 7, make_sample(seed=7))
    if data is not None:
        paths["meta"].write_bytes(data)
    elif text is not None:
        paths["meta"].write_text(text)
    return paths["meta"]


def _meta_doc(**change):
    s = make_sample(seed=7)
    doc = {"version": 1, "K": s["K"].tolist(), "objects": [{"id": 3, "class": "thing0"}, {"id": 5, "class": "thing1"}],
           "meta": {"light": "dark"}}
    doc.update(change)
    return json.dumps(doc)


@pytest.mark.parametrize(
    "make, why",
    [
        (lambda: ("[" * 100_000 + "]" * 100_000).encode(), "nested too deeply"),  # RecursionError before
        (lambda: _meta_doc(K=[[10**400, 0, 0], [0, 1, 0], [0, 0, 1]]).encode(), "K: expected a finite 3x3 .* real"),
        (lambda: ('{"K": ' + "9" * 5000 + "}").encode(), "unreadable JSON value"),  # an int too long to parse
        (lambda: _meta_doc().encode("utf-16"), "not UTF-8"),  # UnicodeDecodeError before
        (lambda: _meta_doc(K="eye").encode(), "K: expected a finite 3x3 intrinsics matrix, got 'eye'"),
        (lambda: _meta_doc(K=[[0, 0, 1], [0, 1, 0], [0, 0, 1]]).encode(), "K: focal lengths must be positive"),
        (lambda: _meta_doc(objects=[{"id": 10**30, "class": "a"}]).encode(), r"objects\[0\]\['id'\] must be an integer in 1..65535"),
        (lambda: _meta_doc(objects=[{"id": True, "class": "a"}]).encode(), r"objects\[0\]\['id'\]"),
        (lambda: _meta_doc(objects=[{"id": 3, "class": 7}, {"id": 5}]).encode(), r"objects\[0\]\['class'\] must be a string"),
        (lambda: _meta_doc(meta=[1, 2]).encode(), "'meta' must be a JSON object"),
        (lambda: b"[1, 2]", "expected a JSON object at the top level"),
        (lambda: b'{"K": [1, 2', r"line 1: invalid JSON"),
    ],
)
def test_load_sample_bad_meta_json_names_the_file(tmp_path, make, why):
    meta = _sample_with_meta(tmp_path, data=make())
    with pytest.raises(ValueError, match=why) as err:
        cornell.load_sample(tmp_path, 7)
    assert str(meta) in str(err.value)


def test_load_sample_objects_without_class_get_unknown(tmp_path):
    _sample_with_meta(tmp_path, text=_meta_doc(objects=[{"id": 3}, {"id": 5, "class": "cup"}]))
    objs = cornell.load_sample(tmp_path, 7)["objects"]
    assert [o["class"] for o in objs] == ["unknown", "cup"]


# --------------------------------------------------------------------------- issue 10: Z, range and K of real copies


def _real_cornell_files(root: Path, index: int, Z: np.ndarray, K: np.ndarray, pcd: bool, tiff: str | None):
    """Write rgb + cpos and, as asked, a point cloud of the Z image ``Z`` seen through K and a d.tiff
    holding the range ('range', GG-CNN's) or the Z ('z'), as real Cornell copies carry them (no meta.json)."""
    H, W = Z.shape
    v, u = np.mgrid[0:H, 0:W]
    x = (u - K[0, 2]) / K[0, 0] * Z
    y = (v - K[1, 2]) / K[1, 1] * Z
    stem = root / f"pcd{index:04d}"
    cv2.imwrite(str(stem) + "r.png", np.zeros((H, W, 3), np.uint8))
    Path(str(stem) + "cpos.txt").write_text("1 1\n4 1\n4 3\n1 3\n")
    if pcd:
        pts = np.stack([x, y, Z], -1).reshape(-1, 3) * 1000.0
        rows = [(*(repr(float(c)) for c in p), 0, i) for i, p in enumerate(pts)]
        write_pcd(Path(str(stem) + ".txt"), rows)
    if tiff is not None:
        img = np.sqrt(x**2 + y**2 + Z**2) if tiff == "range" else Z
        tifffile.imwrite(str(stem) + "d.tiff", img.astype(np.float32))
    return stem


@settings(max_examples=10, deadline=None)
@given(st.floats(200, 900), st.floats(200, 900), st.floats(3, 12), st.floats(2, 9), st.integers(0, 2**31))
def test_point_cloud_gives_back_its_intrinsics(fx, fy, cx, cy, seed):
    """A point cloud made through a known K (every pixel, Z varying): load_sample fits K to 1e-6 and reads Z.

    Fails on the old code, which used CORNELL_K and the range."""
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    Z = np.random.default_rng(seed).uniform(0.6, 1.5, (10, 14))
    with tempfile.TemporaryDirectory() as d:
        _real_cornell_files(Path(d), 7, Z, K, pcd=True, tiff="range")
        s = cornell.load_sample(d, 7)
    assert s["meta"]["K_source"] == "pointcloud_fit" and s["meta"]["depth_source"] == "pointcloud"
    np.testing.assert_allclose(s["K"], K, rtol=1e-6, atol=1e-6)
    assert s["meta"]["K_fit_rms_px"] < 1e-6
    np.testing.assert_allclose(s["depth"], Z, rtol=1e-6)


def test_fit_intrinsics_refuses_a_degenerate_cloud():
    """All points on the optical axis (x / z constant): no K, nan rms; fewer than MIN_FIT_POINTS: no K."""
    from course_lib.datasets import pcd

    xyz = np.tile([0.0, 0.0, 1.0], (20, 1))
    K, rms = pcd.fit_intrinsics(np.arange(20), xyz, (4, 5))
    assert K is None and np.isnan(rms)
    K, _ = pcd.fit_intrinsics(np.arange(3), np.random.default_rng(0).uniform(1, 2, (3, 3)), (4, 5))
    assert K is None


def test_range_tiff_without_meta_converts_to_true_z(tmp_path):
    """A real copy with only GG-CNN's range TIFF: Z = r / sqrt(((u-cx)/fx)^2 + ((v-cy)/fy)^2 + 1) with the
    default K gives back the true Z (the old code returned the range as if it were Z)."""
    K = cornell.CORNELL_K
    H, W = 480, 640
    v, u = np.mgrid[0:H, 0:W]
    Z = (0.8 + 0.65 * (H - 1 - v) / (H - 1)).astype(np.float64)  # an oblique table: 0.8 m at the bottom, 1.45 at the top
    _real_cornell_files(tmp_path, 3, Z, K, pcd=False, tiff="range")
    s = cornell.load_sample(tmp_path, 3)
    assert s["meta"]["depth_source"] == "range_tiff" and s["meta"]["K_source"] == "default"
    np.testing.assert_allclose(s["depth"], Z, rtol=1e-6)
    corner = np.sqrt(((0 - K[0, 2]) / K[0, 0]) ** 2 + ((0 - K[1, 2]) / K[1, 1]) ** 2 + 1)
    assert corner > 1.1  # at the corner the range is over 10 % longer than Z: the error the old loader made


def test_point_cloud_wins_over_a_range_tiff(tmp_path):
    K = np.array([[300.0, 0, 6.5], [0, 300.0, 4.5], [0, 0, 1]])
    Z = np.full((10, 14), 1.2)
    Z[3:6, 4:9] = 1.1
    _real_cornell_files(tmp_path, 4, Z, K, pcd=True, tiff="range")
    s = cornell.load_sample(tmp_path, 4)
    assert s["meta"]["depth_source"] == "pointcloud"
    np.testing.assert_allclose(s["depth"], Z, rtol=1e-6)


def test_old_grasplab_z_tiff_is_still_read_as_z(tmp_path):
    """Our save_sample's TIFFs hold Z, and its meta.json says so ("depth_tiff": "z").  A build written before
    that key existed (meta.json without it) is still read as Z, since a meta.json beside the TIFF marks it ours;
    a meta.json that says "range" converts."""
    s = make_sample(seed=8, n_objects=0)
    paths = cornell.save_sample(tmp_path, 9, s)
    doc = json.loads(paths["meta"].read_text())
    assert doc["depth_tiff"] == "z"
    del doc["depth_tiff"]  # the old writer's meta.json
    paths["meta"].write_text(json.dumps(doc))
    back = cornell.load_sample(tmp_path, 9)
    assert back["meta"]["depth_source"] == "z_tiff"
    assert np.array_equal(back["depth"], s["depth"])
    doc["depth_tiff"] = "range"
    paths["meta"].write_text(json.dumps(doc))
    conv = cornell.load_sample(tmp_path, 9)
    assert conv["meta"]["depth_source"] == "range_tiff"
    np.testing.assert_allclose(conv["depth"], cornell.range_to_z(s["depth"], s["K"]))
    doc["depth_tiff"] = "disparity"
    paths["meta"].write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"pcd0009meta\.json.*depth_tiff"):
        cornell.load_sample(tmp_path, 9)


def test_save_sample_does_not_store_the_derived_meta(tmp_path):
    s = make_sample(seed=9, n_objects=0)
    s["meta"] = {**s["meta"], "depth_source": "range_tiff", "K_source": "pointcloud_fit", "K_fit_rms_px": 0.1}
    paths = cornell.save_sample(tmp_path, 1, s)
    stored = json.loads(paths["meta"].read_text())["meta"]
    assert not {"depth_source", "K_source", "K_fit_rms_px"} & set(stored)


def test_object_ids_from_z_txt(tmp_path):
    """z.txt maps image numbers to object numbers; object_wise folds never share an object."""
    from course_lib.datasets import splits

    s = make_sample(seed=10, n_objects=0)
    for i in range(100, 106):
        cornell.save_sample(tmp_path, i, s)
    (tmp_path / "z.txt").write_text("100 1 mug\n101 1 mug\n102 2 pen\n103 3 cup red\n\n104 3 cup\n105 4 box\n")
    ds = cornell.CornellDataset(tmp_path)
    ids = ds.object_ids()
    assert ids == ["1", "1", "2", "3", "3", "4"]
    for train, test in splits.object_wise(ids, folds=2, seed=0, indices=ds.indices):
        assert not {ids[ds.indices.index(i)] for i in train} & {ids[ds.indices.index(i)] for i in test}
    (tmp_path / "z.txt").write_text("100 1\nbanana\n")
    with pytest.raises(ValueError, match=r"z\.txt, line 2"):
        ds.object_ids()
    (tmp_path / "z.txt").write_text("100 1\n")
    with pytest.raises(ValueError, match=r"no object for images \[101"):
        ds.object_ids()
    (tmp_path / "z.txt").unlink()
    with pytest.raises(FileNotFoundError, match="z.txt"):
        ds.object_ids()


@settings(max_examples=15, deadline=None)
@given(st.floats(100, 900), st.floats(100, 900), st.floats(-5, 20), st.floats(-5, 15), st.integers(0, 2**31))
def test_range_to_z_inverts_the_range_of_any_pinhole(fx, fy, cx, cy, seed):
    """For any K and Z (with holes), range_to_z(|ray| * Z) == Z and the holes stay 0."""
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    rng = np.random.default_rng(seed)
    Z = rng.uniform(0.3, 3.0, (9, 13))
    Z[rng.random(Z.shape) < 0.2] = 0.0
    v, u = np.mgrid[0:9, 0:13]
    r = Z * np.sqrt(((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2 + 1)
    out = cornell.range_to_z(r.astype(np.float32), K)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, Z, rtol=2e-6, atol=1e-7)
    assert np.all((out == 0) == (Z == 0))
