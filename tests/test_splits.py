"""Tests of course_lib.datasets.splits: image-wise and object-wise train/test splits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets import splits

ratios = st.floats(0.05, 0.95)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 200), ratios, st.integers(0, 2**32))
def test_image_wise_disjoint_cover_deterministic(n, ratio, seed):
    n_train = int(np.floor(ratio * n + 0.5))
    if n_train in (0, n):
        with pytest.raises(ValueError, match="ratio"):
            splits.image_wise(n, ratio=ratio, seed=seed)
        return
    train, test = splits.image_wise(n, ratio=ratio, seed=seed)
    assert train.dtype == np.int64 and test.dtype == np.int64
    assert len(train) == n_train and len(test) == n - n_train
    assert np.intersect1d(train, test).size == 0
    assert np.array_equal(np.sort(np.concatenate([train, test])), np.arange(n))
    assert np.all(np.diff(train) > 0) and np.all(np.diff(test) > 0)
    again = splits.image_wise(n, ratio=ratio, seed=seed)
    assert np.array_equal(again[0], train) and np.array_equal(again[1], test)


def test_image_wise_seed_changes_split():
    a = splits.image_wise(100, seed=0)[1]
    b = splits.image_wise(100, seed=1)[1]
    assert not np.array_equal(a, b)


def test_image_wise_of_indices():
    """Given sample indices (e.g. Cornell's 100..1034), the split is of those values."""
    idx = np.arange(100, 110)
    train, test = splits.image_wise(idx, ratio=0.7, seed=3)
    assert len(train) == 7 and len(test) == 3
    assert np.array_equal(np.sort(np.concatenate([train, test])), idx)


def test_image_wise_accepts_generator():
    a = splits.image_wise(20, seed=np.random.default_rng(5))
    b = splits.image_wise(20, seed=np.random.default_rng(5))
    assert np.array_equal(a[0], b[0])


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 60), st.integers(2, 10), st.integers(0, 1000))
def test_image_wise_folds_partition(n, k, seed):
    if k > n:
        with pytest.raises(ValueError, match="folds"):
            splits.image_wise(n, folds=k, seed=seed)
        return
    pairs = splits.image_wise(n, folds=k, seed=seed)
    assert len(pairs) == k
    tests = [te for _, te in pairs]
    assert np.array_equal(np.sort(np.concatenate(tests)), np.arange(n))  # test folds partition the samples
    sizes = [len(te) for te in tests]
    assert max(sizes) - min(sizes) <= 1
    for train, test in pairs:
        assert np.intersect1d(train, test).size == 0 and len(train) + len(test) == n


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_or_indices": 10, "ratio": 0.0}, "ratio"),
        ({"n_or_indices": 10, "ratio": 1.0}, "ratio"),
        ({"n_or_indices": 10, "ratio": 1.5}, "ratio"),
        ({"n_or_indices": 10, "folds": 1}, "folds"),
        ({"n_or_indices": 10, "folds": 2.5}, "folds"),
        ({"n_or_indices": 3, "folds": 4}, "folds"),
        ({"n_or_indices": 1}, "ratio"),
        ({"n_or_indices": -1}, "n_or_indices"),
        ({"n_or_indices": [1, 1, 2]}, "repeat"),
        ({"n_or_indices": [0.5, 1.0]}, "n_or_indices"),
    ],
)
def test_image_wise_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        splits.image_wise(**kwargs)


# --------------------------------------------------------------------------- object-wise

object_lists = st.lists(st.integers(0, 15), min_size=2, max_size=80)


@settings(max_examples=60, deadline=None)
@given(object_lists, ratios, st.integers(0, 2**32))
def test_object_wise_object_disjoint(ids, ratio, seed):
    ids = np.array(ids)
    if len(np.unique(ids)) < 2:
        with pytest.raises(ValueError, match="cannot split"):
            splits.object_wise(ids, ratio=ratio, seed=seed)
        return
    train, test = splits.object_wise(ids, ratio=ratio, seed=seed)
    assert len(train) and len(test)
    assert np.array_equal(np.sort(np.concatenate([train, test])), np.arange(len(ids)))
    assert not set(ids[train]) & set(ids[test])  # no object on both sides
    n_obj = len(np.unique(ids))
    target = np.floor(ratio * n_obj + 0.5)
    # one object a sample: the train side gets round(ratio * n_objects) objects, kept within 1 .. n-1
    assert len(set(ids[train])) == int(np.clip(target, 1, n_obj - 1))
    again = splits.object_wise(list(ids), ratio=ratio, seed=seed)
    assert np.array_equal(again[0], train) and np.array_equal(again[1], test)


