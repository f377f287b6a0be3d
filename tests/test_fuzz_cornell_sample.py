"""Fuzz: Cornell samples (``cornell.load_sample``): a scene of the tiny set, and a real-Cornell-style sample
whose depth comes from the point cloud ``pcdXXXX.txt``.

Each example mutates one file of the sample: its bytes (tests/fuzz_mutations.py),
or, for the images, its values (depth set to NaN, inf, -1, 1e30, 5e29 ...;
mask ids changed; a frame of another size).  ``load_sample`` must give a
sample meeting the conventions of docs/conventions.md (``checks.check_sample``) or a
ValueError / FileNotFoundError naming the mutated file.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest
from fuzz_mutations import (Restore, Tally, depth_value_mutation, fuzz_settings, mutated, run_loader, tally_report,
                            valid_sample)
from hypothesis import given
from hypothesis import strategies as st

from course_lib.datasets import _fileio, cornell

TINY = Path(__file__).resolve().parent.parent / "data" / "tiny"
TALLY = {"cornell sample": Tally("cornell sample (tiff depth)"), "cornell pcd": Tally("cornell sample (point cloud)")}


report = tally_report(*TALLY.values())


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    """root 'scene': the tiny set's scene 3 cropped to 60 x 80 around its objects (all six files, its real
    meta.json); root 'pcd': rgb + point cloud + cpos + cneg, 12 x 16, as in the real Cornell set."""
    scene = tmp_path_factory.mktemp("scene")
    s = cornell.load_sample(TINY, 3)
    ys, xs = np.nonzero(s["objects"][0]["mask"])  # the 60 x 80 window centred on the first object
    y0 = int(np.clip(ys.mean() - 30, 0, s["rgb"].shape[0] - 60))
    x0 = int(np.clip(xs.mean() - 40, 0, s["rgb"].shape[1] - 80))
    rows, cols = slice(y0, y0 + 60), slice(x0, x0 + 80)
    s["rgb"], s["depth"] = s["rgb"][rows, cols].copy(), s["depth"][rows, cols].copy()
    s["objects"] = [{**o, "mask": o["mask"][rows, cols].copy()} for o in s["objects"]]
    s["grasps"] = s["grasps"] - [x0, y0, 0, 0, 0]
    s["neg_grasps"] = s["neg_grasps"] - [x0, y0, 0, 0, 0]
    assert any(o["mask"].any() for o in s["objects"])
    cornell.save_sample(scene, 3, s)
    pcd = tmp_path_factory.mktemp("pcd")
    rng = np.random.default_rng(0)
    H, W = 12, 16
    cv2.imwrite(str(pcd / "pcd0000r.png"), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    (pcd / "pcd0000cpos.txt").write_text("4 4\n10 4\n10 7\n4 7\n3.5 2\n3.5 9\n5.5 9\n5.5 2\n")
    (pcd / "pcd0000cneg.txt").write_text("1 1\n3 1\n3 2\n1 2\n")
    rows = ["# .PCD v.7 - Point Cloud Data file format", "FIELDS x y z rgb index", "SIZE 4 4 4 4 4",
            "TYPE F F F F U", "COUNT 1 1 1 1 1", f"WIDTH {H * W - 5}", "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0",
            f"POINTS {H * W - 5}", "DATA ascii"]
    for i in range(5, H * W):
        rows.append(f"{rng.uniform(-50, 50):.3f} {rng.uniform(-50, 50):.3f} {rng.uniform(600, 900):.3f} 4.2e+06 {i}")
    (pcd / "pcd0000.txt").write_text("\n".join(rows) + "\n")
    assert valid_sample(cornell.load_sample(scene, 3))["meta"]["depth_source"] == "z_tiff"
    assert valid_sample(cornell.load_sample(pcd, 0))["meta"]["depth_source"] == "pointcloud"
    return {"scene": (scene, 3), "pcd": (pcd, 0)}


def _value_mutation(data, path: Path) -> bytes | None:
    """A value-level mutation of an image file (None: use a byte mutation instead)."""
    name = path.name
    out = path.with_name("_tmp" + path.suffix)
    out.unlink(missing_ok=True)
    if name.endswith("d.tiff"):
        return depth_value_mutation(data, path)
    elif name.endswith("mask.png"):
        mask = _fileio.read_label_png(path).copy()
        mask[data.draw(st.integers(0, mask.shape[0] - 1)), :] = data.draw(st.sampled_from([0, 1, 2, 7, 255, 65535]))
        _fileio.write_label_png(out, mask)
    elif name.endswith("r.png"):
        rgb = _fileio.read_rgb(path)
        choice = data.draw(st.sampled_from(["crop", "gray", "16bit"]))
        img = {"crop": rgb[1:, :-2, ::-1], "gray": rgb[..., 0], "16bit": rgb[..., ::-1].astype(np.uint16) * 257}[choice]
        cv2.imwrite(str(out), np.ascontiguousarray(img))
    else:
        return None
    new = out.read_bytes()
    out.unlink()
    return new


def _fuzz(which, roots, data):
    root, index = roots[which]
    files = sorted(p for p in root.rglob(f"pcd{index:04d}*") if not p.name.startswith("_"))
    path = data.draw(st.sampled_from(files), label="file")
    new = None
    if data.draw(st.booleans(), label="value mutation"):
        new = _value_mutation(data, path)
    if new is None:
        new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY["cornell sample" if which == "scene" else "cornell pcd"], path,
                   lambda: cornell.load_sample(root, index), valid_sample)


@fuzz_settings(120)
@given(data=st.data())
def test_fuzz_load_sample_scene(roots, data):
    _fuzz("scene", roots, data)


@fuzz_settings(100)
@given(data=st.data())
def test_fuzz_load_sample_point_cloud(roots, data):
    _fuzz("pcd", roots, data)
