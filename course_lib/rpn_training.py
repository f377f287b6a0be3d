"""Training the two-stage grasp detector (:mod:`course_lib.rpn`): targets, the loss of eq. (1), batches, the loop.

Jiang et al. 2021 train both stages with Faster R-CNN's multi-task loss,
eq. (1)::

    L = 1/N_cls sum_i L_cls(p_i, p_i*) + lambda 1/N_reg sum_i p_i* L_reg(t_i, t_i*)

(binary cross-entropy on the grasp score, smooth-L1 on the five offsets of
eq. (4)-(5), only for positives; ``course_lib.detection.losses.detection_loss``
holds the normalisation), once for the RPN and once for the second stage,
summed: lambda = 1 for the second stage, ``RPN_REG_WEIGHT`` = 0.25 for the
RPN (ours; see its comment).  The targets, per image:

* **RPN** (:func:`rpn_targets`): ``assign_targets`` on the oriented anchors
  (``RPN_MATCH``, ``course_lib.detection.matching``: positive at rotated
  IoU > 0.4 with the angle within 15 deg of a ground truth, plus each
  ground truth's best anchors; negative when no ground truth reaches IoU
  0.3 within 30 deg; the issue's example is IoU > 0.5, we take 0.4 because
  a 12 x 8 px grasp between two stride-8 anchor centres seldom reaches 0.5
  with any anchor), then ``sample_labels``: 256 anchors, at most half
  positive (Faster R-CNN's), plus the 128 negatives the RPN scores highest
  (ours: online hard negatives).  Offsets relative to the anchors, weights 1
  (eq. (4)-(5) as printed).
* **Second stage** (:func:`roi_targets`): the RoIs are the RPN's proposals
  (``pre_nms_train``/``post_nms_train``, computed without gradient), plus
  the ground-truth rectangles (Faster R-CNN's habit, so the head sees
  positives from the first step) and, ours, the sample's labelled negative
  grasps (``neg_grasps``: too wide, off the object, wrong angle), so the
  head learns the near misses the metric refuses.  A RoI is positive when
  its IoU with a ground truth is > 0.5 at an angle within 15 deg, negative
  when no ground truth reaches IoU 0.4 within 30 deg (the rest are ignored:
  ours); 128 are sampled per image, up to a quarter positive (Faster
  R-CNN's fraction).  Offsets relative to the RoIs with ``rpn.ROI_WEIGHTS``
  (10, 10, 5, 5, 10).

:func:`train_rpn` runs this through ``course_lib.train.fit``: the samples
are loaded once, and each epoch visits them in a seeded order, every one
augmented (``course_lib.datasets.augment.augment``: flips, rotations, colour
jitter, camera effects; the paper expands its data 8x offline, we draw a
fresh version every epoch) and cut to a 132 x 178 crop around the objects
(ours, for CPU time: :func:`collate`), in batches of ``batch_size``.  AdamW;
``fit`` sets the rate per epoch, so the first epoch runs at a third of it
(a warm-up) and a cosine takes it down to 5 % by the last (ours,
:func:`lr_factor`).  The default length is a budget of crops
(:func:`default_epochs`).  :func:`evaluate_rpn` gives the rectangle-metric
accuracy.

>>> from course_lib.datasets import load
>>> det = train_rpn([load('tiny')[i] for i in range(2)], 'rgb', epochs=1, batch_size=2, progress=False, log=None)
>>> det.info['epochs'], det.predict(load('tiny')[0]).shape[1]
(1, 6)
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch

from course_lib.checks import check_choice, check_float, check_int, check_sample, check_seed
from course_lib.detection.anchors import SCALES
from course_lib.detection.coding import encode
from course_lib.detection.losses import detection_loss
from course_lib.detection.matching import assign_targets
from course_lib.detection.sampling import sample_labels
from course_lib.rpn import MODALITIES, ROI_WEIGHTS, TwoStageGraspDetector, model_input

__all__ = ["TRAIN_DEFAULTS", "DEFAULT_CROPS", "default_epochs", "split_scenes", "lr_factor", "rpn_targets",
           "roi_targets", "detector_loss", "make_batches", "collate", "crop_window", "train_rpn", "evaluate_rpn",
           "predict_all"]

#: The targets' numbers (see the module docstring).
RPN_MATCH = {"pos_iou": 0.4, "neg_iou": 0.3, "angle_gate_deg": 15.0, "neg_angle_deg": 30.0, "best_per_gt": True}
ROI_MATCH = {"pos_iou": 0.5, "neg_iou": 0.4, "angle_gate_deg": 15.0, "neg_angle_deg": 30.0, "best_per_gt": False}
RPN_BATCH, RPN_POSITIVE_FRACTION = 256, 0.5
#: lambda of eq. (1) for the RPN (ours, 0.25; the paper writes 1): with the regression averaged per positive
#: (``detection_loss``), Faster R-CNN's lambda = 10 over ~2400 anchor locations is about 0.1-0.3 per positive, and
#: our along-the-object offsets are ambiguous (grasps repeat along an object), so at 1 their noise dominates the
#: shared features and the RPN learns the angle slowly (held-out top-1 after 260 steps: 8 % at 1, 21 % at 0.25).
RPN_REG_WEIGHT = 0.25
RPN_HARD_NEGATIVES = 128  # the negatives the RPN scores highest, added to the sample (ours)
ROI_BATCH, ROI_POSITIVE_FRACTION = 128, 0.25
CROP_FOCUS = 0.8  # share of training crops centred near a grasp (ours)

#: train_rpn's defaults: what the shipped checkpoints were trained with.
TRAIN_DEFAULTS = {"crop": (132, 178), "batch_size": 4, "lr": 2e-3, "weight_decay": 1e-4, "grad_clip": 10.0}
#: Training crops seen by default, by modality: about 23 minutes of one CPU core at the measured 0.06 s
#: (one stream) and 0.083 s (rgbd's two) per crop; ``epochs=None`` is this over the number of scenes.
DEFAULT_CROPS = {"rgb": 23000, "depth": 23000, "rgd": 23000, "rgbd": 17000}
MAX_DEFAULT_EPOCHS = 60


def default_epochs(modality: str, n_scenes: int) -> int:
    """``train_rpn``'s epochs when none are given: ``DEFAULT_CROPS[modality] / n_scenes``, within [1, 60].

    >>> default_epochs('rgb', 1000), default_epochs('rgbd', 1000), default_epochs('rgb', 32)
    (23, 17, 60)
    """
    return int(np.clip(round(DEFAULT_CROPS[check_choice(modality, "modality", MODALITIES)] / max(1, n_scenes)), 1,
                       MAX_DEFAULT_EPOCHS))


# --------------------------------------------------------------------------
# targets and the loss of eq. (1)
# --------------------------------------------------------------------------


def rpn_targets(anchors: torch.Tensor, gts: torch.Tensor, rng, logits: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """RPN labels and offsets of one image.

    anchors (N, 5), gts (M, 5) image pixels / radians (M may be 0).  rng: a
    numpy Generator for the sampling.  logits: the image's current RPN
    logits (N,), for the hard negatives.  Returns (labels (N,) int64 in {1,
    0, -1}: 256 sampled at most half positive (Faster R-CNN's), plus the
    ``RPN_HARD_NEGATIVES`` negatives the RPN now scores highest (ours,
    online hard example mining: the top-1 grasp is the best of some 35 000
    anchors, and a random 256 seldom holds the few that outscore the
    grasps), the rest -1; target deltas (N, 5), eq. (4)-(5), zero where not
    positive).
    """
    labels, matched, _ = assign_targets(anchors, gts, **RPN_MATCH)
    labels = torch.as_tensor(labels, device=anchors.device)
    negative = labels == 0
    labels = sample_labels(labels, batch_size=RPN_BATCH, positive_fraction=RPN_POSITIVE_FRACTION, rng=rng)
    if logits is not None and RPN_HARD_NEGATIVES:
        hard = torch.where(negative, logits.detach(), torch.full_like(logits, -math.inf))
        top = hard.topk(min(RPN_HARD_NEGATIVES, int(negative.sum()))).indices
        labels[top] = 0
    targets = torch.zeros((len(anchors), 5), dtype=anchors.dtype, device=anchors.device)
    pos = torch.nonzero(labels == 1).flatten()
    if len(pos):
        m = torch.as_tensor(matched, device=anchors.device)[pos]
        targets[pos] = encode(gts[m], anchors[pos])  # eq. (4)-(5): v_x = (x - x_a) / w_a, ..., v_theta wrapped
    return labels, targets


def roi_targets(rois: torch.Tensor, gts: torch.Tensor, rng) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Second-stage RoIs, labels and offsets of one image.

    rois (K, 5): candidates (proposals, ground truths, labelled negatives);
    gts (M, 5).  Returns (rois (S, 5), labels (S,) in {1, 0}, target deltas
    (S, 5) coded with ``ROI_WEIGHTS``) for the S <= 64 sampled RoIs (up to a
    quarter positive).
    """
    labels, matched, _ = assign_targets(rois, gts, **ROI_MATCH)
    labels = torch.as_tensor(labels, device=rois.device)
    labels = sample_labels(labels, batch_size=ROI_BATCH, positive_fraction=ROI_POSITIVE_FRACTION, rng=rng)
    keep = torch.nonzero(labels >= 0).flatten()
    rois, labels = rois[keep], labels[keep]
    targets = torch.zeros((len(keep), 5), dtype=rois.dtype, device=rois.device)
    pos = torch.nonzero(labels == 1).flatten()
    if len(pos):
        m = torch.as_tensor(matched, device=rois.device)[keep][pos]
        targets[pos] = encode(gts[m], rois[pos], weights=ROI_WEIGHTS)  # eq. (4)-(5) on the RoIs, weighted
    return rois, labels, targets


def detector_loss(model: TwoStageGraspDetector, batch) -> dict:
    """Eq. (1) for both stages on one batch: a dict 'loss' (the sum) and its four parts.

    batch: ``(images (B, C, H, W), gts (list of B (M_b, 5) tensors), negs
    (list of B (K_b, 5) labelled negative grasps), seeds (B,) int64)``, as
    :func:`make_batches` yields.  seeds drive each image's sampling, so a
    batch gives the same loss every time.
    """
    images, gts, negs, seeds = batch
    s = model.settings
    maps, logits, deltas = model.run(images)
    anchors = model.anchors(maps["p3"].shape[-2:])
    rngs = [np.random.default_rng(int(v)) for v in seeds]
    labels, targets = zip(*[rpn_targets(anchors, g, r, lo) for g, r, lo in zip(gts, rngs, logits)])
    # eq. (1) for the RPN: BCE over the sampled anchors + lambda * smooth L1 over the positives
    rpn = detection_loss(logits.reshape(-1), deltas.reshape(-1, 5), torch.cat(labels), torch.cat(targets),
                         reg_weight=RPN_REG_WEIGHT)
    props = model.propose(logits.detach(), deltas.detach(), anchors, images.shape[-2:], s["pre_nms_train"],
                          s["post_nms_train"])
    rois, roi_labels, roi_tgts = [], [], []
    for (boxes, _), g, n, r in zip(props, gts, negs, rngs):
        g = g.to(boxes.dtype)
        cand = torch.cat([boxes, g, n.to(boxes.dtype)])
        ro, la, tg = roi_targets(cand, g, r)
        rois.append(ro), roi_labels.append(la), roi_tgts.append(tg)
    cls, reg = model.second_stage(maps, rois)
    roi = detection_loss(cls, reg, torch.cat(roi_labels), torch.cat(roi_tgts))  # eq. (1) for the second stage
    return {"loss": rpn["total"] + roi["total"], "rpn_cls": rpn["cls"], "rpn_reg": rpn["reg"], "roi_cls": roi["cls"],
            "roi_reg": roi["reg"]}


# --------------------------------------------------------------------------
# batches
# --------------------------------------------------------------------------


class _Epoch:
    """One epoch's batches (an iterable with a length, for the progress bar)."""

    def __init__(self, samples, order, modality, batch_size, augment_fn, crop, rng):
        self.samples, self.order, self.modality = samples, order, modality
        self.batch_size, self.augment_fn, self.crop, self.rng = batch_size, augment_fn, crop, rng

    def __len__(self):
        return -(-len(self.order) // self.batch_size)

    def __iter__(self):
        for start in range(0, len(self.order), self.batch_size):
            chosen = [self.samples[int(i)] for i in self.order[start:start + self.batch_size]]
            if self.augment_fn is not None:
                chosen = [self.augment_fn(s, self.rng) for s in chosen]
            yield collate(chosen, self.modality, self.rng, crop=self.crop)


def crop_window(shape, size, grasps, rng, focus: float = CROP_FOCUS) -> tuple[int, int]:
    """The top-left corner (y0, x0) of a training crop of ``size`` (h, w) in an image of ``shape`` (H, W).

    With probability ``focus`` the crop is centred near a random ground-truth grasp (its centre
    moved by up to a third of the crop), else anywhere; always inside the image (ours: most of a
    scene is table, and a crop around the objects spends the step on the grasps).
    """
    H, W = shape
    h, w = min(size[0], H), min(size[1], W)
    if len(grasps) and rng.random() < focus:
        cx, cy = np.asarray(grasps, float)[rng.integers(len(grasps)), :2] + rng.uniform(-1 / 3, 1 / 3, 2) * (w, h)
    else:
        cx, cy = rng.uniform(0, W), rng.uniform(0, H)
    x0 = int(np.clip(round(cx - w / 2), 0, W - w))
    y0 = int(np.clip(round(cy - h / 2), 0, H - h))
    return y0, x0


def _shift(g: np.ndarray, y0: int, x0: int, h: int, w: int) -> np.ndarray:
    """Rectangles moved into a crop at (y0, x0) of size (h, w); those whose centre falls outside dropped."""
    g = np.asarray(g, np.float32).reshape(-1, 5).copy()
    g[:, 0] -= x0
    g[:, 1] -= y0
    inside = (g[:, 0] >= 0) & (g[:, 0] < w) & (g[:, 1] >= 0) & (g[:, 1] < h)
    return g[inside]


def collate(samples: list, modality: str, rng, crop=None) -> tuple:
    """A training batch: ``(images (B, C, h, w), gts, negs, seeds)`` for :func:`detector_loss`.

    samples: sample dicts of one image size.  crop: None (whole images) or (h, w): each input is
    :func:`model_input` of the whole image (so the depth normalisation is the scene's), then cut to
    the window of :func:`crop_window`; the rectangles move with it.  gts, negs: lists of (M, 5)
    float32 tensors (positives, labelled negatives); seeds: (B,) int64 for the target sampling.
    """
    shapes = {np.asarray(s["rgb"] if "rgb" in s else s["depth"]).shape[:2] for s in samples}
    if len(shapes) != 1:
        raise ValueError(f"samples: a batch needs images of one size, got {sorted(shapes)}")
    (H, W), = shapes
    images, gts, negs = [], [], []
    for s in samples:
        x = model_input(s, modality)
        g = np.asarray(s.get("grasps", np.zeros((0, 5))), np.float32).reshape(-1, 5)
        n = np.asarray(s.get("neg_grasps", np.zeros((0, 5))), np.float32).reshape(-1, 5)
        if crop:
            h, w = min(crop[0], H), min(crop[1], W)
            y0, x0 = crop_window((H, W), (h, w), g, rng)
            x = x[:, y0:y0 + h, x0:x0 + w]
            g, n = _shift(g, y0, x0, h, w), _shift(n, y0, x0, h, w)
        images.append(x)
        gts.append(torch.from_numpy(g))
        negs.append(torch.from_numpy(n))
    seeds = torch.as_tensor(rng.integers(0, 2**62, size=len(samples)), dtype=torch.int64)
    return torch.stack(images), gts, negs, seeds


def make_batches(samples: list, modality: str, batch_size: int, augment: bool = True, crop=None):
    """The ``data(epoch, rng)`` callable :func:`course_lib.train.fit` reads.

    Each epoch: every sample once, in the order ``rng.permutation``, each
    augmented with ``rng`` (when ``augment``) and cut to ``crop`` (see
    :func:`collate`), in batches of ``batch_size`` (the last may be smaller).
    """
    augment_fn = None
    if augment:
        from course_lib.datasets.augment import augment as _augment

        options = augment if isinstance(augment, dict) else {}
        augment_fn = lambda s, rng: _augment(s, rng, **options)  # noqa: E731

    def data(epoch, rng):
        return _Epoch(samples, rng.permutation(len(samples)), modality, batch_size, augment_fn, crop, rng)

    return data


def _preload(samples, name: str) -> list:
    """The samples as a list of dicts (loaded once; the keys training reads)."""
    if isinstance(samples, dict) or isinstance(samples, (str, bytes)):
        raise ValueError(f"{name}: expected a dataset or a list of sample dicts, got {type(samples).__name__}")
    keep = ("rgb", "depth", "K", "grasps", "neg_grasps", "objects", "meta")
    out = []
    for i in range(len(samples)):
        s = check_sample(samples[i], f"{name}[{i}]")
        out.append({k: s[k] for k in keep if k in s})
    if not out:
        raise ValueError(f"{name}: no samples to train on")
    return out


# --------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------


def lr_factor(epoch: int, epochs: int) -> float:
    """The learning-rate factor of an epoch: 1/3 in the first (warm-up), then cosine from 1 down to 0.05 (ours)."""
    if epochs <= 1:
        return 1.0
    if epoch == 0:
        return 1.0 / 3.0
    t = (epoch - 1) / max(1, epochs - 2)
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, t)))


