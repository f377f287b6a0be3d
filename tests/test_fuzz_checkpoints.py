"""Checkpoint fuzz: every mutated checkpoint loads a valid detector, or says which file is wrong.

Mutations, drawn by Hypothesis (derandomized in CI's 'course' profile,
``HYPOTHESIS_PROFILE=explore`` draws ten times as many, fresh):

* byte flips: 1 to 64 bytes of a saved LenzDetector checkpoint xor-ed
  (the issue found that 64 flipped bytes loaded and predicted with weights
  of 1.5e29), and of a fit() checkpoint;
* truncation at any length;
* changed state: a tensor of another shape, dtype or with NaN; a layer
  config setting changed, mistyped, removed or added; whitening statistics
  cut short or mislabelled; search settings of the wrong type; a key
  dropped; then written back with ``torch.save`` (no content hash, like an
  older file) so that only the checks of the content itself stand between
  it and a detector.

The outcome must be one of two: ``LenzDetector.from_checkpoint`` returns a
detector whose weights are finite and which scores rectangles with
probabilities in (0, 1) (valid), or it raises ValueError or
FileNotFoundError naming the file (clean error).  Anything else fails.
The counts (tried / clean error / valid) print at the end (``pytest -s``).
"""

from __future__ import annotations

import os
from collections import Counter

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from course_lib.datasets import load
from course_lib.lenz.detector import LenzDetector
from course_lib.lenz.patches import sample_channels
from course_lib.lenz.scorer import GraspScorer
from course_lib.lenz.ssae import SparseAutoencoder
from course_lib.lenz.training import pretraining_patches
from course_lib.lenz.whitening import feature_groups, fit_whitening
from course_lib.train import FitConfig, fit, load_checkpoint

pytestmark = pytest.mark.usefixtures("one_torch_thread")

EXPLORE = os.environ.get("HYPOTHESIS_PROFILE") == "explore"
TALLY: dict[str, Counter] = {}


def fuzz(examples: int):
    return settings(max_examples=examples * (10 if EXPLORE else 1), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                           HealthCheck.data_too_large])


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    for name, c in TALLY.items():
        print(f"\ncheckpoint fuzz {name}: tried {c['tried']}, clean error {c['error']}, valid {c['valid']}")


@pytest.fixture(scope="module")
def scene():
    return load("tiny")[10]


@pytest.fixture(scope="module")
def small_detector(scene):
    """A detector of patch size 12 and 8 + 8 units, untrained (weights as initialised), with real whitening."""
    P, M = pretraining_patches([scene], size=12, n_labelled=4, n_unlabelled=8)
    stats = fit_whitening(P, M, "lenz")
    groups = feature_groups(stats)

    def stack(seed):
        return [SparseAutoencoder(stats.n_features, 8, groups=groups, patch_size=12, seed=seed,
                                  modality_names=list(stats.modality_names)),
                SparseAutoencoder(8, 8, decoder="sigmoid", seed=seed + 1)]

    return LenzDetector(stats, GraspScorer(stack(0)), GraspScorer(stack(2)), info={"made": "fuzz"})


def test_state_is_a_copy(small_detector):
    state = small_detector.state()
    state["search"]["widths_px"].append(99.0)
    state["small"]["layers"][0]["modality_names"].append("extra")
    state["info"]["made"] = "changed"
    assert 99.0 not in small_detector.search["widths_px"] and small_detector.info["made"] == "fuzz"
    assert "extra" not in small_detector.small.layers[0].modality_names


@pytest.fixture(scope="module")
def saved(small_detector, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "lenz_small.pt"
    small_detector.save(path)
    return path.read_bytes()


def outcome(path, load_fn, check_fn, tally: Counter) -> str:
    """'valid' or 'error'; fails on any other exception, or an error that does not name the file."""
    tally["tried"] += 1
    try:
        obj = load_fn(path)
    except (ValueError, FileNotFoundError) as err:
        assert str(path) in str(err), f"the error does not name the file: {err}"
        assert "weights_only=False" not in str(err) and "size mismatch" not in str(err)
        tally["error"] += 1
        return "error"
    check_fn(obj)
    tally["valid"] += 1
    return "valid"


def check_detector(scene):
    g = np.array([[170.0, 130.0, 20.0, 10.0, 0.3], [150.0, 120.0, 30.0, 9.0, -1.0]])

    def check(det):
        assert isinstance(det, LenzDetector)
        for net in (det.small, det.large):
            assert all(bool(torch.isfinite(p).all()) for p in net.parameters())
            assert net.n_in == det.whitening.n_features
        ch, ok = sample_channels(scene, det.kind)
        for net in ("small", "large"):
            p = det.score(ch, ok, g, net)
            assert p.shape == (2,) and np.all((p > 0) & (p < 1))

    return check


@fuzz(60)
@given(data=st.data())
def test_flipped_or_cut_detector_checkpoints(saved, scene, tmp_path_factory, data):
    raw = bytearray(saved)
    if data.draw(st.booleans(), "truncate"):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), "length")]
    else:
        for _ in range(data.draw(st.integers(1, 64), "flips")):
            i = data.draw(st.integers(0, len(raw) - 1), "at")
            raw[i] ^= data.draw(st.integers(1, 255), "xor")
    path = tmp_path_factory.mktemp("m") / "mutated.pt"
    path.write_bytes(bytes(raw))
    outcome(path, LenzDetector.from_checkpoint, check_detector(scene), TALLY.setdefault("bytes", Counter()))


