"""Rotated ROI align: a fixed-size feature patch under each oriented grasp rectangle (the second stage's input).

Jiang et al. 2021 project every proposal onto the feature map and pool it to
a fixed grid before the fully connected layers.  A proposal here is a grasp
rectangle at any angle, so the grid turns with it: ROI align (He et al.,
Mask R-CNN 2017: bilinear samples, no rounding) on a rotated grid.

Conventions (binding, SPEC of issue 11):

* ``rois`` (K, 6) rows ``[batch_index, x, y, w, h, theta]`` in image pixels
  and radians, a grasp rectangle ``[x, y, w, h, theta]`` (``course_lib.grasp``)
  with the index of its image in the batch in front.
* Output ``(K, C, oh, ow)``.  Column j runs along the opening: the
  direction ``u = (cos t, -sin t)`` on screen (y down), across the width w;
  row i runs along the jaw, ``v = (sin t, cos t)``, across the height h.  At
  theta = 0 the patch is the image's own layout (columns left to right, rows
  top to bottom); the rectangle's corner p0 of ``grasp.to_corners`` is at the
  patch's top-left.
* Bin (i, j) is the mean of ``sampling_ratio ** 2`` samples at the centres
  of a regular sub-grid: the sample (i, j, si, sj) sits at the rectangle
  offsets ``a = w * ((j * s + sj + 0.5) / (ow * s) - 0.5)`` along u and
  ``b = h * ((i * s + si + 0.5) / (oh * s) - 0.5)`` along v, i.e. the image
  point ``p = (x, y) + a u + b v``.
* Image point p -> feature coordinate ``q = p * spatial_scale - 0.5``, with
  feature cell (r, c) at q = (c, r).  So an anchor centre
  ``((c + 0.5) * stride, (r + 0.5) * stride)`` lands exactly on cell (r, c)
  (``spatial_scale = 1 / stride``), and this is ``grid_sample``'s
  ``align_corners=False``.
* Bilinear interpolation between the four cells around q, with the feature
  map zero outside (a neighbour off the map contributes 0): a sample half a
  cell beyond the edge gets half the edge value, one a cell beyond gets 0
  (ours, what ``grid_sample``'s zero padding does; torchvision's
  ``roi_align`` instead clamps samples within a cell of the edge onto it).

A grasp and its pi-turn are the same grasp (theta + pi flips u and v), and
they sample the same patch turned by 180 degrees:
``out(theta + pi) == out(theta).flip(-1, -2)``.  The second stage sees either
orientation; since the rectangles are normalised to [-pi/2, pi/2) before they
get here, each grasp has one patch.  Likewise ``[x, y, h, w, theta + pi/2]``
is the same rectangle as ``[x, y, w, h, theta]`` with opening and jaw
swapped; with the output size swapped too, its patch is the other's turned
by 90 degrees: ``torch.rot90(out, -1, dims=(-2, -1))``.

Two implementations, held together by the tests:

* :func:`rotated_roi_align`, the fast one: the sample points are built as a
  tensor and read with one ``torch.nn.functional.grid_sample`` per image;
  differentiable with respect to the features (and to the rectangles).
* :func:`rotated_roi_align_reference`, the readable one: loops over rois,
  bins and samples, with the bilinear formula written out (float64).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from course_lib.checks import check_float, check_int

__all__ = ["rotated_roi_align", "rotated_roi_align_reference"]


def rotated_roi_align(features: torch.Tensor, rois, output_size=(7, 7), spatial_scale: float = 1 / 8,
                      sampling_ratio: int = 2) -> torch.Tensor:
    """Pool a (C, oh, ow) patch of ``features`` under each rotated rectangle, bilinearly (fast).

    features: (B, C, Hf, Wf) float tensor, the feature map of a batch
        (stride ``1 / spatial_scale`` image pixels per cell).
    rois: (K, 6) ``[batch_index, x, y, w, h, theta]``, image pixels and
        radians (a tensor, or anything ``torch.as_tensor`` takes); batch_index
        an integer in [0, B); w, h >= 0; theta any angle.
    output_size: (oh, ow), or one int for a square patch.
    spatial_scale: feature cells per image pixel (1/8 for stride 8).
    sampling_ratio: s, samples per bin side; each bin is the mean of s * s.

    Returns (K, C, oh, ow), the dtype and device of ``features``: column j
    along the opening (cos t, -sin t), row i along the jaw (sin t, cos t);
    see the module docstring for the exact sample points and the zero
    padding.  K = 0 gives an empty (0, C, oh, ow).  Gradients flow to
    ``features`` (and to ``rois`` where it requires them).  Raises ValueError
    naming the argument for a bad shape, a non-finite value, a batch index
    out of range, a negative size, or a bad option.

    A ramp ``f = 10 * row + col`` at stride 1 under a 4 x 2 rectangle at
    (4, 3), theta 0: the columns sit at image x = 3 and 5 (feature 2.5 and
    4.5), the rows at y = 2.5 and 3.5 (feature 2 and 3):

    >>> f = (10 * torch.arange(6.0)[:, None] + torch.arange(8.0)).expand(1, 1, 6, 8)
    >>> rotated_roi_align(f, torch.tensor([[0, 4, 3, 4, 2, 0.0]]), (2, 2), spatial_scale=1)[0, 0]
    tensor([[22.5000, 24.5000],
            [32.5000, 34.5000]])
    """
    features, rois, (oh, ow), scale, s = _check_args(features, rois, output_size, spatial_scale, sampling_ratio)
    K, (_, C, Hf, Wf) = rois.shape[0], features.shape
    if K == 0:
        return features.new_zeros((0, C, oh, ow))
    px, py = _sample_points(rois[:, 1:], oh, ow, s)  # (s*s, K, oh, ow) image pixels
    # image point -> feature coordinate q = p * scale - 0.5 -> grid_sample's [-1, 1] with align_corners=False,
    # where g = (2 q + 1) / size - 1 (g = -1 is the left edge of cell 0, +1 the right edge of the last cell)
    gx = (2 * (px * scale - 0.5) + 1) / Wf - 1
    gy = (2 * (py * scale - 0.5) + 1) / Hf - 1
    grid = torch.stack([gx, gy], dim=-1)  # (s*s, K, oh, ow, 2), (x, y) order as grid_sample wants
    batch_index = rois[:, 0].round().long()
    pieces, order = [], []
    for b in torch.unique(batch_index).tolist():  # one grid_sample per image: its samples as an (s*s, n*oh*ow) "image"
        sel = torch.nonzero(batch_index == b).squeeze(1)
        n = sel.numel()
        v = F.grid_sample(features[b:b + 1], grid[:, sel].reshape(1, s * s, n * oh * ow, 2), mode="bilinear",
                          padding_mode="zeros", align_corners=False)  # (1, C, s*s, n*oh*ow)
        pieces.append(v.mean(dim=2).reshape(C, n, oh, ow))  # each bin: the mean of its s*s samples
        order.append(sel)
    out = torch.cat(pieces, dim=1).permute(1, 0, 2, 3)  # (K, C, oh, ow), rois grouped by image
    return out[torch.argsort(torch.cat(order))]  # back to the order of rois


def _sample_points(boxes: torch.Tensor, oh: int, ow: int, s: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Image coordinates (x, y), each (s*s, K, oh, ow), of sample (si, sj) of bin (i, j) of box k (index si*s+sj).

    The sample's offsets from the centre: ``a = w * ((j*s + sj + 0.5) / (ow*s) - 0.5)`` along the opening u and
    ``b = h * ((i*s + si + 0.5) / (oh*s) - 0.5)`` along the jaw v.  (The samples lead so that each bin's mean is
    a reduction over a leading dimension, the fast one on a CPU.)
    """
    def fractions(n):  # (s, n): entry [sub, bin] = (bin*s + sub + 0.5) / (n*s) - 0.5, in (-1/2, 1/2)
        return ((torch.arange(n * s, dtype=boxes.dtype, device=boxes.device) + 0.5) / (n * s) - 0.5).reshape(n, s).t()

    x, y, w, h, t = (boxes[:, k][None, None, :, None, None] for k in range(5))  # dims (si, sj, k, i, j)
    a = w * fractions(ow)[None, :, None, None, :]  # offset along the opening u = (cos t, -sin t): (1, s, K, 1, ow)
    b = h * fractions(oh)[:, None, None, :, None]  # offset along the jaw v = (sin t, cos t): (s, 1, K, oh, 1)
    cos, sin = torch.cos(t), torch.sin(t)
    px, py = x + a * cos + b * sin, y - a * sin + b * cos  # (s, s, K, oh, ow)
    return px.reshape(s * s, -1, oh, ow), py.reshape(s * s, -1, oh, ow)