def train_rpn(samples, modality: str = "rgbd", *, val_samples=None, epochs: int | None = None,
              batch_size: int | None = None, lr: float | None = None, seed: int = 0,
              augment: bool = True, checkpoint=None, resume: bool = False, overwrite: bool = False,
              progress: bool = True, device="cpu", scales=SCALES, config: str = "course", backbone: str = "resnet",
              log=print, history_out=None, data_name: str | None = None, callbacks=None,
              crop=None) -> TwoStageGraspDetector:
    """Train a :class:`~course_lib.rpn.TwoStageGraspDetector` on samples with grasp labels.

    samples: a dataset or a list of sample dicts (rgb, depth, K, grasps;
    neg_grasps and objects used where present), all of one image size.
    modality, scales, config, backbone: the detector's.  val_samples:
    optional held-out samples: their top-1 accuracy after every epoch goes
    into the history (``val['top1']``) and ``info['val_top1']``.
    epochs, batch_size, lr: None picks ``TRAIN_DEFAULTS`` (epochs:
    :func:`default_epochs`, about 23 minutes on one core).  AdamW (weight decay 1e-4), lr scaled by
    :func:`lr_factor` per epoch, gradients clipped at norm 10.  seed: the
    network's initial weights, every epoch's order, augmentation and target
    sampling (``fit``'s ``(seed, epoch)`` generator); printed through ``log``.
    augment: ``datasets.augment.augment`` on every sample of every epoch.
    crop: training crops (h, w) cut from the augmented scenes (:func:`collate`;
    None: ``TRAIN_DEFAULTS['crop']``, False: whole images).  The detector
    is fully convolutional and predicts on whole images; a crop around the
    objects costs a quarter of a whole image's step (ours, for CPU time).
    The default (132, 178) leaves the same part-filled last row and column
    of stride-8 cells as a 260 x 346 image (4 and 2 px), so the network
    meets its image border in training as it does when it predicts.
    checkpoint: ``fit``'s training checkpoint (model, optimiser, history: for
    ``resume``; larger than the shipped file, which ``detector.save(path)``
    writes).  resume, overwrite: as ``fit``'s.  progress: tqdm bars.
    device: 'cpu' or 'cuda' (never needed).  log: a callable taking a str
    (None: quiet).  history_out: a dict that receives ``History.to_dict()``.
    data_name: recorded in ``info['data']``.  callbacks: ``fit``'s
    ``cb(epoch, history, model)`` after every epoch (True stops training;
    e.g. a live loss plot).

    Returns the detector in eval mode with its weights rounded to float16
    (what ``save`` stores), ``info``: modality, seed, epochs, batch_size, lr,
    data, n_train, seconds, seconds_per_image, scales, history (loss curve
    and parts per epoch) and val_top1 where measured.  Raises ValueError
    naming the argument for bad input.
    """
    check_choice(modality, "modality", MODALITIES)
    train = _preload(samples, "samples")
    epochs = check_int(default_epochs(modality, len(train)) if epochs is None else epochs, "epochs", low=1)
    batch_size = check_int(TRAIN_DEFAULTS["batch_size"] if batch_size is None else batch_size, "batch_size", low=1)
    lr = check_float(TRAIN_DEFAULTS["lr"] if lr is None else lr, "lr", low=1e-12)
    seed = check_seed(seed)
    if not isinstance(augment, (bool, dict)):
        raise ValueError(f"augment: expected True, False or a dict of augment() options, got {augment!r}")
    crop = _check_crop(TRAIN_DEFAULTS["crop"] if crop is None else crop)
    say = log or (lambda msg: None)
    val = _preload(val_samples, "val_samples") if val_samples is not None else None
    det = TwoStageGraspDetector(modality, config=config, backbone=backbone, scales=scales, seed=seed)
    try:
        det = det.to(torch.device(device))
    except (RuntimeError, AssertionError, TypeError) as err:
        raise ValueError(f"device: cannot use {device!r} ({err})") from None
    say(f"train rpn: modality {modality}, {len(train)} scenes, {epochs} epochs of batch {batch_size}, lr {lr:g}, "
        f"seed {seed}, augment {augment}, crop {crop or 'none'}, device {device}")

    from course_lib.train import FitConfig, fit

    cfg = FitConfig(epochs=epochs, optimizer="adamw", lr=lr, batch_size=batch_size, seed=seed,
                    optimizer_kwargs={"weight_decay": TRAIN_DEFAULTS["weight_decay"]},
                    lr_schedule=lambda e: lr_factor(e, epochs), grad_clip=TRAIN_DEFAULTS["grad_clip"],
                    log_every=5, progress=progress, desc=f"rpn {modality}")
    metric_fn = None
    if val is not None:
        metric_fn = lambda m, _: {"top1": evaluate_rpn(m, val)["accuracy"]}  # noqa: E731
    extra = {"arch": det.arch(), "settings": dict(det.settings), "modality": modality}
    start_epoch = _checkpoint_epoch(checkpoint) if resume else 0
    t0, c0 = time.perf_counter(), time.process_time()
    hist = fit(det, detector_loss, make_batches(train, modality, batch_size, augment, crop), cfg, checkpoint=checkpoint,
               resume=resume, overwrite=overwrite, extra=extra,
               val_data=(lambda e, r: iter(())) if val is not None else None, metric_fn=metric_fn,
               callbacks=callbacks)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    h = hist.to_dict()
    if history_out is not None:
        history_out.update(h)
    det.info.update({
        "modality": modality, "seed": seed, "epochs": hist.epochs, "batch_size": batch_size, "lr": lr,
        "augment": augment, "crop": list(crop) if crop else None, "data": data_name or "", "n_train": len(train),
        "seconds": round(seconds, 1),
        "seconds_per_image": round(sum(h["seconds"]) / max(1, hist.epochs * len(train)), 4),
        "cpu_seconds_per_image": round(cpu / max(1, (hist.epochs - start_epoch) * len(train)), 4),
        "input_shape": list(_input_shape(train)), "K": np.mean([np.asarray(s["K"], float) for s in train], 0).tolist(),
        "scales": list(det.scales), "config": config, "backbone": backbone, "history": h,
        "torch_threads": torch.get_num_threads(),
    })
    if "top1" in h["val"]:
        det.info["val_top1"] = h["val"]["top1"][-1]
    say(f"train rpn: done in {seconds:.0f} s; last epoch loss {h['loss'][-1]:.4f}"
        + (f", val top-1 {100 * det.info['val_top1']:.1f} %" if "val_top1" in det.info else ""))
    det.round_weights()
    return det.eval()


