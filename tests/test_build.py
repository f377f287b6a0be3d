"""Tests of the fresh-seed test set (issue 10, section 4): its reserved seed, its build, ``load('test')`` and
``ensure``.  The real set has 240 scenes; these tests shrink it through ``BUILD_SIZES['test']`` (and the
positive-count floor ``TEST_MIN_POSITIVE``) so each build renders two or three scenes."""

from __future__ import annotations

import json
import shutil

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import course_lib.datasets as datasets
from course_lib.datasets.synthetic import builder
from course_lib.datasets.synthetic.seeds import SEED_STRIDE, TEST_SEED, scene_seed

N_STANDIN = 2  # scenes of the stand-in test set


@pytest.fixture
def small_test_size(monkeypatch):
    """BUILD_SIZES['test'] = 2 and a floor of 1 scene with a positive grasp, for this test only."""
    monkeypatch.setitem(builder.BUILD_SIZES, "test", N_STANDIN)
    monkeypatch.setattr(builder, "TEST_MIN_POSITIVE", 1)


@pytest.fixture(scope="module")
def built_test_set(tmp_path_factory):
    """One stand-in test set (2 scenes), built once; tests copy it before changing it."""
    mp = pytest.MonkeyPatch()
    mp.setitem(builder.BUILD_SIZES, "test", N_STANDIN)
    mp.setattr(builder, "TEST_MIN_POSITIVE", 1)
    try:
        root = builder.build(tmp_path_factory.mktemp("built") / "test", "test", progress=False)
    finally:
        mp.undo()
    return root


@pytest.fixture
def data_dir(tmp_path, monkeypatch, built_test_set, small_test_size):
    """GRASPLAB_DATA_DIR = tmp_path, holding a copy of the stand-in test set as generated/test."""
    shutil.copytree(built_test_set, tmp_path / "generated" / "test")
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("COURSE_DATA", raising=False)
    return tmp_path


def _manifest(root):
    return json.loads((root / "manifest.json").read_text())


def _write_manifest(root, doc):
    (root / "manifest.json").write_text(json.dumps(doc))


# --------------------------------------------------------------------------- the reserved seed


def test_test_set_scene_seeds_are_disjoint_from_tiny_small_full():
    """Every scene and sequence seed that the tiny, small and full builds (default seed) write into their
    manifests, against the test set's (the 240 of its real size): no seed in common.  Before issue 10 there was
    no test set; a test set drawn from seed 0 would share all its scenes with 'tiny'."""
    test = {e["seed"] for e in builder._scene_entries(TEST_SEED, builder.BUILD_SIZES["test"])}
    assert len(test) == builder.BUILD_SIZES["test"] == 240
    assert min(test) == TEST_SEED * SEED_STRIDE == 7_919_023_757
    for size in ("tiny", "small", "full"):
        seed = builder.SIZE_SEEDS.get(size, 0)
        assert seed == 0 != TEST_SEED
        scenes = {e["seed"] for e in builder._scene_entries(seed, builder.BUILD_SIZES[size])}
        seqs = {e["seed"] for e in builder._sequence_entries(seed, builder.SEQUENCE_COUNTS[size], size)}
        assert scenes and seqs and not (scenes | seqs) & test, size


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**7).filter(lambda s: s != TEST_SEED), i=st.integers(0, builder.MAX_SCENES - 1),
       j=st.integers(0, builder.MAX_SEQUENCES - 1), k=st.integers(0, builder.MAX_SCENES - 1))
def test_no_other_seed_reaches_a_test_scene(seed, i, j, k):
    """Any build that build() accepts (any seed but TEST_SEED, at most MAX_SCENES scenes and MAX_SEQUENCES
    sequences) draws no seed of the test set's scenes."""
    test_seed = scene_seed(TEST_SEED, k)
    assert scene_seed(seed, i) != test_seed
    assert scene_seed(seed, builder.SEQUENCE_SEED_OFFSET + j) != test_seed