def rotated_roi_align_reference(features: torch.Tensor, rois, output_size=(7, 7), spatial_scale: float = 1 / 8,
                                sampling_ratio: int = 2) -> torch.Tensor:
    """The same as :func:`rotated_roi_align`, as plain loops with the bilinear formula written out (slow).

    Arguments as there; computes and returns float64 (K, C, oh, ow).  For
    reading and for the tests (forward values and gradients), not for
    training: it makes a few autograd nodes per sample.

    f = 4 * row + col; a 2 x 1 rectangle at (2, 1.5): samples at image x = 1.5
    and 2.5, y = 1.5, i.e. feature cells (1, 1) and (1, 2):

    >>> f = torch.arange(12.0).reshape(1, 1, 3, 4)
    >>> rotated_roi_align_reference(f, [[0, 2, 1.5, 2, 1, 0]], (1, 2), spatial_scale=1)
    tensor([[[[5., 6.]]]], dtype=torch.float64)
    """
    features, rois, (oh, ow), scale, s = _check_args(features, rois, output_size, spatial_scale, sampling_ratio)
    features, rois = features.double(), rois.double()
    patches = []
    for k in range(rois.shape[0]):
        b, x, y, w, h, t = rois[k]
        image = features[int(round(b.item()))]  # (C, Hf, Wf)
        u = (torch.cos(t), -torch.sin(t))  # opening direction, along the columns
        v = (torch.sin(t), torch.cos(t))  # jaw direction, along the rows
        rows = []
        for i in range(oh):
            row = []
            for j in range(ow):
                total = 0
                for si in range(s):
                    for sj in range(s):
                        a = w * ((j * s + sj + 0.5) / (ow * s) - 0.5)  # along u
                        c = h * ((i * s + si + 0.5) / (oh * s) - 0.5)  # along v
                        px, py = x + a * u[0] + c * v[0], y + a * u[1] + c * v[1]
                        total = total + _bilinear(image, px * scale - 0.5, py * scale - 0.5)
                row.append(total / (s * s))
            rows.append(torch.stack(row, dim=-1))  # (C, ow)
        patches.append(torch.stack(rows, dim=-2))  # (C, oh, ow)
    if not patches:
        return torch.zeros((0, features.shape[1], oh, ow), dtype=torch.float64)
    return torch.stack(patches)


