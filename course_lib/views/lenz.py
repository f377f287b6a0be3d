"""Seeing the Lenz detector work: the pictures and reports of notebook 05.

Every function here is pure: numpy arrays (and a detector or score
function) in, a uint8 RGB image or ``(png_bytes, html)`` out, the inputs left
alone.  The widgets in :mod:`course_lib.widgets` make one call into one of
them per change.

* the inputs: :func:`patch_channels_view` draws one grasp patch per channel,
  before and after whitening; :func:`whitening_view` (the mask-scaling
  explorer) cuts the patch out of a sample, whitens it with or without
  Lenz's mask scaling and reports each channel's visible fraction and
  scale factor (:func:`visible_fractions`, :func:`mask_scale_factors`);
* the network: :func:`filters_view` tiles the first-layer filters per
  modality, fading the modalities a unit does not use;
* the search: :func:`score_heatmap` / :func:`heatmap_view` score the sliding
  window's rectangles of one angle over position (:func:`heatmap_strip`:
  several angles side by side);
  :func:`cascade_view` draws the cascade's two stages,
  :func:`closed_loop_views` the closed loop's rounds one by one, and
  :func:`evaluations_html` puts the searches' network evaluations side by
  side;
* the answer: :func:`final_view`, the prediction over the ground truth.

Colours: grasp scores (probabilities) run through OpenCV's 'turbo' map,
dark blue (0) to dark red (1); whitened values through a diverging map,
blue (negative), white (0), red (positive), clipped at +-``vmax``; masked
patch entries are a grey checkerboard.
"""

from __future__ import annotations

import html as _html
from typing import Callable, Mapping, Sequence

import cv2
import numpy as np

from course_lib import viz
from course_lib.checks import check_int, check_sample
from course_lib.grasp import as_grasps, to_corners
from course_lib.lenz.patches import _RGB_TO_YUV, channel_layout, extract_patches, lenz_channels, wang_channels
from course_lib.lenz.search import (DEFAULT_HEIGHTS_PX, DEFAULT_WIDTHS_PX, SearchResult, lenz_step_px,
                                    sliding_window_candidates)
from course_lib.lenz.ssae import first_layer_filters, filter_grid, modality_usage
from course_lib.lenz.whitening import WhiteningStats, whiten
from course_lib.views.metric import draw_comparison

__all__ = [
    "MASKED_COLORS",
    "ELITE_COLOR",
    "MEAN_COLOR",
    "diverging_rgb",
    "score_rgb",
    "visible_fractions",
    "mask_scale_factors",
    "patch_channels_view",
    "grasp_channels",
    "whitening_view",
    "grasp_scale_factors",
    "filters_view",
    "score_function",
    "heatmap_candidates",
    "score_heatmap",
    "heatmap_view",
    "heatmap_strip",
    "HEATMAP_ANGLES_DEG",
    "heatmap_explorer_settings",
    "segment_classes",
    "whitening_explorer_settings",
    "is_detector",
    "search_setting",
    "cascade_view",
    "closed_loop_views",
    "evaluations_html",
    "final_view",
]

#: The two greys of the checkerboard that marks masked patch entries.
MASKED_COLORS = ((70, 70, 70), (110, 110, 110))
#: The closed loop's elites (the rectangles its Gaussians are fitted to).
ELITE_COLOR = (255, 255, 255)
#: The fitted means of the closed loop's Gaussians, and the best rectangle of a heat map.
MEAN_COLOR = (255, 0, 255)

_LABEL_H = 16  # pixels of header above a tile grid
#: The font scale of :func:`filters_view`'s grid titles: the grids are wide and shown shrunk, so the
#: letters are drawn about 17 px tall to stay readable at the size a notebook shows them.
FILTER_TITLE_SCALE = 0.7
_ROW_LABEL_W = 78  # pixels of row labels left of it


# ----------------------------------------------------------------------------- colours


def diverging_rgb(values, vmax: float) -> np.ndarray:
    """Colour signed values: blue (-vmax and below), white (0), red (+vmax and above).

    values: any-shape float array.  vmax: the magnitude at the ends (> 0).
    Returns ``values.shape + (3,)`` uint8 RGB.  NaN is drawn white (0).

    >>> diverging_rgb(np.array([-2.0, 0.0, 1.0]), vmax=2.0).tolist()
    [[0, 0, 255], [255, 255, 255], [255, 128, 128]]
    """
    vmax = float(vmax)
    if not (np.isfinite(vmax) and vmax > 0):
        raise ValueError(f"vmax: expected a positive number, got {vmax!r}")
    t = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64) / vmax), -1.0, 1.0)
    fade = 255.0 * (1.0 - np.abs(t))  # the two colour channels that fade from white
    out = np.empty(t.shape + (3,))
    out[..., 0] = np.where(t < 0, fade, 255.0)
    out[..., 1] = fade
    out[..., 2] = np.where(t > 0, fade, 255.0)
    return np.round(out).astype(np.uint8)


