"""Tests of course_lib.datasets.neurograsp: event text files and sequence directories."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib import eventtypes
from course_lib.datasets import neurograsp
from course_lib.datasets.neurograsp import EVENT_DTYPE
from course_lib.grasp import normalize_angle


def events(rows):
    return np.array([tuple(r) for r in rows], dtype=EVENT_DTYPE)


def random_events(seed, n, t_max=100_000, sensor=(20, 30)):
    rng = np.random.default_rng(seed)
    ev = np.empty(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["x"] = rng.integers(0, sensor[1], n)
    ev["y"] = rng.integers(0, sensor[0], n)
    ev["p"] = rng.choice([-1, 1], n)
    return ev


def test_event_dtype_is_shared():
    assert neurograsp.EVENT_DTYPE is eventtypes.EVENT_DTYPE
    assert EVENT_DTYPE.names == ("t", "x", "y", "p")
    assert [EVENT_DTYPE[f].str for f in EVENT_DTYPE.names] == ["<i8", "<u2", "<u2", "|i1"]


def test_load_events_seconds_form(tmp_path):
    """Float seconds, p in {0, 1}: 0.000010 s = 10 us, 1.5e-5 s = 15 us, 0.5 s = 500000 us; p 0 -> -1."""
    p = tmp_path / "events.txt"
    p.write_text("# t x y p\n0.000010 3 4 1\n1.5e-5 5 6 0\n\n0.5 345 259 1\n")
    ev = neurograsp.load_events(p)
    assert ev.dtype == EVENT_DTYPE
    assert np.array_equal(ev, events([(10, 3, 4, 1), (15, 5, 6, -1), (500000, 345, 259, 1)]))


def test_load_events_microseconds_form(tmp_path):
    p = tmp_path / "events.txt"
    p.write_text("10 3 4 1\n25 5 6 -1\n9000000000 1 1 -1\n")
    assert np.array_equal(neurograsp.load_events(p), events([(10, 3, 4, 1), (25, 5, 6, -1), (9_000_000_000, 1, 1, -1)]))


def test_load_events_auto_rule_and_override(tmp_path):
    """Integer times are microseconds unless format='seconds' says otherwise: '2' s = 2000000 us."""
    p = tmp_path / "events.txt"
    p.write_text("1 0 0 1\n2 0 0 0\n")
    assert neurograsp.load_events(p)["t"].tolist() == [1, 2]
    assert neurograsp.load_events(p, format="seconds")["t"].tolist() == [1_000_000, 2_000_000]
    with pytest.raises(ValueError, match="format"):
        neurograsp.load_events(p, format="ms")


def test_load_events_empty(tmp_path):
    p = tmp_path / "events.txt"
    p.write_text("")
    ev = neurograsp.load_events(p)
    assert ev.shape == (0,) and ev.dtype == EVENT_DTYPE


@pytest.mark.parametrize(
    "text, line, auto_too",
    [
        ("10 3 4 1\n25 5 6\n", 2, True),
        ("# header\n\n10 3 4 1\n25 5 6 1 7\n", 4, True),
        ("0.1 3 4 1\n0.2 5 6\n", 2, True),
        ("10 3 4 1\n20 5 6 1\n21 x 6 1\n", 3, True),
        # a float time in a microseconds file; 'auto' sees the '.' and reads seconds instead
        ("10 3 4 1\n20.5 5 6 1\n", 2, False),
    ],
)
def test_load_events_wrong_fields_names_file_and_line(tmp_path, text, line, auto_too):
    p = tmp_path / "events.txt"
    p.write_text(text)
    fmt = "seconds" if "0.1" in text else "microseconds"
    with pytest.raises(ValueError, match=rf"events\.txt, line {line}:"):
        neurograsp.load_events(p, format=fmt)
    if auto_too:
        with pytest.raises(ValueError, match=rf"events\.txt, line {line}:"):
            neurograsp.load_events(p)


def test_load_events_unsorted(tmp_path):
    """Line 4 (t = 15) is earlier than line 3 (t = 20); sort=True sorts stably (the two t = 15 keep their order)."""
    p = tmp_path / "events.txt"
    p.write_text("10 0 0 1\n# c\n20 1 0 1\n15 2 0 1\n15 3 0 -1\n")
    with pytest.raises(ValueError, match=r"events\.txt, line 4: t = 15 us is earlier"):
        neurograsp.load_events(p)
    ev = neurograsp.load_events(p, sort=True)
    assert ev["t"].tolist() == [10, 15, 15, 20] and ev["x"].tolist() == [0, 2, 3, 1]


@pytest.mark.parametrize(
    "text, match",
    [
        ("1 70000 0 1\n", r"line 1: x 70000 is not in \[0, 65535\]"),
        ("1 0 -1 1\n", r"line 1: y -1"),
        ("0.1 0 0 1\n0.2 1.5 0 1\n", r"line 2: x 1.5 is not an integer"),
        ("1 0 0 1\n2 0 0 2\n", r"line 2: polarity 2"),
        ("1 0 0 0\n2 0 0 -1\n", r"line 2: polarity -1 mixes"),
    ],
)
def test_load_events_bad_values(tmp_path, text, match):
    p = tmp_path / "events.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        neurograsp.load_events(p)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32), st.integers(0, 300), st.sampled_from(["seconds", "microseconds"]), st.booleans())
def test_save_load_events_round_trip(seed, n, fmt, auto):
    """Exact in both forms; 'auto' reads our own files right (seconds files always have a '.')."""
    ev = random_events(seed, n, t_max=10**10)
    with tempfile.TemporaryDirectory() as d:
        path = neurograsp.save_events(Path(d) / "events.txt", ev, format=fmt)
        back = neurograsp.load_events(path, format="auto" if auto else fmt)
    assert back.dtype == EVENT_DTYPE and np.array_equal(back, ev)


def test_save_events_seconds_text(tmp_path):
    p = neurograsp.save_events(tmp_path / "e.txt", events([(5, 1, 2, -1), (1_234_567, 3, 4, 1)]), format="seconds")
    assert p.read_text() == "0.000005 1 2 0\n1.234567 3 4 1\n"


def test_save_events_checks(tmp_path):
    ev = events([(5, 1, 2, -1), (3, 1, 2, 1)])
    with pytest.raises(ValueError, match="not sorted"):
        neurograsp.save_events(tmp_path / "e.txt", ev)
    with pytest.raises(ValueError, match="t >= 0"):
        neurograsp.save_events(tmp_path / "e.txt", events([(-5, 1, 2, -1)]), format="seconds")
    with pytest.raises(ValueError, match="ev"):
        neurograsp.save_events(tmp_path / "e.txt", np.zeros((3, 4)))
    p = tmp_path / "mine.txt"
    p.write_text("keep")
    with pytest.raises(FileExistsError, match="mine.txt"):
        neurograsp.save_events(p, events([(1, 1, 1, 1)]))
    assert p.read_text() == "keep"
    neurograsp.save_events(p, events([(1, 1, 1, 1)]), overwrite=True)
    assert p.read_text() == "1 1 1 1\n"


# --------------------------------------------------------------------------- sequences


def make_sequence(seed=0, T=4, shape=(10, 12), n_events=200, dt=10_000, t_start=0):
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, (T,) + shape + (3,), dtype=np.uint8)
    t_us = t_start + dt * np.arange(T, dtype=np.int64)
    labels = []
    for k in range(T):
        m = int(rng.integers(0, 3))
        labels.append(np.column_stack([rng.uniform(0, 12, m), rng.uniform(0, 10, m), rng.uniform(2, 6, m),
                                       rng.uniform(1, 3, m), rng.uniform(-1.5, 1.5, m)]))
    ev = random_events(seed, n_events, t_max=t_start + dt * T + dt, sensor=shape)
    depth = rng.uniform(0.3, 1.0, (T,) + shape).astype(np.float32)
    return frames, t_us, labels, ev, depth


def test_sequence_round_trip(tmp_path):
    frames, t_us, labels, ev, depth = make_sequence(seed=1)
    K = np.array([[50.0, 0, 6], [0, 50.0, 5], [0, 0, 1]])
    neurograsp.save_sequence(tmp_path / "seq", frames, t_us, labels, ev, meta={"light": "dark", "seed": 1, "K": K},
                             depth=depth)
    assert sorted(p.name for p in (tmp_path / "seq" / "frames").iterdir())[:2] == ["frame_000000.png", "frame_000001.png"]
    samples = list(neurograsp.load_sequence(tmp_path / "seq"))
    assert len(samples) == 4
    for k, s in enumerate(samples):
        assert np.array_equal(s["rgb"], frames[k]) and np.array_equal(s["depth"], depth[k])
        assert np.array_equal(s["K"], K) and s["objects"] == []
        np.testing.assert_allclose(s["grasps"][:, :4], labels[k][:, :4], atol=2e-3)
        d = np.abs(normalize_angle(s["grasps"][:, 4] - labels[k][:, 4]))
        assert np.all(np.minimum(d, np.pi - d) < 2e-3)
        m = s["meta"]
        assert (m["frame"], m["index"], m["source"], m["light"], m["seed"]) == (k, k, "neurograsp", "dark", 1)
        assert m["sensor_size"] == (10, 12) and m["depth_missing"] == 0
        assert s["events"].dtype == EVENT_DTYPE


def test_sequence_windows_tile_the_stream(tmp_path):
    """Default windows: frame k holds t_{k-1} <= t < t_k, frame 0 holds 0 <= t < t_0 (half-open, as
    events.slice_time); together they are every event before the last frame, each once."""
    frames, t_us, labels, ev, _ = make_sequence(seed=2, n_events=500, t_start=5_000)
    ev["t"][:3] = 0  # events at t = 0 go to frame 0
    ev["t"][3:6] = t_us[1]  # events exactly at a frame time go to the next frame
    ev.sort(order="t", kind="stable")
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    samples = list(neurograsp.load_sequence(tmp_path))
    windows = [s["t_window_us"] for s in samples]
    assert windows == [(0, 5000), (5000, 15000), (15000, 25000), (25000, 35000)]
    for s, (t0, t1) in zip(samples, windows):
        t = s["events"]["t"]
        assert np.all((t >= t0) & (t < t1))
    joined = np.concatenate([s["events"] for s in samples])
    assert np.array_equal(joined, ev[ev["t"] < t_us[-1]])
    assert np.count_nonzero(samples[2]["events"]["t"] == t_us[1]) == 3
    assert np.count_nonzero(samples[1]["events"]["t"] == t_us[1]) == 0


@pytest.mark.parametrize("window_ms", [2.5, 30.0])
def test_sequence_fixed_windows(tmp_path, window_ms):
    frames, t_us, labels, ev, _ = make_sequence(seed=3, n_events=400)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    for s, t1 in zip(neurograsp.load_sequence(tmp_path, window_ms=window_ms), t_us):
        t0 = t1 - int(window_ms * 1000)
        assert s["t_window_us"] == (t0, t1)
        assert np.array_equal(s["events"], ev[(ev["t"] >= t0) & (ev["t"] < t1)])
    with pytest.raises(ValueError, match="window_ms"):
        neurograsp.load_sequence(tmp_path, window_ms=0)


def test_sequence_without_depth_and_overwrite(tmp_path):
    frames, t_us, labels, ev, depth = make_sequence(seed=4)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev, depth=depth)
    with pytest.raises(FileExistsError):
        neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev, overwrite=True)
    s = next(neurograsp.load_sequence(tmp_path))
    assert s["meta"]["depth_missing"] == 10 * 12 and s["depth"].dtype == np.float32  # every pixel
    assert s["depth"].shape == (10, 12) and not s["depth"].any()
    assert not any((tmp_path / "depth").glob("*.tiff"))  # stale depth removed


def test_sequence_in_seconds_without_meta(tmp_path):
    """A hand-written sequence in the seconds form, no meta.json: times in seconds in both files."""
    frames, t_us, labels, ev, _ = make_sequence(seed=5, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    (tmp_path / "meta.json").unlink()
    neurograsp.save_events(tmp_path / "events.txt", ev, format="seconds", overwrite=True)
    (tmp_path / "timestamps.txt").write_text("0 0.000000\n1 0.010000\n")
    samples = list(neurograsp.load_sequence(tmp_path))
    assert [s["t_window_us"] for s in samples] == [(0, 0), (0, 10_000)]
    assert np.array_equal(samples[1]["events"], ev[(ev["t"] > 0) & (ev["t"] <= 10_000)])
    assert samples[0]["K"].shape == (3, 3) and samples[0]["meta"]["sensor_size"] == (10, 12)


@pytest.mark.parametrize(
    "text, match",
    [
        ("0 0\n1 10 7\n", r"timestamps\.txt, line 2: expected 2 fields"),
        ("0 0\n1 x\n", r"timestamps\.txt, line 2"),
        ("0 0\n1 10\n2 10\n", r"timestamps\.txt, line 3: timestamp 10 us is not after"),
        ("0 0\n0 10\n", r"timestamps\.txt, line 2: frame number 0 repeats"),
        ("0 0\n-1 10\n", r"timestamps\.txt, line 2: frame number -1"),
    ],
)
def test_sequence_bad_timestamps(tmp_path, text, match):
    frames, t_us, labels, ev, _ = make_sequence(seed=6, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    (tmp_path / "timestamps.txt").write_text(text)
    with pytest.raises(ValueError, match=match):
        neurograsp.load_sequence(tmp_path)


def test_sequence_bad_label_line(tmp_path):
    frames, t_us, labels, ev, _ = make_sequence(seed=7, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    (tmp_path / "labels" / "frame_000001.txt").write_text("1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7\n")
    with pytest.raises(ValueError, match=r"frame_000001\.txt, line 2: expected 8 numbers"):
        neurograsp.load_sequence(tmp_path)


def test_sequence_label_corners_golden(tmp_path):
    """x1 y1 ... x4 y4 = (0,0) (4,0) (4,2) (0,2): centre (2, 1), opening 4 along +x, jaw 2, theta 0."""
    p = tmp_path / "l.txt"
    p.write_text("0 0 4 0 4 2 0 2\n")
    np.testing.assert_allclose(neurograsp.load_labels(p), [[2, 1, 4, 2, 0]])


def test_sequence_missing_files(tmp_path):
    frames, t_us, labels, ev, _ = make_sequence(seed=8, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev)
    (tmp_path / "frames" / "frame_000001.png").unlink()
    with pytest.raises(FileNotFoundError, match="frame_000001.png"):
        neurograsp.load_sequence(tmp_path)
    with pytest.raises(FileNotFoundError, match="nothing"):
        neurograsp.load_sequence(tmp_path / "nothing")


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda a: a.update(t_us=a["t_us"][::-1].copy()), "t_us: frame timestamps"),
        (lambda a: a.update(t_us=a["t_us"].astype(float)), "t_us"),
        (lambda a: a.update(labels=a["labels"][:-1]), "labels: expected 3"),
        (lambda a: a["events"]["x"].__setitem__(0, 12), "events: x or y outside"),
        (lambda a: a.update(meta={"f": object()}), r"meta\['f'\]"),
        (lambda a: a.update(depth=a["depth"][:, :, :-1]), r"depth\[0\]: shape"),
        (lambda a: a.update(frames_rgb=a["frames_rgb"][:, :, :, :2]), r"frames_rgb\[0\]"),
    ],
)
def test_save_sequence_bad_input(tmp_path, change, match):
    frames, t_us, labels, ev, depth = make_sequence(seed=9, T=3)
    args = {"frames_rgb": frames, "t_us": t_us, "labels": labels, "events": ev, "depth": depth}
    change(args)
    with pytest.raises(ValueError, match=match):
        neurograsp.save_sequence(tmp_path / "s", **args)
    assert not (tmp_path / "s").exists()


def test_meta_json_layout(tmp_path):
    frames, t_us, labels, ev, _ = make_sequence(seed=10, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev, meta={"light": "light"}, sensor_size=(20, 30))
    doc = json.loads((tmp_path / "meta.json").read_text())
    assert doc["sensor_size"] == [20, 30] and doc["meta"] == {"light": "light"} and doc["has_depth"] is False
    assert next(neurograsp.load_sequence(tmp_path))["meta"]["sensor_size"] == (20, 30)


# --------------------------------------------------------------------------- sanity checks (issue 9, section 3)


@pytest.mark.parametrize(
    "text, fmt, line",
    [
        ("0.1 0 0 1\n1e300 0 0 1\n", "auto", 2),  # became -2^63 before, and slipped past the sort check
        ("0.1 0 0 1\n9.3e12 0 0 1\n", "auto", 2),  # 9.3e18 us > 2^63
        ("0.1 0 0 1\n-1e300 0 0 1\n", "auto", 2),
        ("10 0 0 1\n9300000000000000000 0 0 1\n", "microseconds", 2),  # fits int64, but beyond 2^53 us
        ("10 0 0 1\n99999999999999999999 0 0 1\n", "microseconds", 2),  # does not fit int64
    ],
)
def test_load_events_out_of_range_times_name_the_line(tmp_path, text, fmt, line):
    p = tmp_path / "events.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=rf"events\.txt, line {line}: .*(out of range|64 bits)"):
        neurograsp.load_events(p, format=fmt)


def test_load_events_largest_time_still_loads(tmp_path):
    p = tmp_path / "events.txt"
    p.write_text(f"0 0 0 1\n{2**53} 0 0 1\n")
    assert neurograsp.load_events(p)["t"].tolist() == [0, 2**53]
    p.write_text(f"0 0 0 1\n{2**53 + 1} 0 0 1\n")
    with pytest.raises(ValueError, match="line 2"):
        neurograsp.load_events(p)


def _saved(tmp_path, **kw):
    frames, t_us, labels, ev, depth = make_sequence(seed=11, T=2)
    neurograsp.save_sequence(tmp_path, frames, t_us, labels, ev, depth=depth, **kw)
    return ev


def test_load_sequence_event_off_the_sensor(tmp_path):
    """x = 400 on a 346-wide sensor (here x = 12 on 12 columns) was accepted before; now events.txt and its line."""
    ev = _saved(tmp_path, sensor_size=(10, 12))
    lines = (tmp_path / "events.txt").read_text().splitlines()
    t, _, y, p = lines[5].split()
    lines[5] = f"{t} 12 {y} {p}"
    (tmp_path / "events.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"events\.txt, line 6: x = 12 is outside the sensor"):
        neurograsp.load_sequence(tmp_path)
    assert len(list(neurograsp.load_sequence(tmp_path, sensor_size=(10, 13)))) == 2  # a wider sensor takes it
    assert ev.size


def test_load_sequence_event_off_the_frame_without_meta(tmp_path):
    _saved(tmp_path)
    (tmp_path / "meta.json").unlink()
    (tmp_path / "events.txt").write_text("0 0 0 1\n5 3 10 1\n")
    with pytest.raises(ValueError, match=r"events\.txt, line 2: y = 10 is outside the sensor"):
        list(neurograsp.load_sequence(tmp_path))


@pytest.mark.parametrize("bad", [[346, 260, 2], [0, 0], "260x346", [100000, 100000], [10.0, 12.0], [True, 12]])
def test_sensor_size_refused(tmp_path, bad):
    _saved(tmp_path)
    with pytest.raises(ValueError, match=r"^sensor_size: "):
        neurograsp.load_sequence(tmp_path, sensor_size=bad)
    doc = json.loads((tmp_path / "meta.json").read_text())
    doc["sensor_size"] = bad
    (tmp_path / "meta.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"meta\.json: sensor_size: "):
        neurograsp.load_sequence(tmp_path)
    with pytest.raises(ValueError, match=r"^sensor_size: "):
        _saved(tmp_path / "other", sensor_size=bad)


def test_load_sequence_nan_depth_is_counted(tmp_path):
    """A NaN depth TIFF was reported with depth_missing=False; now the NaN readings are 0.0 and counted."""
    _saved(tmp_path)
    p = tmp_path / "depth" / "frame_000001.tiff"
    d = np.full((10, 12), np.nan, np.float32)
    d[0, 0] = 0.5
    p.unlink()
    tifffile_write(p, d)
    s = list(neurograsp.load_sequence(tmp_path))
    assert s[0]["meta"]["depth_missing"] == 0 and s[1]["meta"]["depth_missing"] == 119
    assert s[1]["depth"][0, 0] == 0.5 and np.count_nonzero(s[1]["depth"]) == 1
    d[0, 0] = 1e30
    p.unlink()
    tifffile_write(p, d)
    with pytest.raises(ValueError, match=r"frame_000001\.tiff: depth 1e\+30 .*0 <= d <= 10\.0 m"):
        list(neurograsp.load_sequence(tmp_path))


def tifffile_write(p, d):
    from course_lib.datasets import _fileio

    _fileio.write_float_tiff(p, d)


def test_load_sequence_missing_depth_file_when_meta_says_depth(tmp_path):
    _saved(tmp_path)
    (tmp_path / "depth" / "frame_000000.tiff").unlink()
    with pytest.raises(FileNotFoundError, match=r"frame_000000\.tiff: no such file .*says the sequence has depth"):
        neurograsp.load_sequence(tmp_path)


def test_load_sequence_empty_timestamps(tmp_path):
    """An empty timestamps.txt crashed with IndexError."""
    _saved(tmp_path)
    (tmp_path / "timestamps.txt").write_text("")
    with pytest.raises(ValueError, match=r"timestamps\.txt: no frames"):
        neurograsp.load_sequence(tmp_path)


@pytest.mark.parametrize(
    "doc, why",
    [
        ({"K": "eye"}, "meta.json: K: expected a finite 3x3"),
        ({"K": [[10**400, 0, 0], [0, 1, 0], [0, 0, 1]]}, "meta.json: K: "),
        ({"has_depth": "yes"}, "'has_depth' must be true or false"),
        ({"meta": 3}, "'meta' must be a JSON object"),
    ],
)
def test_load_sequence_bad_meta_json(tmp_path, doc, why):
    _saved(tmp_path)
    (tmp_path / "meta.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=why):
        neurograsp.load_sequence(tmp_path)


def test_load_sequence_utf16_or_nested_meta_json(tmp_path):
    _saved(tmp_path)
    (tmp_path / "meta.json").write_bytes(json.dumps({"has_depth": True}).encode("utf-16"))
    with pytest.raises(ValueError, match=r"meta\.json: not UTF-8"):
        neurograsp.load_sequence(tmp_path)
    (tmp_path / "meta.json").write_text("[" * 50_000 + "]" * 50_000)
    with pytest.raises(ValueError, match=r"meta\.json: JSON nested too deeply"):
        neurograsp.load_sequence(tmp_path)


def test_load_labels_rectangle_rule(tmp_path):
    p = tmp_path / "frame_000000.txt"
    p.write_text("0 0 4 0 4 2 0 2\n0 0 10 0 10 5 3 5\n")
    with pytest.raises(ValueError, match=r"frame_000000\.txt, line 2: these four corners are not a rectangle"):
        neurograsp.load_labels(p)
    p.write_text("0 0 4 0 4 2 0 2\n1 1 1 1 1 1 1 1\n")
    with pytest.warns(UserWarning, match="dropped 1 of 2 rectangles: 1 of zero size"):
        assert neurograsp.load_labels(p).shape == (1, 5)


def test_save_sequence_refuses_times_it_could_not_read_back(tmp_path):
    frames, t_us, labels, ev, _ = make_sequence(seed=12, T=2)
    with pytest.raises(ValueError, match="t_us: frame timestamps must be within"):
        neurograsp.save_sequence(tmp_path / "a", frames, np.array([0, 2**60]), labels, ev)
    ev["t"][-1] = 2**60
    with pytest.raises(ValueError, match="events: times must be within"):
        neurograsp.save_sequence(tmp_path / "b", frames, t_us, labels, ev)