def _paths(obj, prefix=()):
    """Every (key path, value) of a nested state, leaves and branches."""
    out = [(prefix, obj)]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, prefix + (i,))
    return out


REPLACEMENTS = [None, "x", "", -1, 0, 1, 3, 10**12, 2.5, float("nan"), float("inf"), -0.5, True, [], [1, 2], {},
                {"a": 1}]


def _mutate(state, data):
    targets = [p for p, _ in _paths(state) if p]
    path = data.draw(st.sampled_from(targets), "target")
    parent = state
    for k in path[:-1]:
        parent = parent[k]
    key, value = path[-1], parent[path[-1]]
    how = data.draw(st.sampled_from(["replace", "drop", "reshape", "retype", "nan"] if isinstance(value, torch.Tensor)
                                    else ["replace", "drop", "add"]), "how")
    if how == "drop":
        if isinstance(parent, dict):
            del parent[key]
        else:
            parent.pop(key)
    elif how == "add":
        if isinstance(parent, dict):
            parent["unexpected_setting"] = 1
        else:
            parent.append(parent[-1] if parent else 0)
    elif how == "reshape":
        parent[key] = torch.zeros(tuple(max(1, s + data.draw(st.integers(-2, 2), "d")) for s in value.shape) or (2,))
    elif how == "retype":
        parent[key] = value.to(data.draw(st.sampled_from([torch.int64, torch.float16, torch.bool]), "dtype"))
    elif how == "nan":
        v = value.clone().float()
        if v.numel():
            v.view(-1)[data.draw(st.integers(0, v.numel() - 1), "i")] = float(data.draw(st.sampled_from(
                ["nan", "inf", "1.5e29"]), "bad"))
        parent[key] = v
    else:
        parent[key] = data.draw(st.sampled_from(REPLACEMENTS), "value")


@fuzz(80)
@given(data=st.data())
def test_changed_shapes_and_configs(small_detector, scene, tmp_path_factory, data):
    state = small_detector.state()  # a copy: the mutations below must not reach the detector
    for _ in range(data.draw(st.integers(1, 3), "changes")):
        _mutate(state, data)
    path = tmp_path_factory.mktemp("m") / "changed.pt"
    torch.save(state, path)
    outcome(path, LenzDetector.from_checkpoint, check_detector(scene), TALLY.setdefault("state", Counter()))


@fuzz(30)
@given(data=st.data())
def test_flipped_or_cut_fit_checkpoints(tmp_path_factory, data):
    """fit()'s own checkpoints, through load_checkpoint and a resumed run."""
    d = tmp_path_factory.mktemp("fit")
    model = torch.nn.Linear(3, 1)
    x = torch.randn(16, 3, generator=torch.Generator().manual_seed(0))
    cfg = FitConfig(epochs=1, batch_size=8, progress=False)
    mse = lambda m, b: (m(b[0]) ** 2).mean()  # noqa: E731
    fit(model, mse, (x,), cfg, checkpoint=d / "run.pt")
    raw = bytearray((d / "run.pt").read_bytes())
    if data.draw(st.booleans(), "truncate"):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), "length")]
    else:
        for _ in range(data.draw(st.integers(1, 64), "flips")):
            raw[data.draw(st.integers(0, len(raw) - 1), "at")] ^= data.draw(st.integers(1, 255), "xor")
    path = d / "mutated.pt"
    path.write_bytes(bytes(raw))

    def check(state):
        m = torch.nn.Linear(3, 1)
        fit(m, mse, (x,), FitConfig(epochs=2, batch_size=8, progress=False), checkpoint=path, resume=True)
        assert all(bool(torch.isfinite(p).all()) for p in m.parameters())

    def load_and_resume(p):
        state = load_checkpoint(p)
        check(state)
        return state

    outcome(path, load_and_resume, lambda s: None, TALLY.setdefault("fit", Counter()))


def test_the_fuzz_saw_both_outcomes():
    """The mutations are not all caught by one check, nor all harmless (runs after the fuzz tests above)."""
    total = sum(TALLY.values(), Counter())
    if total["tried"] == 0:
        pytest.skip("run with the fuzz tests above")
    assert total["error"] > 0 and total["valid"] > 0