def score_rgb(scores, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    """Colour scores with OpenCV's 'turbo' map: ``lo`` dark blue, ``hi`` dark red.

    scores: (N,) floats (clipped to [lo, hi]).  Returns (N, 3) uint8 RGB.

    >>> c = score_rgb([0.0, 1.0])
    >>> bool(c[0, 2] > c[0, 0]), bool(c[1, 0] > c[1, 2])    # low: blue, high: red
    (True, True)
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise ValueError(f"lo, hi: expected finite lo < hi, got {lo!r}, {hi!r}")
    level = np.round(np.clip((np.nan_to_num(s, nan=lo) - lo) / (hi - lo), 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.applyColorMap(level.reshape(-1, 1), cv2.COLORMAP_TURBO)[:, 0, ::-1].copy()


def _checker(shape: tuple[int, int], cell: int) -> np.ndarray:
    """(H, W, 3) uint8 grey checkerboard of ``cell``-pixel squares (MASKED_COLORS)."""
    yy, xx = np.indices(shape)
    odd = ((yy // cell + xx // cell) % 2).astype(bool)
    return np.where(odd[..., None], np.array(MASKED_COLORS[1], np.uint8), np.array(MASKED_COLORS[0], np.uint8))


def _zoom(img: np.ndarray, zoom: int) -> np.ndarray:
    return img.repeat(zoom, axis=0).repeat(zoom, axis=1) if zoom > 1 else img


def _label(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.4) -> None:
    """Dark text on a light background (in place)."""
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (20, 20, 20), 1, cv2.LINE_AA)


def _stack_rows(*imgs, pad: int = 4) -> np.ndarray:
    """Images top to bottom, left-aligned on white."""
    rgbs = [viz.side_by_side(im, pad=0) for im in imgs]  # (H, W, 3) uint8 copies
    width = max(im.shape[1] for im in rgbs)
    out = np.full((sum(im.shape[0] for im in rgbs) + pad * (len(rgbs) - 1), width, 3), 255, np.uint8)
    y = 0
    for im in rgbs:
        out[y:y + im.shape[0], :im.shape[1]] = im
        y += im.shape[0] + pad
    return out


def _title_height(scale: float) -> int:
    """The height of :func:`_title`'s text strip (less its 2-pixel margin) for a font scale."""
    (_, th), base = cv2.getTextSize("Ag", cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return max(_LABEL_H, th + base + 5)


def _title(img: np.ndarray, text: str, scale: float = 0.4) -> np.ndarray:
    """``img`` with a white strip of text above it (``scale``: the font scale; the strip fits the text)."""
    _, base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    height = _title_height(scale)
    strip = np.full((height + 2, img.shape[1], 3), 255, np.uint8)
    _label(strip, text, (2, height - base - 1), scale)
    return _stack_rows(strip, img, pad=0)


#: The font scale of the captions drawn on scene images (letters about 12 px tall).
CAPTION_SCALE = 0.5


def _wrap(text: str, width_px: int, scale: float) -> list[str]:
    """``text`` broken at spaces into lines at most ``width_px`` wide (a word longer than that gets its own line)."""
    lines, line = [], ""
    for word in text.split(" "):
        trial = f"{line} {word}" if line else word
        if line and cv2.getTextSize(trial, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] > width_px:
            lines.append(line)
            line = word
        else:
            line = trial
    return lines + [line]


def _caption(img: np.ndarray, text: str, scale: float = CAPTION_SCALE) -> np.ndarray:
    """``img`` with white text on a darkened band along its top, wrapped onto more lines where it is too long.

    The font scale is ``scale`` on images at least 346 px wide (a DAVIS346 frame: letters about 12 px
    tall), smaller in proportion on narrower ones, so a caption never hides most of a small image.
    """
    out = img.copy()
    scale = scale * min(1.0, out.shape[1] / 346.0)
    lines = _wrap(text, out.shape[1] - 8, scale)
    (_, th), base = cv2.getTextSize("Ag", cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    step = th + base + 3
    widest = max(cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] for line in lines)
    band = out[:step * len(lines) + 4, :min(widest + 8, out.shape[1])]
    band[...] = (0.35 * band).astype(np.uint8)
    for k, line in enumerate(lines):
        cv2.putText(out, line, (4, th + 3 + k * step), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return out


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

    checker = _checker((s * zoom, s * zoom), max(zoom, 2))
    hidden = (~m).repeat(zoom, axis=1).repeat(zoom, axis=2)

    def tile(rgb_small: np.ndarray, ci: int) -> np.ndarray:
        return np.where(hidden[ci][..., None], checker, _zoom(rgb_small, zoom))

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

    tw = s * zoom
    label_w = max(_ROW_LABEL_W, 8 + max(cv2.getTextSize(lbl, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0][0]
                                        for lbl, _ in grid_rows))
    header = np.full((_LABEL_H, label_w + c * tw + (c - 1) * pad, 3), 255, np.uint8)
    for ci, name in enumerate(names):
        _label(header, name, (label_w + ci * (tw + pad) + 2, _LABEL_H - 4))
    body = []
    for lbl, tiles in grid_rows:
        left = np.full((tw, label_w, 3), 255, np.uint8)
        for k, line in enumerate(lbl.split("\n")):
            _label(left, line, (2, tw // 2 + 4 + 14 * k))
        body.append(np.concatenate([left, viz.side_by_side(*tiles, pad=pad)], axis=1))
    out = _stack_rows(header, *body, pad=pad)
    if stages:
        out = viz.side_by_side(out, _diverging_bar(out.shape[0], vmax), pad=pad)
    return out


def _diverging_bar(height: int, vmax: float, width: int = 12) -> np.ndarray:
    """A vertical colour bar of :func:`diverging_rgb` from +vmax (top) to -vmax, with its ends labelled."""
    h = max(height - 2 * _LABEL_H, 8)
    bar = np.repeat(diverging_rgb(np.linspace(vmax, -vmax, h), vmax)[:, None], width, axis=1)
    out = np.full((height, width + 36, 3), 255, np.uint8)
    out[_LABEL_H:_LABEL_H + h, :width] = bar
    _label(out, f"+{vmax:g}", (0, _LABEL_H - 4), 0.35)
    _label(out, f"-{vmax:g}", (0, min(height - 3, _LABEL_H + h + 12)), 0.35)
    _label(out, "0", (width + 3, _LABEL_H + h // 2 + 4), 0.35)
    return out


# ----------------------------------------------------------------------------- whitening, from a sample


def grasp_channels(sample: dict, kind: str = "lenz") -> tuple[np.ndarray, np.ndarray]:
    """The channel stack of a sample for ``kind`` ('lenz': 7 channels, 'wang': 9), with its validity.

    ``lenz_channels`` or ``wang_channels`` of ``sample['rgb']``,
    ``['depth']`` and ``['K']``: ``(channels (H, W, C) float32, valid
    (H, W, C) bool)``.  Compute it once per sample and pass it to
    :func:`whitening_view` when the same sample is viewed many times.
    """
    check_sample(sample)
    if kind == "lenz":
        return lenz_channels(sample["rgb"], sample["depth"], sample["K"])
    if kind == "wang":
        return wang_channels(sample["rgb"], sample["depth"], sample["K"])
    raise ValueError(f"kind: expected 'lenz' or 'wang', got {kind!r}")


def _close_up(rgb: np.ndarray, grasp: np.ndarray, zoom: int, margin_px: int):
    """The box around one grasp, padded by ``margin_px``, magnified: (crop, x0, y0, zoom used).

    The zoom is lowered (not below 1) so that the close-up is no larger than the image."""
    c = to_corners(grasp[:1, :5])[0]
    hgt, wid = rgb.shape[:2]
    x0 = int(np.clip(np.floor(c[:, 0].min()) - margin_px, 0, wid - 1))
    y0 = int(np.clip(np.floor(c[:, 1].min()) - margin_px, 0, hgt - 1))
    x1 = int(np.clip(np.ceil(c[:, 0].max()) + margin_px + 1, x0 + 1, wid))
    y1 = int(np.clip(np.ceil(c[:, 1].max()) + margin_px + 1, y0 + 1, hgt))
    z = int(max(1, min(int(zoom), hgt // (y1 - y0), wid // (x1 - x0))))
    crop = rgb[y0:y1, x0:x1].repeat(z, axis=0).repeat(z, axis=1)
    return np.ascontiguousarray(crop), x0, y0, z


def _zoomed(g: np.ndarray, x0: int, y0: int, zoom: int) -> np.ndarray:
    """Grasps in the coordinates of a close-up: pixel centre x maps to (x - x0) zoom + (zoom - 1) / 2."""
    out = np.array(g[:, :5], dtype=np.float64, copy=True)
    out[:, 0] = (out[:, 0] - x0) * zoom + (zoom - 1) / 2
    out[:, 1] = (out[:, 1] - y0) * zoom + (zoom - 1) / 2
    out[:, 2:4] *= zoom
    return out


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
    crop, x0, y0, z = _close_up(rgb, g, 4, 8)
    close = viz.draw_grasps(crop, _zoomed(g, x0, y0, z), thickness=1, labels=False)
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
    return np.einsum("ck,hcyx->hkyx", _RGB_TO_YUV.astype(np.float64), f)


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
        grids.append(_title(grid, f"{name}: used by {used}/{n_show}", FILTER_TITLE_SCALE))
    return viz.side_by_side(*grids, pad=8)


# ----------------------------------------------------------------------------- the sliding window's heat map


def is_detector(obj) -> bool:
    """True for a detector these views can score with: it has ``score``, ``channels`` and ``predict``
    (a :class:`~course_lib.lenz.detector.LenzDetector`); False for a plain score function.

    >>> is_detector(lambda g: g[:, 0])
    False
    """
    return hasattr(obj, "score") and hasattr(obj, "channels") and hasattr(obj, "predict")


def score_function(detector, sample: dict | None = None, net: str = "large", channels=None) -> Callable:
    """A ``score_fn(grasps (N, 5)) -> (N,)`` for one sample, from a detector or a score function.

    detector: a :class:`~course_lib.lenz.detector.LenzDetector` (then the
    sample's channels are computed once, or taken from ``channels``, and
    ``net`` picks 'small' or 'large'), or already a callable
    ``score_fn(grasps) -> scores``, returned as it is.

    >>> f = score_function(lambda g: g[:, 0])
    >>> f(np.array([[3.0, 1, 4, 2, 0]])).tolist()
    [3.0]
    """
    if is_detector(detector):
        if sample is None and channels is None:
            raise ValueError("sample: a detector needs the sample to score rectangles on")
        ch, ok = detector.channels(sample) if channels is None else channels
        return lambda g: detector.score(ch, ok, g, net)
    if callable(detector):
        return detector
    raise ValueError(f"detector: expected a LenzDetector or a callable score_fn(grasps), got {type(detector).__name__}")


def _segment_mask(segment, shape: tuple[int, int]) -> np.ndarray:
    m = np.asarray(segment.mask if hasattr(segment, "mask") else segment)
    if m.shape != shape:
        raise ValueError(f"segment: expected a Segment or an (H, W) = {shape} mask, got shape {m.shape}")
    m = m.astype(bool, copy=False)
    if not m.any():
        raise ValueError("segment: the mask is empty")
    return m


def search_setting(detector, key: str, default):
    """``detector.search[key]`` when the detector has that search setting (not None), else ``default``.

    >>> search_setting(lambda g: g, "step_px", 8.0)
    8.0
    """
    s = getattr(detector, "search", None)
    return s.get(key, default) if isinstance(s, dict) and s.get(key) is not None else default


def _sizes(w, h) -> tuple[list[float], list[float]]:
    """The openings and jaw sizes as lists of positive floats (one value or several)."""
    ws = [float(v) for v in np.atleast_1d(np.asarray(w, dtype=np.float64))]
    hs = [float(v) for v in np.atleast_1d(np.asarray(h, dtype=np.float64))]
    if not ws or not hs or not all(np.isfinite(ws + hs)) or min(ws + hs) <= 0:
        raise ValueError(f"w, h: expected positive sizes in pixels, got w={w!r}, h={h!r}")
    if max(ws) < min(hs):
        raise ValueError(f"w, h: the sliding window uses w >= h, no pair fits in w={w!r}, h={h!r}")
    return ws, hs


def heatmap_candidates(segment, image_shape, theta_deg: float, w, h, step_px: float | None = None,
                       min_mask_fraction: float = 0.5, pad_px: float = 20.0) -> np.ndarray:
    """The sliding window's rectangles of one angle (and one size, or several) on one segment.

    segment: a ``Segment`` (its ``mask``) or an (H, W) bool mask.
    image_shape: (H, W).  theta_deg: the opening's angle in degrees
    (counter-clockwise on screen).  w, h: opening and jaw size, pixels, or
    sequences of them (every pair with w >= h is used).  step_px: the centre
    grid's spacing (None: Lenz's, scaled to the image, ``lenz_step_px``).
    Returns (N, 5): exactly the rows of ``sliding_window_candidates`` with
    this angle and these sizes.

    >>> m = np.zeros((60, 80), bool); m[20:40, 20:60] = True
    >>> g = heatmap_candidates(m, m.shape, 90, 16, 8, step_px=5)
    >>> bool(len(g) > 0), sorted(set(np.round(np.degrees(g[:, 4])).tolist()))
    (True, [-90.0])
    """
    shape = (int(image_shape[0]), int(image_shape[1]))
    mask = _segment_mask(segment, shape)
    ws, hs = _sizes(w, h)
    return sliding_window_candidates([mask], shape, angles_deg=[float(theta_deg)], step_px=step_px,
                                     widths_px=ws, heights_px=hs, min_mask_fraction=min_mask_fraction,
                                     pad_px=pad_px, graspable_only=False)


def _grid_map(g: np.ndarray, scores: np.ndarray, shape: tuple[int, int], step: float) -> np.ndarray:
    """(H, W) float64: each pixel takes the best score of the rectangles centred at its nearest grid point, NaN if none."""
    gh, gw = int(np.floor((shape[0] - 1) / step + 0.5)) + 2, int(np.floor((shape[1] - 1) / step + 0.5)) + 2
    grid = np.full((gh, gw), -np.inf)
    iy = np.clip(np.floor(g[:, 1] / step + 0.5).astype(np.int64), 0, gh - 1)
    ix = np.clip(np.floor(g[:, 0] / step + 0.5).astype(np.int64), 0, gw - 1)
    np.maximum.at(grid, (iy, ix), scores)
    grid[np.isneginf(grid)] = np.nan
    ry = np.floor(np.arange(shape[0]) / step + 0.5).astype(np.int64)
    rx = np.floor(np.arange(shape[1]) / step + 0.5).astype(np.int64)
    return grid[ry[:, None], rx[None, :]]


def score_heatmap(detector, sample: dict, segment, theta_deg: float, w=None, h=None,
                  step_px: float | None = None, *, net: str = "large", channels=None,
                  return_candidates: bool = False):
    """The scores of the sliding window's rectangles of one angle, over position.

    detector: a ``LenzDetector`` (its ``net`` network scores) or a
    ``score_fn(grasps (N, 5)) -> (N,)``.  sample: the sample dict (``rgb``
    for the shape; ``depth`` and ``K`` for a detector).  segment: a
    ``Segment`` or an (H, W) bool mask.  theta_deg: the angle (degrees).
    w: the opening (pixels), several, or None: every opening of the
    detector's grid (``search['widths_px']``; ``DEFAULT_WIDTHS_PX`` for a
    score function).  h: the jaw size likewise; None: the detector's
    smallest for one w, all of the grid for w None.  step_px: the centre
    spacing (None: the detector's, else Lenz's scaled step).
    The candidates are :func:`heatmap_candidates` with the detector's
    ``min_mask_fraction`` and ``pad_px``.  channels: the detector's
    ``channels(sample)``, when already computed.

    Returns (H, W) float64: at each pixel the best score of the rectangles
    centred at the nearest grid point (the grid of spacing ``step_px``; with
    one size there is one rectangle per grid point); NaN where that grid
    point has no candidate (off the object, or the rectangle would leave
    the image).  With ``return_candidates``, also the (N, 6) scored
    candidates ``[x, y, w, h, theta, score]`` in grid order.

    >>> m = np.zeros((40, 60), bool); m[10:30, 10:50] = True
    >>> hm = score_heatmap(lambda g: g[:, 0] / 60, {"rgb": np.zeros((40, 60, 3), np.uint8)}, m, 90, 12, 6, step_px=4)
    >>> hm.shape, bool(np.nanmax(hm) > np.nanmin(hm)), bool(np.isnan(hm[0, 0]))
    ((40, 60), True, True)
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    shape = np.asarray(sample["rgb"]).shape[:2]
    heights = search_setting(detector, "heights_px", DEFAULT_HEIGHTS_PX)
    if w is None:
        w = search_setting(detector, "widths_px", DEFAULT_WIDTHS_PX)
        h = heights if h is None else h
    elif h is None:
        h = float(min(heights))
    step = step_px if step_px is not None else search_setting(detector, "step_px", None)
    step = lenz_step_px(shape) if step is None else float(step)
    g = heatmap_candidates(segment, shape, theta_deg, w, h, step,
                           min_mask_fraction=search_setting(detector, "min_mask_fraction", 0.5),
                           pad_px=search_setting(detector, "pad_px", 20.0))
    if len(g):
        s = np.asarray(score_function(detector, sample, net, channels)(g), dtype=np.float64).reshape(-1)
        if s.shape != (len(g),) or not np.all(np.isfinite(s)):
            raise ValueError(f"detector: expected {len(g)} finite scores, got shape {s.shape}")
    else:
        s = np.zeros(0)
    hm = _grid_map(g, s, shape, step)
    return (hm, np.column_stack([g, s]) if len(g) else np.zeros((0, 6))) if return_candidates else hm


def _outline(img: np.ndarray, mask: np.ndarray, color=(255, 255, 255)) -> np.ndarray:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = img.copy()
    cv2.drawContours(out, contours, -1, color, 1, cv2.LINE_AA)
    return out


def _heatmap_image(detector, sample, segment, theta_deg, w, h, step_px, net, channels, alpha):
    """(image (H, W, 3) uint8, scored candidates (N, 6)) of one heat map."""
    if not 0 <= float(alpha) <= 1:
        raise ValueError(f"alpha: expected a value in [0, 1], got {alpha!r}")
    hm, cand = score_heatmap(detector, sample, segment, theta_deg, w, h, step_px, net=net, channels=channels,
                             return_candidates=True)
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    have = np.isfinite(hm)
    img = rgb.astype(np.float64)
    img[have] = (1 - alpha) * img[have] + alpha * score_rgb(hm[have]).astype(np.float64)
    img = _outline(np.round(img).astype(np.uint8), _segment_mask(segment, hm.shape))
    if len(cand):
        best = cand[int(np.argmax(cand[:, 5]))]
        img = viz.draw_grasps(img, best[None, :5], jaw_color=MEAN_COLOR, opening_color=MEAN_COLOR, labels=False)
    return img, cand


def heatmap_view(detector, sample: dict, segment, theta_deg: float, w=None, h=None,
                 step_px: float | None = None, *, net: str = "large", channels=None,
                 alpha: float = 0.7) -> tuple[bytes, str]:
    """What the heat-map explorer shows: :func:`score_heatmap` over the image, and a summary.

    Arguments as :func:`score_heatmap` (w None: the best over every size
    of the grid at each position).  The image: the scores coloured by
    :func:`score_rgb` (blue 0 to red 1) blended (``alpha``) over the RGB
    where there is a candidate, the segment's outline in white, and the
    best rectangle of this angle in magenta (``MEAN_COLOR``).  The HTML
    reports the angle (``class="theta"``), the sizes, the number of
    rectangles scored (``class="n-candidates"``), the best score
    (``class="best-score"``) and where it is.

    Returns ``(png_bytes, html)``.
    """
    img, cand = _heatmap_image(detector, sample, segment, theta_deg, w, h, step_px, net, channels, alpha)
    if len(cand):
        best = cand[int(np.argmax(cand[:, 5]))]
        where = (f'<span class="best-score">{best[5]:.3f}</span> at ({best[0]:.0f}, {best[1]:.0f}) px, '
                 f"w = {best[2]:g} px, h = {best[3]:g} px")
        n_sizes = len(np.unique(cand[:, 2:4], axis=0))
        sizes = (f"w = {cand[0, 2]:g} px, h = {cand[0, 3]:g} px" if n_sizes == 1
                 else f"the best of {n_sizes} sizes at each position")
    else:
        where = '<span class="best-score">none</span> (no rectangle of this size fits on the segment)'
        sizes = "no size fits"
    report = (f'<div><b>Sliding window at θ = <span class="theta">{float(theta_deg):g}</span>°</b>, {sizes}<br>'
              f'<span class="n-candidates">{len(cand)}</span> rectangles scored; best {where}<br>'
              f"<small>colour: the best score of the rectangles centred at the nearest grid point "
              f"(blue 0 → red 1); magenta: the best one</small></div>")
    return viz.to_png(img), report


def heatmap_strip(detector, sample: dict, segment, angles_deg=(0, 45, 90, 135), w=None, h=None,
                  step_px: float | None = None, *, net: str = "large", channels=None, alpha: float = 0.7,
                  crop_px: int | None = 30) -> np.ndarray:
    """The heat maps of several angles side by side, each captioned with its angle and best score.

    Arguments as :func:`heatmap_view`, with ``angles_deg`` (degrees) for
    the angle.  crop_px: each map is cropped to the segment's bounding box
    padded by this many pixels (None: the whole image), and a crop narrower
    than 100 px magnified (pixels repeated ``200 // width`` times); each is
    titled above.  For a detector the
    sample's channels are computed once for all the angles.
    Returns (H', W', 3) uint8.
    """
    if is_detector(detector) and channels is None:
        channels = detector.channels(sample)
    angles = [float(a) for a in np.atleast_1d(angles_deg)]
    if not angles:
        raise ValueError("angles_deg: expected one or more angles in degrees")
    shape = np.asarray(sample["rgb"]).shape[:2]
    mask = _segment_mask(segment, shape)
    ys, xs = np.nonzero(mask)
    if crop_px is None:
        y0, y1, x0, x1 = 0, shape[0], 0, shape[1]
    else:
        y0, y1 = max(int(ys.min()) - crop_px, 0), min(int(ys.max()) + crop_px + 1, shape[0])
        x0, x1 = max(int(xs.min()) - crop_px, 0), min(int(xs.max()) + crop_px + 1, shape[1])
    zoom = max(1, 200 // max(x1 - x0, 1))  # small crops magnified (pixels repeated), so the titles stay legible
    panels = []
    for a in angles:
        img, cand = _heatmap_image(detector, sample, segment, a, w, h, step_px, net, channels, alpha)
        best = f", best {cand[:, 5].max():.2f}" if len(cand) else ", nothing fits"
        panels.append(_title(_zoom(img[y0:y1, x0:x1], zoom), f"{a:g} deg{best}", CAPTION_SCALE))
    return viz.side_by_side(*panels, pad=4)


def segment_classes(segments, sample: dict) -> list[str | None]:
    """The class of the sample's object under each segment, read from the data: a list, one per segment.

    segments: ``Segment`` objects or (H, W) masks.  sample: a sample dict;
    its ``objects`` (dicts with ``mask`` and ``class``) name the segments:
    each gets the class of the object its mask overlaps most, None when it
    overlaps none (or the sample has no objects).  This is how notebook 05
    says what a segment is, instead of naming it in the text.

    >>> m = np.zeros((4, 4), bool); m[:2] = True
    >>> segment_classes([m, ~m], {"objects": [{"mask": m, "class": "tape"}]})
    ['tape', None]
    """
    objects = (sample.get("objects") or []) if isinstance(sample, dict) else []
    names = []
    for seg in segments:
        mask = np.asarray(getattr(seg, "mask", seg), bool)
        overlap = [int(np.count_nonzero(mask & np.asarray(o["mask"], bool))) for o in objects]
        names.append(str(objects[int(np.argmax(overlap))]["class"]) if overlap and max(overlap) > 0 else None)
    return names


#: The heat-map explorer's angles: Lenz's 0, 15, ..., 165 degrees.
HEATMAP_ANGLES_DEG = tuple(range(0, 180, 15))


def heatmap_explorer_settings(detector, sample: dict, segment_index: int = 0, segments=None, theta_deg: int = 0,
                              w="all", h: float | None = None) -> dict:
    """The heat-map explorer's arguments, checked and completed.

    detector: a ``LenzDetector`` or a ``score_fn(grasps (N, 5)) -> (N,)``.
    sample: a sample dict with ``rgb``.  segments: ``Segment`` objects or
    (H, W) masks (None: ``detector.segments(sample)`` for a detector, the
    sample's object masks otherwise); empty ones are left out.
    segment_index, theta_deg (one of ``HEATMAP_ANGLES_DEG``), w ('all' or
    one of the detector's openings of at least h) and h (None: the
    detector's smallest jaw size) as :func:`course_lib.widgets.heatmap_explorer`.

    Returns a dict: ``segments`` (the non-empty ones), ``labels`` (one
    line per segment: its number, the class of the object under it from
    :func:`segment_classes`, its verdict and size), ``segment_index``,
    ``theta_deg``, ``widths`` (the openings offered), ``w``, ``h`` and
    ``channels`` (the detector's channels of the sample, None for a score
    function).

    >>> m = np.zeros((60, 80), bool); m[20:40, 20:60] = True
    >>> s = heatmap_explorer_settings(lambda g: g[:, 0], {"rgb": np.zeros((60, 80, 3), np.uint8)}, segments=[m])
    >>> s["labels"], s["w"], s["h"]
    (['segment 0, 800 px'], 'all', 8.0)
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    detects = is_detector(detector)
    if not detects and not callable(detector):
        raise ValueError(f"detector: expected a LenzDetector or a callable score_fn, got {type(detector).__name__}")
    if segments is None:
        if detects:
            segments = detector.segments(sample)
        else:
            segments = [np.asarray(o["mask"], bool) for o in sample.get("objects", [])]
    segments = [s for s in segments if np.asarray(getattr(s, "mask", s)).any()]
    if not segments:
        raise ValueError("segments: no non-empty segment to search")
    segment_index = check_int(segment_index, "segment_index", low=0, high=len(segments) - 1)
    if isinstance(theta_deg, bool) or theta_deg not in HEATMAP_ANGLES_DEG:
        raise ValueError(f"theta_deg: expected one of {list(HEATMAP_ANGLES_DEG)}, got {theta_deg!r}")
    widths = [float(v) for v in search_setting(detector, "widths_px", DEFAULT_WIDTHS_PX)]
    if h is None:
        h = float(min(search_setting(detector, "heights_px", DEFAULT_HEIGHTS_PX)))
    widths = [v for v in widths if v >= h] or [float(h)]
    if isinstance(w, str) and w == "all":
        pass
    elif isinstance(w, (int, float, np.number)) and not isinstance(w, bool) and float(w) in widths:
        w = float(w)
    else:
        raise ValueError(f"w: expected 'all' or one of the widths {widths}, got {w!r}")
    labels = []
    for i, (seg, name) in enumerate(zip(segments, segment_classes(segments, sample))):
        verdict = "" if not hasattr(seg, "graspable") else (" (graspable)" if seg.graspable else " (not graspable)")
        what = "" if name is None else f": {name}"
        labels.append(f"segment {i}{what}{verdict}, {int(np.count_nonzero(getattr(seg, 'mask', seg)))} px")
    return {"segments": list(segments), "labels": labels, "segment_index": segment_index, "theta_deg": int(theta_deg),
            "widths": widths, "w": w, "h": h, "channels": detector.channels(sample) if detects else None}


# ----------------------------------------------------------------------------- the searches


def _draw_by_score(img: np.ndarray, g: np.ndarray, scores: np.ndarray, lo: float, hi: float,
                   thickness: int = 1, n_bins: int = 16) -> np.ndarray:
    """Rectangles coloured by score, low scores first so the best end up on top (one draw call per colour bin)."""
    if len(g) == 0:
        return img
    t = np.clip((scores - lo) / (hi - lo), 0.0, 1.0)
    bins = np.minimum((t * n_bins).astype(np.int64), n_bins - 1)
    colours = score_rgb((np.arange(n_bins) + 0.5) / n_bins)
    for b in np.unique(bins):
        sel = bins == b
        order = np.argsort(-scores[sel], kind="stable")  # draw_grasps puts the first on top
        c = colours[b]
        img = viz.draw_grasps(img, g[sel][order, :5], jaw_color=c, opening_color=c, thickness=thickness,
                              labels=False)
    return img


def cascade_view(result: SearchResult, rgb, n_show: int | None = None) -> np.ndarray:
    """Lenz's cascade in two panels: what the small net kept, and how the large net re-ranked it.

    result: a cascade :class:`~course_lib.lenz.search.SearchResult` (its
    ``first_stage`` holds every candidate and its small-net score).  rgb:
    the image.  Left: the small network's best rectangles (as many as were
    re-scored, or ``n_show``), coloured by their small-net probability.
    Right: the same rectangles coloured by the large network's probability
    (``result.probability``), the five it ranks first thick, the winner in
    magenta.  Returns (H, 2W + 4, 3) uint8.
    """
    if not isinstance(result, SearchResult) or result.method != "cascade" or result.first_stage is None:
        raise ValueError("result: expected a cascade SearchResult (cascade_search, or predict(search='cascade'))")
    base = viz.as_rgb(rgb)
    fs = result.first_stage
    n = len(result.grasps) if n_show is None else int(n_show)
    top = fs[np.argsort(-fs[:, 5], kind="stable")[:n]]
    left = _draw_by_score(base, top[:, :5], top[:, 5], 0.0, 1.0)
    left = _caption(left, f"small net: {len(fs)} scored, best {len(top)} kept")
    g = result.grasps[:n]
    p = g[:, 5] if result.probability is None else np.asarray(result.probability, dtype=np.float64)[:n]
    right = _draw_by_score(base, g[:, :5], p, 0.0, 1.0)
    if len(g):
        right = _draw_by_score(right, g[:5, :5], p[:5], 0.0, 1.0, thickness=2)
        right = viz.draw_grasps(right, g[:1, :5], jaw_color=MEAN_COLOR, opening_color=MEAN_COLOR, thickness=2,
                                labels=False)
    right = _caption(right, f"large net: {len(result.grasps)} re-scored, winner p = {p[0]:.2f}" if len(g)
                     else "large net: nothing to re-score")
    return viz.side_by_side(left, right, pad=4)


def closed_loop_views(history: Sequence[dict], rgb, *, lo: float = 0.0, hi: float = 1.0) -> list[np.ndarray]:
    """The closed loop's rounds drawn one by one.

    history: ``SearchResult.history`` of :func:`~course_lib.lenz.search.closed_loop_search`
    (one dict per round: ``candidates``, ``scores`` and, except after the
    last round, ``elites`` and ``means``).  rgb: the (H, W, 3) uint8 image.
    Each round's image: its candidates thin, coloured by score (``lo`` blue
    to ``hi`` red, :func:`score_rgb`); the elites kept after it in white
    (``ELITE_COLOR``); the means of the Gaussians fitted to them, which the
    next round samples from, thick in magenta (``MEAN_COLOR``); and a
    caption with the round, the rectangles scored and the best score.

    Returns a list of (H, W, 3) uint8 images, one per round.
    """
    base = viz.as_rgb(rgb)
    if not isinstance(history, (list, tuple)) or not all(isinstance(e, Mapping) for e in history):
        raise ValueError("history: expected a list of round dicts (SearchResult.history of closed_loop_search)")
    out = []
    total = 0
    for i, entry in enumerate(history):
        if "candidates" not in entry or "scores" not in entry:
            raise ValueError(f"history[{i}]: expected 'candidates' and 'scores'")
        g = as_grasps(entry["candidates"], f"history[{i}]['candidates']")[:, :5]
        s = np.asarray(entry["scores"], dtype=np.float64).reshape(-1)
        if s.shape != (len(g),):
            raise ValueError(f"history[{i}]: {len(g)} candidates but {s.size} scores")
        total += len(g)
        img = _draw_by_score(base, g, s, lo, hi)
        if "elites" in entry and len(entry["elites"]):
            img = viz.draw_grasps(img, as_grasps(entry["elites"], f"history[{i}]['elites']")[:, :5],
                                  jaw_color=ELITE_COLOR, opening_color=ELITE_COLOR, thickness=1, labels=False)
        if "means" in entry and len(entry["means"]):
            img = viz.draw_grasps(img, as_grasps(entry["means"], f"history[{i}]['means']")[:, :5],
                                  jaw_color=MEAN_COLOR, opening_color=MEAN_COLOR, thickness=2, labels=False)
        best = f", best {s.max():.2f}" if len(s) else ""
        out.append(_caption(img, f"round {entry.get('iteration', i)}: {len(g)} scored ({total} in all){best}"))
    return out


def _evaluation_row(value) -> dict:
    if all(hasattr(value, a) for a in ("predictions", "result", "stats")):  # a detector's Explanation
        return _evaluation_row((value.result, value.stats))
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], SearchResult):
        row = _evaluation_row(value[0])
        row["seconds"] = _evaluation_row(value[1])["seconds"]
        return row
    if isinstance(value, SearchResult):
        ev = value.evaluations
        best = None
        if len(value.grasps):
            best = value.probability[0] if value.probability is not None else value.grasps[0, 5]
        return {"small": ev.get("small", 0), "large": ev.get("large", ev.get("score", 0)),
                "total": value.n_evaluations, "best": best, "seconds": None}
    if isinstance(value, Mapping) and "n_evaluations" in value:
        secs = value.get("seconds", {})
        return {"small": value.get("n_small", 0), "large": value.get("n_large", 0), "total": value["n_evaluations"],
                "best": value.get("best"), "seconds": secs.get("total") if isinstance(secs, Mapping) else None}
    raise ValueError("results: expected SearchResults, LenzDetector.explain(...) Explanations, their stats dicts "
                     "or (SearchResult, stats) pairs")


def evaluations_html(results: Mapping[str, object]) -> str:
    """A table of what each search cost: network evaluations (small net, large net, total) side by side.

    results: ``{name: value}``, each value an
    :class:`~course_lib.lenz.detector.Explanation` of
    ``LenzDetector.explain(sample, search, seed=...)``, a SearchResult, an
    Explanation's ``stats`` dict or the pair ``(result, stats)``: the counts
    and the winner's probability come from the SearchResult, the seconds
    from ``stats`` (a bare ``stats`` dict may carry a ``'best'``
    probability to show).  Each
    row's total is in ``<td class="total-<name>">``; a column gives it as a
    percentage of the largest total.

    >>> from course_lib.lenz.search import SearchResult
    >>> r = SearchResult(np.zeros((1, 6)), np.zeros(1, np.int64), {"score": 50}, "closed_loop")
    >>> 'class="total-closed_loop">50<' in evaluations_html({"closed_loop": r})
    True
    """
    if not isinstance(results, Mapping) or not results:
        raise ValueError("results: expected a non-empty dict {name: Explanation, SearchResult or stats}")
    rows = {str(k): _evaluation_row(v) for k, v in results.items()}
    most = max(max(r["total"] for r in rows.values()), 1)
    body = []
    for name, r in rows.items():
        best = "" if r["best"] is None else f"{float(r['best']):.3f}"
        secs = "" if r["seconds"] is None else f"{float(r['seconds']):.2f}"
        key = _html.escape(name.replace(" ", "_"))
        body.append(f"<tr><td>{_html.escape(name)}</td><td>{int(r['small'])}</td><td>{int(r['large'])}</td>"
                    f'<td class="total-{key}">{int(r["total"])}</td><td>{100.0 * r["total"] / most:.1f} %</td>'
                    f"<td>{best}</td><td>{secs}</td></tr>")
    head = ("<tr><th>search</th><th>small net</th><th>large net</th><th>total</th><th>% of the most</th>"
            "<th>winner's p</th><th>seconds</th></tr>")
    return f"<table>{head}{''.join(body)}</table>"


# ----------------------------------------------------------------------------- the answer


def final_view(sample: dict, prediction, gts=None, *, zoom: int = 3, margin_px: int = 24) -> np.ndarray:
    """The final grasp next to the ground truth: the whole scene, and a close-up.

    sample: the sample dict (``rgb``; ``objects`` masks are tinted lightly
    when present).  prediction: the detector's output, (N, 6) or (N, 5)
    best first (only the first row is drawn), or one row.  gts: (M, 5)
    ground truth (default ``sample['grasps']``).  Drawn as
    :func:`course_lib.views.metric.draw_comparison`: ground truth green, the
    prediction red (jaws) and blue (opening).  The close-up is the box
    around the prediction padded by ``margin_px``, magnified ``zoom`` times
    (less where that would make it larger than the image).
    Returns (H', W', 3) uint8.
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    p = as_grasps(prediction, "prediction")
    if len(p) == 0:
        raise ValueError("prediction: is empty; there is no grasp to show")
    p = p[:1, :5]
    g = as_grasps(sample.get("grasps", np.zeros((0, 5))) if gts is None else gts, "gts")[:, :5]
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    if sample.get("objects"):
        rgb = viz.draw_masks(rgb, sample["objects"], alpha=0.2, labels=False)
    full = draw_comparison(rgb, p, g)
    crop, x0, y0, z = _close_up(rgb, p, zoom, margin_px)
    close = draw_comparison(crop, _zoomed(p, x0, y0, z), _zoomed(g, x0, y0, z))
    return viz.side_by_side(full, close, pad=6)