@pytest.mark.parametrize("size", ["tiny", "small", "full", 5])
def test_other_sizes_refuse_the_reserved_seed(tmp_path, size):
    with pytest.raises(ValueError, match=r"seed: 7919 is TEST_SEED, reserved for the fresh-seed test set"):
        builder.build(tmp_path / "x", size, seed=TEST_SEED, progress=False)
    with pytest.raises(ValueError, match="reserved"):
        builder.check_build(tmp_path / "x", size, seed=TEST_SEED)
    assert not (tmp_path / "x").exists()  # refused before anything was written


@pytest.mark.parametrize("seed", [0, 1, TEST_SEED + 1])
def test_the_test_size_refuses_any_other_seed(tmp_path, seed):
    with pytest.raises(ValueError, match=r"seed: the 'test' set is always built from its reserved seed"):
        builder.build(tmp_path / "x", "test", seed=seed, progress=False)
    with pytest.raises(ValueError, match="reserved seed"):
        builder.check_build(tmp_path / "x", "test", seed=seed)
    assert not (tmp_path / "x").exists()


def test_default_seed_is_the_sizes_own(tmp_path):
    builder.check_build(tmp_path / "a", "test")  # None: TEST_SEED
    builder.check_build(tmp_path / "b", "test", seed=TEST_SEED)
    builder.check_build(tmp_path / "c", "tiny")  # None: 0
    assert builder._check_request("test", None, None)[2] == TEST_SEED
    assert builder._check_request("small", None, None)[2] == 0


# --------------------------------------------------------------------------- the build


def test_build_test_writes_the_reserved_seed_and_the_usual_mix(built_test_set):
    doc = _manifest(built_test_set)
    assert doc["size"] == "test" and doc["seed"] == TEST_SEED and doc["n"] == N_STANDIN
    assert doc["status"] == "complete" and doc["sequences"] == []  # no event sequences by default
    assert [e["seed"] for e in doc["scenes"]] == [TEST_SEED * SEED_STRIDE + i for i in range(N_STANDIN)]
    for e in doc["scenes"]:  # the light and shadow of every build (dark 1 in 3, shadows 1 in 2)
        assert (e["light"], e["shadows"]) == builder._build_conditions(e["seed"])
    assert doc["with_positive"] == builder.count_positive_scenes(built_test_set, N_STANDIN)
    assert 1 <= doc["with_positive"] <= N_STANDIN


def test_count_positive_scenes_counts_scenes_with_a_rectangle(tmp_path):
    root = shutil.copytree(_built(tmp_path), tmp_path / "copy")
    n = builder.count_positive_scenes(root, N_STANDIN)
    first = next(p for p in sorted(root.glob("00/pcd*cpos.txt")) if p.read_text().strip())
    first.write_text("")  # one scene fewer with a positive
    assert builder.count_positive_scenes(root, N_STANDIN) == n - 1


def _built(tmp_path):
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(builder.BUILD_SIZES, "test", N_STANDIN)
        mp.setattr(builder, "TEST_MIN_POSITIVE", 1)
        return builder.build(tmp_path / "built" / "test", "test", progress=False)


def test_too_few_positives_leave_the_test_set_incomplete(tmp_path, small_test_size, monkeypatch):
    """The test set promises TEST_MIN_POSITIVE scenes with a positive: with fewer, build raises and load refuses."""
    monkeypatch.setattr(builder, "TEST_MIN_POSITIVE", N_STANDIN + 1)
    root = tmp_path / "generated" / "test"
    with pytest.raises(RuntimeError, match=r"scenes have a positive grasp, fewer than TEST_MIN_POSITIVE = 3"):
        builder.build(root, "test", progress=False)
    assert _manifest(root)["status"] == "incomplete"
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    with pytest.raises(ValueError, match="incomplete"):
        datasets.load("test")


def test_the_real_size_has_room_for_200_positives():
    assert builder.BUILD_SIZES["test"] >= builder.TEST_MIN_POSITIVE == 200


