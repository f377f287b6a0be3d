"""Box coding: grasp rectangles as offsets from their anchors, and back (Jiang et al. 2021, eq. (4)-(5)).

A detector does not regress a rectangle ``[x, y, w, h, theta]`` directly but
its offsets ``v`` from the anchor ``[x_a, y_a, w_a, h_a, theta_a]`` it starts
from (pixels and radians, the grasp convention of :mod:`course_lib.grasp`):

* eq. (4): ``v_x = (x - x_a) / w_a``, ``v_y = (y - y_a) / h_a``,
  ``v_w = log(w / w_a)``, ``v_h = log(h / h_a)``;
* eq. (5): ``v_theta = theta - theta_a + k pi``, k the integer that puts it in
  the grasp period [-pi/2, pi/2) (a grasp is the same grasp turned by pi, so
  the nearest turn is always the one to learn): :func:`wrap_angle`.

The centre offsets are taken along the image axes, as the paper writes them
(not in the anchor's rotated frame).  Each offset is multiplied by
``weights[i]`` on encoding and divided by it on decoding (the weights of
torchvision's box coder; ours to offer, the paper uses none: all 1).

``angle='direct'`` is the paper's coding above.  The RetinaNet's Euler region
regression (NeuroGrasp, eq. (5)) codes the angle on its own, as a point on the
unit circle, not relative to the anchor (its anchors have no angle):

* ``'euler'`` (the paper's): ``(t_Im, t_Re) = (sin theta, cos theta)``, decoded
  as ``theta = atan2(t_Im, t_Re)``;
* ``'euler2'`` (ours): ``(sin 2 theta, cos 2 theta)``, decoded as
  ``atan2(t_Im, t_Re) / 2``.  A grasp is the same grasp turned by pi, so only
  the double angle is continuous over the grasp period: with ``'euler'``,
  89 deg and -89 deg, nearly the same grasp, sit at opposite ends of the
  circle.

With an Euler coding :func:`encode` gives (N, 6): the four box offsets of
eq. (4) and the two angle terms; :func:`decode` reads them back.
:func:`encode_angle` and :func:`decode_angle` are the angle part alone.

Tensors in, tensors out: torch tensors keep their floating dtype and device
(the anchors' decide); numpy arrays and lists become float32 tensors on CPU.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.checks import check_choice, check_float
from course_lib.grasp import normalize_angle

__all__ = ["ANGLE_CODINGS", "ANGLE_DIMS", "DEFAULT_WEIGHTS", "MAX_LOG", "wrap_angle", "encode", "decode",
           "encode_angle", "decode_angle", "as_box_tensor"]

ANGLE_CODINGS = ("direct", "euler", "euler2")
"""The angle codings: ``'direct'`` (Jiang's eq. (5), relative to the anchor), ``'euler'`` (NeuroGrasp's) and ``'euler2'`` (ours)."""

ANGLE_DIMS = {"direct": 1, "euler": 2, "euler2": 2}
"""How many numbers each angle coding regresses per rectangle."""

DEFAULT_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 1.0)
"""Offset weights (v_x, v_y, v_w, v_h, v_theta): all 1, the paper's plain eq. (4)-(5)."""

MAX_LOG = math.log(1000.0 / 16)
"""The largest v_w, v_h that decode exponentiates (a side at most 62.5 times its anchor's), so exp cannot overflow.

Ours, after the bound torchvision's box coder uses; the value is the same.
"""


def wrap_angle(t, period=math.pi):
    """Angles (radians) wrapped into [-period/2, period/2): t + k * period for the integer k that lands there.

    t: a float, a numpy array or a torch tensor; the result is of the same
    kind (a float, a float64 array, a tensor of t's dtype and device).
    period: a positive number, pi for grasps (then numpy input goes through
    :func:`course_lib.grasp.normalize_angle`, exactly).  The result is
    always strictly below period/2: where rounding would give period/2, it
    folds onto -period/2, the same angle.

    >>> wrap_angle(3 * math.pi / 4)
    -0.7853981633974483
    >>> wrap_angle(torch.tensor([math.pi / 2, -math.pi / 2]))
    tensor([-1.5708, -1.5708])
    """
    period = check_float(period, "period")
    if not period > 0:
        raise ValueError(f"period: expected a number > 0, got {period!r}")
    if isinstance(t, torch.Tensor):
        half = period / 2
        out = torch.remainder(t + half, period) - half
        return torch.where(out >= half, out - period, out)  # remainder can round up to period
    if period == math.pi:
        out = normalize_angle(t)
    else:
        half = period / 2
        out = np.mod(np.asarray(t, dtype=np.float64) + half, period) - half
        out = np.where(out >= half, out - period, out)
    return float(out) if np.ndim(t) == 0 and not isinstance(t, np.ndarray) else out