def test_object_wise_object_count_golden():
    """10 objects, 2 images each, ratio 0.8: exactly 8 objects (16 images) train, 2 objects (4 images) test."""
    ids = [f"obj{k}" for k in range(10) for _ in range(2)]
    train, test = splits.object_wise(ids, ratio=0.8, seed=4)
    assert len(train) == 16 and len(test) == 4
    assert len({ids[i] for i in test}) == 2


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.integers(0, 25), min_size=1, max_size=3), min_size=2, max_size=40), st.integers(0, 99))
def test_object_wise_multi_object_samples(entries, seed):
    """Samples that show several objects: no object may end up on both sides."""
    try:
        train, test = splits.object_wise(entries, ratio=0.5, seed=seed)
    except ValueError as exc:
        assert "cannot split" in str(exc)
        return
    train_objs = {o for i in train for o in entries[i]}
    test_objs = {o for i in test for o in entries[i]}
    assert not train_objs & test_objs
    assert sorted(np.concatenate([train, test]).tolist()) == list(range(len(entries)))


@settings(max_examples=30, deadline=None)
@given(object_lists, st.integers(2, 5), st.integers(0, 99))
def test_object_wise_folds(ids, k, seed):
    ids = np.array(ids)
    if len(np.unique(ids)) < k:
        with pytest.raises(ValueError, match="folds"):
            splits.object_wise(ids, folds=k, seed=seed)
        return
    pairs = splits.object_wise(ids, folds=k, seed=seed)
    assert len(pairs) == k
    assert np.array_equal(np.sort(np.concatenate([te for _, te in pairs])), np.arange(len(ids)))
    for train, test in pairs:
        assert len(test) and not set(ids[train]) & set(ids[test])


def test_object_wise_returns_given_indices():
    ids = ["a", "a", "b", "c", "d"]
    idx = [100, 101, 150, 170, 200]
    train, test = splits.object_wise(ids, ratio=0.5, seed=0, indices=idx)
    assert sorted(np.concatenate([train, test]).tolist()) == idx
    assert {100, 101} <= set(train.tolist()) or {100, 101} <= set(test.tolist())


def test_object_wise_numpy_and_python_ids_agree():
    """np.int64(3) and 3 are one object, and the split does not depend on how ids are spelled."""
    a = splits.object_wise([np.int64(i % 5) for i in range(20)], seed=2)
    b = splits.object_wise([i % 5 for i in range(20)], seed=2)
    assert np.array_equal(a[0], b[0])


@pytest.mark.parametrize(
    "args, match",
    [
        (([1, 2, 3],), None),
        (([1, 2, []],), r"object_ids\[2\]"),
        (([1, 2, 3], 0.0), "ratio"),
        (([1, 1, 1],), "cannot split"),
        (([[1, 2], [2, 3], [3, 1]],), "cannot split"),
        (([1, 2, 3], 0.8, 1), "folds"),
        (([1, 2, [[0]]],), "hashable"),
    ],
)
def test_object_wise_errors(args, match):
    if match is None:
        splits.object_wise(*args)
        return
    with pytest.raises(ValueError, match=match):
        splits.object_wise(*args)
    with pytest.raises(ValueError, match="indices"):
        splits.object_wise([1, 2, 3], indices=[0, 1])


@pytest.mark.parametrize(
    "kw, why",
    [({"ratio": float("nan")}, "^ratio: expected a finite number"), ({"ratio": "0.8"}, "^ratio: "),
     ({"ratio": True}, "^ratio: "), ({"folds": True}, "^folds: expected an integer"), ({"folds": 2.0}, "^folds: "),
     ({"seed": None}, "^seed: "), ({"seed": -1}, "^seed: "), ({"seed": "0"}, "^seed: ")],
)
def test_bad_arguments_name_themselves(kw, why):
    """Arguments go through course_lib.checks: ValueError naming the argument (a TypeError or a silent
    fresh-entropy seed before)."""
    for split in (lambda: splits.image_wise(10, **kw), lambda: splits.object_wise(list(range(10)), **kw)):
        with pytest.raises(ValueError, match=why):
            split()
