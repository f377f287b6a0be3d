"""Fuzz: NeuroGrasp event files (``neurograsp.load_events``, both time forms) and sequence directories
(``neurograsp.load_sequence``: events.txt, timestamps.txt, frames, labels, depth, meta.json).

Each example mutates one file (tests/fuzz_mutations.py; depth TIFFs also by
value).  The loader must give events / samples meeting the conventions of docs/conventions.md
(``checks.check_events`` on the sensor, ``checks.check_sample``) or a
ValueError / FileNotFoundError naming the mutated file.
"""


import numpy as np
import pytest
from fuzz_mutations import (Restore, Tally, depth_value_mutation, fuzz_settings, mutated, run_loader, tally_report,
                            valid_sample)
from hypothesis import given
from hypothesis import strategies as st

from course_lib import checks
from course_lib.datasets import neurograsp
from course_lib.eventtypes import EVENT_DTYPE

TALLY = {"events": Tally("neurograsp events"), "sequence": Tally("neurograsp sequence")}
SHAPE = (10, 12)


report = tally_report(*TALLY.values())


def _events(seed, n=60, t_max=30_000):
    rng = np.random.default_rng(seed)
    ev = np.empty(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["x"], ev["y"] = rng.integers(0, SHAPE[1], n), rng.integers(0, SHAPE[0], n)
    ev["p"] = rng.choice([-1, 1], n)
    return ev


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    """events.txt in microseconds and in seconds, and a 3-frame sequence with depth and meta.json."""
    d = tmp_path_factory.mktemp("ng")
    ev = _events(0)
    neurograsp.save_events(d / "us" / "events.txt", ev)
    neurograsp.save_events(d / "s" / "events.txt", ev, format="seconds")
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (3,) + SHAPE + (3,), dtype=np.uint8)
    labels = [np.array([[6, 5, 4, 2, 0.3]]), np.zeros((0, 5)), np.array([[5, 4, 5, 2, -1.0], [7, 5, 3, 1, 1.2]])]
    depth = rng.uniform(0.4, 0.9, (3,) + SHAPE).astype(np.float32)
    seq = neurograsp.save_sequence(d / "seq", frames, np.array([10_000, 20_000, 30_000]), labels, _events(2),
                                   meta={"light": "dark", "seed": 2}, depth=depth)
    assert all(valid_sample(s) for s in neurograsp.load_sequence(seq))
    return d


def _valid_events(ev):
    checks.check_events(ev)
    assert ev.size == 0 or np.abs(ev["t"]).max() <= neurograsp.MAX_TIME_US
    return ev


@pytest.mark.parametrize("form", ["us", "s"])
@fuzz_settings(100)
@given(data=st.data())
def test_fuzz_load_events(dirs, form, data):
    path = dirs / form / "events.txt"
    new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY["events"], path, lambda: neurograsp.load_events(path), _valid_events)


def _valid_sequence(samples):
    for s in samples:
        valid_sample(s, keys=("rgb", "depth", "K", "grasps", "events", "t_window_us", "meta"))
        checks.check_events(s["events"], sensor_size=s["meta"]["sensor_size"])
        t0, t1 = s["t_window_us"]
        assert s["events"].size == 0 or (s["events"]["t"].min() >= t0 and s["events"]["t"].max() < t1)
    return samples


@fuzz_settings(120)
@given(data=st.data())
def test_fuzz_load_sequence(dirs, data):
    root = dirs / "seq"
    files = sorted(p for p in root.rglob("*") if p.is_file() and not p.name.startswith("_"))
    path = data.draw(st.sampled_from(files), label="file")
    if path.suffix == ".tiff" and data.draw(st.booleans(), label="value mutation"):
        new = depth_value_mutation(data, path)
    else:
        new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY["sequence"], path, lambda: list(neurograsp.load_sequence(root)), _valid_sequence)
