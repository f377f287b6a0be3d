"""Drawing helpers that several notebooks share: grasp rectangles, corners, masks, maps and events.

Every drawing function takes numpy arrays and returns a new (H, W, 3) uint8
RGB image; the input is never changed.  Only :func:`show` (images in a
notebook figure) uses matplotlib, so the drawing a widget callback does
stays cheap.  The figures of a single notebook live in its module of
:mod:`course_lib.views`.

Grasp rectangles are drawn the way the grasp papers draw them (Jiang 2011,
Lenz 2015): the two jaw (gripper plate) edges in one colour, the two opening
edges in another, and a dot at the centre.  With the corner order of
:mod:`course_lib.grasp`, the opening edges are p0 -> p1 and p2 -> p3, and the
jaw edges are p1 -> p2 and p3 -> p0.

Maps: :func:`depth_to_rgb` (depth), :func:`draw_height_map` (heights above
the table) and :func:`normals_to_rgb` (surface normals).  Events
(``EVENT_DTYPE`` arrays, see :mod:`course_lib.eventtypes`) are drawn ON red
and OFF blue (:func:`draw_events`).  :func:`put_label` writes legible text
on any background.

The module is over 500 lines because it holds every drawing helper that
two or more notebooks share (each function short, with its contract and an
example); the height and normal maps stay beside :func:`depth_to_rgb`, the
same colour-map step, for the learned detectors' depth inputs.

Names that moved to a view keep working here (``viz.encoding_to_rgb``,
``viz.draw_event_rate``, ``viz.pixel_trace_figure``,
``viz.draw_point_cloud``): they load their view module on first use.

>>> import numpy as np
>>> img = draw_grasps(np.zeros((40, 60, 3), np.uint8), [[30, 20, 30, 10, 0.0]])
>>> img.shape, img.dtype
((40, 60, 3), dtype('uint8'))
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from course_lib.checks import check_sensor_size
from course_lib.eventtypes import as_events
from course_lib.grasp import as_grasps, to_corners

__all__ = [
    "JAW_COLOR",
    "OPENING_COLOR",
    "palette",
    "display_gain",
    "draw_grasps",
    "draw_corners",
    "draw_masks",
    "depth_to_rgb",
    "to_png",
    "side_by_side",
    "show",
    "ON_COLOR",
    "OFF_COLOR",
    "EVENT_BACKGROUND",
    "draw_events",
    "draw_height_map",
    "normals_to_rgb",
    "as_rgb",
    "as_color",
    "put_label",
    "FONT",
    "LABEL_SCALE",
    "CMAPS",
]

#: Default colour of the jaw (plate) edges, RGB: red, as in Jiang 2011 / Lenz 2015.
JAW_COLOR = (255, 0, 0)
#: Default colour of the opening edges, RGB: blue.
OPENING_COLOR = (0, 0, 255)

_SHIFT = 4  # cv2 fixed-point bits: coordinates are drawn to 1/16 pixel
#: The font of every label drawn into an image, and the scale of :func:`put_label`'s labels
#: (capitals about 10 px tall, 12 px from the top of an 'l' to the tail of a 'p').
FONT = cv2.FONT_HERSHEY_SIMPLEX
LABEL_SCALE = 0.45

#: The OpenCV colour maps :func:`depth_to_rgb` and :func:`draw_height_map` take, by name.
CMAPS = {
    "viridis": cv2.COLORMAP_VIRIDIS,
    "magma": cv2.COLORMAP_MAGMA,
    "inferno": cv2.COLORMAP_INFERNO,
    "plasma": cv2.COLORMAP_PLASMA,
    "turbo": cv2.COLORMAP_TURBO,
    "jet": cv2.COLORMAP_JET,
    "bone": cv2.COLORMAP_BONE,
}


# ----------------------------------------------------------------------------- helpers


def as_rgb(rgb, name: str = "rgb") -> np.ndarray:
    """A (H, W, 3) uint8 copy of an RGB image; (H, W) grey images are stacked to three channels."""
    arr = np.asarray(rgb)
    if arr.dtype != np.uint8:
        raise ValueError(f"{name}: expected a uint8 image, got dtype {arr.dtype}")
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"{name}: expected an (H, W, 3) RGB image, got shape {arr.shape}")
    return np.ascontiguousarray(arr).copy()


def as_color(color, name: str) -> tuple[int, int, int]:
    """An RGB triple of ints in [0, 255], or ValueError naming ``name``."""
    c = np.asarray(color)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c > 255):
        raise ValueError(f"{name}: expected an RGB triple of values in [0, 255], got {color!r}")
    return tuple(int(round(float(v))) for v in c)


def _fixed(p: np.ndarray) -> tuple[int, int]:
    """A point (x, y) in pixels as cv2 fixed-point integers (see ``_SHIFT``)."""
    return int(round(float(p[0]) * (1 << _SHIFT))), int(round(float(p[1]) * (1 << _SHIFT)))


def put_label(img: np.ndarray, text: str, org: tuple[int, int], scale: float | None = None) -> None:
    """White text with a one-pixel dark outline, legible on any background (draws in place).

    img: (H, W, 3) uint8, changed in place.  org: the text's bottom-left
    corner (x, y) in pixels, as ``cv2.putText``.  scale: the font scale
    (default ``LABEL_SCALE``: 12 px from the top of an 'l' to the tail of a 'p').  The outline is the
    same thin text drawn one pixel off in each of the 8 directions, so it
    follows the letters exactly (a thicker stroke would advance each glyph
    further and leave ghost letters beside the text).
    """
    scale = LABEL_SCALE if scale is None else float(scale)
    x, y = int(org[0]), int(org[1])
    for dx, dy in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cv2.putText(img, text, (x + dx, y + dy), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)


def display_gain(rgb, target: float = 200.0, percentile: float = 99.0, max_gain: float = 8.0):
    """A dark image brightened for display only: ``(image, gain)``, the gain to say in the caption.

    rgb: (H, W, 3) or (H, W) uint8.  The gain brings the ``percentile`` of
    the pixel values up to ``target`` (never down: a lit image keeps gain
    1), at most ``max_gain``; values are multiplied, rounded and clipped to
    255.  Only for showing a dark scene: the data keep their values.
    Returns a new (H, W, 3) uint8 image and the gain (a float >= 1).

    >>> img, gain = display_gain(np.full((2, 2, 3), 25, np.uint8))
    >>> gain, int(img[0, 0, 0])
    (8.0, 200)
    """
    out = as_rgb(rgb)
    level = float(np.percentile(out, percentile)) if out.size else 0.0
    gain = float(min(max(target / max(level, 1e-9), 1.0), max_gain))
    if gain > 1.0:
        out = np.clip(np.rint(out * gain), 0, 255).astype(np.uint8)
    return out, gain


def palette(n: int) -> np.ndarray:
    """``n`` distinct colours, the same every call: (n, 3) uint8 RGB.

    Hues are spaced by the golden ratio, so the first few colours are far apart
    and colour i does not depend on n.

    >>> palette(3).shape
    (3, 3)
    >>> bool(np.all(palette(5)[:3] == palette(3)))
    True
    """
    if int(n) != n or n < 0:
        raise ValueError(f"n: expected a non-negative integer, got {n!r}")
    golden = 0.618033988749895
    rows = [colorsys.hsv_to_rgb((0.11 + i * golden) % 1.0, 0.75, 0.95) for i in range(int(n))]
    return np.round(np.array(rows, dtype=np.float64).reshape(-1, 3) * 255).astype(np.uint8)


# ----------------------------------------------------------------------------- grasps


def draw_grasps(
    rgb,
    grasps,
    jaw_color=JAW_COLOR,
    opening_color=OPENING_COLOR,
    thickness: int = 2,
    scores=None,
    labels: bool = True,
) -> np.ndarray:
    """Draw grasp rectangles: jaw edges in one colour, opening edges in another.

    rgb: (H, W, 3) uint8 RGB image (an (H, W) grey image is also accepted).
    grasps: (N, 5) ``[x, y, w, h, theta]`` in pixels and radians, or (N, 6)
    scored predictions with the score last.
    jaw_color, opening_color: RGB triples; the jaw edges are p1 -> p2 and
    p3 -> p0, the opening edges p0 -> p1 and p2 -> p3 (see
    :func:`course_lib.grasp.to_corners`).
    thickness: line width in pixels (>= 1).  Lines are anti-aliased and drawn
    at sub-pixel positions.
    scores: optional (N,) scores to print; by default the sixth column of an
    (N, 6) input.  labels: print the scores (as ``0.87``) beside each centre.

    Returns a new (H, W, 3) uint8 image; ``rgb`` is not changed.  Rectangles
    are drawn in reverse order, so the first (best) one ends up on top.

    >>> img = np.zeros((40, 60, 3), np.uint8)
    >>> out = draw_grasps(img, [[30, 20, 30, 10, 0.0]], thickness=1)
    >>> out[20, 15].tolist(), out[15, 30].tolist()   # left jaw edge, top opening edge
    ([232, 0, 0], [0, 0, 232])
    >>> int(img.max())                                 # the input is left alone
    0
    """
    out = as_rgb(rgb)
    g = as_grasps(grasps, "grasps")
    if g.shape[1] not in (5, 6):
        raise ValueError(f"grasps: expected (N, 5) or (N, 6) columns, got shape {g.shape}")
    jaw = as_color(jaw_color, "jaw_color")
    opening = as_color(opening_color, "opening_color")
    if int(thickness) != thickness or thickness < 1:
        raise ValueError(f"thickness: expected an integer >= 1, got {thickness!r}")
    thickness = int(thickness)
    if scores is None and g.shape[1] == 6:
        scores = g[:, 5]
    if scores is not None:
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        if scores.shape[0] != g.shape[0]:
            raise ValueError(f"scores: expected {g.shape[0]} scores (one per grasp), got {scores.shape[0]}")
    if g.shape[0] == 0:
        return out
    corners = to_corners(g[:, :5])
    radius = (thickness + 1) << _SHIFT
    for i in range(g.shape[0] - 1, -1, -1):
        p = [_fixed(c) for c in corners[i]]
        for a, b in ((0, 1), (2, 3)):
            cv2.line(out, p[a], p[b], opening, thickness, cv2.LINE_AA, _SHIFT)
        for a, b in ((1, 2), (3, 0)):
            cv2.line(out, p[a], p[b], jaw, thickness, cv2.LINE_AA, _SHIFT)
        centre = _fixed(g[i, :2])
        cv2.circle(out, centre, radius, jaw, -1, cv2.LINE_AA, _SHIFT)
        if labels and scores is not None:
            org = (int(round(g[i, 0])) + thickness + 3, int(round(g[i, 1])) - thickness - 3)
            put_label(out, f"{scores[i]:.2f}", org)
    return out


def draw_corners(rgb, grasps, color=(255, 255, 0), labels: bool = True) -> np.ndarray:
    """Mark the four corners p0..p3 of each grasp rectangle, labelled by index.

    rgb: (H, W, 3) uint8; grasps: (N, 5) or (N, 6) ``[x, y, w, h, theta, ...]``.
    Draws a dot of ``color`` (RGB) at each corner and, with ``labels``, the text
    ``p0``..``p3`` just outside the rectangle.  Returns a new uint8 image.

    >>> out = draw_corners(np.zeros((40, 60, 3), np.uint8), [[30, 20, 30, 10, 0.0]], labels=False)
    >>> out[15, 15].tolist()   # p0, the top-left corner when theta = 0
    [255, 255, 0]
    """
    out = as_rgb(rgb)
    g = as_grasps(grasps, "grasps")
    col = as_color(color, "color")
    if g.shape[0] == 0:
        return out
    corners = to_corners(g[:, :5])
    for i in range(g.shape[0]):
        centre = g[i, :2]
        for k in range(4):
            cv2.circle(out, _fixed(corners[i, k]), 3 << _SHIFT, col, -1, cv2.LINE_AA, _SHIFT)
            if labels:
                away = corners[i, k] - centre
                away = away / max(float(np.hypot(*away)), 1e-9)
                at = corners[i, k] + 9.0 * away - np.array([7.0, -4.0])
                put_label(out, f"p{k}", (int(round(at[0])), int(round(at[1]))), scale=0.4)
    return out


# ----------------------------------------------------------------------------- masks


def _mask_stack(masks, shape: tuple[int, int]) -> tuple[np.ndarray, list[str] | None]:
    """(K, H, W) bool masks and their class names (None when none were given)."""
    names = None
    if isinstance(masks, (list, tuple)) and masks and all(isinstance(m, dict) for m in masks):
        for j, obj in enumerate(masks):
            if "mask" not in obj:
                raise ValueError(f"masks: object {j} has no 'mask' key")
        names = [str(obj.get("class", obj.get("id", j))) for j, obj in enumerate(masks)]
        masks = [obj["mask"] for obj in masks]
    if isinstance(masks, (list, tuple)):
        if not masks:
            return np.zeros((0,) + shape, dtype=bool), names
        arr = np.stack([np.asarray(m) for m in masks]) if len({np.shape(m) for m in masks}) == 1 else None
        if arr is None:
            raise ValueError(f"masks: every mask must have the image's shape {shape}, got {[np.shape(m) for m in masks]}")
    else:
        arr = np.asarray(masks)
        if arr.ndim == 2:
            arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != shape:
        raise ValueError(f"masks: expected (K, H, W) masks with (H, W) = {shape}, got shape {arr.shape}")
    return arr != 0, names


def draw_masks(rgb, masks, alpha: float = 0.4, colors=None, labels=True) -> np.ndarray:
    """Tint object masks onto an image, each object in its own colour.

    rgb: (H, W, 3) uint8.  masks: a (K, H, W) or (H, W) array (nonzero = inside),
    a list of (H, W) masks, or a sample's ``objects`` list of dicts with
    ``mask`` and ``class``.  alpha: opacity of the tint in [0, 1].  colors:
    (K, 3) RGB, by default :func:`palette` (K), so object k always gets the
    same colour.  labels: True prints the class names (from an ``objects``
    list) just above each mask's box; a list of K strings prints those; False or
    None prints nothing.  Overlapping masks are blended in order.

    Without labels only pixels inside some mask change.  Returns a new uint8 image.

    >>> img = np.zeros((4, 4, 3), np.uint8)
    >>> m = np.zeros((4, 4), bool); m[1, 1] = True
    >>> out = draw_masks(img, m, alpha=0.5, colors=[[200, 100, 0]])
    >>> out[1, 1].tolist(), out[0, 0].tolist()
    ([100, 50, 0], [0, 0, 0])
    """
    out = as_rgb(rgb)
    if not 0.0 <= float(alpha) <= 1.0:
        raise ValueError(f"alpha: expected a value in [0, 1], got {alpha!r}")
    stack, names = _mask_stack(masks, out.shape[:2])
    k = stack.shape[0]
    if colors is None:
        cols = palette(k).astype(np.float64)
    else:
        cols = np.asarray(colors, dtype=np.float64).reshape(-1, 3) if np.size(colors) else np.zeros((0, 3))
        if cols.shape[0] < k or np.any(cols < 0) or np.any(cols > 255):
            raise ValueError(f"colors: expected at least {k} RGB triples in [0, 255], got shape {np.shape(colors)}")
    if labels is True:
        text = names
    elif labels:
        text = [str(s) for s in labels]
        if len(text) != k:
            raise ValueError(f"labels: expected {k} strings (one per mask), got {len(text)}")
    else:
        text = None
    work = out.astype(np.float64)
    for j in range(k):
        m = stack[j]
        work[m] = (1.0 - alpha) * work[m] + alpha * cols[j]
    out = np.clip(np.round(work), 0, 255).astype(np.uint8)
    if text:
        for j in range(k):
            ys, xs = np.nonzero(stack[j])
            if xs.size:
                # above the mask's box (inside it when at the top edge), clear of grasp centres
                (_, text_h), _ = cv2.getTextSize(text[j], FONT, LABEL_SCALE, 1)
                top = int(ys.min())
                y = top - 3 if top - 3 >= text_h else top + text_h + 2
                put_label(out, text[j], (int(xs.min()), y))
    return out


# ----------------------------------------------------------------------------- depth


def _map_arg(values, name: str, what: str, cmap: str) -> np.ndarray:
    """An (H, W) float64 map and a known colour map, or ValueError naming the argument."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"{name}: expected an (H, W) {what}, got shape {np.shape(values)}")
    if cmap != "gray" and cmap not in CMAPS:
        raise ValueError(f"cmap: expected one of {sorted(CMAPS) + ['gray']}, got {cmap!r}")
    return v