def as_box_tensor(x, name: str, dtype=torch.float32, device=None, positive_sides: bool = False) -> torch.Tensor:
    """``x`` as an (N, 5) tensor of ``dtype`` on ``device``, or ValueError naming ``name``.

    x: an (N, 5) torch tensor, numpy array or nested list of real numbers
    (an empty input gives (0, 5)).  Every value must be finite; with
    ``positive_sides``, columns 2 and 3 (w, h) must be > 0.  A tensor already
    of that dtype and device comes back as is (no copy; gradients flow).

    >>> as_box_tensor([[1, 2, 3, 4, 0.5]], "gt")
    tensor([[1.0000, 2.0000, 3.0000, 4.0000, 0.5000]])
    >>> as_box_tensor([[1, 2, 3]], "gt")
    Traceback (most recent call last):
    ...
    ValueError: gt: expected an (N, 5) array [x, y, w, h, theta], got shape (1, 3)
    """
    if not isinstance(x, torch.Tensor):
        if isinstance(x, (str, bytes, dict)):
            raise ValueError(f"{name}: expected an (N, 5) array [x, y, w, h, theta], got {x!r:.60}")
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected an (N, 5) array [x, y, w, h, theta], got {type(x).__name__}") from None
        if arr.dtype.kind not in "iuf":
            raise ValueError(f"{name}: expected real numbers, got dtype {arr.dtype}")
        x = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float64))
    elif x.dtype == torch.bool or x.is_complex():
        raise ValueError(f"{name}: expected real numbers, got dtype {x.dtype}")
    if x.numel() == 0 and x.dim() <= 2:
        x = x.reshape(0, 5)
    if x.dim() != 2 or x.shape[1] != 5:
        raise ValueError(f"{name}: expected an (N, 5) array [x, y, w, h, theta], got shape {tuple(x.shape)}")
    x = x.to(dtype=dtype, device=device)
    finite = torch.isfinite(x).all(dim=1)
    if not bool(finite.all()):
        i = int(torch.nonzero(~finite)[0])
        raise ValueError(f"{name}: row {i} contains NaN or inf: {x[i].tolist()}")
    if positive_sides:
        ok = (x[:, 2] > 0) & (x[:, 3] > 0)
        if not bool(ok.all()):
            i = int(torch.nonzero(~ok)[0])
            raise ValueError(f"{name}: row {i} has w = {float(x[i, 2]):g}, h = {float(x[i, 3]):g}; both must be > 0")
    return x


def _dtype_device(anchors):
    """The dtype and device the coding works in: a floating anchors tensor's, else float32 on CPU."""
    if isinstance(anchors, torch.Tensor) and anchors.is_floating_point():
        return anchors.dtype, anchors.device
    return torch.float32, None


def _check_weights(weights, like: torch.Tensor) -> torch.Tensor:
    if isinstance(weights, (str, bytes, dict)) or np.ndim(weights) != 1 or len(weights) != 5:
        raise ValueError(f"weights: expected five numbers (v_x, v_y, v_w, v_h, v_theta), got {weights!r:.60}")
    values = [check_float(float(w) if isinstance(w, torch.Tensor) else w, f"weights[{i}]") for i, w in enumerate(weights)]
    for i, w in enumerate(values):
        if not w > 0:
            raise ValueError(f"weights[{i}]: expected a number > 0, got {w!r}")
    return torch.tensor(values, dtype=like.dtype, device=like.device)


def _check_pair(a: torch.Tensor, b: torch.Tensor, name_a: str, name_b: str) -> None:
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{name_a} and {name_b}: expected one row each per anchor, got {a.shape[0]} and {b.shape[0]} rows")