# --------------------------------------------------------------------------- load('test') and ensure


def test_known_names_include_test():
    assert "test" in datasets.known_names()


def test_load_test_reads_generated_test(data_dir):
    ds = datasets.load("test")
    assert ds.root == data_dir / "generated" / "test" and len(ds) == N_STANDIN
    assert ds[0]["meta"]["seed"] == TEST_SEED * SEED_STRIDE


def test_load_test_missing_names_the_command(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    with pytest.raises(datasets.DatasetNotFoundError, match=r"python -m course_lib data --size test"):
        datasets.load("test")


def test_load_test_refuses_an_incomplete_build(data_dir):
    root = data_dir / "generated" / "test"
    _write_manifest(root, {**_manifest(root), "status": "incomplete"})
    with pytest.raises(ValueError, match=r"this GraspLab build is incomplete") as err:
        datasets.load("test")
    # the command it names finishes this build (build accepts it: the size 'test' with its own seed)
    assert f"python -m course_lib data --size test --out {root.parent} --seed {TEST_SEED}" in str(err.value)


@pytest.mark.parametrize("change", [{"seed": 0}, {"size": "tiny"}])
def test_load_test_refuses_another_build_in_its_folder(data_dir, change, monkeypatch):
    """A build of another size or seed copied into generated/test is not the test set."""
    root = data_dir / "generated" / "test"
    _write_manifest(root, {**_manifest(root), **change})
    with pytest.raises(ValueError, match=r"not the fresh-seed test set"):
        datasets.load("test")
    monkeypatch.setenv("COURSE_DATA", "test")
    with pytest.raises(ValueError, match=r"not the fresh-seed test set"):
        datasets.load()


def test_ensure_builds_then_loads(tmp_path, monkeypatch, small_test_size):
    monkeypatch.setenv("GRASPLAB_DATA_DIR", str(tmp_path))
    ds = datasets.ensure("test", progress=False)
    assert ds.root == tmp_path / "generated" / "test" and len(ds) == N_STANDIN
    assert _manifest(ds.root)["status"] == "complete"


def test_ensure_loads_a_complete_set_without_building(data_dir, monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("ensure rebuilt a complete set")

    monkeypatch.setattr(builder, "build", no_build)
    assert len(datasets.ensure("test", progress=False)) == N_STANDIN


def test_ensure_resumes_an_interrupted_build(data_dir, built_test_set):
    """An interrupted build (manifest 'incomplete', one scene never written) is finished, not refused."""
    root = data_dir / "generated" / "test"
    _write_manifest(root, {**_manifest(root), "status": "incomplete"})
    for p in (root / "00").glob("pcd0001*"):
        p.unlink()
    kept = (root / "00" / "pcd0000r.png").stat().st_mtime_ns
    ds = datasets.ensure("test", progress=False)
    assert len(ds) == N_STANDIN and _manifest(root)["status"] == "complete"
    assert (root / "00" / "pcd0000r.png").stat().st_mtime_ns == kept  # the finished scene was left as it was
    assert (root / "00" / "pcd0001r.png").read_bytes() == (built_test_set / "00" / "pcd0001r.png").read_bytes()


def test_ensure_refuses_names_it_cannot_build():
    for name in ("tiny", "full", "medium"):
        with pytest.raises(ValueError, match=r"ensure: name must be one of \['test', 'small'\]"):
            datasets.ensure(name)


def test_cli_data_size_test_builds_the_test_set(tmp_path, small_test_size, capsys):
    """`python -m course_lib data --size test` (no --seed) builds the test set from its reserved seed."""
    from course_lib.__main__ import main

    assert main(["data", "--size", "test", "--out", str(tmp_path), "--no-progress"]) == 0, capsys.readouterr().err
    doc = _manifest(tmp_path / "test")
    assert doc["seed"] == TEST_SEED and doc["status"] == "complete"
