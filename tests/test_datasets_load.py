"""Tests of course_lib.datasets.load, DATA_DIR and known_names, on a tiny set built in tmp_path."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import course_lib.datasets as datasets
from course_lib.datasets import cornell

REPO = Path(__file__).resolve().parent.parent


def tiny_sample(seed):
    rng = np.random.default_rng(seed)
    return {
        "rgb": rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
        "depth": rng.uniform(0.5, 1.0, (6, 8)).astype(np.float32),
        "K": np.eye(3),
        "grasps": np.array([[4.0, 3.0, 4.0, 2.0, 0.25]]),
        "meta": {"seed": seed},
    }


@pytest.fixture
def data_dir(tmp_path, monkeypatch):
    """A data directory with 'tiny' (3 samples) and 'small' (2 samples); GRASPLAB_DATA_DIR points at it."""
    for i in range(3):
        cornell.save_sample(tmp_path / "tiny", i, tiny_sample(i))
    for i in (10, 11):
        cornell.save_sample(tmp_path / "generated" / "small", i, tiny_sample(i))
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("COURSE_DATA", raising=False)
    return tmp_path


def test_known_names():
    assert datasets.known_names() == ["tiny", "small", "full", "test"]


def test_data_dir_default_and_override(tmp_path, monkeypatch):
    monkeypatch.delenv("GRASPLAB_DATA_DIR", raising=False)
    assert datasets.DATA_DIR == REPO / "data" == datasets.data_dir()
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    assert datasets.DATA_DIR == tmp_path


def test_load_named_sets(data_dir):
    ds = datasets.load("tiny")
    assert isinstance(ds, cornell.CornellDataset) and ds.indices == [0, 1, 2]
    assert ds[1]["meta"]["seed"] == 1
    assert datasets.load("small").indices == [10, 11]
    assert datasets.load("tiny", split=[2, 0]).indices == [0, 2]


def test_load_reads_course_data(data_dir, monkeypatch):
    assert datasets.load().root == data_dir / "tiny"  # default 'tiny'
    monkeypatch.setenv("COURSE_DATA", "small")
    assert datasets.load().indices == [10, 11]
    monkeypatch.setenv("COURSE_DATA", str(data_dir / "tiny"))  # a path works too
    assert datasets.load().indices == [0, 1, 2]


def test_load_directory_path(data_dir):
    assert datasets.load(data_dir / "generated" / "small").indices == [10, 11]
    assert datasets.load(str(data_dir / "tiny")).indices == [0, 1, 2]


def test_load_unknown_name_lists_known_names(data_dir):
    with pytest.raises(ValueError, match=r"unknown dataset 'medium'.*\['tiny', 'small', 'full', 'test'\]"):
        datasets.load("medium")


def test_load_known_but_not_generated(data_dir):
    """'full' is known but missing: the error is a FileNotFoundError and a ValueError, with the command."""
    with pytest.raises(ValueError, match=r"python -m course_lib data --size full --out data/generated"):
        datasets.load("full")
    with pytest.raises(FileNotFoundError, match="full"):
        datasets.load("full")


def test_load_missing_tiny(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    with pytest.raises(datasets.DatasetNotFoundError, match="tiny"):
        datasets.load("tiny")


def test_package_import_is_light():
    """Importing course_lib.datasets loads no format module (and never synthetic); attribute access loads one."""
    code = (
        "import sys, course_lib.datasets as d\n"
        "assert not any(m.startswith('course_lib.datasets.') for m in sys.modules), sorted(sys.modules)\n"
        "assert 'cv2' not in sys.modules\n"
        "d.splits\n"
        "assert 'course_lib.datasets.splits' in sys.modules and 'course_lib.datasets.synthetic' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_unknown_attribute():
    with pytest.raises(AttributeError, match="nothing_here"):
        datasets.nothing_here


# --------------------------------------------------------------------------- incomplete builds (issue 9, section 3)


@pytest.fixture
def tiny_copy(tmp_path, monkeypatch):
    """A copy of the shipped tiny build (manifest, 32 scenes, 8 sequences), as GRASPLAB_DATA_DIR/tiny."""
    import shutil

    shutil.copytree(REPO / "data" / "tiny", tmp_path / "tiny")
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("COURSE_DATA", raising=False)
    return tmp_path / "tiny"


def _set_status(root, status):
    import json

    doc = json.loads((root / "manifest.json").read_text())
    doc["status"] = status
    (root / "manifest.json").write_text(json.dumps(doc))


def test_complete_build_loads(tiny_copy):
    ds = datasets.load("tiny")
    assert len(ds) == 32 and len(datasets.load_sequences("tiny")) == 8
    assert ds[0]["meta"]["depth_missing"] == 0  # the shipped TIFFs hold no NaN


def test_incomplete_manifest_is_refused_with_the_command(tiny_copy):
    """Before: a set whose manifest said 'incomplete' loaded without a word."""
    _set_status(tiny_copy, "incomplete")
    cmd = f"python -m course_lib data --size tiny --out {tiny_copy.parent} --seed 0 --sequences 8"
    for call in (lambda: datasets.load("tiny"), lambda: datasets.load_sequences("tiny"),
                 lambda: cornell.load_sample(tiny_copy, 0), lambda: cornell.CornellDataset(tiny_copy)):
        with pytest.raises(ValueError, match=r"manifest\.json: this GraspLab build is incomplete") as err:
            call()
        assert cmd in str(err.value) and "resumes" in str(err.value)


def test_scene_missing_mask_and_meta_is_refused(tiny_copy):
    """Before: a scene lacking its mask and meta.json loaded with the default Cornell K and no objects."""
    (tiny_copy / "00" / "pcd0003mask.png").unlink()
    (tiny_copy / "00" / "pcd0003meta.json").unlink()
    cmd = f"python -m course_lib data --size tiny --out {tiny_copy.parent} --seed 0 --sequences 8"
    with pytest.raises(FileNotFoundError, match=r"sample 3 .*incomplete: pcd0003mask\.png, pcd0003meta\.json missing") as err:
        datasets.load("tiny")
    assert cmd in str(err.value)
    with pytest.raises(FileNotFoundError, match=r"sample 3 .*incomplete"):
        cornell.load_sample(tiny_copy, 3)
    assert cornell.load_sample(tiny_copy, 4)["meta"]["index"] == 4  # the others still load one by one


def test_scene_never_written_is_refused(tiny_copy):
    for p in (tiny_copy / "00").glob("pcd0031*"):
        p.unlink()
    with pytest.raises(FileNotFoundError, match=r"sample 31 .*pcd0031r\.png"):
        datasets.load("tiny")


def test_sequence_missing_files_is_refused(tiny_copy):
    (tiny_copy / "sequences" / "seq_0002" / "meta.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"seq_0002/meta\.json: missing.*python -m course_lib data --size tiny"):
        datasets.load_sequences("tiny")


def test_sequence_path_changed_in_manifest_names_the_manifest(tiny_copy):
    """Found by the explore fuzz profile: the error named only the missing file, not the manifest that listed it."""
    import json

    doc = json.loads((tiny_copy / "manifest.json").read_text())
    doc["sequences"][1]["path"] = "sequences/seq_nan"
    (tiny_copy / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(FileNotFoundError, match=r"seq_nan/timestamps\.txt: missing, so .* listed in .*manifest\.json"):
        datasets.load_sequences("tiny")


def test_a_users_manifest_is_not_a_build(data_dir):
    """A manifest.json that GraspLab did not write does not make a folder a build; a broken one is named."""
    (data_dir / "tiny" / "manifest.json").write_text('{"status": "incomplete", "mine": true}')
    assert len(datasets.load("tiny")) == 3
    (data_dir / "tiny" / "manifest.json").write_bytes('{"a": 1}'.encode("utf-16"))
    with pytest.raises(ValueError, match=r"tiny/manifest\.json: not UTF-8"):
        datasets.load("tiny")


def test_finish_command_for_numbered_sizes(tmp_path):
    from course_lib.datasets import _fileio

    assert _fileio.finish_command(tmp_path / "mine", {"size": "custom", "n": 7, "seed": 3, "sequences": [{}]}) == (
        f"python -m course_lib data --size 7 --out {tmp_path / 'mine'} --seed 3 --sequences 1")


@pytest.mark.parametrize("n", [10**30, -1, "32", True])
def test_manifest_with_a_bad_scene_count_is_named(tiny_copy, n):
    """A huge n used to be range()-ed over (it would hang); any n that is not a count is refused."""
    import json

    doc = json.loads((tiny_copy / "manifest.json").read_text())
    doc["n"] = n
    (tiny_copy / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"manifest\.json: 'n' must be the number of scenes"):
        datasets.load("tiny")
