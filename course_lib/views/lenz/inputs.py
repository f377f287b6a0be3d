"""Notebook 05's figures of the detector's inputs and network: patches per channel, whitening, first-layer filters.

* :func:`patch_channels_view` draws one grasp patch per channel, before and
  after whitening; :func:`whitening_view` (the mask-scaling explorer) cuts
  the patch out of a sample, whitens it with or without Lenz's mask scaling
  and reports each channel's visible fraction and scale factor
  (:func:`visible_fractions`, :func:`mask_scale_factors`,
  :func:`grasp_scale_factors`); :func:`whitening_explorer_settings` checks
  the explorer's arguments;
* :func:`filters_view` tiles the first-layer filters per modality, fading
  the modalities a unit does not use.
"""

from __future__ import annotations

import html as _html
from typing import Mapping, Sequence

import cv2
import numpy as np

from course_lib import viz
from course_lib.checks import check_int, check_sample
from course_lib.grasp import as_grasps
from course_lib.lenz.patches import RGB_TO_YUV, channel_layout, extract_patches, sample_channels
from course_lib.lenz.ssae import first_layer_filters, filter_grid, modality_usage
from course_lib.lenz.whitening import WhiteningStats, whiten
from course_lib.views.lenz.drawing import (LABEL_H, ROW_LABEL_W, checkerboard, close_up, diverging_rgb, draw_text,
                                           stack_rows, with_title, zoom_image, zoomed_grasps)

__all__ = ["FILTER_TITLE_SCALE", "visible_fractions", "mask_scale_factors", "patch_channels_view", "grasp_channels",
           "whitening_view", "grasp_scale_factors", "whitening_explorer_settings", "filters_view"]

#: The font scale of :func:`filters_view`'s grid titles: the grids are wide and shown shrunk, so the
#: letters are drawn about 17 px tall to stay readable at the size a notebook shows them.
FILTER_TITLE_SCALE = 0.7


# ----------------------------------------------------------------------------- mask scaling


def _check_masks(masks, name: str = "masks") -> np.ndarray:
    m = np.asarray(masks)
    if m.dtype != bool or m.ndim not in (3, 4):
        raise ValueError(f"{name}: expected a bool (C, S, S) or (N, C, S, S) mask, got {m.dtype} {m.shape}")
    return m[None] if m.ndim == 3 else m


def visible_fractions(masks) -> np.ndarray:
    """The fraction of each patch channel that is visible (valid).

    masks: (N, C, S, S) bool (or one (C, S, S) patch's).  Returns (N, C)
    float64 in [0, 1] (for one patch, (1, C)).  Padding outside the
    rectangle counts as not visible, as in ``whiten``.

    >>> m = np.zeros((1, 2, 2, 2), bool); m[0, 0] = True; m[0, 1, 0, 0] = True
    >>> visible_fractions(m).tolist()
    [[1.0, 0.25]]
    """
    m = _check_masks(masks)
    return m.reshape(m.shape[0], m.shape[1], -1).mean(axis=2)


def mask_scale_factors(masks, min_visible: float = 0.6) -> np.ndarray:
    """Lenz's mask scaling: the factor ``1 / max(visible fraction, min_visible)`` per patch channel.

    ``whiten(..., mask_scaling=True)`` multiplies every visible entry of a
    channel by this factor, so a half-hidden channel speaks as loudly as a
    whole one would; the floor ``min_visible`` (0.6) keeps a nearly hidden
    channel from being blown up.  masks: (N, C, S, S) bool.  Returns (N, C)
    float64 in [1, 1 / min_visible].

    >>> m = np.zeros((1, 2, 2, 2), bool); m[0, 0] = True; m[0, 1, 0, 0] = True
    >>> mask_scale_factors(m).round(4).tolist()      # 1 / 1 and 1 / max(0.25, 0.6)
    [[1.0, 1.6667]]
    """
    mv = float(min_visible)
    if not 0 < mv <= 1:
        raise ValueError(f"min_visible: expected a fraction in (0, 1], got {min_visible!r}")
    return 1.0 / np.maximum(visible_fractions(masks), mv)


# ----------------------------------------------------------------------------- one patch, per channel


