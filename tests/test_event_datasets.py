"""Tests of the event datasets: synthetic.render_event_sample / render_event_sequence, the sequences that
synthetic.build writes (read back with neurograsp.load_sequence), datasets.load_sequences and data/tiny."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from build_helpers import assert_same_files, kill_on_call

import course_lib.datasets as datasets
from course_lib.datasets import cornell, neurograsp
from course_lib.datasets import synthetic as sy
from course_lib.dvs import PRESETS, DVSEmulator, lin_log
from course_lib.eventtypes import EVENT_DTYPE

H, W = sy.SHAPES["davis"]
REPO = Path(__file__).resolve().parent.parent
TINY = REPO / "data" / "tiny"


def _check_stream(ev, t0, t1):
    """EVENT_DTYPE, sorted by t, t0 <= t < t1 (half-open, as events.slice_time), inside the DAVIS346 sensor."""
    assert ev.dtype == EVENT_DTYPE and ev.ndim == 1
    assert np.all(np.diff(ev["t"]) >= 0)
    assert np.all(ev["t"] >= t0) and np.all(ev["t"] < t1)
    assert np.all(ev["x"] < W) and np.all(ev["y"] < H)
    assert set(np.unique(ev["p"]).tolist()) <= {-1, 1}


# --------------------------------------------------------------------------
# render_event_sample


def test_event_sample_keys_dtypes_and_window():
    """Defaults: a 33 ms window after at least 10 ms of warm-up at 1 kHz, so t1 = 43 ms on the frame grid."""
    s = sy.render_event_sample(3)
    assert s["rgb"].shape == (H, W, 3) and s["rgb"].dtype == np.uint8
    assert s["depth"].shape == (H, W) and s["depth"].dtype == np.float32
    assert s["K"].shape == (3, 3) and s["K"][0, 0] == 300.0
    for key in ("grasps", "neg_grasps"):
        assert s[key].ndim == 2 and s[key].shape[1] == 5 and s[key].dtype == np.float64
    assert len(s["grasps"]) > 0 and len(s["grasp_ids"]) == len(s["grasps"])
    assert s["objects"] and all(o["mask"].shape == (H, W) and o["mask"].dtype == bool for o in s["objects"])
    assert s["t_window_us"] == (10_000, 43_000)
    assert len(s["events"]) > 100
    _check_stream(s["events"], *s["t_window_us"])
    m = s["meta"]
    assert (m["source"], m["light"], m["seed"], m["sensor_size"]) == ("synthetic-events", "light", 3, (H, W))
    assert (m["window_ms"], m["warmup_ms"], m["rate_hz"]) == (33.0, 10.0, 1000.0)
    lo, hi = sy.EVENT_SPEED_MM_S
    assert lo <= m["speed_mm_s"] <= hi and 0.0 <= m["direction_deg"] < 360.0
    emu = m["emulator"]
    assert emu["preset"] == "davis346" and isinstance(emu["seed"], int)
    assert {k: emu[k] for k in PRESETS["davis346"]} == PRESETS["davis346"]


def test_event_sample_is_deterministic_from_its_seed():
    a, b, c = sy.render_event_sample(4), sy.render_event_sample(4), sy.render_event_sample(5)
    assert a["events"].tobytes() == b["events"].tobytes() and a["rgb"].tobytes() == b["rgb"].tobytes()
    assert np.array_equal(a["grasps"], b["grasps"]) and a["meta"] == b["meta"]
    assert not np.array_equal(a["rgb"], c["rgb"]) and a["meta"]["emulator"]["seed"] != c["meta"]["emulator"]["seed"]


def test_an_emulator_instance_gives_its_parameters_reseeded_and_is_left_alone():
    """An instance is copied (parameters), reseeded from the scene seed: the same events as its preset name."""
    emu = DVSEmulator.from_preset("davis346", seed=99)
    a, b = sy.render_event_sample(6, emulator=emu), sy.render_event_sample(6, emulator="davis346")
    assert a["events"].tobytes() == b["events"].tobytes()
    assert a["meta"]["emulator"]["preset"] is None and a["meta"]["emulator"]["seed"] == b["meta"]["emulator"]["seed"]
    assert emu.sensor_size is None and emu.seed == 99  # never run


def test_window_warmup_and_rate_arguments():
    """window 20 ms after >= 5 ms at 2 kHz: 50 steps of 500 us, t1 = 25 ms, t0 = 5 ms.  A 12.3 ms window
    after 10 ms at 1 kHz: ceil(22.3) = 23 steps, t1 = 23 ms, t0 = 23 - 12.3 = 10.7 ms (the window is exact)."""
    s = sy.render_event_sample(1, window_ms=20, warmup_ms=5, rate_hz=2000, emulator="clean")
    assert s["t_window_us"] == (5_000, 25_000) and s["meta"]["warmup_ms"] == 5.0
    _check_stream(s["events"], 5_000, 25_000)
    s = sy.render_event_sample(1, window_ms=12.3, emulator="clean")
    assert s["t_window_us"] == (10_700, 23_000) and s["meta"]["warmup_ms"] == 10.7


@pytest.mark.parametrize("kwargs, name", [
    (dict(light="dusk"), "light"), (dict(light="random"), "light"), (dict(window_ms=0), "window_ms"),
    (dict(warmup_ms=-1), "warmup_ms"), (dict(rate_hz=0), "rate_hz"), (dict(emulator="v2e"), "emulator"),
    (dict(emulator=3), "emulator"), (dict(spoon=1), "scene_options"), (dict(speed_mm_s=-5), "speed_mm_s"),
])
def test_bad_event_sample_arguments_raise_value_errors_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        sy.render_event_sample(0, **kwargs)


def test_the_sample_is_the_frame_at_t1_and_its_grasps_lie_on_its_masks():
    """RGB, masks and labels are those of the camera at t1: render_sequence's RGB frame at t1 with the same
    motion has the same labels and instance image; they differ from t = 0's, and every grasp centre lies on
    the mask of its object in the sample's own masks."""
    s = sy.render_event_sample(7, speed_mm_s=150)
    t1 = s["t_window_us"][1]
    q = sy.render_sequence(7, duration_s=t1 / 1e6, rgb_rate_hz=1e6 / t1, speed_mm_s=150,
                           direction_deg=s["meta"]["direction_deg"])
    assert q["rgb_t_us"].tolist() == [0, t1]
    assert np.array_equal(q["labels"][-1], s["grasps"]) and np.array_equal(q["instances"][-1], s["instances"])
    assert not np.array_equal(q["instances"][0], s["instances"])
    masks = {o["id"]: o["mask"] for o in s["objects"]}
    cx, cy = np.rint(s["grasps"][:, 0]).astype(int), np.rint(s["grasps"][:, 1]).astype(int)
    assert all(masks[i][y, x] for i, x, y in zip(s["grasp_ids"], cx, cy))
    assert s["meta"]["camera_C"] != q["meta"]["camera_C"]  # the sample's meta is at t1, the sequence's at 0


