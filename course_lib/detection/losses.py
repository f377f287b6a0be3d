"""Detection losses: smooth L1 on the box offsets, the two-term loss of eq. (1) of Jiang et al. 2021, and the
focal loss of RetinaNet's class subnet (:func:`focal_loss`, for NeuroGrasp's detector).

Eq. (1) is Faster R-CNN's multi-task loss, for one image's sampled anchors
(or, in the second stage, proposals) i:

    L = 1/N_cls * sum_i L_cls(p_i, p*_i) + lambda * 1/N_reg * sum_i p*_i L_reg(v_i, v*_i)

* L_cls: binary cross-entropy of the grasp logit against the label p*_i
  (1 grasp, 0 background), over the sampled labels (>= 0; -1 is left out);
* L_reg: smooth L1 (:func:`smooth_l1`) summed over the five offsets
  ``[v_x, v_y, v_w, v_h, v_theta]`` (:func:`course_lib.detection.coding.encode`),
  counted only for positives (the factor p*_i);
* N_cls: the number of sampled labels; N_reg: the number of positives (at
  least 1); lambda = ``reg_weight`` (1).

The normalisation is ours: the paper takes eq. (1) as it stands, and Faster
R-CNN set N_reg to the number of anchor locations (about 2400) with
lambda = 10.  Dividing by the positives instead keeps the regression term's
size independent of the image size and of how many positives an image has.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from course_lib.checks import check_float

__all__ = ["SMOOTH_L1_BETA", "FOCAL_ALPHA", "FOCAL_GAMMA", "smooth_l1", "focal_loss", "detection_loss"]

SMOOTH_L1_BETA = 1.0 / 9
"""Where smooth L1 turns from quadratic to linear: 1/9, the value of Faster R-CNN's RPN (its sigma = 3, beta = 1 / sigma^2)."""


FOCAL_ALPHA, FOCAL_GAMMA = 0.25, 2.0
"""RetinaNet's focal-loss numbers (Lin et al. 2017), which NeuroGrasp's class subnet uses."""


def focal_loss(logits, targets, alpha=FOCAL_ALPHA, gamma=FOCAL_GAMMA) -> torch.Tensor:
    """Elementwise sigmoid focal loss: ``-alpha_t (1 - p_t)^gamma log(p_t)``, the class subnet's loss.

    logits: a tensor of any shape (one logit per anchor and class); targets: the same shape, 1 for the
    anchor's class, 0 otherwise (values in [0, 1]); alpha in [0, 1] weighs the positives (1 - alpha the
    negatives), alpha < 0 switches the weighting off; gamma >= 0 (0 gives alpha-weighted binary
    cross-entropy).  ``p_t`` is the probability given to the right answer, so well-classified anchors
    (p_t near 1) add almost nothing: RetinaNet's answer to the ~100,000 easy background anchors of one
    image.  Returns a tensor of the logits' shape; the caller sums it and divides by the number of
    positive anchors (eq. (6)-(7) of NeuroGrasp).  Computed from ``binary_cross_entropy_with_logits``,
    so it stays finite for large logits.

    >>> x = torch.tensor([0.0, 0.0])  # p = 0.5 for a positive and a negative anchor
    >>> focal_loss(x, torch.tensor([1.0, 0.0]))  # 0.25 * 0.25 * ln 2 and 0.75 * 0.25 * ln 2
    tensor([0.0433, 0.1300])
    """
    logits, targets = torch.as_tensor(logits), torch.as_tensor(targets, dtype=torch.as_tensor(logits).dtype)
    if logits.shape != targets.shape:
        raise ValueError(f"logits and targets: shapes differ, {tuple(logits.shape)} and {tuple(targets.shape)}")
    if targets.numel() and (targets.min() < 0 or targets.max() > 1):
        raise ValueError("targets: expected values in [0, 1] (1 for the anchor's class)")
    alpha = check_float(alpha, "alpha", high=1.0)
    gamma = check_float(gamma, "gamma", low=0.0)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")  # -log(p_t)
    p = torch.sigmoid(logits)
    p_t = p * targets + (1 - p) * (1 - targets)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * targets + (1 - alpha) * (1 - targets))  # alpha_t
    return loss