def _bilinear(image: torch.Tensor, qx: torch.Tensor, qy: torch.Tensor) -> torch.Tensor:
    """(C,) value of ``image`` (C, H, W) at feature coordinate (qx, qy): cell (r, c) at (c, r), zero off the map.

    f(q) = (1-fx)(1-fy) f[y0, x0] + fx (1-fy) f[y0, x0+1] + (1-fx) fy f[y0+1, x0] + fx fy f[y0+1, x0+1],
    x0 = floor(qx), fx = qx - x0 (likewise y); a neighbour outside the map counts as 0.
    """
    _, H, W = image.shape
    x0, y0 = math.floor(qx.item()), math.floor(qy.item())
    fx, fy = qx - x0, qy - y0
    value = image.new_zeros(image.shape[0])
    for r, wy in ((y0, 1 - fy), (y0 + 1, fy)):
        for c, wx in ((x0, 1 - fx), (x0 + 1, fx)):
            if 0 <= r < H and 0 <= c < W:
                value = value + wy * wx * image[:, r, c]
    return value


def _check_args(features, rois, output_size, spatial_scale, sampling_ratio):
    """The one gate of both versions: (features, rois as features' dtype, (oh, ow), scale, s), or ValueError."""
    if not isinstance(features, torch.Tensor) or features.ndim != 4 or not features.is_floating_point():
        got = (f"shape {tuple(features.shape)} dtype {features.dtype}" if isinstance(features, torch.Tensor)
               else f"a {type(features).__name__}")
        raise ValueError(f"features: expected a (B, C, Hf, Wf) floating-point tensor, got {got}")
    try:
        rois = torch.as_tensor(rois)
    except (TypeError, ValueError, RuntimeError) as err:
        raise ValueError(f"rois: expected a (K, 6) array [batch_index, x, y, w, h, theta] ({err})") from None
    if rois.ndim != 2 or rois.shape[1] != 6 or not (rois.is_floating_point() or rois.dtype in (torch.int32,
                                                                                             torch.int64)):
        raise ValueError(f"rois: expected a (K, 6) array [batch_index, x, y, w, h, theta], "
                         f"got shape {tuple(rois.shape)} dtype {rois.dtype}")
    rois = rois.to(device=features.device, dtype=features.dtype)
    plain = rois.detach()
    if not bool(torch.isfinite(plain).all()):
        raise ValueError("rois: contains NaN or inf")
    index = plain[:, 0]
    bad = (index != index.round()) | (index < 0) | (index >= features.shape[0])
    if bool(bad.any()):
        k = int(torch.nonzero(bad)[0])
        raise ValueError(f"rois: row {k} has batch_index {index[k].item():g}; expected an integer in "
                         f"[0, {features.shape[0]})")
    negative = (plain[:, 3] < 0) | (plain[:, 4] < 0)
    if bool(negative.any()):
        k = int(torch.nonzero(negative)[0])
        raise ValueError(f"rois: row {k} has w = {plain[k, 3].item():g}, h = {plain[k, 4].item():g}; both must be >= 0")
    if isinstance(output_size, (tuple, list)) and len(output_size) == 2:
        size = tuple(check_int(n, "output_size", low=1) for n in output_size)
    elif isinstance(output_size, (tuple, list)):
        raise ValueError(f"output_size: expected (oh, ow) or one integer, got {output_size!r:.60}")
    else:
        size = (check_int(output_size, "output_size", low=1),) * 2
    scale = check_float(spatial_scale, "spatial_scale", low=0)
    if scale == 0:
        raise ValueError("spatial_scale: expected a number > 0, got 0.0")
    s = check_int(sampling_ratio, "sampling_ratio", low=1)
    return features, rois, size, scale, s
