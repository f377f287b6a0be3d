"""The oriented-anchor two-stage grasp detector of Jiang et al. 2021, stage by stage.

Jiang et al. ("manipulator grabbing position detection with information
fusion of color image and depth image using deep learning", 2021) detect
grasp rectangles as Faster R-CNN detects boxes, with anchors that also have
an angle.  :class:`TwoStageGraspDetector` is that detector, in the order an
image goes through it:

1. **Input** (:func:`model_input`): one of four modalities: ``'rgb'`` (3
   channels), ``'depth'`` (1), ``'rgd'`` (the B channel replaced by the depth
   normalised to 0-255, :func:`depth_to_255`) and ``'rgbd'`` (RGB, and the
   normalised depth repeated as 3 channels, in two parallel streams).
2. **Backbone + FPN** (``course_lib.backbones``): a ResNet (``config='course'``
   a narrow ResNet-18-like net that trains on a CPU, ``'paper'`` ResNet-50;
   ``backbone='vgg16'`` the paper's other option) and a feature pyramid of
   which the detector reads ``p3``, stride 8: our grasp rectangles are
   small (median 12 x 8 px at 260 x 346), so the coarser levels would put
   several grasps in one cell.  ``'rgbd'``: one backbone + FPN per stream,
   their ``p3`` maps concatenated and fused by a 1 x 1 convolution (+ ReLU)
   before the heads (the paper fuses the two streams' features; where
   exactly is ours).
3. **RPN head**: a 3 x 3 convolution, then per anchor one grasp logit and
   five box deltas (eq. (4)-(5): ``course_lib.detection.coding``) for the
   ``len(scales) * len(ratios) * len(angles)`` oriented anchors at each
   cell (``course_lib.detection.anchors``: the paper's six angles, scales
   (4, 8, 16, 32) of a 1.5 px base).
4. **Proposals** (:meth:`TwoStageGraspDetector.propose`): the deltas decoded
   onto the anchors, the best ``pre_nms`` by RPN score, those centred off
   the image dropped, sides clipped to [2 px, the image diagonal], rotated NMS at IoU
   ``rpn_nms_iou``, the best ``post_nms`` kept.
5. **Rotated ROI align** (``course_lib.detection.roi_align``): each proposal
   cut out of ``p3`` as a 7 x 7 grid that turns with it (columns along the
   opening, rows along the jaw).  Ours: the grid covers the rectangle with
   its sides doubled (``ROI_CONTEXT``), and the same grid is also cut from
   the backbone's stride-4 ``c2`` map and stacked on it, because a 12 x 8 px
   rectangle spans one or two stride-8 cells: on ``p3`` alone a grasp, the
   same rectangle turned by 30 deg and one twice as wide pool nearly the
   same numbers.
6. **Second stage** (:class:`BoxHead`): two fully connected layers, then a
   grasp logit and five deltas relative to the proposal (encoded with the
   Faster R-CNN-like weights ``ROI_WEIGHTS`` = (10, 10, 5, 5, 10): ours,
   the paper names none; they bring the small second-stage offsets to about
   unit size).
7. **Output**: the refined rectangles scored by the second stage's
   probability, rotated NMS at ``final_nms_iou``, best first:
   :meth:`~TwoStageGraspDetector.predict` returns (N, 6)
   ``[x, y, w, h, theta, score]`` (DESIGN), the top-1 grasp is row 0, and
   :func:`best_per_object` gives the paper's output (above 0.7, the best
   rectangle per object).

The loss of eq. (1) (both stages), the targets and the training loop are in
``course_lib.rpn_training`` (``train_rpn``).  A checkpoint
(:meth:`~TwoStageGraspDetector.save`) holds the weights in float16, so the
shipped files stay under 5 MB; it loads with ``torch.load(weights_only=True)``
through ``course_lib.train.read_state``.

>>> det = TwoStageGraspDetector('rgb')
>>> from course_lib.datasets import load
>>> det.predict(load('tiny')[0]).shape[1]
6
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from course_lib.backbones import FPN, VGG16, init_weights, resnet
from course_lib.checks import check_choice, check_float, check_int, check_numbers, check_sample, check_seed
from course_lib.detection.anchors import (ANGLES, BASE_SIZE_PX, RATIOS, SCALES, anchors_per_location, feature_size,
                                          oriented_anchors)
from course_lib.detection.coding import decode, encode
from course_lib.detection.nms import rotated_nms
from course_lib.detection.roi_align import rotated_roi_align
from course_lib.grasp import normalize_angle

__all__ = ["MODALITIES", "CONFIGS", "BACKBONES", "DEFAULT_SETTINGS", "ROI_WEIGHTS", "ROI_CONTEXT", "STRIDE",
           "DEFAULT_CHECKPOINTS", "depth_to_255", "model_input", "TwoStageGraspDetector", "RPNHead", "BoxHead",
           "best_per_object", "oriented_anchors", "encode", "decode", "rotated_roi_align"]

MODALITIES = ("rgb", "depth", "rgd", "rgbd")
BACKBONES = ("resnet", "vgg16")
STRIDE = 8  # the detector works on p3

#: The numbers each ``config`` picks: FPN width, RPN head width, FC width of the second stage, ROI grid side.
CONFIGS = {
    "course": {"fpn_channels": 64, "head_channels": 64, "fc_channels": 128, "roi_size": 7},
    "paper": {"fpn_channels": 256, "head_channels": 256, "fc_channels": 1024, "roi_size": 7},
}

#: The second stage pools a region this many times the rectangle's sides (ours: our rectangles span one or
#: two stride-8 cells, and the grid must see the object's edges around the jaws to tell a grasp from a near miss).
ROI_CONTEXT = 2.0

#: Second-stage box coding weights (x, y, w, h, theta), ours (Faster R-CNN's (10, 10, 5, 5) plus 10 for the angle).
ROI_WEIGHTS = (10.0, 10.0, 5.0, 5.0, 10.0)

#: The proposal and output settings a detector starts from (plain values; saved in checkpoints).
DEFAULT_SETTINGS = {
    "pre_nms_train": 200,  # RPN proposals kept before NMS, in training (rotated NMS is quadratic: ours, for CPU speed)
    "post_nms_train": 100,  # ... and after it
    "pre_nms_test": 400,
    "post_nms_test": 100,
    "rpn_nms_iou": 0.7,  # Faster R-CNN's
    "final_nms_iou": 0.3,  # on the refined rectangles (ours: distinct top-5 rows)
    "top_k": 100,  # rows predict returns at most
    "score": "second_stage",  # the output score: the second stage's probability, or 'both' (ours: sqrt(p_rpn p_2nd))
    "refine_passes": 1,  # second-stage passes at prediction (ours: > 1 re-scores and re-refines its own output)
}
_SCORES = ("second_stage", "both")

#: Where the shipped checkpoints live (``data/checkpoints/rpn_<modality>.pt``).
DEFAULT_CHECKPOINTS = {m: Path(__file__).resolve().parent.parent / "data" / "checkpoints" / f"rpn_{m}.pt"
                       for m in MODALITIES}

_FORMAT = "course_lib.rpn.TwoStageGraspDetector"
_VERSION = 1
_MEAN, _STD = 0.5, 0.25  # inputs: v / 255 mapped to (v / 255 - 0.5) / 0.25, about unit range


# --------------------------------------------------------------------------
# 1. input
# --------------------------------------------------------------------------


def depth_to_255(depth) -> np.ndarray:
    """Depth normalised to 0-255, as the paper's 'rgd' and depth streams read it.

    depth: (H, W) float32 metres, 0.0 for a missing reading.  The valid
    readings' 1st and 99th percentiles map to 0 and 255 (near is dark, far
    bright; values beyond are clipped), so the range follows each scene's
    camera distance: our choice, the paper says only "normalised to
    0-255".  Missing readings are 0.  Returns (H, W) float32 in [0, 255].

    >>> d = np.array([[0.5, 0.6], [0.7, 0.0]], np.float32)
    >>> depth_to_255(d).round(1)
    array([[  0. , 127.5],
           [255. ,   0. ]], dtype=float32)
    """
    from course_lib.checks import check_depth

    d = check_depth(depth, "depth")
    valid = d > 0
    out = np.zeros(d.shape, np.float32)
    if not valid.any():
        return out
    lo, hi = np.percentile(d[valid], (1.0, 99.0))
    scale = 255.0 / max(float(hi - lo), 1e-6)
    out[valid] = np.clip((d[valid] - lo) * scale, 0.0, 255.0)
    return out


def model_input(sample: dict, modality: str) -> torch.Tensor:
    """The network input of one sample: (C, H, W) float32, about unit range.

    sample: a dict with ``rgb`` (H, W, 3) uint8 and/or ``depth`` (H, W)
    float32 metres, as the modality needs.  modality: 'rgb' (C = 3),
    'depth' (1: :func:`depth_to_255`), 'rgd' (3: R, G, and the normalised
    depth in place of B) or 'rgbd' (6: R, G, B, then the normalised depth
    three times, for the depth stream).  Each 0-255 channel v becomes
    ``(v / 255 - 0.5) / 0.25``.

    >>> s = {'rgb': np.zeros((4, 5, 3), np.uint8), 'depth': np.full((4, 5), 0.5, np.float32), 'K': np.eye(3)}
    >>> [tuple(model_input(s, m).shape) for m in MODALITIES]
    [(3, 4, 5), (1, 4, 5), (3, 4, 5), (6, 4, 5)]
    """
    check_choice(modality, "modality", MODALITIES)
    check_sample(sample, keys=_needed_keys(modality))
    chans = []
    if modality in ("rgb", "rgd", "rgbd"):
        rgb = np.asarray(sample["rgb"], np.float32)
        chans += [rgb[..., 0], rgb[..., 1]] + ([rgb[..., 2]] if modality != "rgd" else [])
    if modality != "rgb":
        d = depth_to_255(sample["depth"])
        chans += [d] * {"depth": 1, "rgd": 1, "rgbd": 3}[modality]
    x = torch.from_numpy(np.stack(chans, 0))
    return (x / 255.0 - _MEAN) / _STD


def _needed_keys(modality: str) -> tuple:
    return {"rgb": ("rgb",), "depth": ("depth",)}.get(modality, ("rgb", "depth"))


# --------------------------------------------------------------------------
# 2.-6. the network parts
# --------------------------------------------------------------------------


class _Stream(nn.Module):
    """One backbone and its FPN: (B, C, H, W) -> p3 (B, F, ceil(H / 8), ceil(W / 8))."""

    def __init__(self, backbone: str, config: str, in_channels: int, fpn_channels: int, seed: int):
        super().__init__()
        self.body = (resnet(config, in_channels=in_channels, seed=seed) if backbone == "resnet"
                     else VGG16(in_channels=in_channels, seed=seed))
        self.levels = [k for k in ("c3", "c4", "c5") if k in self.body.out_channels]
        self.fpn = FPN({k: self.body.out_channels[k] for k in self.levels}, out_channels=fpn_channels, seed=seed)
        self.c2_channels = self.body.out_channels.get("c2", 0)

    def forward(self, x):
        """(p3, c2): the FPN's stride-8 map and the backbone's stride-4 one (None where it has none)."""
        feats = self.body(x)
        return self.fpn({k: feats[k] for k in self.levels})["p3"], feats.get("c2")


class RPNHead(nn.Module):
    """Step 3: a 3 x 3 conv + ReLU, then per anchor a grasp logit and 5 deltas.

    forward(p3 (B, C, Hf, Wf)) -> (logits (B, Hf * Wf * A), deltas (B, Hf * Wf * A, 5)), in the anchor
    order of ``oriented_anchors``: index ``(y * Wf + x) * A + a``.
    """

    def __init__(self, channels: int, head_channels: int, n_anchors: int, seed: int = 0):
        super().__init__()
        self.n_anchors = n_anchors
        self.conv = nn.Conv2d(channels, head_channels, 3, padding=1)
        self.cls = nn.Conv2d(head_channels, n_anchors, 1)
        self.reg = nn.Conv2d(head_channels, 5 * n_anchors, 1)
        gen = torch.Generator().manual_seed(seed)
        for layer in (self.conv, self.cls, self.reg):  # Faster R-CNN's initialisation: N(0, 0.01), bias 0
            nn.init.normal_(layer.weight, std=0.01, generator=gen)
            nn.init.zeros_(layer.bias)

    def forward(self, p3):
        t = F.relu(self.conv(p3))
        B, _, H, W = t.shape
        A = self.n_anchors
        logits = self.cls(t).permute(0, 2, 3, 1).reshape(B, H * W * A)
        deltas = self.reg(t).reshape(B, A, 5, H, W).permute(0, 3, 4, 1, 2).reshape(B, H * W * A, 5)
        return logits, deltas


class BoxHead(nn.Module):
    """Step 6: two fully connected layers (+ ReLU), then a grasp logit and 5 deltas per RoI.

    forward(roi_features (K, C, S, S)) -> (logits (K,), deltas (K, 5)) (deltas coded with ``ROI_WEIGHTS``).
    """

    def __init__(self, channels: int, roi_size: int, fc_channels: int, seed: int = 0):
        super().__init__()
        self.fc1 = nn.Linear(channels * roi_size * roi_size, fc_channels)
        self.fc2 = nn.Linear(fc_channels, fc_channels)
        self.cls = nn.Linear(fc_channels, 1)
        self.reg = nn.Linear(fc_channels, 5)
        gen = torch.Generator().manual_seed(seed)
        for layer in (self.fc1, self.fc2):
            nn.init.kaiming_uniform_(layer.weight, a=1.0, generator=gen)
            nn.init.zeros_(layer.bias)
        nn.init.normal_(self.cls.weight, std=0.01, generator=gen)  # Faster R-CNN's output layers
        nn.init.normal_(self.reg.weight, std=0.001, generator=gen)
        nn.init.zeros_(self.cls.bias)
        nn.init.zeros_(self.reg.bias)

    def forward(self, roi_features):
        h = F.relu(self.fc1(roi_features.flatten(1)))
        h = F.relu(self.fc2(h))
        return self.cls(h).squeeze(1), self.reg(h)


# --------------------------------------------------------------------------
# the detector
# --------------------------------------------------------------------------


class TwoStageGraspDetector(nn.Module):
    """The oriented-anchor two-stage grasp detector (see the module docstring for the stages).

    modality: 'rgb', 'depth', 'rgd' or 'rgbd' (two streams, fused before the heads).
    config: 'course' (narrow ResNet-18-like backbone, FPN 64, FC 128: trains on a CPU)
        or 'paper' (ResNet-50, FPN 256, FC 1024).
    backbone: 'resnet' or 'vgg16' (the paper's other option; builds and runs).
    scales, ratios, angles, base_size: the anchors (``oriented_anchors``).
    settings: overrides of ``DEFAULT_SETTINGS`` (proposal counts, NMS thresholds).
    info: plain values kept in the checkpoint (how it was trained).

    ``forward(x)`` on a (B, C, H, W) batch returns ``(p3, rpn_logits, rpn_deltas)``;
    the stages are :meth:`features`, :meth:`propose`, :meth:`second_stage`, and
    :meth:`detect` runs them all.  Raises ValueError naming the argument for a
    bad choice or anchor set.
    """

    def __init__(self, modality: str = "rgbd", config: str = "course", backbone: str = "resnet",
                 scales=SCALES, angles=ANGLES, ratios=RATIOS, base_size: float = BASE_SIZE_PX, *,
                 seed: int = 0, settings: dict | None = None, info: dict | None = None):
        super().__init__()
        self.modality = check_choice(modality, "modality", MODALITIES)
        self.config = check_choice(config, "config", tuple(CONFIGS))
        self.backbone = check_choice(backbone, "backbone", BACKBONES)
        self.scales = list(check_numbers(scales, "scales", positive=True))
        self.ratios = list(check_numbers(ratios, "ratios", positive=True))
        self.angles = [float(normalize_angle(a)) for a in check_numbers(angles, "angles")]
        self.base_size = check_float(base_size, "base_size", low=1e-3)
        self.settings = _check_settings(settings)
        self.info = dict(info or {})
        seed = check_seed(seed)
        c = CONFIGS[self.config]
        F_ = c["fpn_channels"]
        if self.modality == "rgbd":  # two parallel streams, fused by concat + 1x1 conv
            self.streams = nn.ModuleList([_Stream(self.backbone, self.config, 3, F_, seed=seed * 8 + i)
                                          for i in range(2)])
            self.fuse = nn.Conv2d(2 * F_, F_, 1)
            init_weights(self.fuse, seed * 8 + 2)
        else:
            self.streams = nn.ModuleList([_Stream(self.backbone, self.config, 1 if self.modality == "depth" else 3,
                                                  F_, seed=seed * 8)])
            self.fuse = None
        self.n_anchors = anchors_per_location(self.scales, self.ratios, self.angles)
        self.rpn_head = RPNHead(F_, c["head_channels"], self.n_anchors, seed=seed * 8 + 3)
        c2 = [st.c2_channels for st in self.streams]
        self.c2_channels = sum(c2) if all(c2) else 0  # the second stage also pools stride-4 features (ours)
        self.roi_context = ROI_CONTEXT
        self.box_head = BoxHead(F_ + self.c2_channels, c["roi_size"], c["fc_channels"], seed=seed * 8 + 4)
        self.roi_size = c["roi_size"]
        self._anchor_cache: dict = {}

    # --- properties ----------------------------------------------------------

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    @property
    def in_channels(self) -> int:
        """Channels of :func:`model_input` for this modality."""
        return {"rgb": 3, "depth": 1, "rgd": 3, "rgbd": 6}[self.modality]

    def arch(self) -> dict:
        """The constructor's architecture arguments as plain values (what a checkpoint stores)."""
        return {"modality": self.modality, "config": self.config, "backbone": self.backbone,
                "scales": list(self.scales), "angles": list(self.angles), "ratios": list(self.ratios),
                "base_size": self.base_size}

    def __repr__(self) -> str:
        n = sum(p.numel() for p in self.parameters())
        return (f"TwoStageGraspDetector(modality={self.modality!r}, config={self.config!r}, backbone={self.backbone!r},"
                f" scales={tuple(self.scales)}, {self.n_anchors} anchors/cell, {n / 1e6:.2f}M parameters)")

    # --- 2. features -----------------------------------------------------------

    def feature_maps(self, x: torch.Tensor) -> dict:
        """Step 2: (B, C, H, W) input -> {'p3': (B, F, ceil(H / 8), ceil(W / 8)), 'c2': (B, C2, ceil(H / 4), ...)}.

        rgbd: p3 of the two streams concatenated and fused (1 x 1 conv + ReLU); c2 of the two streams
        concatenated.  c2 is None for a backbone without a stride-4 output.
        """
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"x: expected (B, {self.in_channels}, H, W) for modality {self.modality!r}, "
                             f"got {tuple(x.shape)}")
        if self.fuse is None:
            p3, c2 = self.streams[0](x)
        else:
            (p_rgb, c_rgb), (p_d, c_d) = self.streams[0](x[:, :3]), self.streams[1](x[:, 3:])
            p3 = F.relu(self.fuse(torch.cat([p_rgb, p_d], 1)))
            c2 = torch.cat([c_rgb, c_d], 1) if self.c2_channels else None
        return {"p3": p3, "c2": c2 if self.c2_channels else None}

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Step 2: p3 (B, F, ceil(H / 8), ceil(W / 8)) of a (B, C, H, W) input (rgbd: both streams, fused)."""
        return self.feature_maps(x)["p3"]

    def anchors(self, feature_hw) -> torch.Tensor:
        """The (Hf * Wf * A, 5) oriented anchors of a p3 map of size ``feature_hw``, on the model's device."""
        key = (int(feature_hw[0]), int(feature_hw[1]), str(self.device))
        if key not in self._anchor_cache:
            self._anchor_cache[key] = oriented_anchors(key[:2], STRIDE, scales=self.scales, ratios=self.ratios,
                                                       angles=self.angles, base_size=self.base_size).to(self.device)
        return self._anchor_cache[key]

    def forward(self, x: torch.Tensor):
        """Steps 2-3: ``(p3, rpn_logits (B, N), rpn_deltas (B, N, 5))`` for N anchors."""
        maps, logits, deltas = self.run(x)
        return maps["p3"], logits, deltas

    def run(self, x: torch.Tensor):
        """Steps 2-3 keeping every feature map: ``(maps, rpn_logits, rpn_deltas)`` (maps: :meth:`feature_maps`)."""
        maps = self.feature_maps(x)
        logits, deltas = self.rpn_head(maps["p3"])
        return maps, logits, deltas

    # --- 4. proposals ----------------------------------------------------------

    @torch.no_grad()
    def propose(self, logits: torch.Tensor, deltas: torch.Tensor, anchors: torch.Tensor, image_hw,
                pre_nms: int, post_nms: int, keep_before_nms: bool = False):
        """Step 4 for each image of a batch: decode, keep the best, drop those centred off the image, rotated NMS.

        logits (B, N), deltas (B, N, 5), anchors (N, 5); image_hw (H, W).
        Returns a list of B ``(boxes (P, 5), scores (P,))`` (scores: RPN
        probabilities, best first, P <= post_nms); with ``keep_before_nms``
        a list of ``(boxes, scores, boxes_before_nms, scores_before_nms)``.
        """
        H, W = image_hw
        diag = math.hypot(H, W)
        out = []
        for b in range(logits.shape[0]):
            k = min(int(pre_nms), logits.shape[1])
            score, idx = logits[b].topk(k)
            boxes = decode(deltas[b, idx], anchors[idx])  # eq. (4)-(5) inverted: x = x_a + v_x w_a, ...
            inside = (boxes[:, 0] >= 0) & (boxes[:, 0] < W) & (boxes[:, 1] >= 0) & (boxes[:, 1] < H)
            boxes, score = boxes[inside], score[inside]  # a grasp centred off the image is no grasp
            boxes = torch.cat([boxes[:, :2], boxes[:, 2:4].clamp(2.0, diag), boxes[:, 4:]], 1)
            prob = torch.sigmoid(score)
            keep = torch.as_tensor(rotated_nms(boxes, prob, self.settings["rpn_nms_iou"], max_output=int(post_nms)),
                                   dtype=torch.long, device=boxes.device)
            row = (boxes[keep], prob[keep])
            out.append(row + (boxes, prob) if keep_before_nms else row)
        return out

    # --- 5.-6. second stage ----------------------------------------------------

    def roi_regions(self, rois: torch.Tensor) -> torch.Tensor:
        """The regions the second stage pools: each rectangle with its sides times ``roi_context`` (ours)."""
        return torch.cat([rois[:, :2], rois[:, 2:4] * self.roi_context, rois[:, 4:5]], 1)

    def second_stage(self, maps: dict, rois: list) -> tuple[torch.Tensor, torch.Tensor]:
        """Steps 5-6: rotated ROI align of each image's RoIs, then the box head.

        maps: :meth:`feature_maps`' dict; rois: a list of B (K_b, 5) rectangles in image pixels.
        Each RoI's region (:meth:`roi_regions`) is pooled as a ``roi_size`` square grid from p3
        (stride 8) and, where there is one, from c2 (stride 4; ours, for the detail a stride-8 map
        lacks at our rectangles' size); the two are stacked along the channels.
        Returns (logits (K,), deltas (K, 5)) for the K = sum K_b RoIs in order.
        """
        p3 = maps["p3"]
        idx = torch.cat([torch.full((len(r), 1), float(b), device=p3.device) for b, r in enumerate(rois)])
        rows = torch.cat([idx, self.roi_regions(torch.cat(list(rois)).to(p3.dtype))], 1)
        size = (self.roi_size, self.roi_size)
        pooled = rotated_roi_align(p3, rows, output_size=size, spatial_scale=1.0 / STRIDE, sampling_ratio=2)
        if maps.get("c2") is not None:
            fine = rotated_roi_align(maps["c2"], rows, output_size=size, spatial_scale=2.0 / STRIDE, sampling_ratio=2)
            pooled = torch.cat([pooled, fine], 1)
        return self.box_head(pooled)

    # --- 7. output ---------------------------------------------------------------

    @torch.no_grad()
    def detect(self, x: torch.Tensor, keep_stages: bool = False) -> list:
        """All stages on a batch (eval mode is the caller's): a list of B (N, 6) tensors, best first.

        Each row ``[x, y, w, h, theta, score]``: the second stage's refined
        rectangle (decoded with ``ROI_WEIGHTS`` from its proposal), its
        probability as the score, after rotated NMS at ``final_nms_iou``, at
        most ``top_k`` rows.  With ``keep_stages`` each entry is a dict
        'rpn', 'nms', 'final' of (N, 6) tensors.
        """
        s = self.settings
        maps, logits, deltas = self.run(x)
        anchors = self.anchors(maps["p3"].shape[-2:])
        props = self.propose(logits, deltas, anchors, x.shape[-2:], s["pre_nms_test"], s["post_nms_test"],
                             keep_before_nms=keep_stages)
        boxes = [p[0] for p in props]
        scores = [torch.zeros(len(b), device=x.device) for b in boxes]
        for _ in range(s["refine_passes"]):  # ours: more than one pass feeds the refined rectangles back
            cls, reg = self.second_stage(maps, boxes)
            sizes = [len(b) for b in boxes]
            # eq. (4)-(5) again, relative to the proposals, with the second stage's weights
            boxes = [decode(r, b, weights=ROI_WEIGHTS) for r, b in zip(reg.split(sizes), boxes)]
            scores = [acc + torch.sigmoid(c) for acc, c in zip(scores, cls.split(sizes))]
        out = []
        for prop, refined, score in zip(props, boxes, scores):
            score = score / s["refine_passes"]  # the mean probability over the passes
            if s["score"] == "both":  # ours: the geometric mean of the two stages' probabilities
                score = torch.sqrt(score * prop[1])
            keep = torch.as_tensor(rotated_nms(refined, score, s["final_nms_iou"], max_output=s["top_k"]),
                                   dtype=torch.long, device=refined.device)
            final = torch.cat([refined[keep], score[keep, None]], 1)
            if keep_stages:
                out.append({"rpn": torch.cat([prop[2], prop[3][:, None]], 1),
                            "nms": torch.cat([prop[0], prop[1][:, None]], 1), "final": final})
            else:
                out.append(final)
        return out

    def _input(self, sample) -> torch.Tensor:
        return model_input(sample, self.modality)[None].to(self.device)

    def predict(self, sample: dict) -> np.ndarray:
        """Grasps of one sample: (N, 6) float64 ``[x, y, w, h, theta, score]``, best first.

        sample: a dict with ``rgb`` and/or ``depth`` (what the modality
        reads).  Scores are the second stage's probabilities in (0, 1);
        theta is normalised to [-pi/2, pi/2); N <= ``settings['top_k']``
        after rotated NMS.  Row 0 is the top-1 grasp.  Runs in eval mode
        without gradients and keeps no state.
        """
        with _eval(self):
            final = self.detect(self._input(sample))[0]
        return _to_rows(final)

    def stages(self, sample: dict) -> dict:
        """What each stage made of one sample, for the notebook: a dict of numpy arrays.

        'anchors': (N, 5) every anchor; 'rpn': (P, 6) the best ``pre_nms_test``
        decoded proposals with their RPN probability, before NMS; 'nms': the
        ``post_nms_test`` left after rotated NMS; 'final': what :meth:`predict`
        returns.  Rows best first; theta normalised.
        """
        with _eval(self):
            x = self._input(sample)
            st = self.detect(x, keep_stages=True)[0]
            anchors = self.anchors(feature_size(x.shape[-2:], STRIDE))
        out = {k: _to_rows(v) for k, v in st.items()}
        out["anchors"] = anchors.cpu().numpy().astype(np.float64)
        return out

    # --- checkpoints -----------------------------------------------------------

    def state(self) -> dict:
        """The detector as plain values and float16 tensors (``torch.load(weights_only=True)``-safe)."""
        weights = {k: (v.detach().to("cpu", torch.float16) if v.is_floating_point() else v.detach().cpu())
                   for k, v in self.state_dict().items()}
        return {"format": _FORMAT, "version": _VERSION, "arch": self.arch(), "settings": copy.deepcopy(self.settings),
                "info": copy.deepcopy(self.info), "weights": weights}

    def round_weights(self) -> "TwoStageGraspDetector":
        """Round every floating parameter and buffer to float16 precision, in place (what :meth:`save` stores)."""
        with torch.no_grad():
            for t in list(self.parameters()) + list(self.buffers()):
                if t.is_floating_point():
                    t.copy_(t.to(torch.float16).to(t.dtype))
        return self

    def save(self, path, overwrite: bool = False) -> Path:
        """Write the checkpoint (float16 weights, under 5 MB for the course config) to ``path``.

        The detector's own weights are rounded to float16 first
        (:meth:`round_weights`), so the file and the detector in memory
        predict the same.  FileExistsError if ``path`` exists and not ``overwrite``.
        """
        from course_lib.train import write_state

        if Path(path).exists() and not overwrite:
            raise FileExistsError(f"{path}: exists; pass overwrite=True (--overwrite) to replace it")
        self.round_weights()
        return write_state(path, self.state(), overwrite=overwrite)

    @classmethod
    def from_state(cls, state: dict, where: str = "state") -> "TwoStageGraspDetector":
        """Rebuild from :meth:`state`'s dict; ValueError naming ``where`` for a wrong one."""
        from course_lib.train import load_model_state

        if isinstance(state, dict) and state.get("format") == "course_lib.train/1":  # train_rpn's training checkpoint
            extra = state.get("extra") if isinstance(state.get("extra"), dict) else {}
            info = {"epochs": state.get("epoch"), "training_checkpoint": True, "modality": extra.get("modality")}
            state = {"format": _FORMAT, "version": _VERSION, "arch": extra.get("arch"),
                     "settings": extra.get("settings"), "info": info, "weights": state.get("model")}
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"{where}: not a TwoStageGraspDetector checkpoint (format {_FORMAT!r} expected)")
        if state.get("version") != _VERSION:
            raise ValueError(f"{where}: checkpoint version {state.get('version')!r}, this code reads {_VERSION}")
        missing = [k for k in ("arch", "weights") if not isinstance(state.get(k), dict)]
        if missing:
            raise ValueError(f"{where}: missing key(s) {missing}")
        try:
            det = cls(**state["arch"], settings=state.get("settings"), info=state.get("info"))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: arch: {err}") from None
        own = det.state_dict()
        weights = {k: (v.to(own[k].dtype) if k in own and isinstance(v, torch.Tensor) else v)
                   for k, v in state["weights"].items()}
        load_model_state(det, weights, f"{where}: weights")
        return det.eval()

    @classmethod
    def from_checkpoint(cls, path) -> "TwoStageGraspDetector":
        """Load a checkpoint written by :meth:`save` (``torch.load(weights_only=True)``, via ``train.read_state``).

        A training checkpoint of ``rpn_training.train_rpn`` (``checkpoint=``,
        written by ``course_lib.train.fit`` after every epoch) loads too: its
        model weights at the last completed epoch (float32, not rounded).
        """
        from course_lib.train import read_state

        hint = " (train one with `python -m course_lib train rpn`)"
        state = read_state(path, hint)
        try:
            return cls.from_state(state, where=str(path))
        except (TypeError, KeyError, AttributeError, IndexError, RuntimeError) as err:
            raise ValueError(f"{path}: not a valid TwoStageGraspDetector checkpoint ({type(err).__name__}: {err})") \
                from None


