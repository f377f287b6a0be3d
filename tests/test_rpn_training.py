"""Training the two-stage detector (course_lib.rpn_training): targets, the loss, batches, resume, a tiny overfit."""

import numpy as np
import pytest
import torch

from course_lib.datasets import load
from course_lib.rpn import ROI_WEIGHTS, TwoStageGraspDetector
from course_lib.rpn_training import (ROI_BATCH, RPN_BATCH, RPN_REG_WEIGHT, collate, detector_loss, evaluate_rpn,
                                     lr_factor, make_batches, roi_targets, rpn_targets, split_scenes, train_rpn)


@pytest.fixture(scope="module")
def tiny():
    d = load("tiny")
    return [d[i] for i in range(len(d))]


def _anchors():
    return TwoStageGraspDetector("rgb").anchors((8, 10))


# --------------------------------------------------------------------------- targets


def test_rpn_targets_anchor_on_a_grasp_is_positive_with_zero_offsets():
    """A ground truth equal to anchor 1000 matches it exactly: positive, target deltas 0."""
    anchors = _anchors()
    gt = anchors[1000:1001].clone()
    labels, targets = rpn_targets(anchors, gt, np.random.default_rng(0))
    assert labels[1000] == 1
    assert torch.allclose(targets[1000], torch.zeros(5), atol=1e-6)
    assert int((labels >= 0).sum()) <= RPN_BATCH and int((labels == 1).sum()) <= RPN_BATCH // 2
    assert torch.all(targets[labels != 1] == 0)


def test_rpn_targets_without_grasps_are_all_negative_samples():
    labels, targets = rpn_targets(_anchors(), torch.zeros((0, 5)), np.random.default_rng(0))
    assert int((labels == 0).sum()) == RPN_BATCH and int((labels == 1).sum()) == 0
    assert not targets.any()


def test_roi_targets_sampling_and_coding():
    """The gts among the candidates are positives with zero offsets; a shifted copy has the offsets
    of ROI_WEIGHTS: a 1 px shift in x of a w = 10 RoI is 10 * 1 / 10 = 1."""
    gts = torch.tensor([[50.0, 40.0, 12.0, 8.0, 0.3]])
    shifted = torch.tensor([[49.0, 40.0, 10.0, 8.0, 0.3]])
    far = torch.stack([torch.tensor([x, 10.0, 12.0, 8.0, 0.0]) for x in np.linspace(100, 300, 200)]).float()
    rois, labels, targets = roi_targets(torch.cat([gts, shifted, far]), gts, np.random.default_rng(0))
    assert len(rois) == ROI_BATCH and int(labels.sum()) == 2 and set(labels.tolist()) <= {0, 1}
    pos = labels == 1
    by_w = {round(float(r[2])): t for r, t in zip(rois[pos], targets[pos])}
    assert torch.allclose(by_w[12], torch.zeros(5), atol=1e-6)
    expected = torch.tensor([ROI_WEIGHTS[0] * 1 / 10, 0.0, ROI_WEIGHTS[2] * np.log(12 / 10), 0.0, 0.0])
    assert torch.allclose(by_w[10], expected.float(), atol=1e-5)
    assert torch.all(targets[~pos] == 0)


def test_roi_positives_capped_at_a_quarter():
    gts = torch.tensor([[50.0, 40.0, 12.0, 8.0, 0.3]])
    rois = torch.cat([gts.repeat(100, 1), torch.tensor([[200.0, 10.0, 12.0, 8.0, 0.0]]).repeat(100, 1)])
    _, labels, _ = roi_targets(rois, gts, np.random.default_rng(1))
    assert int(labels.sum()) == ROI_BATCH // 4 and len(labels) == ROI_BATCH


# --------------------------------------------------------------------------- loss and batches


def test_detector_loss_parts_and_gradient(tiny):
    det = TwoStageGraspDetector("rgd")
    batch = collate(tiny[:2], "rgd", np.random.default_rng(0))
    out = detector_loss(det, batch)
    assert set(out) == {"loss", "rpn_cls", "rpn_reg", "roi_cls", "roi_reg"}
    assert torch.isfinite(out["loss"]) and torch.allclose(
        out["loss"], out["rpn_cls"] + RPN_REG_WEIGHT * out["rpn_reg"] + out["roi_cls"] + out["roi_reg"])
    out["loss"].backward()
    for name in ("rpn_head.cls.weight", "box_head.cls.weight", "streams.0.body.stem.0.weight"):
        p = dict(det.named_parameters()).get(name)
        if p is not None:
            assert p.grad is not None and p.grad.abs().sum() > 0, name
    again = detector_loss(det, batch)  # the batch's seeds fix the sampling
    assert torch.allclose(again["loss"], out["loss"])


