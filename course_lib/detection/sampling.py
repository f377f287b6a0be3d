"""Balanced sampling of anchor labels: the minibatch of anchors a detector's loss is taken over (Faster R-CNN).

An image has tens of thousands of anchors and a dozen grasps, so nearly all
labels are negative.  Faster R-CNN (and the RPN of Jiang et al. 2021 after it)
draws a minibatch per image: up to ``batch_size * positive_fraction``
positives at random, then negatives at random to fill the batch; everything
not drawn becomes -1 (ignored).  The numbers 256 and 0.5 are Faster R-CNN's;
the paper gives none.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.checks import as_rng, check_float, check_int

__all__ = ["sample_labels"]


def sample_labels(labels, batch_size=256, positive_fraction=0.5, rng=None):
    """A copy of ``labels`` with all but a balanced random minibatch set to -1.

    labels: (N,) integers in {1: positive, 0: negative, -1: ignore} (torch or
    numpy; :func:`course_lib.detection.matching.assign_targets` gives them);
    batch_size: how many labels to keep at most (>= 1); positive_fraction:
    the largest share of positives, in [0, 1]; rng: a
    ``numpy.random.Generator`` or a seed (required: nothing draws from the
    global generator).

    Keeps ``n_pos = min(#positives, int(batch_size * positive_fraction))``
    positives and ``min(#negatives, batch_size - n_pos)`` negatives, each
    drawn uniformly without replacement; so with few positives the
    negatives fill the batch.  Returns the same type as ``labels`` (a
    tensor on its device, or a numpy array) of its dtype; the input is not
    modified.

    >>> labels = np.array([1, 1, 1, 0, 0, 0, 0, 0, -1])
    >>> out = sample_labels(labels, batch_size=4, positive_fraction=0.25, rng=np.random.default_rng(0))
    >>> int((out == 1).sum()), int((out == 0).sum()), int((out == -1).sum())
    (1, 3, 5)
    """
    if rng is None:
        raise ValueError("rng: expected a numpy.random.Generator or a seed, got None (nothing draws from global state)")
    rng = as_rng(rng, "rng")
    batch_size = check_int(batch_size, "batch_size", low=1)
    positive_fraction = check_float(positive_fraction, "positive_fraction", low=0.0, high=1.0)
    is_tensor = isinstance(labels, torch.Tensor)
    values = labels.detach().cpu().numpy() if is_tensor else np.asarray(labels)
    if values.ndim != 1 or (values.size and values.dtype.kind not in "iu"):
        raise ValueError(f"labels: expected an (N,) array of integers in {{1, 0, -1}}, got shape {values.shape} "
                         f"dtype {values.dtype}")
    if values.size and not np.isin(values, (-1, 0, 1)).all():
        raise ValueError(f"labels: expected values in {{1, 0, -1}}, got {sorted(set(values.tolist()) - {-1, 0, 1})[:5]}")
    positives = np.flatnonzero(values == 1)
    negatives = np.flatnonzero(values == 0)
    n_pos = min(len(positives), int(batch_size * positive_fraction))
    n_neg = min(len(negatives), batch_size - n_pos)
    keep = np.concatenate([rng.choice(positives, n_pos, replace=False), rng.choice(negatives, n_neg, replace=False)])
    out = np.full_like(values, -1)
    out[keep] = values[keep]
    if is_tensor:
        return torch.as_tensor(out, device=labels.device)
    return out