@pytest.mark.parametrize("seed", [0, 1])
def test_dark_scenes_lose_events_below_the_joint_and_in_the_slower_low_pass(seed):
    """The emulator sees the dark condition's luminance (gain 0.15-0.3 instead of 0.85-1.1): a scaled copy
    of the light one.  Every count below is the davis346 pixel with its shot noise off, on the same scene,
    motion and thresholds, so each comparison isolates one cause:

    * a pure log pixel (joint at 0.5 DN) with no low-pass sees the same log changes in the dark: the
      same events (within 1 %);
    * with the 20 DN lin-log joint, dark pixels below it respond linearly, so the same relative change is a
      smaller log change: fewer events in the dark, none lost in the light (all its pixels are above it);
    * the photoreceptor low-pass, whose bandwidth falls with intensity, loses events against the same
      scene with the low-pass off, and a larger fraction of them in the dark than in the light.  The test
      runs it at 100 Hz, a third of the preset's 300 Hz (where the loss is a few per cent), so that the
      loss stands well above the events its lag moves across the window's edges.
    With the full preset and a still camera there are only noise events, and shot noise is stronger in
    dark pixels (v2e's intensity factor): dark > light."""
    def count(light, **params):
        emu = DVSEmulator.from_preset("davis346", shot_noise_rate_hz=0.0, **params)
        return len(sy.render_event_sample(seed, light, emulator=emu)["events"])

    n = {(light, cutoff, joint): count(light, cutoff_hz=cutoff, lin_log_dn=joint)
         for light in ("light", "dark") for cutoff, joint in ((0.0, 0.5), (0.0, 20.0), (100.0, 20.0))}
    assert abs(n["dark", 0.0, 0.5] - n["light", 0.0, 0.5]) <= 0.01 * n["light", 0.0, 0.5]
    assert n["light", 0.0, 20.0] == n["light", 0.0, 0.5]
    assert n["dark", 0.0, 20.0] < 0.97 * n["dark", 0.0, 0.5]
    assert n["dark", 100.0, 20.0] < 0.95 * n["dark", 0.0, 20.0]
    assert n["dark", 100.0, 20.0] / n["dark", 0.0, 20.0] < n["light", 100.0, 20.0] / n["light", 0.0, 20.0] - 0.03
    if seed == 0:
        still = [len(sy.render_event_sample(2, cond, speed_mm_s=0)["events"]) for cond in ("light", "dark")]
        assert still[1] > still[0] > 0


