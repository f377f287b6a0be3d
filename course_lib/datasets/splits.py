"""Train/test splits of grasp datasets, image-wise and object-wise.

* Image-wise: shuffle the images and cut (NeuroGrasp uses 8:2, Jiang et al.
  7:3), or k-fold cross-validation (5 folds is the Cornell practice).  The
  same object may appear on both sides, so it measures generalisation to new
  poses of seen objects.
* Object-wise: split the *objects*, so that no object appears in both train
  and test; it measures generalisation to unseen objects.

Both are deterministic functions of ``seed`` (a non-negative int, or a
``numpy.random.Generator`` that is drawn from; ``checks.as_rng``).  Every split returns sorted
int64 arrays of sample indices.
"""

from __future__ import annotations

import operator
from typing import Hashable, Sequence

import numpy as np

from course_lib import checks

__all__ = ["image_wise", "object_wise"]


def _sample_indices(n_or_indices) -> np.ndarray:
    if np.ndim(n_or_indices) == 0:
        try:
            n = operator.index(n_or_indices)
        except TypeError:
            raise ValueError(f"n_or_indices: expected a count or a 1-D array of indices, got {n_or_indices!r}") from None
        if n < 0:
            raise ValueError(f"n_or_indices: a count must be >= 0, got {n}")
        return np.arange(n, dtype=np.int64)
    arr = np.asarray(n_or_indices)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"n_or_indices: expected a 1-D array of integer indices, got dtype {arr.dtype} shape {arr.shape}")
    arr = arr.astype(np.int64)
    if len(np.unique(arr)) != len(arr):
        raise ValueError("n_or_indices: indices repeat")
    return arr


def _check_ratio(ratio) -> float:
    r = checks.check_float(ratio, "ratio")
    if not 0.0 < r < 1.0:
        raise ValueError(f"ratio: the train fraction must be in (0, 1), got {ratio!r}")
    return r


def _check_folds(folds, n: int, what: str) -> int:
    k = checks.check_int(folds, "folds", low=2)
    if k > n:
        raise ValueError(f"folds: {k} folds need at least {k} {what}, got {n}")
    return k


def _n_train(ratio: float, n: int, what: str) -> int:
    n_train = int(np.floor(ratio * n + 0.5))
    if n_train == 0 or n_train == n:
        raise ValueError(f"ratio: {ratio} of {n} {what} leaves an empty train or test side")
    return n_train


def image_wise(n_or_indices, ratio: float = 0.8, folds: int | None = None, seed=0):
    """Split samples at random, image-wise.

    n_or_indices: a count n (samples 0..n-1) or a 1-D array of distinct
    sample indices (e.g. ``CornellDataset.indices``).  ratio: the train
    fraction, in (0, 1); the train side gets round(ratio * n) samples.
    folds: None for one split; k >= 2 for k-fold cross-validation (ratio is
    then ignored).  seed: int or numpy Generator.

    Returns ``(train, test)``, or with ``folds`` a list of k such pairs whose
    test sides partition the samples (sizes differ by at most 1).  Arrays
    are sorted int64 sample indices.  ValueError for a ratio outside (0, 1),
    folds < 2 or more folds than samples, or a side that would be empty.

    >>> train, test = image_wise(10, ratio=0.8, seed=0)
    >>> len(train), len(test), sorted(np.concatenate([train, test]).tolist()) == list(range(10))
    (8, 2, True)
    >>> [len(te) for _, te in image_wise(10, folds=5)]
    [2, 2, 2, 2, 2]
    """
    idx = _sample_indices(n_or_indices)
    rng = checks.as_rng(seed)
    perm = idx[rng.permutation(len(idx))]
    if folds is None:
        n_train = _n_train(_check_ratio(ratio), len(idx), "samples")
        return np.sort(perm[:n_train]), np.sort(perm[n_train:])
    k = _check_folds(folds, len(idx), "samples")
    parts = np.array_split(perm, k)
    return [(np.sort(np.concatenate(parts[:i] + parts[i + 1 :])), np.sort(parts[i])) for i in range(k)]