def _colour_map(scaled: np.ndarray, valid: np.ndarray, cmap: str) -> np.ndarray:
    """(H, W) values in [0, 1] as (H, W, 3) uint8 RGB through ``cmap``; black where not ``valid``."""
    level = np.round(scaled * 255).astype(np.uint8)
    if cmap == "gray":
        out = np.repeat(level[:, :, None], 3, axis=2)
    else:
        out = cv2.cvtColor(cv2.applyColorMap(level, CMAPS[cmap]), cv2.COLOR_BGR2RGB)
    out[~valid] = 0
    return out


def depth_to_rgb(depth, vmin=None, vmax=None, cmap: str = "viridis") -> np.ndarray:
    """Colour a depth map; missing readings (0.0, or NaN) are black.

    depth: (H, W) float, metres, 0.0 where the sensor gave no reading.
    vmin, vmax: the depths (metres) at the two ends of the colour map; by
    default the smallest and largest valid depth.  Values outside are clipped.
    cmap: one of 'viridis', 'magma', 'inferno', 'plasma', 'turbo', 'jet',
    'bone' (OpenCV's colour maps: no matplotlib needed), or 'gray'.
    Returns (H, W, 3) uint8 RGB.

    >>> d = np.array([[0.0, 0.5], [1.0, 1.5]], np.float32)
    >>> out = depth_to_rgb(d, cmap="gray")
    >>> out[..., 0].tolist()
    [[0, 0], [128, 255]]
    """
    d = _map_arg(depth, "depth", "depth map", cmap)
    valid = np.isfinite(d) & (d != 0.0)
    if not valid.any():
        return np.zeros(d.shape + (3,), dtype=np.uint8)
    lo = float(d[valid].min()) if vmin is None else float(vmin)
    hi = float(d[valid].max()) if vmax is None else float(vmax)
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
        raise ValueError(f"vmin, vmax: expected finite vmin <= vmax, got vmin={lo}, vmax={hi}")
    span = hi - lo if hi > lo else 1.0
    scaled = np.zeros(d.shape, dtype=np.float64)
    scaled[valid] = np.clip((d[valid] - lo) / span, 0.0, 1.0)
    return _colour_map(scaled, valid, cmap)


