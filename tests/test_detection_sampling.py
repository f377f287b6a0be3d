"""Tests for course_lib.detection.sampling: the balanced, seeded minibatch of anchor labels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.sampling import sample_labels

SOME = settings(max_examples=150, deadline=None)


@SOME
@given(st.lists(st.sampled_from([-1, 0, 1]), max_size=400), st.integers(1, 300), st.floats(0.0, 1.0),
       st.integers(0, 2**32 - 1))
def test_counts_and_subset(values, batch_size, fraction, seed):
    """Positives capped at int(batch * fraction), negatives fill the rest; kept labels unchanged; the rest -1."""
    labels = np.array(values, dtype=np.int64)
    out = sample_labels(labels, batch_size, fraction, rng=np.random.default_rng(seed))
    n_pos, n_neg = int((labels == 1).sum()), int((labels == 0).sum())
    expect_pos = min(n_pos, int(batch_size * fraction))
    assert int((out == 1).sum()) == expect_pos
    assert int((out == 0).sum()) == min(n_neg, batch_size - expect_pos)
    kept = out != -1
    np.testing.assert_array_equal(out[kept], labels[kept])
    assert kept.sum() <= batch_size
    assert out.dtype == labels.dtype


def test_seeded_and_input_untouched():
    labels = np.r_[np.ones(50, np.int64), np.zeros(1000, np.int64), -np.ones(20, np.int64)]
    before = labels.copy()
    a = sample_labels(labels, 64, 0.25, rng=np.random.default_rng(7))
    b = sample_labels(labels, 64, 0.25, rng=7)
    c = sample_labels(labels, 64, 0.25, rng=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(labels, before)
    assert (a == 1).sum() == 16 and (a == 0).sum() == 48


def test_draw_is_uniform():
    """Each of 10 positives is kept about half the time when 5 are drawn (2000 draws: 1000 +- 4 sigma)."""
    labels = np.r_[np.ones(10, np.int64), np.zeros(10, np.int64)]
    rng = np.random.default_rng(0)
    counts = sum((sample_labels(labels, 10, 0.5, rng) == 1)[:10].astype(int) for _ in range(2000))
    assert np.all(np.abs(counts - 1000) < 4 * np.sqrt(2000 * 0.25))


def test_few_positives_negatives_fill():
    """3 positives for a batch of 256 at 0.5: all 3 kept, 253 negatives."""
    labels = torch.zeros(10_000, dtype=torch.int64)
    labels[[5, 50, 500]] = 1
    out = sample_labels(labels, rng=np.random.default_rng(1))
    assert isinstance(out, torch.Tensor) and out.dtype == torch.int64
    assert out[[5, 50, 500]].tolist() == [1, 1, 1]
    assert int((out == 0).sum()) == 253 and int((out == -1).sum()) == 10_000 - 256


def test_empty():
    out = sample_labels(np.zeros(0, np.int64), rng=0)
    assert out.shape == (0,)


@pytest.mark.parametrize("kwargs, name", [
    ({"labels": np.array([0, 2])}, "labels"),
    ({"labels": np.array([0.0, 1.0])}, "labels"),
    ({"labels": np.zeros((2, 2), np.int64)}, "labels"),
    ({"batch_size": 0}, "batch_size"),
    ({"positive_fraction": 1.5}, "positive_fraction"),
    ({"rng": None}, "rng"),
    ({"rng": -1}, "rng"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    args = {"labels": np.array([1, 0, -1]), "rng": 0, **kwargs}
    with pytest.raises(ValueError, match="^" + name):
        sample_labels(**args)