def _objects_of(entry, pos: int) -> list:
    """The object ids of one sample: a scalar id, or a collection of ids."""
    if isinstance(entry, (str, bytes)) or np.ndim(entry) == 0:
        items = [entry]
    else:
        items = list(np.asarray(entry).tolist()) if isinstance(entry, np.ndarray) else list(entry)
    if not items:
        raise ValueError(f"object_ids[{pos}]: a sample needs at least one object id")
    out = []
    for o in items:
        o = o.item() if isinstance(o, np.generic) else o
        if not isinstance(o, Hashable):
            raise ValueError(f"object_ids[{pos}]: object id {o!r} is not hashable")
        out.append(o)
    return out


def _key(o) -> tuple[str, str]:
    return (type(o).__name__, repr(o))


def object_wise(
    object_ids: Sequence,
    ratio: float = 0.8,
    folds: int | None = None,
    seed=0,
    indices=None,
):
    """Split samples so that no object is on both sides.

    object_ids: one entry per sample: the id of its object (an int or a
    str, e.g. a model name; several samples share one), or a collection of
    ids for a sample that shows several objects.  Objects that appear
    together in a sample are kept on the same side (connected groups), so
    the split is made over these groups; with one object per sample they
    are the objects.  ratio: the train fraction of the *objects*, in (0, 1):
    the cut between the shuffled groups falls where the train side's object
    count is nearest round(ratio * n_objects).  folds: None for one split;
    k >= 2 for k folds of groups (ratio ignored).  seed: int or Generator.
    indices: optional (n,) sample indices to return instead of the positions
    0..n-1 (e.g. ``CornellDataset.indices``).

    Returns ``(train, test)`` or a list of k pairs, sorted int64 arrays.
    ValueError for a bad ratio or folds, an empty entry, or too few groups
    to split.

    >>> train, test = object_wise(["mug", "mug", "pen", "pen", "cup", "bowl", "box"], ratio=0.6, seed=1)
    >>> sorted(np.concatenate([train, test]).tolist())
    [0, 1, 2, 3, 4, 5, 6]
    >>> bool(np.isin(train, [0, 1]).any() and np.isin(test, [0, 1]).any())
    False
    """
    per_sample = [_objects_of(e, i) for i, e in enumerate(object_ids)]
    n = len(per_sample)
    if indices is None:
        out_idx = np.arange(n, dtype=np.int64)
    else:
        out_idx = _sample_indices(indices)
        if len(out_idx) != n:
            raise ValueError(f"indices: expected {n} sample indices (one per object_ids entry), got {len(out_idx)}")

    # union-find over object ids: objects seen in one sample form one group
    parent: dict = {}

    def find(o):
        while parent[o] != o:
            parent[o] = parent[parent[o]]
            o = parent[o]
        return o

    for objs in per_sample:
        for o in objs:
            parent.setdefault(o, o)
        r0 = find(objs[0])
        for o in objs[1:]:
            r = find(o)
            if r != r0:
                # attach the later key under the earlier one, for a stable root
                a, b = sorted((r0, r), key=_key)
                parent[b] = a
                r0 = a
    groups: dict = {}
    for o in sorted(parent, key=_key):
        groups.setdefault(find(o), []).append(o)
    roots = sorted(groups, key=_key)
    rng = checks.as_rng(seed)
    order = [roots[i] for i in rng.permutation(len(roots))]
    rank = {r: pos for pos, r in enumerate(order)}  # position of each group in the shuffled order
    sample_rank = np.array([rank[find(objs[0])] for objs in per_sample], dtype=np.int64)

    def sides(test_ranks: np.ndarray):
        is_test = np.isin(sample_rank, test_ranks)
        return np.sort(out_idx[~is_test]), np.sort(out_idx[is_test])

    if folds is None:
        r = _check_ratio(ratio)
        if len(order) < 2:
            raise ValueError(
                f"object_ids: {len(parent)} objects form {len(order)} group(s) through shared samples; cannot split them"
            )
        sizes = np.array([len(groups[g]) for g in order])
        target = np.floor(r * sizes.sum() + 0.5)
        cum = np.cumsum(sizes)[:-1]  # train = first j+1 groups, j <= G-2, so test is never empty
        j = int(np.argmin(np.abs(cum - target)))
        return sides(np.arange(j + 1, len(order)))
    k = _check_folds(folds, len(order), "object groups")
    parts = np.array_split(np.arange(len(order)), k)
    return [sides(part) for part in parts]