def encode(gt, anchors, weights=DEFAULT_WEIGHTS, angle="direct") -> torch.Tensor:
    """Offsets of ground-truth rectangles from their anchors, eq. (4)-(5): (N, 5) ``[v_x, v_y, v_w, v_h, v_theta]``.

    gt: (N, 5) rectangles ``[x, y, w, h, theta]`` (pixels, radians), row i the
    target of anchor i; anchors: (N, 5), w, h > 0; weights: five positive
    numbers, each offset multiplied by its weight; angle: the angle coding
    (``'direct'``, see the module docstring).  v_theta is in
    [-pi/2, pi/2) times its weight.  The result has the anchors' dtype and
    device when they are a floating tensor, else float32.

    Raises ValueError naming the argument for a bad shape, NaN or inf, a side
    <= 0, row counts that differ or an unknown angle coding.

    >>> a = torch.tensor([[100.0, 50.0, 12.0, 8.0, math.pi / 3]])
    >>> g = torch.tensor([[103.0, 48.0, 24.0, 8.0, -math.pi / 2]])
    >>> encode(g, a)  # 3/12, -2/8, log 2, log 1, -pi/2 - pi/3 + pi = pi/6
    tensor([[ 0.2500, -0.2500,  0.6931,  0.0000,  0.5236]])
    """
    check_choice(angle, "angle", ANGLE_CODINGS)
    dtype, device = _dtype_device(anchors)
    a = as_box_tensor(anchors, "anchors", dtype, device, positive_sides=True)
    g = as_box_tensor(gt, "gt", dtype, a.device, positive_sides=True)
    _check_pair(g, a, "gt", "anchors")
    w = _check_weights(weights, a)
    box = torch.stack([
        (g[:, 0] - a[:, 0]) / a[:, 2],  # eq. (4): v_x = (x - x_a) / w_a
        (g[:, 1] - a[:, 1]) / a[:, 3],  #          v_y = (y - y_a) / h_a
        torch.log(g[:, 2] / a[:, 2]),  #          v_w = log(w / w_a)
        torch.log(g[:, 3] / a[:, 3]),  #          v_h = log(h / h_a)
    ], dim=1)
    if angle == "direct":
        turn = wrap_angle(g[:, 4] - a[:, 4])[:, None]  # eq. (5): v_theta = theta - theta_a + k pi, in [-pi/2, pi/2)
    else:
        turn = encode_angle(g[:, 4], angle)  # the angle alone, on the unit circle
    return torch.cat([box * w[:4], turn * w[4]], dim=1)


def decode(deltas, anchors, weights=DEFAULT_WEIGHTS, max_log=MAX_LOG, angle="direct") -> torch.Tensor:
    """Rectangles from offsets and anchors, the inverse of :func:`encode`: (N, 5) ``[x, y, w, h, theta]``.

    deltas: (N, 5) offsets ``[v_x, v_y, v_w, v_h, v_theta]`` (as :func:`encode`
    gives, or a head predicts; gradients flow through); anchors: (N, 5), w,
    h > 0; weights: as given to :func:`encode` (each offset is divided by
    its weight); max_log: v_w and v_h are clamped to at most this before
    ``exp`` (``MAX_LOG``); angle: the angle coding.  theta is normalised to
    [-pi/2, pi/2), so ``decode(encode(g, a), a) == g`` for normalised g.
    The result has the anchors' dtype and device when they are a floating
    tensor, else float32.

    >>> a = torch.tensor([[100.0, 50.0, 12.0, 8.0, math.pi / 3]])
    >>> decode(torch.tensor([[0.25, -0.25, math.log(2), 0.0, math.pi / 6]]), a)
    tensor([[103.0000,  48.0000,  24.0000,   8.0000,  -1.5708]])
    """
    check_choice(angle, "angle", ANGLE_CODINGS)
    dtype, device = _dtype_device(anchors)
    a = as_box_tensor(anchors, "anchors", dtype, device, positive_sides=True)
    d = _as_deltas(deltas, 4 + ANGLE_DIMS[angle], dtype, a.device)
    _check_pair(d, a, "deltas", "anchors")
    max_log = check_float(max_log, "max_log")
    w = _check_weights(weights, a)
    v, t = d[:, :4] / w[:4], d[:, 4:] / w[4]
    theta = wrap_angle(a[:, 4] + t[:, 0]) if angle == "direct" else decode_angle(t, angle)
    return torch.stack([
        a[:, 0] + v[:, 0] * a[:, 2],  # eq. (4) inverted: x = x_a + v_x w_a
        a[:, 1] + v[:, 1] * a[:, 3],  #                   y = y_a + v_y h_a
        a[:, 2] * torch.exp(v[:, 2].clamp(max=max_log)),  # w = w_a exp(v_w)
        a[:, 3] * torch.exp(v[:, 3].clamp(max=max_log)),  # h = h_a exp(v_h)
        theta,  # eq. (5) inverted (direct: theta = theta_a + v_theta, normalised; Euler: atan2)
    ], dim=1)