def _channel_names(names, c: int) -> list[str]:
    if names is None:
        for kind in ("lenz", "wang"):
            layout = channel_layout(kind)[0]
            if len(layout) == c:
                return list(layout)
        return [f"ch {i}" for i in range(c)]
    names = [str(n) for n in names]
    if len(names) != c:
        raise ValueError(f"channel_names: expected {c} names (one per channel), got {len(names)}")
    return names


def patch_channels_view(patch, mask, whitened=None, channel_names=None, *, vmax: float = 3.0, zoom: int = 3,
                        pad: int = 3) -> np.ndarray:
    """One grasp patch per channel: a column per channel, a row per stage.

    patch: (C, S, S) float (or (1, C, S, S)), one patch of
    :func:`course_lib.lenz.patches.extract_patches`, in the channels' units.
    mask: the same shape, bool (True = visible).  whitened: the patch's
    whitened features, (D,) with D = C*S*S in channel-major order, or
    (C, S, S), or (1, D); or a dict ``{row label: features}`` for several
    rows (e.g. with and without mask scaling); None: the patch row only.
    channel_names: C column titles (default: Lenz's or Wang's names for 7 or
    9 channels).

    Row 'patch': each channel on its own grey scale, its smallest visible
    value black, its largest white.  Whitened rows: the diverging colours of
    :func:`diverging_rgb` on one fixed scale, +-``vmax`` (whitened units, about
    standard deviations), the same for every channel and row, so that mask
    scaling's larger values show as stronger colour.  Masked entries (the
    mask is False: missing data, outliers and the padding outside the
    rectangle) are a grey checkerboard in every row; their whitened value is
    exactly 0.  zoom: pixels per patch pixel; pad: pixels between tiles.
    Returns (rows, cols, 3) uint8.

    >>> P = np.zeros((2, 4, 4), np.float32); P[0, :, 2:] = 1.0
    >>> M = np.ones(P.shape, bool); M[1, :2] = False
    >>> img = patch_channels_view(P, M, whitened=P.reshape(-1), channel_names=["a", "b"], zoom=2)
    >>> img.dtype, img.shape[2]
    (dtype('uint8'), 3)
    """
    p = np.asarray(patch, dtype=np.float64)
    if p.ndim == 4 and p.shape[0] == 1:
        p = p[0]
    if p.ndim != 3 or p.shape[1] != p.shape[2]:
        raise ValueError(f"patch: expected one (C, S, S) patch, got shape {np.shape(patch)}")
    m = _check_masks(mask, "mask")
    if m.shape != (1,) + p.shape:
        raise ValueError(f"mask: expected shape {p.shape} (like patch), got {np.shape(mask)}")
    m = m[0]
    c, s = p.shape[0], p.shape[1]
    names = _channel_names(channel_names, c)
    if int(zoom) != zoom or zoom < 1:
        raise ValueError(f"zoom: expected an integer >= 1, got {zoom!r}")
    zoom = int(zoom)
    if whitened is None:
        rows = {}
    elif isinstance(whitened, Mapping):
        rows = dict(whitened)
    else:
        rows = {"whitened": whitened}
    stages = {}
    for label, x in rows.items():
        a = np.asarray(x, dtype=np.float64)
        if a.size != c * s * s:
            raise ValueError(f"whitened: {label!r} has {a.size} values, the patch has C*S*S = {c * s * s}")
        stages[str(label)] = a.reshape(c, s, s)

    checker = checkerboard((s * zoom, s * zoom), max(zoom, 2))
    hidden = (~m).repeat(zoom, axis=1).repeat(zoom, axis=2)

    def tile(rgb_small: np.ndarray, ci: int) -> np.ndarray:
        return np.where(hidden[ci][..., None], checker, zoom_image(rgb_small, zoom))

    raw_tiles = []
    for ci in range(c):
        vals = p[ci]
        vis = m[ci] & np.isfinite(vals)
        lo, hi = (float(vals[vis].min()), float(vals[vis].max())) if vis.any() else (0.0, 1.0)
        g = np.clip((np.nan_to_num(vals) - lo) / (hi - lo), 0, 1) if hi > lo else np.full(vals.shape, 0.5)
        raw_tiles.append(tile(np.repeat(np.round(255 * g).astype(np.uint8)[..., None], 3, axis=2), ci))
    grid_rows = [("patch", raw_tiles)]
    for label, x in stages.items():
        grid_rows.append((label, [tile(diverging_rgb(x[ci], vmax), ci) for ci in range(c)]))

    out = _labelled_grid(grid_rows, names, s * zoom, pad)
    if stages:
        out = viz.side_by_side(out, _diverging_bar(out.shape[0], vmax), pad=pad)
    return out