def _check_crop(crop):
    """False or a pair of ints >= 32 (h, w)."""
    if crop is False:
        return False
    if isinstance(crop, (str, bytes, bool)) or not hasattr(crop, "__len__") or len(crop) != 2:
        raise ValueError(f"crop: expected (h, w), None or False, got {crop!r}")
    return tuple(check_int(v, "crop", low=32) for v in crop)


def _checkpoint_epoch(checkpoint) -> int:
    """Completed epochs in an existing training checkpoint (0 when there is none)."""
    from pathlib import Path

    from course_lib.train import load_checkpoint

    if checkpoint is None or not Path(checkpoint).exists():
        return 0
    return int(load_checkpoint(checkpoint)["epoch"])


def _input_shape(samples) -> tuple[int, int]:
    """The most common (H, W) of the samples' images."""
    shapes = [tuple(np.asarray(s["rgb"] if "rgb" in s else s["depth"]).shape[:2]) for s in samples]
    values, counts = np.unique(np.array(shapes), axis=0, return_counts=True)
    return tuple(int(v) for v in values[int(np.argmax(counts))])


def split_scenes(samples_or_n, seed: int = 0, ratio: float = 0.8, val_fraction: float = 0.1) -> dict:
    """The one image-wise split ``train rpn``, ``evaluate --model rpn_*`` and the benchmark share.

    samples_or_n: a count n or a sequence (its length is used).  The test
    side is ``splits.image_wise(n, ratio, seed)``'s; the validation side is
    cut from the train side by ``splits.image_wise(train, 1 - val_fraction,
    default_rng([seed, 1]))`` (none when val_fraction is 0).  Returns
    ``{'train', 'val', 'test'}``, sorted int64 positions.

    >>> s = split_scenes(100)
    >>> [len(s[k]) for k in ('train', 'val', 'test')]
    [72, 8, 20]
    """
    from course_lib.datasets import splits

    n = samples_or_n if isinstance(samples_or_n, (int, np.integer)) and not isinstance(samples_or_n, bool) \
        else len(samples_or_n)
    n = check_int(n, "samples_or_n", low=2)
    val_fraction = check_float(val_fraction, "val_fraction", low=0.0, high=0.9)
    train, test = splits.image_wise(n, ratio, seed=check_seed(seed))
    if val_fraction == 0:
        return {"train": train, "val": np.zeros(0, np.int64), "test": test}
    tr, va = splits.image_wise(train, ratio=1.0 - val_fraction, seed=np.random.default_rng([seed, 1]))
    return {"train": np.sort(tr).astype(np.int64), "val": np.sort(va).astype(np.int64), "test": test}