def _edges(lum, px=2):
    """Pixels within ``px`` of a log-luminance gradient above 0.03 per pixel (noise-free luminance)."""
    gy, gx = np.gradient(lin_log(lum))
    mask = (np.hypot(gx, gy) > 0.03).astype(np.uint8)
    return cv2.dilate(mask, np.ones((2 * px + 1, 2 * px + 1), np.uint8)) > 0


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_events_concentrate_on_intensity_edges(seed):
    """Seeds 2-4 are scenes whose noise-free luminance has edges (object outlines, patterns) on under 20 %
    of the image.  The noise-free 'clean' emulator fires only where the moving edges change the log
    intensity: at least 95 % of its events lie within 2 px of an edge.  The davis346 preset adds noise
    everywhere, yet its event density near edges is still at least 3x the density elsewhere."""
    clean = sy.render_event_sample(seed, emulator="clean")
    davis = sy.render_event_sample(seed)
    t1 = clean["t_window_us"][1]
    lum = sy.render_sequence(seed, duration_s=t1 / 1e6, rgb_rate_hz=1e6 / t1, speed_mm_s=clean["meta"]["speed_mm_s"],
                             direction_deg=clean["meta"]["direction_deg"])["frames"][-1]
    near = _edges(lum)
    assert near.mean() < 0.2
    ev = clean["events"]
    assert len(ev) > 200 and near[ev["y"], ev["x"]].mean() >= 0.95
    ev = davis["events"]
    on = near[ev["y"], ev["x"]]
    assert on.sum() / near.sum() >= 3 * (~on).sum() / (~near).sum()


# --------------------------------------------------------------------------
# render_event_sequence


def test_event_sequence_frames_and_events():
    """3 RGB frames at 30 Hz on the 1 kHz grid: 33, 67 and 100 ms; events fill (0, 100 ms]."""
    q = sy.render_event_sequence(8, "dark", n_rgb_frames=3)
    assert q["rgb_frames"].shape == (3, H, W, 3) and q["rgb_t_us"].tolist() == [33_000, 67_000, 100_000]
    assert q["depth"].shape == (3, H, W) and len(q["labels"]) == len(q["neg_labels"]) == 3
    assert q["sensor_size"] == (H, W) and q["meta"]["light"] == "dark" and q["meta"]["duration_s"] == 0.1
    _check_stream(q["events"], 0, 100_000)
    per_frame = np.histogram(q["events"]["t"], bins=[0, 33_000, 67_000, 100_001])[0]
    assert np.all(per_frame > 100)
    with pytest.raises(ValueError, match="n_rgb_frames"):
        sy.render_event_sequence(8, n_rgb_frames=0)
    with pytest.raises(ValueError, match="rgb_rate_hz"):
        sy.render_event_sequence(8, rgb_rate_hz=2000)


def test_every_sequence_event_falls_in_a_frame_window(tmp_path):
    """Windows are half-open, [t_{j-1}, t_j) with t_0 = 0, as load_sequence cuts them, so an event stamped at
    exactly the last frame's time would be in no window.  Heavy shot noise on a small sensor puts some noise
    events at exactly each frame time (rounded up from the interval's last half microsecond): the sequence
    must leave out the ones at the last frame, and every event it keeps is in exactly one window."""
    emu = DVSEmulator.from_preset("davis346", shot_noise_rate_hz=2000.0)
    q = sy.render_event_sequence(5, n_rgb_frames=2, emulator=emu, shape=(60, 80))
    ev, t = q["events"], q["rgb_t_us"]
    assert np.count_nonzero(ev["t"] == t[0]) > 0  # frame times do get events: they open the next window
    assert ev["t"].min() >= 0 and ev["t"].max() < t[-1]
    out = neurograsp.save_sequence(tmp_path / "seq", q["rgb_frames"], t, q["labels"], ev, depth=q["depth"],
                                   K=q["K"], sensor_size=q["sensor_size"])
    windows = list(neurograsp.load_sequence(out))
    assert [s["t_window_us"] for s in windows] == [(0, int(t[0])), (int(t[0]), int(t[1]))]
    assert sum(len(s["events"]) for s in windows) == len(ev)