# --------------------------------------------------------------------------
# the paper's output
# --------------------------------------------------------------------------


def best_per_object(pred, sample: dict, threshold: float = 0.7) -> np.ndarray:
    """The paper's output: the rectangles above ``threshold``, then the best one per object.

    pred: (N, 6) scored grasps, best first (``predict``'s output).
    sample: its sample; an object is the entry of ``sample['objects']``
    whose mask holds the rectangle's centre (pixel ``round(y), round(x)``).
    Rectangles on no object's mask are dropped; a sample without
    ``objects`` counts as one object covering the image (our reading for
    Cornell-like data).  Returns (K, 6), K <= number of objects, best first;
    (0, 6) when no rectangle passes.  The top-1 grasp is ``pred[0]``.

    >>> m = np.zeros((10, 10), bool); m[:, :5] = True
    >>> s = {'objects': [{'id': 1, 'class': 'a', 'mask': m}, {'id': 2, 'class': 'b', 'mask': ~m}]}
    >>> p = np.array([[2, 2, 4, 2, 0, .9], [3, 3, 4, 2, 0, .8], [7, 2, 4, 2, 0, .75], [8, 8, 4, 2, 0, .5]])
    >>> best_per_object(p, s)[:, 5]
    array([0.9 , 0.75])
    """
    from course_lib.checks import check_scored

    p = check_scored(pred, "pred")
    thr = check_float(threshold, "threshold", low=0.0, high=1.0)
    if not isinstance(sample, dict):
        raise ValueError(f"sample: expected a sample dict, got {type(sample).__name__}")
    p = p[p[:, 5] > thr]
    objects = sample.get("objects")
    if not objects or len(p) == 0:
        return p[:1].copy()
    seen, rows = set(), []
    for row in p:
        owner = None
        for o in objects:
            m = o["mask"]
            yy, xx = int(round(row[1])), int(round(row[0]))
            if 0 <= yy < m.shape[0] and 0 <= xx < m.shape[1] and m[yy, xx]:
                owner = o["id"]
                break
        if owner is not None and owner not in seen:
            seen.add(owner)
            rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, 6)


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------