def test_make_batches_is_seeded(tiny):
    data = make_batches(tiny[:5], "rgb", batch_size=2, augment=True)
    a = list(data(0, np.random.default_rng([0, 0])))
    b = list(data(0, np.random.default_rng([0, 0])))
    c = list(data(0, np.random.default_rng([0, 1])))
    assert len(a) == 3 and [x[0].shape[0] for x in a] == [2, 2, 1]
    assert all(torch.equal(x[0], y[0]) for x, y in zip(a, b))
    assert not all(torch.equal(x[0], y[0]) for x, y in zip(a, c))


def test_lr_factor():
    f = [lr_factor(e, 6) for e in range(6)]
    assert f[0] == pytest.approx(1 / 3) and f[1] == pytest.approx(1.0) and f[-1] == pytest.approx(0.05)
    assert all(a >= b for a, b in zip(f[1:], f[2:]))


def test_split_scenes():
    s = split_scenes(100, seed=3)
    assert [len(s[k]) for k in ("train", "val", "test")] == [72, 8, 20]
    assert len(np.unique(np.concatenate(list(s.values())))) == 100
    np.testing.assert_array_equal(split_scenes(100, seed=3)["val"], s["val"])
    assert len(split_scenes(10, val_fraction=0)["val"]) == 0
    with pytest.raises(ValueError, match="val_fraction"):
        split_scenes(10, val_fraction=1.5)


@pytest.mark.parametrize("kwargs, name", [({"modality": "rgba"}, "modality"), ({"epochs": 0}, "epochs"),
                                          ({"batch_size": 0}, "batch_size"), ({"lr": -1.0}, "lr"),
                                          ({"augment": "yes"}, "augment"), ({"seed": -2}, "seed")])
def test_train_rpn_bad_arguments(tiny, kwargs, name):
    with pytest.raises(ValueError, match=name):
        train_rpn(tiny[:1], **{"modality": "rgb", **kwargs}, progress=False, log=None)
    with pytest.raises(ValueError, match="samples"):
        train_rpn([], "rgb", progress=False, log=None)


# --------------------------------------------------------------------------- the loop


def test_resume_gives_the_uninterrupted_weights(tmp_path, tiny):
    two = tiny[:2]
    kw = dict(modality="depth", batch_size=2, progress=False, log=None)
    full = train_rpn(two, epochs=2, **kw)
    ckpt = tmp_path / "train.ckpt"
    train_rpn(two, epochs=2, checkpoint=ckpt, callbacks=[lambda epoch, hist, model: epoch == 0], **kw)  # stopped
    resumed = train_rpn(two, epochs=2, checkpoint=ckpt, resume=True, **kw)
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        assert torch.equal(a, b), k
    assert resumed.info["epochs"] == 2 and len(resumed.info["history"]["loss"]) == 2
    mid = TwoStageGraspDetector.from_checkpoint(ckpt)  # the training checkpoint loads as a detector
    assert mid.modality == "depth" and mid.info["training_checkpoint"]


def test_tiny_overfit_reaches_high_top1(tiny):
    """4 tiny scenes, no augmentation, a fixed seeded budget: the trained detector's top-1 is right on
    (nearly) all of them, where the untrained one is not."""
    four = [s for s in tiny if len(s["grasps"])][:4]
    untrained = evaluate_rpn(TwoStageGraspDetector("rgb"), four)["accuracy"]
    det = train_rpn(four, "rgb", epochs=40, batch_size=4, lr=2e-3, augment=False, crop=False, progress=False,
                    log=None)
    r = evaluate_rpn(det, four)
    assert untrained <= 0.25
    assert r["accuracy"] >= 0.75, r["per_image"]
    assert det.info["history"]["loss"][-1] < 0.7 * det.info["history"]["loss"][0]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU (training never does; --device cuda is optional)")
def test_train_and_predict_on_cuda(tiny, tmp_path):
    det = train_rpn(tiny[:2], "rgbd", epochs=1, batch_size=2, device="cuda", progress=False, log=None)
    assert det.device.type == "cuda"
    p = det.predict(tiny[0])
    assert p.shape[1] == 6 and np.all(np.diff(p[:, 5]) <= 0)
    back = TwoStageGraspDetector.from_checkpoint(det.save(tmp_path / "gpu.pt"))  # loads on the CPU
    for (k, a), b in zip(det.state_dict().items(), back.state_dict().values()):
        assert torch.equal(a.cpu(), b), k
    assert back.predict(tiny[0]).shape[1] == 6
