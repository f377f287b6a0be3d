"""Oriented anchors: rotated grasp rectangles laid on a grid of feature-map cells (Jiang et al. 2021).

Each cell of a stride-``s`` feature map carries ``A = n_scale * n_ratio * n_angle``
anchors, rectangles ``[x, y, w, h, theta]`` in the grasp convention of
:mod:`course_lib.grasp` (pixels of the input image, theta in radians,
counter-clockwise on screen, normalised to [-pi/2, pi/2)).  An anchor's size is
``sqrt(w * h) = base_size * scale``; its ratio is ``w / h`` (opening over jaw),
so ``w = size * sqrt(ratio)`` and ``h = size / sqrt(ratio)``.

What is the paper's and what is ours:

* the six angles -pi/6, 0, pi/6, pi/3, pi/2, 2pi/3 and the scales 4, 8, 16, 32
  are the paper's (its Table 1 compares the scale sets (8, 16, 32), (4, 8, 16)
  and (4, 8, 16, 32));
* the paper names no aspect ratio and no base size.  ``RATIOS = (1.5,)`` is
  ours: the median w/h of our grasp labels.  ``BASE_SIZE_PX`` is ours too, see
  its note below.

The anchors of one cell are centred on the cell's centre in image pixels,
``((x + 0.5) * stride, (y + 0.5) * stride)``, the point
:func:`course_lib.detection.roi_align.rotated_roi_align` maps back onto cell x.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.checks import check_float, check_int, check_numbers
from course_lib.grasp import normalize_angle

__all__ = [
    "PAPER_ANGLES",
    "ANGLES",
    "SCALES",
    "RATIOS",
    "BASE_SIZE_PX",
    "oriented_anchors",
    "anchors_per_location",
    "feature_size",
]

PAPER_ANGLES = (-math.pi / 6, 0.0, math.pi / 6, math.pi / 3, math.pi / 2, 2 * math.pi / 3)
"""The paper's six anchor angles in radians, as it writes them (30 degrees apart, covering the half-turn)."""

ANGLES = tuple(float(normalize_angle(t)) for t in PAPER_ANGLES)
"""The six angles normalised to [-pi/2, pi/2), in the paper's order: (-pi/6, 0, pi/6, pi/3, -pi/2, -pi/3).

pi/2 and 2pi/3 become -pi/2 and -pi/3: the same grasps, since a grasp is
symmetric under a half-turn.
"""

SCALES = (4, 8, 16, 32)
"""The paper's anchor scales; an anchor's size is ``BASE_SIZE_PX * scale`` pixels."""

RATIOS = (1.5,)
"""Anchor aspect ratios w / h (opening over jaw).  Ours: the median w/h of our labels; the paper names none."""

BASE_SIZE_PX = 1.5
"""Pixels per unit of scale: an anchor's size ``sqrt(w * h)`` is ``BASE_SIZE_PX * scale``.  Ours (the paper names none).

Chosen so that scale 4 matches the smallest grasp rectangles at our resolution
(260 x 346 scenes, fx = 300): the labels' 5th percentiles are w = 5 px and
h = 4.5 px (size about 4.7 px) and their medians w = 12, h = 8 (size about
9.8 px).  With 1.5 the scales 4, 8, 16, 32 give sizes 6, 12, 24 and 48 px; at
ratio 1.5 the scale-4 anchor is 7.3 x 4.9 px, so a centred, aligned 5 x 4.5 px
grasp lies inside it (IoU 22.5 / 36 = 0.63), and the scale-8 anchor,
14.7 x 9.8 px, holds the median grasp at IoU 96 / 144 = 0.67.  Scale 32
(58.8 x 39.2 px) reaches the widest labels (95th percentile w = 41, max 90).
"""


def anchors_per_location(scales=SCALES, ratios=RATIOS, angles=ANGLES) -> int:
    """How many anchors each feature-map cell carries: ``len(scales) * len(ratios) * len(angles)``.

    >>> anchors_per_location()
    24
    >>> anchors_per_location(scales=(8, 16, 32))
    18
    """
    return len(check_numbers(scales, "scales", positive=True)) * len(check_numbers(ratios, "ratios", positive=True)) * len(
        check_numbers(angles, "angles"))