# ----------------------------------------------------------------------------- output


def to_png(img) -> bytes:
    """PNG bytes of an image, e.g. for an ``ipywidgets.Image`` value.

    img: (H, W, 3) uint8 RGB or (H, W) uint8 grey.  The encoding is lossless
    and deterministic: the same pixels always give the same bytes.

    >>> to_png(np.zeros((2, 2, 3), np.uint8))[:8]
    b'\\x89PNG\\r\\n\\x1a\\n'
    """
    arr = np.asarray(img)
    if arr.dtype != np.uint8 or not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise ValueError(f"img: expected an (H, W, 3) or (H, W) uint8 image, got {arr.dtype} {arr.shape}")
    if arr.ndim == 3:
        arr = cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", arr)
    if not ok:  # pragma: no cover - cv2 fails only on an empty image
        raise ValueError(f"img: could not encode an image of shape {arr.shape} as PNG")
    return buf.tobytes()


def side_by_side(*imgs, pad: int = 4, pad_value: int = 255) -> np.ndarray:
    """Put images next to each other, left to right, with ``pad`` pixels between.

    imgs: (H_i, W_i, 3) or (H_i, W_i) uint8 images; shorter ones are padded
    at the bottom to the tallest.  pad_value: the grey level of the gaps.
    Returns (max H_i, sum W_i + pad * (n - 1), 3) uint8.

    >>> side_by_side(np.zeros((2, 3, 3), np.uint8), np.zeros((4, 1), np.uint8), pad=2).shape
    (4, 6, 3)
    """
    if not imgs:
        raise ValueError("imgs: expected at least one image")
    if int(pad) != pad or pad < 0:
        raise ValueError(f"pad: expected a non-negative integer, got {pad!r}")
    rgbs = [as_rgb(im, f"imgs[{i}]") for i, im in enumerate(imgs)]
    height = max(im.shape[0] for im in rgbs)
    width = sum(im.shape[1] for im in rgbs) + int(pad) * (len(rgbs) - 1)
    out = np.full((height, width, 3), pad_value, dtype=np.uint8)
    x = 0
    for im in rgbs:
        out[: im.shape[0], x : x + im.shape[1]] = im
        x += im.shape[1] + int(pad)
    return out