# --------------------------------------------------------------------------
# build with sequences


def _manifest(root):
    return json.loads((root / "manifest.json").read_text())


DEFAULT_FRAMES = sy.SEQUENCE_FRAMES["default"]  # read at import, before short_build_sequences shortens it
SEED = 4  # the shared build's seed: both of its sequences have 2 RGB frames (with the short range below)
OTHER_SEED = 3  # its first sequence has 1 frame, so replacing SEED's must remove a frame file


@pytest.fixture(scope="module", autouse=True)
def short_build_sequences():
    """The builds here draw 1-2 RGB frames per sequence (the 'tiny' set's range) instead of the 3-6 that an
    integer size gets, to keep them cheap: resuming, growing, shrinking and overwriting do not depend on the
    length.  test_integer_sizes_draw_the_default_frame_range holds the real range."""
    from course_lib.datasets.synthetic import builder

    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(builder.SEQUENCE_FRAMES, "default", builder.SEQUENCE_FRAMES["tiny"])
        yield


@pytest.fixture(scope="module")
def seq_build(tmp_path_factory, short_build_sequences):
    """One scene and 2 sequences with seed SEED, built once; tests that change it work on a copy."""
    return sy.build(tmp_path_factory.mktemp("seq_build") / "set", 1, seed=SEED, sequences=2, progress=False)


def _copy(build, tmp_path, name="set"):
    return Path(shutil.copytree(build, tmp_path / name))


def test_integer_sizes_draw_the_default_frame_range():
    """Outside this module's short builds: an integer size draws 3-6 frames per sequence (each value over 40
    sequences), 'tiny' 1-2."""
    from course_lib.datasets.synthetic import builder

    assert DEFAULT_FRAMES == (3, 6)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(builder.SEQUENCE_FRAMES, "default", DEFAULT_FRAMES)
        assert {e["n_frames"] for e in builder._sequence_entries(0, 40, "5")} == {3, 4, 5, 6}
    assert {e["n_frames"] for e in builder._sequence_entries(0, 40, "tiny")} == {1, 2}


def test_build_writes_sequences_that_load_sequence_reads_back(seq_build):
    """Each sequence is render_event_sequence of its manifest entry: load_sequence gives back its frames,
    depth, labels (3 decimals in the label files), and per frame exactly the events of
    t_{k-1} <= t < t_k (half-open, the first window from 0).  The stream ends before the last frame's time
    (events at it would be in no window), so the windows hold every event."""
    root = seq_build
    m = _manifest(root)
    assert m["status"] == "complete" and [e["index"] for e in m["sequences"]] == [0, 1]
    assert [e["light"] for e in m["sequences"]] == ["light", "dark"]
    assert [e["n_frames"] for e in m["sequences"]] == [2, 2]
    assert [p.name for p in datasets.load_sequences(root)] == ["seq_0000", "seq_0001"]
    assert cornell.CornellDataset(root).indices == [0]
    for entry in m["sequences"]:
        folder = root / entry["path"]
        assert entry["seed"] == sy.scene_seed(SEED, sy.SEQUENCE_SEED_OFFSET + entry["index"])
        for name in ("events.txt", "timestamps.txt", "meta.json"):
            assert (folder / name).is_file()
        q = sy.render_event_sequence(entry["seed"], entry["light"], n_rgb_frames=entry["n_frames"],
                                     emulator=entry["emulator"], shadows=entry["shadows"])
        samples = list(neurograsp.load_sequence(folder))
        assert len(samples) == entry["n_frames"] == len(q["rgb_frames"])
        t_prev = 0
        for k, s in enumerate(samples):
            t1 = int(q["rgb_t_us"][k])
            assert s["t_window_us"] == (t_prev, t1)
            ev = q["events"]
            expect = ev[(ev["t"] >= t_prev) & (ev["t"] < t1)]
            assert s["events"].tobytes() == expect.tobytes()
            assert np.array_equal(s["rgb"], q["rgb_frames"][k]) and np.array_equal(s["depth"], q["depth"][k])
            np.testing.assert_allclose(s["grasps"], q["labels"][k], atol=2e-3)
            assert s["meta"]["sensor_size"] == (H, W) and s["meta"]["seed"] == entry["seed"]
            assert s["meta"]["light"] == entry["light"] and s["meta"]["source"] == "synthetic-events"
            np.testing.assert_array_equal(s["K"], q["K"])
            t_prev = t1
        assert q["events"]["t"].max() < t_prev  # the stream ends before the last frame: no event is in no window
        assert sum(len(s["events"]) for s in samples) == len(q["events"])