def _as_deltas(deltas, width: int, dtype, device) -> torch.Tensor:
    """(N, width) finite float offsets; ValueError naming ``deltas`` otherwise."""
    d = torch.as_tensor(np.asarray(deltas) if not isinstance(deltas, torch.Tensor) else deltas)
    if d.ndim != 2 or d.shape[1] != width:
        raise ValueError(f"deltas: expected shape (N, {width}) for this angle coding, got {tuple(d.shape)}")
    d = d.to(dtype=dtype, device=device)
    if not torch.isfinite(d).all():
        raise ValueError("deltas: contains NaN or inf")
    return d


def encode_angle(theta, angle: str = "euler2") -> torch.Tensor:
    """The angle part of a coding on its own: (N, ANGLE_DIMS[angle]) targets of angles theta (N,), radians.

    'direct': theta normalised to [-pi/2, pi/2) (one column); 'euler': NeuroGrasp's eq. (5) targets
    ``(t_Im, t_Re) = (sin theta, cos theta)``; 'euler2' (ours): ``(sin 2 theta, cos 2 theta)``, the same
    for theta and theta + pi, as a grasp is.  A float tensor keeps its dtype and device.

    >>> encode_angle(torch.tensor([math.pi / 4]), 'euler2').round(decimals=4) + 0.0  # (sin pi/2, cos pi/2)
    tensor([[1., 0.]])
    """
    check_choice(angle, "angle", ANGLE_CODINGS)
    t = torch.as_tensor(theta)
    t = t.to(torch.float32) if not t.is_floating_point() else t
    if t.ndim != 1:
        raise ValueError(f"theta: expected shape (N,), got {tuple(t.shape)}")
    if angle == "direct":
        return wrap_angle(t)[:, None]
    k = 1.0 if angle == "euler" else 2.0
    return torch.stack([torch.sin(k * t), torch.cos(k * t)], dim=1)  # (t_Im, t_Re)


def decode_angle(t, angle: str = "euler2") -> torch.Tensor:
    """Angles (N,) in [-pi/2, pi/2) from the targets (N, ANGLE_DIMS[angle]) that :func:`encode_angle` gives.

    'euler': ``theta = atan2(t_Im, t_Re)`` (eq. (5)), then normalised to the grasp period; 'euler2':
    ``atan2(t_Im, t_Re) / 2``.  atan2 reads only the direction of ``(t_Im, t_Re)``, so a head's output
    need not lie on the unit circle.  Gradients flow through.

    >>> decode_angle(torch.tensor([[0.0, -2.0]]), 'euler2')  # 2 theta = pi: theta = pi/2, the same grasp as -pi/2
    tensor([-1.5708])
    """
    check_choice(angle, "angle", ANGLE_CODINGS)
    t = torch.as_tensor(t)
    t = t.to(torch.float32) if not t.is_floating_point() else t
    if t.ndim != 2 or t.shape[1] != ANGLE_DIMS[angle]:
        raise ValueError(f"t: expected shape (N, {ANGLE_DIMS[angle]}) for angle coding {angle!r}, got {tuple(t.shape)}")
    if angle == "direct":
        return wrap_angle(t[:, 0])
    theta = torch.atan2(t[:, 0], t[:, 1])  # eq. (5): theta = atan2(t_Im, t_Re)
    return wrap_angle(theta / 2 if angle == "euler2" else theta)
