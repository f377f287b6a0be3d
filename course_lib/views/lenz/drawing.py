"""The drawing pieces of notebook 05's figures: colours, text strips, close-ups.

Shared by :mod:`course_lib.views.lenz.inputs` and
:mod:`course_lib.views.lenz.search`.  Grasp scores (probabilities) run
through OpenCV's 'turbo' map, dark blue (0) to dark red (1); whitened values
through a diverging map, blue (negative), white (0), red (positive), clipped
at +-``vmax``; masked patch entries are a grey checkerboard.  Text is drawn
at least about 11 px tall at the size the notebook shows it.
"""

from __future__ import annotations

import cv2
import numpy as np

from course_lib import viz
from course_lib.grasp import to_corners

__all__ = ["MASKED_COLORS", "ELITE_COLOR", "MEAN_COLOR", "LABEL_H", "ROW_LABEL_W", "CAPTION_SCALE", "diverging_rgb",
           "score_rgb", "checkerboard", "zoom_image", "draw_text", "stack_rows", "title_height", "with_title",
           "with_caption", "close_up", "zoomed_grasps", "draw_by_score"]

#: The two greys of the checkerboard that marks masked patch entries.
MASKED_COLORS = ((70, 70, 70), (110, 110, 110))
#: The closed loop's elites (the rectangles its Gaussians are fitted to).
ELITE_COLOR = (255, 255, 255)
#: The fitted means of the closed loop's Gaussians, and the best rectangle of a heat map.
MEAN_COLOR = (255, 0, 255)

#: Pixels of header above a tile grid, and of row labels left of it.
LABEL_H = 16
ROW_LABEL_W = 78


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


def checkerboard(shape: tuple[int, int], cell: int) -> np.ndarray:
    """(H, W, 3) uint8 grey checkerboard of ``cell``-pixel squares (MASKED_COLORS)."""
    yy, xx = np.indices(shape)
    odd = ((yy // cell + xx // cell) % 2).astype(bool)
    return np.where(odd[..., None], np.array(MASKED_COLORS[1], np.uint8), np.array(MASKED_COLORS[0], np.uint8))


def zoom_image(img: np.ndarray, zoom: int) -> np.ndarray:
    """``img`` magnified ``zoom`` times by repeating its pixels (no resampling); ``img`` itself for zoom 1."""
    return img.repeat(zoom, axis=0).repeat(zoom, axis=1) if zoom > 1 else img


def draw_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.4) -> None:
    """Dark text on a light background (in place)."""
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (20, 20, 20), 1, cv2.LINE_AA)


def stack_rows(*imgs, pad: int = 4) -> np.ndarray:
    """Images top to bottom, left-aligned on white."""
    rgbs = [viz.side_by_side(im, pad=0) for im in imgs]  # (H, W, 3) uint8 copies
    width = max(im.shape[1] for im in rgbs)
    out = np.full((sum(im.shape[0] for im in rgbs) + pad * (len(rgbs) - 1), width, 3), 255, np.uint8)
    y = 0
    for im in rgbs:
        out[y:y + im.shape[0], :im.shape[1]] = im
        y += im.shape[0] + pad
    return out


def title_height(scale: float) -> int:
    """The height of :func:`with_title`'s text strip (less its 2-pixel margin) for a font scale."""
    (_, th), base = cv2.getTextSize("Ag", cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return max(LABEL_H, th + base + 5)


def with_title(img: np.ndarray, text: str, scale: float = 0.4) -> np.ndarray:
    """``img`` with a white strip of text above it (``scale``: the font scale; the strip fits the text)."""
    _, base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    height = title_height(scale)
    strip = np.full((height + 2, img.shape[1], 3), 255, np.uint8)
    draw_text(strip, text, (2, height - base - 1), scale)
    return stack_rows(strip, img, pad=0)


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


def with_caption(img: np.ndarray, text: str, scale: float = CAPTION_SCALE) -> np.ndarray:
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


# ----------------------------------------------------------------------------- close-ups and scored rectangles


def close_up(rgb: np.ndarray, grasp: np.ndarray, zoom: int, margin_px: int):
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


def zoomed_grasps(g: np.ndarray, x0: int, y0: int, zoom: int) -> np.ndarray:
    """Grasps in the coordinates of a close-up: pixel centre x maps to (x - x0) zoom + (zoom - 1) / 2."""
    out = np.array(g[:, :5], dtype=np.float64, copy=True)
    out[:, 0] = (out[:, 0] - x0) * zoom + (zoom - 1) / 2
    out[:, 1] = (out[:, 1] - y0) * zoom + (zoom - 1) / 2
    out[:, 2:4] *= zoom
    return out


def draw_by_score(img: np.ndarray, g: np.ndarray, scores: np.ndarray, lo: float, hi: float,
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