def feature_size(image_hw, stride) -> tuple[int, int]:
    """The (Hf, Wf) of a stride-``stride`` feature map of an (H, W) image: ``(ceil(H / stride), ceil(W / stride))``.

    That is what a backbone of stride-2 convolutions with padding gives (each
    halves a side, rounding up).  image_hw: (H, W) pixels; stride: a positive
    integer.

    >>> feature_size((260, 346), 8)
    (33, 44)
    """
    if isinstance(image_hw, (str, bytes)) or np.ndim(image_hw) != 1 or len(image_hw) != 2:
        raise ValueError(f"image_hw: expected (H, W), two integers, got {image_hw!r:.60}")
    H, W = (check_int(v, f"image_hw[{i}]", low=1) for i, v in enumerate(image_hw))
    stride = check_int(stride, "stride", low=1)
    return -(-H // stride), -(-W // stride)


def oriented_anchors(feature_hw, stride, scales=SCALES, ratios=RATIOS, angles=ANGLES, base_size=BASE_SIZE_PX,
                     device=None) -> torch.Tensor:
    """Every anchor of a feature map, in image pixels: (Hf * Wf * A, 5) float32 ``[x, y, w, h, theta]``.

    feature_hw: (Hf, Wf) cells (:func:`feature_size`); stride: image pixels per
    cell (a positive number, usually 8); scales, ratios (w / h), angles
    (radians, any finite value; normalised to [-pi/2, pi/2) on output):
    non-empty sequences; base_size: pixels per unit of scale
    (``BASE_SIZE_PX``); device: where the tensor is made (default CPU).

    Layout: ``A = len(scales) * len(ratios) * len(angles)`` anchors per cell;
    the anchor of cell (y, x) with index a in its cell is row
    ``(y * Wf + x) * A + a``, and ``a = (i_scale * n_ratio + i_ratio) * n_angle + i_angle``,
    so the angle runs fastest, then the ratio, then the scale (theta is
    normalised in float64, then rounded: -pi/2 becomes float32's -pi/2, a
    hair below the float64 value).  A head's
    (A * k, Hf, Wf) output comes in this order when viewed as (A, k, Hf, Wf),
    permuted to (Hf, Wf, A, k) and reshaped to (-1, k).
    Anchor centre: ``((x + 0.5) * stride, (y + 0.5) * stride)``; size
    ``sqrt(w * h) = base_size * scale``, ``w = size * sqrt(ratio)``,
    ``h = size / sqrt(ratio)``.

    >>> a = oriented_anchors((33, 44), 8)
    >>> a.shape, a.dtype
    (torch.Size([34848, 5]), torch.float32)
    >>> a[0]  # cell (0, 0), scale 4: size 6 px, w = 6 sqrt(1.5), h = 6 / sqrt(1.5), theta = -pi/6
    tensor([ 4.0000,  4.0000,  7.3485,  4.8990, -0.5236])
    """
    if isinstance(feature_hw, (str, bytes)) or np.ndim(feature_hw) != 1 or len(feature_hw) != 2:
        raise ValueError(f"feature_hw: expected (Hf, Wf), two integers, got {feature_hw!r:.60}")
    Hf, Wf = (check_int(v, f"feature_hw[{i}]", low=1) for i, v in enumerate(feature_hw))
    stride = check_float(stride, "stride")
    if not stride > 0:
        raise ValueError(f"stride: expected a number > 0, got {stride!r}")
    scales = check_numbers(scales, "scales", positive=True)
    ratios = check_numbers(ratios, "ratios", positive=True)
    angles = tuple(float(t) for t in normalize_angle(check_numbers(angles, "angles")))
    base_size = check_float(base_size, "base_size")
    if not base_size > 0:
        raise ValueError(f"base_size: expected a number > 0, got {base_size!r}")

    # one cell's anchors (A, 3): [w, h, theta] in the order scale, ratio, angle (angle fastest); float64 until the end
    shape = [(base_size * s * math.sqrt(r), base_size * s / math.sqrt(r), t)
             for s in scales for r in ratios for t in angles]
    cell = torch.tensor(shape, dtype=torch.float64, device=device)
    A = len(shape)
    ys = (torch.arange(Hf, dtype=torch.float64, device=device) + 0.5) * stride
    xs = (torch.arange(Wf, dtype=torch.float64, device=device) + 0.5) * stride
    cy, cx = torch.meshgrid(ys, xs, indexing="ij")  # (Hf, Wf), cell (y, x) at row-major position y * Wf + x
    centres = torch.stack([cx.reshape(-1), cy.reshape(-1)], dim=1)  # (Hf * Wf, 2)
    out = torch.cat([centres[:, None, :].expand(-1, A, -1), cell[None, :, :].expand(Hf * Wf, -1, -1)], dim=2)
    return out.reshape(-1, 5).to(torch.float32)