# --------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------


def predict_all(detector: TwoStageGraspDetector, samples, progress: bool = False) -> list:
    """``detector.predict`` on every sample: a list of (N, 6) arrays."""
    from tqdm.auto import tqdm

    return [detector.predict(samples[i]) for i in tqdm(range(len(samples)), disable=not progress, desc="predict")]


def evaluate_rpn(detector: TwoStageGraspDetector, samples, top_k: int = 1, progress: bool = False,
                 only_positive: bool = True) -> dict:
    """Rectangle-metric accuracy of the detector (``course_lib.metrics.evaluate``) over samples.

    only_positive: count only the scenes with at least one positive grasp
    (as ``python -m course_lib evaluate`` does).  Returns evaluate's dict plus
    ``'predictions'`` (the list of (N, 6) arrays) and ``'indices'`` (the samples scored).
    """
    from course_lib.metrics import evaluate

    idx = [i for i in range(len(samples)) if not only_positive or len(samples[i].get("grasps", ())) > 0]
    if not idx:
        raise ValueError("samples: no scene with a positive grasp to evaluate")
    chosen = [samples[i] for i in idx]
    preds = predict_all(detector, chosen, progress)
    out = evaluate(preds, chosen, top_k=top_k)
    out["predictions"], out["indices"] = preds, idx
    return out