def test_build_resumes_sequences_and_grows_or_shrinks_them(seq_build, tmp_path):
    """A finished sequence is skipped (a marked file survives), one without its meta.json is redone, a
    rebuild leaves the manifest as it was; more sequences are added beside the old ones; fewer need
    overwrite=True, which removes the extra ones; resume=False rewrites."""
    root = _copy(seq_build, tmp_path, "r")
    seqs = root / "sequences"
    manifest = (root / "manifest.json").read_bytes()
    png0 = seqs / "seq_0000" / "frames" / "frame_000000.png"
    events1 = (seqs / "seq_0001" / "events.txt").read_bytes()
    png0.write_bytes(b"marked")
    (seqs / "seq_0001" / "meta.json").unlink()
    (seqs / "seq_0001" / "events.txt").write_bytes(b"half")
    sy.build(root, 1, seed=SEED, sequences=2, progress=False)
    assert png0.read_bytes() == b"marked"
    assert (seqs / "seq_0001" / "events.txt").read_bytes() == events1 and (seqs / "seq_0001" / "meta.json").is_file()
    assert (root / "manifest.json").read_bytes() == manifest
    assert not (tmp_path / ".r.partial").exists()

    sy.build(root, 1, seed=SEED, sequences=3, progress=False)
    assert png0.read_bytes() == b"marked" and len(_manifest(root)["sequences"]) == 3
    sy.build(root, 1, seed=SEED, progress=False)  # None keeps what a previous build made
    assert len(_manifest(root)["sequences"]) == 3 and (seqs / "seq_0002").is_dir()
    with pytest.raises(ValueError, match="overwrite=True"):
        sy.build(root, 1, seed=SEED, sequences=1, progress=False)
    assert (seqs / "seq_0002").is_dir()
    sy.build(root, 1, seed=SEED, sequences=1, overwrite=True, progress=False)
    assert sorted(p.name for p in seqs.iterdir()) == ["seq_0000"] and len(_manifest(root)["sequences"]) == 1
    assert png0.read_bytes() == b"marked"
    sy.build(root, 1, seed=SEED, sequences=1, resume=False, progress=False)
    assert png0.read_bytes() != b"marked"


def test_build_with_sequences_still_refuses_foreign_directories(seq_build, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="not a GraspLab build"):
            sy.build(mine, 1, sequences=1, overwrite=overwrite, progress=False)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    root = _copy(seq_build, tmp_path, "s")
    with pytest.raises(ValueError, match="overwrite"):
        sy.build(root, 1, seed=2, sequences=1, progress=False)
    sy.build(root, 1, seed=2, sequences=0, overwrite=True, progress=False)  # another seed: old sequences go
    assert list((root / "sequences").iterdir()) == [] and _manifest(root)["sequences"] == []


def test_overwrite_removes_only_the_sequence_files_the_build_wrote(seq_build, tmp_path):
    """Fewer sequences, or another seed, with overwrite: the old sequences' own files go, the user's stay.
    The other seed's first sequence has 1 frame where the old one had 2: the old second frame goes too."""
    root = _copy(seq_build, tmp_path, "s")
    seqs = root / "sequences"
    assert len(list((seqs / "seq_0000" / "frames").iterdir())) == 2
    (seqs / "seq_0001" / "frames" / "my_note.txt").write_text("mine")
    (seqs / "seq_0000" / "README").write_text("mine too")
    (seqs / "mine").mkdir()
    (seqs / "mine" / "events.txt").write_text("0 1 1 1\n")
    sy.build(root, 1, seed=SEED, sequences=1, overwrite=True, progress=False)
    assert sorted(p.relative_to(seqs / "seq_0001").as_posix() for p in (seqs / "seq_0001").rglob("*")) == [
        "frames", "frames/my_note.txt"]
    sy.build(root, 1, seed=OTHER_SEED, sequences=1, overwrite=True, progress=False)  # seq_0000 is replaced
    assert (seqs / "seq_0000" / "README").read_text() == "mine too"
    assert (seqs / "mine" / "events.txt").read_text() == "0 1 1 1\n"
    entry = _manifest(root)["sequences"][0]
    assert entry["seed"] == sy.scene_seed(OTHER_SEED, sy.SEQUENCE_SEED_OFFSET) and entry["n_frames"] == 1
    q = sy.render_event_sequence(entry["seed"], entry["light"], n_rgb_frames=entry["n_frames"],
                                 emulator=entry["emulator"], shadows=entry["shadows"])
    assert neurograsp.load_events(seqs / "seq_0000" / "events.txt").tobytes() == q["events"].tobytes()
    assert len(list((seqs / "seq_0000" / "frames").iterdir())) == entry["n_frames"]