def show(img, titles=None, figsize=None, cols: int | None = None):
    """Show one image or a list of images in a matplotlib figure; returns the Figure.

    img: an (H, W, 3) uint8 RGB image, an (H, W) array (shown in grey), or a
    list of them.  titles: one string per image.  figsize: inches, by default
    about 4 inches per image.  cols: images per row (default: all in one row,
    at most 4).  Axes are hidden.  In a notebook write ``fig = show(...)`` so
    the figure appears once.

    >>> fig = show([np.zeros((4, 4, 3), np.uint8)] * 2, titles=["a", "b"])
    >>> len(fig.axes)
    2
    """
    import matplotlib.pyplot as plt

    items = list(img) if isinstance(img, (list, tuple)) else [img]
    if not items:
        raise ValueError("img: expected an image or a non-empty list of images")
    if titles is not None:
        titles = [titles] if isinstance(titles, str) else list(titles)
        if len(titles) != len(items):
            raise ValueError(f"titles: expected {len(items)} titles (one per image), got {len(titles)}")
    n = len(items)
    cols = min(n, 4) if cols is None else int(cols)
    if cols < 1:
        raise ValueError(f"cols: expected a positive integer, got {cols!r}")
    rows = -(-n // cols)
    if figsize is None:
        first = np.asarray(items[0])
        aspect = first.shape[0] / max(first.shape[1], 1)
        figsize = (4.0 * cols, 4.0 * rows * aspect + 0.4 * rows)
    fig, axes = plt.subplots(rows, cols, figsize=figsize, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= n:
            fig.delaxes(ax)
            continue
        arr = np.asarray(items[k])
        if arr.ndim not in (2, 3):
            raise ValueError(f"img[{k}]: expected an (H, W) or (H, W, 3) image, got shape {arr.shape}")
        ax.imshow(arr, cmap="gray" if arr.ndim == 2 else None)
        ax.set_axis_off()
        if titles is not None:
            ax.set_title(titles[k])
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- events

#: Event colours, RGB: ON (brighter) events red, OFF (darker) events blue, on a
#: white background -- the look of most event-camera papers.
ON_COLOR = (215, 25, 28)
OFF_COLOR = (30, 90, 230)
EVENT_BACKGROUND = (255, 255, 255)

def _window_events(ev, sensor_size, t0, t1, name: str = "ev") -> tuple[np.ndarray, tuple[int, int]]:
    """The events with t0 <= t < t1 (None: unbounded), checked against sensor_size."""
    arr = as_events(ev, name)
    hw = check_sensor_size(sensor_size)
    if t0 is not None and t1 is not None and t1 < t0:
        raise ValueError(f"t0, t1: expected t0 <= t1, got t0={t0}, t1={t1}")
    lo = 0 if t0 is None else int(np.searchsorted(arr["t"], t0, side="left"))
    hi = arr.size if t1 is None else int(np.searchsorted(arr["t"], t1, side="left"))
    win = arr[lo:hi]
    if win.size and (int(win["x"].max()) >= hw[1] or int(win["y"].max()) >= hw[0]):
        raise ValueError(f"{name}: x or y outside sensor_size (H, W) = {hw}")
    return win, hw


def draw_events(ev, sensor_size, t0=None, t1=None, background=None, on_color=ON_COLOR, off_color=OFF_COLOR,
                dim: float = 0.5) -> np.ndarray:
    """The event image of a time window: ON pixels red, OFF pixels blue.

    ev: an ``EVENT_DTYPE`` array (t in microseconds, sorted).  sensor_size:
    (H, W).  t0, t1: the window in microseconds, half-open ``t0 <= t < t1``
    like ``events.slice_time`` (None: from the first / to the last event).
    A pixel is coloured by the sign of its net polarity in the window:
    ``on_color`` where ON events outnumber OFF ones, ``off_color`` where OFF
    outnumber ON, and the mean of the two where a pixel has both in equal
    numbers.  Pixels without events show the background.

    background: None for plain white (``EVENT_BACKGROUND``), or an (H, W, 3)
    uint8 RGB frame (or (H, W) grey) shown dimmed: multiplied by ``dim`` in
    [0, 1], so the events stand out.

    Returns a new (H, W, 3) uint8 RGB image.

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 1, 0, 1), (5, 2, 0, -1), (9, 2, 0, -1)], dtype=EVENT_DTYPE)
    >>> img = draw_events(ev, (2, 3))
    >>> img[0, 1].tolist(), img[0, 2].tolist(), img[1, 0].tolist()
    ([215, 25, 28], [30, 90, 230], [255, 255, 255])
    >>> draw_events(ev, (2, 3), t0=0, t1=5)[0, 2].tolist()   # t = 5 is outside [0, 5)
    [255, 255, 255]
    """
    win, (hgt, wid) = _window_events(ev, sensor_size, t0, t1)
    on = np.asarray(as_color(on_color, "on_color"), np.float64)
    off = np.asarray(as_color(off_color, "off_color"), np.float64)
    if background is None:
        out = np.empty((hgt, wid, 3), np.uint8)
        out[:] = EVENT_BACKGROUND
    else:
        if not 0.0 <= float(dim) <= 1.0:
            raise ValueError(f"dim: expected a value in [0, 1], got {dim!r}")
        out = as_rgb(background, "background")
        if out.shape[:2] != (hgt, wid):
            raise ValueError(f"background: expected shape ({hgt}, {wid}) (sensor_size), got {out.shape[:2]}")
        out = np.round(out * float(dim)).astype(np.uint8)
    if win.size == 0:
        return out
    flat = win["y"].astype(np.int64) * wid + win["x"]
    net = np.bincount(flat, weights=win["p"], minlength=hgt * wid).reshape(hgt, wid)
    hit = np.bincount(flat, minlength=hgt * wid).reshape(hgt, wid) > 0
    out[net > 0] = np.round(on).astype(np.uint8)
    out[net < 0] = np.round(off).astype(np.uint8)
    out[hit & (net == 0)] = np.round(0.5 * (on + off)).astype(np.uint8)
    return out



# ----------------------------------------------------------------------------- 3-D: heights, normals, point clouds


def draw_height_map(height_m, vmax_m=None, cmap: str = "turbo") -> np.ndarray:
    """Colour a height map (metres above the table); missing heights (NaN) are black.

    height_m: (H, W) float, metres above the table plane (e.g.
    :func:`course_lib.views.ransac.height_above_plane`), NaN where unknown.
    Unlike :func:`depth_to_rgb`, 0.0 is a real value here (the table itself),
    drawn at the low end of the colour map.  vmax_m: the height at the top of
    the colour map (default: the largest valid height, at least 1 cm).
    Heights are clipped to [0, vmax_m], so depth noise below the table shows
    as table.  cmap: as for :func:`depth_to_rgb` (default 'turbo': the table
    dark blue, tall objects red).  Returns (H, W, 3) uint8 RGB.

    >>> h = np.array([[0.0, 0.02], [0.04, np.nan]])
    >>> out = draw_height_map(h, vmax_m=0.04, cmap="gray")
    >>> out[..., 0].tolist()
    [[0, 128], [255, 0]]
    """
    h = _map_arg(height_m, "height_m", "height map", cmap)
    valid = np.isfinite(h)
    if vmax_m is None:
        top = float(h[valid].max()) if valid.any() else 0.0
        vmax_m = max(top, 0.01)
    vmax_m = float(vmax_m)
    if not np.isfinite(vmax_m) or vmax_m <= 0:
        raise ValueError(f"vmax_m: expected a positive height in metres, got {vmax_m!r}")
    scaled = np.zeros(h.shape)
    scaled[valid] = np.clip(h[valid] / vmax_m, 0.0, 1.0)
    return _colour_map(scaled, valid, cmap)


def normals_to_rgb(normals) -> np.ndarray:
    """Colour unit surface normals the way normal maps are usually drawn; unknown normals (NaN) are black.

    normals: (H, W, 3) float unit vectors in the camera frame (X right, Y
    down, Z forward; e.g. :func:`course_lib.segmentation.surface_normals`).
    Each component in [-1, 1] becomes a channel in [0, 255]:
    R = (1 + n_x) / 2 (right), G = (1 - n_y) / 2 (up in the image),
    B = (1 - n_z) / 2 (toward the camera).  So a surface facing the camera,
    n = (0, 0, -1), is lavender (128, 128, 255), one tilted to the right is
    pinker, one tilted up greener.  Returns (H, W, 3) uint8 RGB.

    >>> n = np.array([[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [np.nan, np.nan, np.nan]]])
    >>> normals_to_rgb(n).tolist()
    [[[128, 128, 255], [255, 128, 128], [0, 0, 0]]]
    """
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals: expected an (H, W, 3) normal map, got shape {np.shape(normals)}")
    valid = np.all(np.isfinite(n), axis=2)
    rgb = np.zeros(n.shape)
    rgb[valid] = (1.0 + n[valid] * np.array([1.0, -1.0, -1.0])) / 2.0
    out = np.round(np.clip(rgb, 0.0, 1.0) * 255).astype(np.uint8)
    out[~valid] = 0
    return out


# ----------------------------------------------------------------------------- names that moved to a view

_MOVED = {
    "ENCODING_KINDS": "course_lib.views.events",
    "encoding_to_rgb": "course_lib.views.events",
    "draw_event_rate": "course_lib.views.dvs",
    "pixel_trace_figure": "course_lib.views.dvs",
    "draw_point_cloud": "course_lib.views.ransac",
}


def __getattr__(name: str):
    """The drawing of a single notebook, at its old name here (loaded on first use: views import viz)."""
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
