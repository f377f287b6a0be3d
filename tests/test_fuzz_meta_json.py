"""Fuzz: the JSON files the loaders read: a Cornell-layout scene's ``pcdXXXXmeta.json``, a NeuroGrasp
sequence's ``meta.json`` and a GraspLab build's ``manifest.json``.

Each example either replaces one value of the valid document (or deletes
its key) by a drawn JSON value (nested arrays, huge ints, NaN, strings such
as "eye", objects ...), or mutates the file's bytes (tests/fuzz_mutations.py:
UTF-16, truncation, junk ...), or writes a pathological document (100 000
nested brackets, a 5000-digit int).  The loader must give samples meeting
the conventions of docs/conventions.md or a ValueError / FileNotFoundError naming the file.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from fuzz_mutations import Restore, Tally, fuzz_settings, mutated, run_loader, tally_report, valid_sample
from hypothesis import given
from hypothesis import strategies as st

import course_lib.datasets as datasets
from course_lib.datasets import cornell, neurograsp
from course_lib.eventtypes import EVENT_DTYPE

TALLY = {"scene": Tally("meta.json (cornell scene)"), "sequence": Tally("meta.json (neurograsp sequence)"),
         "manifest": Tally("manifest.json (build)")}

SPECIAL = st.sampled_from([
    "eye", "", None, True, False, 0, -1, 1, 3, 2**63, 10**30, 10**400, 1e300, -1e300, float("nan"), float("inf"),
    [], {}, [[1, 0, 0], [0, 1, 0]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 0, 0], [0, 0, 0], [0, 0, 1]],
    [346, 260, 2], [0, 0], "260x346", [100000, 100000], [260.0, 346.0], [[["deep"]]], "complete", "incomplete",
    [{"id": 1}], [{"id": 10**30, "class": "a"}], [{"id": 1, "class": 5}], [{"class": "a"}], {"light": "dark"},
])
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=8) | SPECIAL,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=12,
)


report = tally_report(*TALLY.values())


def _sample(seed, shape=(16, 20)):
    rng = np.random.default_rng(seed)
    masks = [np.zeros(shape, bool), np.zeros(shape, bool)]
    masks[0][2:8, 3:9] = True
    masks[1][9:14, 10:18] = True
    return {"rgb": rng.integers(0, 256, shape + (3,), dtype=np.uint8),
            "depth": rng.uniform(0.5, 0.9, shape).astype(np.float32),
            "K": np.array([[40.0, 0, 9.5], [0, 40.0, 7.5], [0, 0, 1]]), "grasps": np.array([[6, 5, 6, 2, 0.2]]),
            "neg_grasps": np.array([[14, 11, 5, 2, 1.0]]),
            "objects": [{"id": 1, "class": "box", "mask": masks[0]}, {"id": 2, "class": "cup", "mask": masks[1]}],
            "meta": {"light": "dark", "seed": seed, "source": "synthetic"}}


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    d = tmp_path_factory.mktemp("json")
    cornell.save_sample(d / "scene", 0, _sample(0))
    for i in range(2):
        cornell.save_sample(d / "build", i, _sample(i))
    manifest = {"generator": "course_lib.datasets.synthetic", "version": 1, "size": "custom", "n": 2, "seed": 0,
                "shape": [16, 20], "status": "complete",
                "scenes": [{"index": i, "seed": i, "light": "dark", "shadows": False} for i in range(2)],
                "sequences": [{"index": 0, "path": "sequences/seq_0000"}]}
    (d / "build" / "manifest.json").write_text(json.dumps(manifest, indent=1))
    ev = np.zeros(20, EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = np.arange(20) * 1000, np.arange(20) % 12, np.arange(20) % 10, 1
    frames = np.random.default_rng(3).integers(0, 256, (2, 10, 12, 3), dtype=np.uint8)
    for where in (d / "seq", d / "build" / "sequences" / "seq_0000"):
        neurograsp.save_sequence(where, frames, np.array([5000, 15000]), [np.array([[6, 5, 4, 2, 0.0]])] * 2, ev,
                                 meta={"light": "light"}, depth=np.full((2, 10, 12), 0.6, np.float32),
                                 K=np.array([[30.0, 0, 6], [0, 30, 5], [0, 0, 1]]))
    return d


def _paths(doc, prefix=()):
    """Every key path of a JSON document (dict keys and list positions)."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    for k, v in items:
        out.append(prefix + (k,))
        if len(prefix) < 3:
            out.extend(_paths(v, prefix + (k,)))
    return out


def _mutated_json(data, path: Path) -> bytes:
    original = path.read_bytes()
    how = data.draw(st.sampled_from(["value", "value", "value", "delete", "bytes", "pathological"]), label="how")
    if how == "bytes":
        return data.draw(mutated(original), label="mutation")[0]
    if how == "pathological":
        return data.draw(st.sampled_from([b"[" * 100_000 + b"]" * 100_000, b'{"K": ' + b"9" * 5000 + b"}",
                                          b'{"a": ' + b"[" * 3000 + b"]" * 3000 + b"}", b"null", b"[]", b'"s"',
                                          json.dumps(json.loads(original)).encode("utf-16")]), label="doc")
    doc = json.loads(original)
    keys = _paths(doc)
    key = data.draw(st.sampled_from(keys), label="key")
    parent = doc
    for k in key[:-1]:
        parent = parent[k]
    if how == "delete":
        del parent[key[-1]]
    else:
        parent[key[-1]] = data.draw(JSON_VALUES, label="value")
    return json.dumps(doc).encode()


@fuzz_settings(120)
@given(data=st.data())
def test_fuzz_cornell_meta_json(roots, data):
    path = roots / "scene" / "00" / "pcd0000meta.json"
    with Restore(path, _mutated_json(data, path)):
        run_loader(TALLY["scene"], path, lambda: cornell.load_sample(roots / "scene", 0), valid_sample)


def _valid_samples(samples):
    for s in samples:
        valid_sample(s, keys=("rgb", "depth", "K", "grasps", "events", "t_window_us", "meta"))
    return samples


@fuzz_settings(120)
@given(data=st.data())
def test_fuzz_sequence_meta_json(roots, data):
    path = roots / "seq" / "meta.json"
    with Restore(path, _mutated_json(data, path)):
        run_loader(TALLY["sequence"], path, lambda: list(neurograsp.load_sequence(roots / "seq")), _valid_samples)


def _load_build(root):
    ds = datasets.load(root)
    seqs = datasets.load_sequences(root)
    return [ds[i] for i in range(len(ds))], [list(neurograsp.load_sequence(p)) for p in seqs]


def _valid_build(result):
    scenes, seqs = result
    for s in scenes:
        valid_sample(s)
    for q in seqs:
        _valid_samples(q)
    return result


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_build_manifest(roots, data):
    path = roots / "build" / "manifest.json"
    with Restore(path, _mutated_json(data, path)):
        run_loader(TALLY["manifest"], path, lambda: _load_build(roots / "build"), _valid_build)
