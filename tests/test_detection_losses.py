"""Tests for course_lib.detection.losses: smooth L1 and eq. (1) of Jiang et al. 2021, with hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.losses import SMOOTH_L1_BETA, detection_loss, focal_loss, smooth_l1


def test_smooth_l1_golden():
    """beta = 1/9: d = 0.05 -> 0.5 * 0.0025 * 9 = 0.01125; d = -1 -> 1 - 1/18 = 0.94444; d = 0 -> 0.

    At the joint d = beta both branches give beta / 2 = 1/18.
    """
    d = torch.tensor([0.05, -1.0, 0.0, 1 / 9], dtype=torch.float64)
    out = smooth_l1(d, torch.zeros(4, dtype=torch.float64))
    torch.testing.assert_close(out, torch.tensor([0.01125, 1 - 1 / 18, 0.0, 1 / 18], dtype=torch.float64))
    assert SMOOTH_L1_BETA == pytest.approx(1 / 9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-5, 5), st.floats(0.0, 2.0))
def test_smooth_l1_shape_of_the_curve(d, beta):
    """Quadratic inside beta, linear outside, never above |d|, and beta = 0 is plain L1."""
    v = smooth_l1(torch.tensor([d], dtype=torch.float64), torch.zeros(1, dtype=torch.float64), beta).item()
    if beta == 0 or abs(d) >= beta:
        assert v == pytest.approx(abs(d) - 0.5 * beta, abs=1e-12)
    else:
        assert v == pytest.approx(0.5 * d * d / beta, abs=1e-12)
    assert 0 <= v <= abs(d) + 1e-12


def test_smooth_l1_is_continuous_with_its_slope():
    beta = 0.3
    x = torch.tensor([beta - 1e-7, beta + 1e-7], dtype=torch.float64, requires_grad=True)
    y = smooth_l1(x, torch.zeros(2, dtype=torch.float64), beta)
    y.sum().backward()
    assert abs(y[0].item() - y[1].item()) < 1e-6
    assert abs(x.grad[0].item() - x.grad[1].item()) < 1e-5


def test_detection_loss_golden():
    """Four anchors, labels (1, 1, 0, -1), hand-computed (beta = 1/9, lambda = 2):

    cls: the mean over the three sampled, BCE(logit, p*) = log(1 + e^-z) for
    p* = 1 and log(1 + e^z) for p* = 0:
      z = (0, ln 3, ln 3): log 2, log(4/3), log 4 -> (log 2 + log 4/3 + log 4) / 3 = log(32/3) / 3 = 0.78899.
    reg: positives 0 and 1; anchor 0 is off by (0.05, 0, 0, 0, -1): 0.01125 + 17/18;
      anchor 1 is exact: 0.  Sum / n_pos = (0.01125 + 0.94444) / 2 = 0.47785.
    Anchor 2 (negative) and anchor 3 (ignored) hold NaN targets: never read.
    total = cls + 2 * reg = 1.74469.
    """
    logits = torch.tensor([0.0, math.log(3), math.log(3), 100.0], dtype=torch.float64)
    deltas = torch.tensor([[0.05, 0, 0, 0, -1.0], [0.2, 0.1, 0.0, 0.3, 0.4], [9.0] * 5, [9.0] * 5],
                          dtype=torch.float64)
    targets = deltas.clone()
    targets[0] = 0.0
    targets[2:] = float("nan")
    out = detection_loss(logits, deltas, torch.tensor([1, 1, 0, -1]), targets, reg_weight=2.0)
    cls = math.log(32 / 3) / 3
    reg = (0.01125 + 17 / 18) / 2
    assert out["cls"].item() == pytest.approx(cls, rel=1e-12)
    assert out["reg"].item() == pytest.approx(reg, rel=1e-12)
    assert out["total"].item() == pytest.approx(cls + 2 * reg, rel=1e-12)
    assert out["n_pos"].item() == 2 and out["n_neg"].item() == 1


def test_no_positives_and_nothing_sampled():
    """No positives: reg is 0 (N_reg = max(1, 0)); nothing sampled: cls is 0; gradients still flow (zeros)."""
    logits = torch.zeros(3, requires_grad=True)
    deltas = torch.zeros(3, 5, requires_grad=True)
    out = detection_loss(logits, deltas, torch.tensor([0, 0, -1]), torch.zeros(3, 5))
    assert out["reg"].item() == 0.0 and out["cls"].item() == pytest.approx(math.log(2))
    out = detection_loss(logits, deltas, torch.tensor([-1, -1, -1]), torch.zeros(3, 5))
    assert out["cls"].item() == 0.0 and out["total"].item() == 0.0
    out["total"].backward()
    assert torch.all(logits.grad == 0) and torch.all(deltas.grad == 0)


def test_gradients_only_from_sampled_and_positive_rows():
    logits = torch.zeros(4, requires_grad=True)
    deltas = torch.ones(4, 5, requires_grad=True)
    detection_loss(logits, deltas, torch.tensor([1, 0, -1, -1]), torch.zeros(4, 5))["total"].backward()
    assert logits.grad[2:].abs().sum() == 0 and logits.grad[:2].abs().sum() > 0
    assert deltas.grad[1:].abs().sum() == 0 and deltas.grad[0].abs().sum() > 0


@pytest.mark.parametrize("which, value, name", [
    ("logits", torch.zeros(3, 1), "logits"),
    ("deltas", torch.zeros(3, 4), "deltas"),
    ("labels", torch.zeros(2, dtype=torch.int64), "labels"),
    ("labels", torch.tensor([0, 2, 1]), "labels"),
    ("labels", torch.zeros(3), "labels"),
    ("target_deltas", [[0.0] * 5] * 3, "target_deltas"),
])
def test_bad_arguments_name_themselves(which, value, name):
    args = {"logits": torch.zeros(3), "deltas": torch.zeros(3, 5), "labels": torch.tensor([1, 0, -1]),
            "target_deltas": torch.zeros(3, 5)}
    args[which] = value
    with pytest.raises(ValueError, match="^" + name):
        detection_loss(**args)
    with pytest.raises(ValueError, match="^reg_weight"):
        detection_loss(torch.zeros(1), torch.zeros(1, 5), torch.tensor([1]), torch.zeros(1, 5), reg_weight=-1)
    with pytest.raises(ValueError, match="^pred and target"):
        smooth_l1(torch.zeros(2), torch.zeros(3))


# --------------------------------------------------------------------------- the focal loss (RetinaNet's class subnet)


def test_focal_loss_golden_values():
    """By hand, alpha 0.25, gamma 2: a positive at p = sigmoid(2) = 0.8808 costs
    0.25 * (1 - 0.8808)^2 * -ln 0.8808 = 0.25 * 0.014208 * 0.126928 = 4.5085e-4; a negative at the same logit
    costs 0.75 * 0.8808^2 * -ln(1 - 0.8808) = 0.75 * 0.775803 * 2.126928 = 1.237560."""
    x = torch.tensor([2.0, 2.0], dtype=torch.float64)
    got = focal_loss(x, torch.tensor([1.0, 0.0], dtype=torch.float64))
    assert got.tolist() == pytest.approx([4.5085e-4, 1.237560], rel=1e-4)


def test_focal_loss_is_weighted_cross_entropy_at_gamma_zero():
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(50, generator=g), (torch.rand(50, generator=g) > 0.7).double().float()
    ce = torch.nn.functional.binary_cross_entropy_with_logits(x, y, reduction="none")
    assert torch.allclose(focal_loss(x, y, alpha=-1, gamma=0.0), ce)
    assert torch.allclose(focal_loss(x, y, alpha=0.25, gamma=0.0), ce * (0.25 * y + 0.75 * (1 - y)))


def test_focal_loss_down_weights_easy_anchors_and_stays_finite():
    """Well-classified anchors cost far less than under cross-entropy; a logit of 100 gives no inf or NaN."""
    easy = torch.tensor([-6.0])  # a confident, right negative
    ce = torch.nn.functional.binary_cross_entropy_with_logits(easy, torch.zeros(1))
    assert focal_loss(easy, torch.zeros(1), alpha=-1) < 1e-4 * ce
    big = focal_loss(torch.tensor([100.0, -100.0]), torch.tensor([0.0, 1.0]))
    assert torch.isfinite(big).all() and big.min() > 10


def test_focal_loss_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="^logits and targets"):
        focal_loss(torch.zeros(3), torch.zeros(2))
    with pytest.raises(ValueError, match="^targets"):
        focal_loss(torch.zeros(2), torch.tensor([0.0, 2.0]))
    with pytest.raises(ValueError, match="^gamma"):
        focal_loss(torch.zeros(2), torch.zeros(2), gamma=-1.0)
    with pytest.raises(ValueError, match="^alpha"):
        focal_loss(torch.zeros(2), torch.zeros(2), alpha=1.5)