def _labelled_grid(grid_rows: list, names: list[str], tw: int, pad: int) -> np.ndarray:
    """Rows of ``tw``-pixel tiles, each row labelled on its left, the columns titled by ``names`` on top."""
    c = len(names)
    label_w = max(ROW_LABEL_W, 8 + max(cv2.getTextSize(lbl, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0][0]
                                        for lbl, _ in grid_rows))
    header = np.full((LABEL_H, label_w + c * tw + (c - 1) * pad, 3), 255, np.uint8)
    for ci, name in enumerate(names):
        draw_text(header, name, (label_w + ci * (tw + pad) + 2, LABEL_H - 4))
    body = []
    for lbl, tiles in grid_rows:
        left = np.full((tw, label_w, 3), 255, np.uint8)
        for k, line in enumerate(lbl.split("\n")):
            draw_text(left, line, (2, tw // 2 + 4 + 14 * k))
        body.append(np.concatenate([left, viz.side_by_side(*tiles, pad=pad)], axis=1))
    return stack_rows(header, *body, pad=pad)


def _diverging_bar(height: int, vmax: float, width: int = 12) -> np.ndarray:
    """A vertical colour bar of :func:`diverging_rgb` from +vmax (top) to -vmax, with its ends labelled."""
    h = max(height - 2 * LABEL_H, 8)
    bar = np.repeat(diverging_rgb(np.linspace(vmax, -vmax, h), vmax)[:, None], width, axis=1)
    out = np.full((height, width + 36, 3), 255, np.uint8)
    out[LABEL_H:LABEL_H + h, :width] = bar
    draw_text(out, f"+{vmax:g}", (0, LABEL_H - 4), 0.35)
    draw_text(out, f"-{vmax:g}", (0, min(height - 3, LABEL_H + h + 12)), 0.35)
    draw_text(out, "0", (width + 3, LABEL_H + h // 2 + 4), 0.35)
    return out


# ----------------------------------------------------------------------------- whitening, from a sample


def grasp_channels(sample: dict, kind: str = "lenz") -> tuple[np.ndarray, np.ndarray]:
    """The channel stack of a sample for ``kind`` ('lenz': 7 channels, 'wang': 9), with its validity.

    :func:`course_lib.lenz.patches.sample_channels` (``lenz_channels`` or
    ``wang_channels`` of ``sample['rgb']``, ``['depth']`` and ``['K']``)
    after :func:`course_lib.checks.check_sample`: ``(channels (H, W, C)
    float32, valid (H, W, C) bool)``.  Compute it once per sample and pass
    it to :func:`whitening_view` when the same sample is viewed many times.
    """
    return sample_channels(check_sample(sample), kind)


def _one_grasp(grasp, name: str = "grasp") -> np.ndarray:
    g = as_grasps(grasp, name)[:, :5]
    if g.shape[0] != 1:
        raise ValueError(f"{name}: expected one grasp [x, y, w, h, theta], got {g.shape[0]}")
    return g


def _grasp_patch(sample: dict, grasp, stats, channels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grasp (1, 5), patch (1, C, S, S), mask) of one grasp of a sample, its arguments checked."""
    check_sample(sample)
    if not isinstance(stats, WhiteningStats):
        raise ValueError(f"stats: expected WhiteningStats (fit_whitening), got {type(stats).__name__}")
    g = _one_grasp(grasp)
    ch, ok = grasp_channels(sample, stats.kind) if channels is None else channels
    P, M = extract_patches(ch, g, stats.size, valid=ok, kind=stats.kind)
    return g, P, M


def _scale_factors(M: np.ndarray, stats, mask_scaling: bool) -> np.ndarray:
    return mask_scale_factors(M, stats.min_visible)[0] if mask_scaling else np.ones(M.shape[1])


def grasp_scale_factors(sample: dict, grasp, stats: WhiteningStats, mask_scaling: bool = True, *,
                        channels=None) -> np.ndarray:
    """(C,) the factor whitening applies to each channel of one grasp's patch: what :func:`whitening_view` reports.

    ``mask_scale_factors`` of the patch's mask with mask scaling, ones
    without.  Arguments as :func:`whitening_view`.
    """
    _, _, M = _grasp_patch(sample, grasp, stats, channels)
    return _scale_factors(M, stats, mask_scaling)


def whitening_view(sample: dict, grasp, stats: WhiteningStats, mask_scaling: bool = True, *, channels=None,
                   vmax: float = 3.0, zoom: int = 3) -> tuple[bytes, str]:
    """What the mask-scaling explorer shows: one grasp's patch before and after whitening.

    sample: a sample dict (``rgb``, ``depth``, ``K``).  grasp: one rectangle
    ``[x, y, w, h, theta]`` (pixels, radians).  stats: fitted
    :class:`~course_lib.lenz.whitening.WhiteningStats` (its kind picks the
    channels, its size the patch).  mask_scaling: whiten with Lenz's step 5
    (True) or without (False).  channels: ``grasp_channels(sample,
    stats.kind)``, when already computed.

    The image: the sample with the rectangle drawn, a close-up of it, and
    :func:`patch_channels_view` of the patch and its whitened features.  The
    HTML: a table with, per channel, its visible fraction f in the patch,
    the scale factor applied to its visible entries
    (``class="scale-<i>"``: 1/max(f, min_visible) with mask scaling, 1
    without), and the largest whitened magnitude; plus the mode
    (``class="mask-scaling"``: 'on' or 'off').

    Returns ``(png_bytes, html)``.
    """
    g, P, M = _grasp_patch(sample, grasp, stats, channels)
    X, _ = whiten(P, M, stats, mask_scaling=bool(mask_scaling))
    label = "whitened\n(scaled)" if mask_scaling else "whitened\n(unscaled)"
    grid = patch_channels_view(P[0], M[0], {label: X[0]}, stats.channel_names, vmax=vmax, zoom=zoom)
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    crop, x0, y0, z = close_up(rgb, g, 4, 8)
    close = viz.draw_grasps(crop, zoomed_grasps(g, x0, y0, z), thickness=1, labels=False)
    scene = viz.draw_grasps(rgb, g, thickness=1, labels=False)
    png = viz.to_png(viz.side_by_side(scene, close, grid, pad=6))

    frac = visible_fractions(M)[0]
    factor = _scale_factors(M, stats, mask_scaling)
    peak = np.abs(X[0].reshape(stats.n_channels, -1)).max(axis=1)
    rows = "".join(
        f"<tr><td>{_html.escape(name)}</td><td>{_html.escape(stats.modality_names[int(grp)])}</td>"
        f'<td class="frac-{i}">{frac[i]:.3f}</td><td class="scale-{i}">{factor[i]:.3f}</td>'
        f"<td>{peak[i]:.2f}</td></tr>"
        for i, (name, grp) in enumerate(zip(stats.channel_names, stats.channel_groups)))
    mode = "on" if mask_scaling else "off"
    report = (
        f'<div><b>Mask scaling: <span class="mask-scaling">{mode}</span></b>'
        f"<table><tr><th>channel</th><th>modality</th><th>visible f</th><th>scale</th><th>max |x|</th></tr>"
        f"{rows}</table><small>scale = 1 / max(f, {stats.min_visible:g}) with mask scaling, 1 without; "
        f"masked entries are 0 either way</small></div>")
    return png, report


def whitening_explorer_settings(sample: dict, stats, grasp_index: int = 0) -> np.ndarray:
    """The mask-scaling explorer's arguments, checked: the sample's grasps, (M, 5), M >= 1.

    sample: a sample dict with ``rgb``, ``depth``, ``K`` and ``grasps``.
    stats: fitted ``WhiteningStats``.  grasp_index: the grasp shown first,
    an integer in [0, M).
    """
    check_sample(sample, keys=("rgb", "depth", "K", "grasps"))
    if not isinstance(stats, WhiteningStats):
        raise ValueError(f"stats: expected WhiteningStats (fit_whitening), got {type(stats).__name__}")
    grasps = as_grasps(sample["grasps"], "sample['grasps']")[:, :5]
    if len(grasps) == 0:
        raise ValueError("sample: 'grasps' is empty; the explorer needs at least one grasp")
    check_int(grasp_index, "grasp_index", low=0, high=len(grasps) - 1)
    return grasps


# ----------------------------------------------------------------------------- first-layer filters


def _yuv_to_rgb_filters(f: np.ndarray) -> np.ndarray:
    """(H, 3, s, s) filters over (Y, U, V) as the equivalent filters over (R, G, B).

    A unit's response to colour is ``w_yuv . (A rgb) = (A^T w_yuv) . rgb``
    with A the RGB -> YUV matrix, so its filter in RGB is ``A^T w_yuv``.
    """
    return np.einsum("ck,hcyx->hkyx", RGB_TO_YUV.astype(np.float64), f)


def filters_view(ae, modality_names: Sequence[str] | None = None, *, size: int | None = None,
                 max_units: int | None = 50, usage_threshold: float = 0.25, ncols: int | None = None,
                 zoom: int = 3, yuv_as_rgb: bool = True) -> np.ndarray:
    """The first-layer filters, one grid per modality, units in the same places in every grid.

    ae: a :class:`~course_lib.lenz.ssae.SparseAutoencoder`, a stack from
    ``pretrain_stack`` or a ``GraspScorer`` (its first layer).
    modality_names: grid titles, in group order (default: the layer's own).
    size: the patch side (default: the layer's ``patch_size``).  max_units:
    show the first this many units (None: all).  Each unit's filter in a
    modality is drawn by :func:`~course_lib.lenz.ssae.filter_grid` (mid-grey
    0, scaled by its own largest magnitude; a 3-channel modality in colour,
    others in grey side by side).  With ``yuv_as_rgb``, a 'colour YUV'
    modality is drawn as the equivalent RGB filter (see
    ``_yuv_to_rgb_filters``), so its colours are the colours the unit likes.
    Where a unit does not use a modality (:func:`~course_lib.lenz.ssae.modality_usage`
    with ``usage_threshold``: its largest weight there is below that
    fraction of its largest weight anywhere) the tile is faded to a quarter
    of its contrast around a light grey: the structured penalty's work shows
    as faded tiles.
    Returns (rows, cols, 3) uint8.
    """
    filt = first_layer_filters(ae, size, modality_names)
    usage = modality_usage(ae, usage_threshold)
    n_units = next(iter(filt.values())).shape[0]
    n_show = n_units if max_units is None else max(1, min(int(max_units), n_units))
    ncols = max(1, int(np.ceil(np.sqrt(n_show))) if ncols is None else int(ncols))
    grids = []
    for r, (name, f) in enumerate(filt.items()):
        f = f[:n_show].astype(np.float64)
        if yuv_as_rgb and f.shape[1] == 3 and "yuv" in str(name).lower():
            f = _yuv_to_rgb_filters(f)
        tiles = []
        for j in range(n_show):  # one tile per unit (a loop over units, not pixels)
            t = filter_grid(f[j:j + 1], ncols=1, pad=0, zoom=zoom).astype(np.float64)
            if not usage[j, r]:
                t = 200.0 + 0.25 * (t - 128.0)  # a quarter of the contrast, around a light grey
            tiles.append(np.clip(np.round(t), 0, 255).astype(np.uint8))
        th, tw = tiles[0].shape[:2]
        nrows = -(-n_show // ncols)
        grid = np.full((nrows * (th + 1) + 1, ncols * (tw + 1) + 1, 3), 255, np.uint8)
        for j, t in enumerate(tiles):
            q, k = divmod(j, ncols)
            grid[1 + q * (th + 1):1 + q * (th + 1) + th, 1 + k * (tw + 1):1 + k * (tw + 1) + tw] = t
        used = int(usage[:n_show, r].sum())
        grids.append(with_title(grid, f"{name}: used by {used}/{n_show}", FILTER_TITLE_SCALE))
    return viz.side_by_side(*grids, pad=8)