def test_an_interrupted_sequence_build_resumes_byte_identically(seq_build, tmp_path, monkeypatch):
    """Killed while emulating the second sequence: incomplete, then the same call gives the files of an
    uninterrupted build."""
    from course_lib.datasets.synthetic import builder

    real = builder.render_event_sequence
    kill_on_call(monkeypatch, builder, "render_event_sequence", 2)
    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        sy.build(cut, 1, seed=SEED, sequences=2, progress=False)
    assert _manifest(cut)["status"] == "incomplete" and not (cut / "sequences" / "seq_0001").exists()
    monkeypatch.setattr(builder, "render_event_sequence", real)
    sy.build(cut, 1, seed=SEED, sequences=2, progress=False)
    assert_same_files(seq_build, cut)


@pytest.mark.parametrize("sequences", [99999999999, sy.MAX_SEQUENCES + 1])
def test_build_refuses_absurd_sequence_counts_naming_the_maximum(tmp_path, sequences):
    """``--sequences 99999999999`` used to hang; it must fail before anything is written."""
    with pytest.raises(ValueError, match=r"^sequences: .*10000") as err:
        sy.build(tmp_path / "x", 1, sequences=sequences, progress=False)
    assert "MAX_SEQUENCES" in str(err.value) and not (tmp_path / "x").exists()


@pytest.mark.parametrize("sequences", [-1, 1.5, True, "8"])
def test_build_rejects_bad_sequence_counts(tmp_path, sequences):
    with pytest.raises(ValueError, match="sequences"):
        sy.build(tmp_path / "x", 1, sequences=sequences, progress=False)
    assert not (tmp_path / "x").exists()


def test_named_sizes_have_default_sequence_counts():
    assert sy.SEQUENCE_COUNTS == {"tiny": 8, "small": 100, "full": 1000}
    assert sy.sequence_folder(7) == "seq_0007"


# --------------------------------------------------------------------------
# datasets.load_sequences and data/tiny


def test_load_sequences_honours_course_data(seq_build, tmp_path, monkeypatch):
    root = _copy(seq_build, tmp_path)
    (root / "sequences" / "notes").mkdir()  # not a sequence: no timestamps.txt
    monkeypatch.setenv("COURSE_DATA", str(root))
    assert datasets.load_sequences() == [root / "sequences" / "seq_0000", root / "sequences" / "seq_0001"]
    plain = sy.build(tmp_path / "plain", 1, progress=False)
    assert datasets.load_sequences(plain) == []
    with pytest.raises(ValueError, match="no-such-set"):
        datasets.load_sequences("no-such-set")


def test_tiny_has_sequences_that_load_and_its_32_scenes():
    """data/tiny: the 32 Cornell scenes (the sequences' frame_*.png do not match pcd*r.png), and at least 8
    sequences, light and dark, every frame with rgb, depth, grasps and events in its window."""
    assert cornell.CornellDataset(TINY).indices == list(range(32))
    m = _manifest(TINY)
    assert m["status"] == "complete" and len(m["sequences"]) >= 8
    paths = datasets.load_sequences("tiny")
    assert [p.relative_to(TINY).as_posix() for p in paths] == [e["path"] for e in m["sequences"]]
    lights = set()
    for path in paths:
        samples = list(neurograsp.load_sequence(path))
        assert samples
        for s in samples:
            assert s["rgb"].shape == (H, W, 3) and not s["meta"]["depth_missing"] and len(s["events"]) > 0
            _check_stream(s["events"], *s["t_window_us"])
            assert s["grasps"].shape[1] == 5
        lights.add(samples[0]["meta"]["light"])
    assert lights == {"light", "dark"}