class _eval:
    """Context: eval mode and no gradients, the module's mode restored afterwards."""

    def __init__(self, module):
        self.module = module

    def __enter__(self):
        self.was = self.module.training
        self.no_grad = torch.no_grad()
        self.no_grad.__enter__()
        self.module.eval()

    def __exit__(self, *exc):
        self.module.train(self.was)
        self.no_grad.__exit__(*exc)


def _to_rows(t: torch.Tensor) -> np.ndarray:
    """(N, 6) tensor -> float64 numpy with theta normalised (decode's float32 can land a hair off)."""
    a = t.detach().cpu().numpy().astype(np.float64).reshape(-1, 6)
    a[:, 4] = normalize_angle(a[:, 4])
    return a


def _check_settings(settings: dict | None) -> dict:
    """DEFAULT_SETTINGS with ``settings``' values, each checked; ValueError naming ``settings['key']``."""
    if settings is not None and not isinstance(settings, dict):
        raise ValueError(f"settings: expected a dict, got {type(settings).__name__}")
    out = dict(DEFAULT_SETTINGS)
    for k, v in dict(settings or {}).items():
        if k not in DEFAULT_SETTINGS:
            raise ValueError(f"settings: unknown setting {k!r}; known: {sorted(DEFAULT_SETTINGS)}")
        out[k] = v
    for k, v in out.items():
        if k == "score":
            check_choice(v, "settings['score']", _SCORES)
        elif k.endswith("_iou"):
            out[k] = check_float(v, f"settings[{k!r}]", low=0.0, high=1.0)
        else:
            out[k] = check_int(v, f"settings[{k!r}]", low=1)
    return out