def smooth_l1(pred, target, beta=SMOOTH_L1_BETA) -> torch.Tensor:
    """Elementwise smooth L1: ``0.5 d^2 / beta`` where ``|d| < beta``, else ``|d| - 0.5 beta``; d = pred - target.

    pred, target: tensors of the same shape (any); beta >= 0 (0 is plain
    L1).  Returns a tensor of that shape: quadratic near 0 (a gradient that
    fades as the error does), linear beyond (robust to outliers), continuous
    with a continuous slope at ``|d| = beta``.

    >>> smooth_l1(torch.tensor([0.0, 0.1, 1.0]), torch.zeros(3), beta=0.5)
    tensor([0.0000, 0.0100, 0.7500])
    """
    pred, target = torch.as_tensor(pred), torch.as_tensor(target)
    if pred.shape != target.shape:
        raise ValueError(f"pred and target: shapes differ, {tuple(pred.shape)} and {tuple(target.shape)}")
    beta = check_float(beta, "beta", low=0.0)
    d = (pred - target).abs()
    if beta == 0:
        return d
    return torch.where(d < beta, 0.5 * d * d / beta, d - 0.5 * beta)


def _check_shapes(logits, deltas, labels, target_deltas):
    for name, t in (("logits", logits), ("deltas", deltas), ("labels", labels), ("target_deltas", target_deltas)):
        if not isinstance(t, torch.Tensor):
            raise ValueError(f"{name}: expected a torch tensor, got {type(t).__name__}")
    if logits.dim() != 1:
        raise ValueError(f"logits: expected shape (N,), got {tuple(logits.shape)}")
    n = logits.shape[0]
    for name, t, shape in (("deltas", deltas, (n, 5)), ("labels", labels, (n,)), ("target_deltas", target_deltas, (n, 5))):
        if tuple(t.shape) != shape:
            raise ValueError(f"{name}: expected shape {shape} (N from logits), got {tuple(t.shape)}")
    if labels.is_floating_point() or labels.dtype == torch.bool:
        raise ValueError(f"labels: expected integers in {{1, 0, -1}}, got dtype {labels.dtype}")
    if n and not bool(((labels >= -1) & (labels <= 1)).all()):
        raise ValueError("labels: expected values in {1, 0, -1}")


def detection_loss(logits, deltas, labels, target_deltas, reg_weight=1.0, beta=SMOOTH_L1_BETA) -> dict:
    """The loss of eq. (1) for one batch of anchors or proposals: classification plus weighted regression.

    logits: (N,) grasp logits; deltas: (N, 5) predicted offsets; labels: (N,)
    int in {1, 0, -1} (after :func:`course_lib.detection.sampling.sample_labels`;
    -1 is left out); target_deltas: (N, 5) the offsets of each anchor's
    matched gt (``encode(gts[matched], anchors)``; only rows with label 1
    are read, others may hold anything, NaN included); reg_weight: lambda;
    beta: smooth L1's (``SMOOTH_L1_BETA``).  Tensors, on one device.

    Returns a dict of 0-d tensors: ``'cls'`` = mean BCE-with-logits over the
    labels >= 0 (0 when there are none); ``'reg'`` = the sum of smooth L1 over
    the positives' five offsets / max(1, n_pos) (0 without positives);
    ``'total'`` = cls + reg_weight * reg; and ``'n_pos'``, ``'n_neg'`` (int64
    counts).  Gradients flow to logits and deltas.

    >>> logits = torch.tensor([0.0, 0.0, 5.0])
    >>> deltas = torch.tensor([[0.0, 0, 0, 0, 1.0], [0.0] * 5, [0.0] * 5])
    >>> out = detection_loss(logits, deltas, torch.tensor([1, 0, -1]), torch.zeros(3, 5))
    >>> round(out["cls"].item(), 4), round(out["reg"].item(), 4)  # log 2; 1 - 1/18
    (0.6931, 0.9444)
    """
    _check_shapes(logits, deltas, labels, target_deltas)
    reg_weight = check_float(reg_weight, "reg_weight", low=0.0)
    sampled = labels >= 0
    positive = labels == 1
    n_pos = positive.sum()
    if bool(sampled.any()):
        # eq. (1), first term: 1/N_cls sum L_cls, N_cls = the sampled labels
        cls = F.binary_cross_entropy_with_logits(logits[sampled], positive[sampled].to(logits.dtype))
    else:
        cls = logits.sum() * 0.0  # keeps the graph (and the device) when nothing is sampled
    # eq. (1), second term: 1/N_reg sum p* L_reg, N_reg = the positives (ours), rows selected so that
    # the other rows' targets never enter (p* = 0 times NaN would still be NaN)
    reg = smooth_l1(deltas[positive], target_deltas[positive].to(deltas.dtype), beta).sum() / n_pos.clamp(min=1)
    return {"cls": cls, "reg": reg, "total": cls + reg_weight * reg, "n_pos": n_pos,
            "n_neg": (labels == 0).sum()}
