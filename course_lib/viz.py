"""Drawing for the notebooks: grasp rectangles, object masks, depth maps and events.

Every drawing function takes numpy arrays and returns a new (H, W, 3) uint8
RGB image; the input is never changed.  Only :func:`show` (images in a
notebook figure) and :func:`pixel_trace_figure` (a plot) use matplotlib, so
the drawing a widget callback does stays cheap.

Grasp rectangles are drawn the way the grasp papers draw them (Jiang 2011,
Lenz 2015): the two jaw (gripper plate) edges in one colour, the two opening
edges in another, and a dot at the centre.  With the corner order of
:mod:`course_lib.grasp`, the opening edges are p0 -> p1 and p2 -> p3, and the
jaw edges are p1 -> p2 and p3 -> p0.

Events (``EVENT_DTYPE`` arrays, see :mod:`course_lib.eventtypes`) are drawn
ON red and OFF blue (:func:`draw_events`); :func:`encoding_to_rgb` colours
any event encoding (frequency, count, time surface, voxel grid) with black
where there were no events.

3-D geometry (notebook 04): :func:`draw_height_map` colours heights above the
table, :func:`normals_to_rgb` colours surface normals, and
:func:`draw_point_cloud` (matplotlib 3-D, a figure) shows a point cloud with
a fitted plane and grasp approach arrows.  Open3D's viewer needs a window,
so it is not used.

>>> import numpy as np
>>> img = draw_grasps(np.zeros((40, 60, 3), np.uint8), [[30, 20, 30, 10, 0.0]])
>>> img.shape, img.dtype
((40, 60, 3), dtype('uint8'))
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from course_lib.eventtypes import as_events
from course_lib.grasp import as_grasps, to_corners

__all__ = [
    "JAW_COLOR",
    "OPENING_COLOR",
    "palette",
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
    "ENCODING_KINDS",
    "draw_events",
    "encoding_to_rgb",
    "draw_event_rate",
    "pixel_trace_figure",
    "draw_height_map",
    "normals_to_rgb",
    "draw_point_cloud",
]

#: Default colour of the jaw (plate) edges, RGB: red, as in Jiang 2011 / Lenz 2015.
JAW_COLOR = (255, 0, 0)
#: Default colour of the opening edges, RGB: blue.
OPENING_COLOR = (0, 0, 255)

_SHIFT = 4  # cv2 fixed-point bits: coordinates are drawn to 1/16 pixel
_FONT = cv2.FONT_HERSHEY_SIMPLEX

_CMAPS = {
    "viridis": cv2.COLORMAP_VIRIDIS,
    "magma": cv2.COLORMAP_MAGMA,
    "inferno": cv2.COLORMAP_INFERNO,
    "plasma": cv2.COLORMAP_PLASMA,
    "turbo": cv2.COLORMAP_TURBO,
    "jet": cv2.COLORMAP_JET,
    "bone": cv2.COLORMAP_BONE,
}


# ----------------------------------------------------------------------------- helpers


def _as_rgb(rgb, name: str = "rgb") -> np.ndarray:
    """A (H, W, 3) uint8 copy of an RGB image; (H, W) grey images are stacked to three channels."""
    arr = np.asarray(rgb)
    if arr.dtype != np.uint8:
        raise ValueError(f"{name}: expected a uint8 image, got dtype {arr.dtype}")
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"{name}: expected an (H, W, 3) RGB image, got shape {arr.shape}")
    return np.ascontiguousarray(arr).copy()


def _as_color(color, name: str) -> tuple[int, int, int]:
    c = np.asarray(color)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c > 255):
        raise ValueError(f"{name}: expected an RGB triple of values in [0, 255], got {color!r}")
    return tuple(int(round(float(v))) for v in c)


def _fixed(p: np.ndarray) -> tuple[int, int]:
    """A point (x, y) in pixels as cv2 fixed-point integers (see ``_SHIFT``)."""
    return int(round(float(p[0]) * (1 << _SHIFT))), int(round(float(p[1]) * (1 << _SHIFT)))


def _put_label(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.35) -> None:
    """White text with a dark outline, legible on any background (draws in place)."""
    cv2.putText(img, text, org, _FONT, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)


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
    out = _as_rgb(rgb)
    g = as_grasps(grasps, "grasps")
    if g.shape[1] not in (5, 6):
        raise ValueError(f"grasps: expected (N, 5) or (N, 6) columns, got shape {g.shape}")
    jaw = _as_color(jaw_color, "jaw_color")
    opening = _as_color(opening_color, "opening_color")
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
            _put_label(out, f"{scores[i]:.2f}", org)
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
    out = _as_rgb(rgb)
    g = as_grasps(grasps, "grasps")
    col = _as_color(color, "color")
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
                _put_label(out, f"p{k}", (int(round(at[0])), int(round(at[1]))), scale=0.4)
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
    out = _as_rgb(rgb)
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
                (_, text_h), _ = cv2.getTextSize(text[j], _FONT, 0.35, 1)
                top = int(ys.min())
                y = top - 3 if top - 3 >= text_h else top + text_h + 2
                _put_label(out, text[j], (int(xs.min()), y))
    return out


# ----------------------------------------------------------------------------- depth


def _map_arg(values, name: str, what: str, cmap: str) -> np.ndarray:
    """An (H, W) float64 map and a known colour map, or ValueError naming the argument."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"{name}: expected an (H, W) {what}, got shape {np.shape(values)}")
    if cmap != "gray" and cmap not in _CMAPS:
        raise ValueError(f"cmap: expected one of {sorted(_CMAPS) + ['gray']}, got {cmap!r}")
    return v


def _colour_map(scaled: np.ndarray, valid: np.ndarray, cmap: str) -> np.ndarray:
    """(H, W) values in [0, 1] as (H, W, 3) uint8 RGB through ``cmap``; black where not ``valid``."""
    level = np.round(scaled * 255).astype(np.uint8)
    if cmap == "gray":
        out = np.repeat(level[:, :, None], 3, axis=2)
    else:
        out = cv2.cvtColor(cv2.applyColorMap(level, _CMAPS[cmap]), cv2.COLOR_BGR2RGB)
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
    rgbs = [_as_rgb(im, f"imgs[{i}]") for i, im in enumerate(imgs)]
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

#: The encodings :func:`encoding_to_rgb` knows, and what each expects.
ENCODING_KINDS = ("frequency", "count", "time_surface", "voxel_grid", "signed", "gray")


def _sensor_hw(sensor_size) -> tuple[int, int]:
    try:
        hw = tuple(int(s) for s in sensor_size)
    except (TypeError, ValueError):
        raise ValueError(f"sensor_size: expected (H, W), got {sensor_size!r}") from None
    if len(hw) != 2 or min(hw) < 1 or any(int(s) != s for s in sensor_size):
        raise ValueError(f"sensor_size: expected (H, W) positive integers, got {sensor_size!r}")
    return hw


def _window_events(ev, sensor_size, t0, t1, name: str = "ev") -> tuple[np.ndarray, tuple[int, int]]:
    """The events with t0 <= t < t1 (None: unbounded), checked against sensor_size."""
    arr = as_events(ev, name)
    hw = _sensor_hw(sensor_size)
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
    on = np.asarray(_as_color(on_color, "on_color"), np.float64)
    off = np.asarray(_as_color(off_color, "off_color"), np.float64)
    if background is None:
        out = np.empty((hgt, wid, 3), np.uint8)
        out[:] = EVENT_BACKGROUND
    else:
        if not 0.0 <= float(dim) <= 1.0:
            raise ValueError(f"dim: expected a value in [0, 1], got {dim!r}")
        out = _as_rgb(background, "background")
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


def _robust_max(values: np.ndarray, percentile: float = 99.0) -> float:
    """A scale for colour maps: the percentile of the non-zero magnitudes (1.0 when all are zero)."""
    mag = np.abs(values[values != 0])
    if mag.size == 0:
        return 1.0
    k = min(mag.size - 1, int(np.ceil(percentile / 100.0 * mag.size)) - 1)
    return max(float(np.partition(mag, k)[k]), 1e-12)


def _two_colour(on_level: np.ndarray, off_level: np.ndarray) -> np.ndarray:
    """Additive colours on black: ON level (0..1) times ON_COLOR plus OFF level times OFF_COLOR."""
    on = np.clip(on_level, 0.0, 1.0)[..., None] * np.asarray(ON_COLOR, np.float32)
    off = np.clip(off_level, 0.0, 1.0)[..., None] * np.asarray(OFF_COLOR, np.float32)
    return np.clip(np.rint(on + off), 0, 255).astype(np.uint8)


def _signed_rgb(v: np.ndarray, vmax: float) -> np.ndarray:
    scaled = v.astype(np.float32) / np.float32(vmax)
    return _two_colour(scaled, -scaled)


def _level_gray(v: np.ndarray, vmax: float) -> np.ndarray:
    level = np.clip(np.rint(v.astype(np.float32) * np.float32(255.0 / vmax)), 0, 255).astype(np.uint8)
    return np.repeat(level[:, :, None], 3, axis=2)


def encoding_to_rgb(frame_or_channels, kind: str, vmax=None, cmap: str = "inferno", pad: int = 2) -> np.ndarray:
    """Colour an event encoding for display; no events always shows black.

    frame_or_channels: the encoding as numpy, (H, W) or (C, H, W).  kind:

    * ``'frequency'``: (H, W) values in [0, 255] (the NeuroGrasp sigmoid
      encoding) shown as grey levels, value v -> grey round(v);
    * ``'count'``: (2, H, W) per-polarity counts, channel 0 ON and channel 1
      OFF (``events.count_frame(..., polarity='split')``), shown ON red and
      OFF blue, added on black; an (H, W) frame of counts in grey, or of
      signed counts (any negative) as ``'signed'``;
    * ``'time_surface'``: (H, W) values in [0, 1] through the colour map
      ``cmap`` (an OpenCV map, see :func:`depth_to_rgb`; exact zeros black), or
      (2, H, W) per-polarity surfaces (ON, OFF) in red and blue like counts;
    * ``'voxel_grid'``: (B, H, W) signed bins, each shown as ``'signed'`` on one
      common scale, left to right (bin 0 first), ``pad`` grey pixels apart;
    * ``'signed'``: (H, W) signed values, positive red, negative blue;
    * ``'gray'``: (H, W) non-negative values in grey.

    vmax: the value shown at full colour for counts, signed values and gray
    (default: the 99th percentile of the non-zero magnitudes, so a few hot
    pixels do not wash out the rest); values above it saturate.  Ignored
    for 'frequency' (fixed 0..255) and 'time_surface' (fixed 0..1).

    Returns (H, W, 3) uint8 RGB ((H, B W + pad (B - 1), 3) for a voxel grid).

    >>> encoding_to_rgb(np.array([[0.0, 118.0]]), "frequency")[..., 0].tolist()
    [[0, 118]]
    >>> encoding_to_rgb(np.array([[[1, 0]], [[0, 2]]]), "count", vmax=1)[0].tolist()  # (2, 1, 2): ON, OFF
    [[215, 25, 28], [30, 90, 230]]
    """
    arr = np.asarray(frame_or_channels)
    if kind not in ENCODING_KINDS:
        raise ValueError(f"kind: expected one of {list(ENCODING_KINDS)}, got {kind!r}")
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise ValueError(f"frame_or_channels: expected an (H, W) or (C, H, W) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"frame_or_channels: expected real numbers, got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("frame_or_channels: contains NaN or inf")
    if vmax is not None and not (np.isfinite(vmax) and vmax > 0):
        raise ValueError(f"vmax: expected a positive number or None, got {vmax!r}")

    def need(ndims, what):
        if arr.ndim not in ndims or (arr.ndim == 3 and what == "two" and arr.shape[0] != 2):
            raise ValueError(f"frame_or_channels: kind {kind!r} expects {what_shapes[kind]}, got shape {arr.shape}")

    what_shapes = {"frequency": "(H, W)", "count": "(2, H, W) or (H, W)", "time_surface": "(H, W) or (2, H, W)",
                   "voxel_grid": "(B, H, W)", "signed": "(H, W)", "gray": "(H, W)"}
    if kind == "frequency":
        need((2,), "")
        if arr.min() < 0 or arr.max() > 255:
            raise ValueError(f"frame_or_channels: a frequency encoding lies in [0, 255], got [{arr.min()}, {arr.max()}]")
        return _level_gray(arr, 255.0)
    if kind == "count":
        need((2, 3), "two")
        if arr.ndim == 3:
            if arr.min() < 0:
                raise ValueError("frame_or_channels: per-polarity counts must be non-negative")
            scale = float(vmax) if vmax is not None else _robust_max(arr)
            return _two_colour(arr[0] / np.float32(scale), arr[1] / np.float32(scale))
        kind = "signed" if arr.min() < 0 else "gray"
    if kind == "time_surface":
        need((2, 3), "two")
        if arr.min() < 0 or arr.max() > 1:
            raise ValueError(f"frame_or_channels: a time surface lies in [0, 1], got [{arr.min()}, {arr.max()}]")
        if arr.ndim == 3:
            return _two_colour(arr[0], arr[1])
        if cmap not in _CMAPS:
            raise ValueError(f"cmap: expected one of {sorted(_CMAPS)}, got {cmap!r}")
        level = np.clip(np.rint(arr.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)
        out = cv2.cvtColor(cv2.applyColorMap(level, _CMAPS[cmap]), cv2.COLOR_BGR2RGB)
        out[arr == 0] = 0
        return out
    if kind == "voxel_grid":
        need((3,), "")
        scale = float(vmax) if vmax is not None else _robust_max(arr)
        return side_by_side(*[_signed_rgb(b, scale) for b in arr], pad=pad, pad_value=128)
    need((2,), "")
    scale = float(vmax) if vmax is not None else _robust_max(arr)
    if kind == "signed":
        return _signed_rgb(arr, scale)
    if arr.min() < 0:
        raise ValueError("frame_or_channels: kind 'gray' expects non-negative values; use 'signed'")
    return _level_gray(arr, scale)


def draw_event_rate(edges_us, on_counts, off_counts, size=(260, 346)) -> np.ndarray:
    """A bar chart of events per time bin, drawn with OpenCV: ON up in red, OFF down in blue.

    edges_us: (B + 1,) increasing bin edges in microseconds.  on_counts,
    off_counts: (B,) non-negative event counts per bin.  size: (H, W) of the
    chart in pixels.  The vertical scale is symmetric, labelled with its
    largest count; the time axis is labelled in ms at both ends.

    Returns (H, W, 3) uint8 RGB on white.

    >>> img = draw_event_rate([0, 1000, 2000], [5, 0], [0, 3], size=(100, 160))
    >>> img.shape
    (100, 160, 3)
    """
    hgt, wid = _sensor_hw(size)
    edges = np.asarray(edges_us, dtype=np.float64).reshape(-1)
    on = np.asarray(on_counts, dtype=np.float64).reshape(-1)
    off = np.asarray(off_counts, dtype=np.float64).reshape(-1)
    if edges.size < 2 or np.any(np.diff(edges) <= 0) or not np.all(np.isfinite(edges)):
        raise ValueError(f"edges_us: expected at least 2 increasing finite bin edges, got {edges.size}")
    nb = edges.size - 1
    for name, c in (("on_counts", on), ("off_counts", off)):
        if c.shape != (nb,) or np.any(c < 0) or not np.all(np.isfinite(c)):
            raise ValueError(f"{name}: expected {nb} non-negative counts (one per bin), got shape {c.shape}")
    out = np.full((hgt, wid, 3), 255, np.uint8)
    left, right, top, bottom = 4, wid - 4, 14, hgt - 14
    mid = (top + bottom) // 2
    half = max(mid - top, 1)
    peak = max(float(on.max()), float(off.max()), 1.0)
    x = left + (edges - edges[0]) / (edges[-1] - edges[0]) * (right - left)
    for k in range(nb):
        x0, x1 = int(round(x[k])), max(int(round(x[k + 1])) - 1, int(round(x[k])))
        up = int(round(on[k] / peak * half))
        down = int(round(off[k] / peak * half))
        if up:
            cv2.rectangle(out, (x0, mid - up), (x1, mid - 1), ON_COLOR, -1)
        if down:
            cv2.rectangle(out, (x0, mid + 1), (x1, mid + down), OFF_COLOR, -1)
    cv2.line(out, (left, mid), (right, mid), (0, 0, 0), 1)
    ink = (40, 40, 40)
    cv2.putText(out, f"ON  (max {int(peak)}/bin)", (left, top - 3), _FONT, 0.35, ink, 1, cv2.LINE_AA)
    cv2.putText(out, "OFF", (left, bottom + 11), _FONT, 0.35, ink, 1, cv2.LINE_AA)
    t_end = f"{edges[-1] / 1000.0:.1f} ms"
    (tw, _), _ = cv2.getTextSize(t_end, _FONT, 0.35, 1)
    cv2.putText(out, t_end, (right - tw, bottom + 11), _FONT, 0.35, ink, 1, cv2.LINE_AA)
    cv2.putText(out, f"{edges[0] / 1000.0:.1f}", (left + 30, bottom + 11), _FONT, 0.35, ink, 1, cv2.LINE_AA)
    return out


def pixel_trace_figure(trace: dict, stamps: dict | None = None, title: str | None = None, figsize=(9.0, 4.0)):
    """One pixel's log intensity, its memorised level, the thresholds and its events; returns the Figure.

    trace: a dict as made by :func:`course_lib.event_view.pixel_trace`:

    * ``t_us`` (T,) frame times, µs, and ``log`` (T,) the pixel's log
      intensity (the emulator's lin-log response) at those times;
    * ``ev_t`` (K,) event times, µs, and ``ev_p`` (K,) polarities +1/-1;
    * ``ref_t`` (K + 1,) and ``ref`` (K + 1,): the memorised level from each
      time on (first entry: the start of the trace; then one per event);
    * ``pos_thres``, ``neg_thres``: the contrast thresholds (log units).

    The plot shows the log intensity (black), the memorised level (grey
    steps), the ON level ``ref + pos_thres`` and OFF level ``ref - neg_thres``
    (dashed red and blue steps), the frame times (grey ticks at the bottom)
    and each event as a tick: red ON, blue OFF, at its own time.  stamps:
    optional ``{label: (K,) times in µs}``, other time stamps of the same
    events (e.g. :func:`course_lib.event_view.restamp_at_frames`), drawn as
    extra rows of ticks under the trace, so their timing can be compared.

    >>> import numpy as np
    >>> tr = {"t_us": np.array([0, 1000]), "log": np.array([0.0, 0.5]), "ev_t": np.array([400, 800]),
    ...       "ev_p": np.array([1, 1]), "ref_t": np.array([0, 400, 800]), "ref": np.array([0.0, 0.2, 0.4]),
    ...       "pos_thres": 0.2, "neg_thres": 0.2}
    >>> fig = pixel_trace_figure(tr)
    >>> len(fig.axes)
    1
    """
    import matplotlib.pyplot as plt

    missing = [k for k in ("t_us", "log", "ev_t", "ev_p", "ref_t", "ref", "pos_thres", "neg_thres") if k not in trace]
    if missing:
        raise ValueError(f"trace: missing keys {missing} (see course_lib.event_view.pixel_trace)")
    t_ms = np.asarray(trace["t_us"], dtype=np.float64) / 1000.0
    log = np.asarray(trace["log"], dtype=np.float64)
    ev_t = np.asarray(trace["ev_t"], dtype=np.float64) / 1000.0
    ev_p = np.asarray(trace["ev_p"])
    ref_t = np.asarray(trace["ref_t"], dtype=np.float64) / 1000.0
    ref = np.asarray(trace["ref"], dtype=np.float64)
    if t_ms.shape != log.shape or t_ms.ndim != 1 or t_ms.size < 2:
        raise ValueError(f"trace: 't_us' and 'log' must be (T,) with T >= 2, got {t_ms.shape} and {log.shape}")
    if ev_t.shape != ev_p.shape or ref_t.shape != ref.shape or ref.shape[0] != ev_t.shape[0] + 1:
        raise ValueError("trace: expected (K,) 'ev_t' and 'ev_p' and (K + 1,) 'ref_t' and 'ref'")
    stamps = dict(stamps or {})
    for name, ts in stamps.items():
        if np.shape(ts) != ev_t.shape:
            raise ValueError(f"stamps[{name!r}]: expected {ev_t.shape[0]} times (one per event), got {np.shape(ts)}")

    fig, ax = plt.subplots(figsize=figsize)
    step_t = np.append(ref_t, t_ms[-1])
    step_ref = np.append(ref, ref[-1])
    pos, neg = float(trace["pos_thres"]), float(trace["neg_thres"])
    on_c, off_c = np.asarray(ON_COLOR) / 255.0, np.asarray(OFF_COLOR) / 255.0
    ax.step(step_t, step_ref + pos, where="post", color=on_c, ls="--", lw=1, label="ON level (ref + θ_on)")
    ax.step(step_t, step_ref, where="post", color="0.55", lw=1.5, label="memorised level (ref)")
    ax.step(step_t, step_ref - neg, where="post", color=off_c, ls="--", lw=1, label="OFF level (ref − θ_off)")
    ax.plot(t_ms, log, color="k", lw=1.2, marker=".", ms=3, label="log intensity (frames)")
    lo = min(float(log.min()), float((ref - neg).min()))
    hi = max(float(log.max()), float((ref + pos).max()))
    span = max(hi - lo, 1e-6)
    row = 0.09 * span
    ax.vlines(t_ms, lo - 0.4 * row, lo - 0.1 * row, color="0.6", lw=0.6)
    ax.text(t_ms[-1], lo - 0.25 * row, "  frames", va="center", fontsize=8, color="0.4")
    rows = [("events (interpolated)", ev_t)] + [(name, np.asarray(ts, np.float64) / 1000.0) for name, ts in stamps.items()]
    for r, (name, ts) in enumerate(rows):
        y0 = lo - (r + 1.5) * row
        for sign, colour in ((1, on_c), (-1, off_c)):
            sel = ev_p == sign
            ax.vlines(ts[sel], y0 - 0.35 * row, y0 + 0.35 * row, color=colour, lw=1.2)
        ax.text(t_ms[-1], y0, "  " + name, va="center", fontsize=8)
    ax.set_ylim(lo - (len(rows) + 1.2) * row, hi + 0.1 * span)
    ax.set_xlim(t_ms[0], t_ms[-1])
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("log intensity")
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- 3-D: heights, normals, point clouds


def draw_height_map(height_m, vmax_m=None, cmap: str = "turbo") -> np.ndarray:
    """Colour a height map (metres above the table); missing heights (NaN) are black.

    height_m: (H, W) float, metres above the table plane (e.g.
    :func:`course_lib.ransac_view.height_above_plane`), NaN where unknown.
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


def _cloud_points(points, colors, stride: int, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The (M, 3) valid points to draw and their (M, 3) colours in [0, 1] (or None)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim not in (2, 3) or pts.shape[-1] != 3:
        raise ValueError(f"points: expected an (N, 3) array or an (H, W, 3) point map, got shape {np.shape(points)}")
    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride: expected a positive integer, got {stride!r}")
    if isinstance(max_points, bool) or int(max_points) != max_points or max_points < 1:
        raise ValueError(f"max_points: expected a positive integer, got {max_points!r}")
    col = None
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != pts.shape:
            raise ValueError(f"colors: expected shape {pts.shape} (one RGB triple per point), got {c.shape}")
        if c.dtype == np.uint8:
            col = c.astype(np.float64) / 255.0
        else:
            col = c.astype(np.float64)
            if not np.all(np.isfinite(col)) or col.min() < 0 or col.max() > 1:
                raise ValueError("colors: expected uint8 RGB, or floats in [0, 1]")
    s = int(stride)
    if pts.ndim == 3:  # a point map: every stride-th row and column
        pts = pts[::s, ::s].reshape(-1, 3)
        col = None if col is None else col[::s, ::s].reshape(-1, 3)
    else:
        pts, col = pts[::s], (None if col is None else col[::s])
    keep = np.all(np.isfinite(pts), axis=1)
    pts, col = pts[keep], (None if col is None else col[keep])
    if len(pts) > max_points:  # evenly thinned: deterministic, and the picture keeps its coverage
        idx = np.round(np.linspace(0, len(pts) - 1, int(max_points))).astype(np.int64)
        pts, col = pts[idx], (None if col is None else col[idx])
    return pts, col


def _plane_patch(plane, pts: np.ndarray) -> np.ndarray:
    """(4, 3) corners of a square on ``plane`` around the projection of ``pts`` (the points' extent)."""
    p = np.asarray(plane, dtype=np.float64).reshape(-1)
    if p.shape != (4,) or not np.all(np.isfinite(p)) or not np.linalg.norm(p[:3]) > 0:
        raise ValueError(f"plane: expected a finite [a, b, c, d] with a non-zero normal, got {plane!r}")
    p = p / np.linalg.norm(p[:3])
    n = p[:3]
    centre = pts.mean(axis=0) if len(pts) else -p[3] * n
    centre = centre - (centre @ n + p[3]) * n  # onto the plane
    # an in-plane basis: u along the camera X axis as far as the plane allows
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = helper - (helper @ n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    if len(pts):
        rel = pts - centre
        half_u, half_v = float(np.abs(rel @ u).max()), float(np.abs(rel @ v).max())
    else:
        half_u = half_v = 0.1
    half_u, half_v = max(half_u, 1e-3), max(half_v, 1e-3)
    return np.array([centre + su * half_u * u + sv * half_v * v for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def _pose_arrows(poses, arrow_m: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """(K, 2, 3) approach arrows (start, vector) ending at each pose's position, and each pose's jaw segment."""
    arrows, jaws = [], []
    for i, pose in enumerate(poses):
        try:
            pos = np.asarray(pose.position, dtype=np.float64).reshape(3)
            app = np.asarray(pose.approach, dtype=np.float64).reshape(3)
        except (AttributeError, ValueError, TypeError):
            raise ValueError(f"poses[{i}]: expected an object with (3,) .position and .approach "
                             "(a segmentation.GraspPose)") from None
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(app)) and np.linalg.norm(app) > 0):
            raise ValueError(f"poses[{i}]: position and approach must be finite, approach non-zero")
        app = app / np.linalg.norm(app)
        arrows.append([pos - arrow_m * app, arrow_m * app])
        closing, opening = getattr(pose, "closing", None), getattr(pose, "opening_m", None)
        if closing is not None and opening is not None:
            c = np.asarray(closing, dtype=np.float64).reshape(3)
            jaws.append(np.array([pos - 0.5 * float(opening) * c, pos + 0.5 * float(opening) * c]))
    return np.asarray(arrows, dtype=np.float64).reshape(-1, 2, 3), jaws


def draw_point_cloud(points, colors=None, ax=None, plane=None, poses=None, arrows=None, stride: int = 4,
                     max_points: int = 20_000, arrow_m: float = 0.08, elev: float = 30.0, azim: float = -60.0,
                     figsize=(7.0, 6.0), title: str | None = None, point_size: float = 3.0):
    """A 3-D view of a point cloud with a fitted plane and grasp approach arrows (matplotlib); returns the Figure.

    points: (N, 3) float metres, or an (H, W, 3) point map from
    :func:`course_lib.segmentation.backproject`, in the camera frame (X right,
    Y down, Z forward); points with a NaN are skipped.  colors: the points'
    colours, the same leading shape: uint8 RGB (e.g. the sample's ``rgb``)
    or floats in [0, 1]; None colours the points by depth.  stride: every
    stride-th row and column of a point map (every stride-th point of an
    (N, 3) array) is drawn; then at most ``max_points``, evenly thinned, so a
    full image stays quick to draw.

    plane: ``[a, b, c, d]`` (a X + b Y + c Z + d = 0), drawn as a
    translucent square patch spanning the drawn points.  poses: grasp poses
    (anything with ``.position`` and ``.approach``, (3,) metres and a
    direction, e.g. :class:`course_lib.segmentation.GraspPose`); each is an
    arrow ``arrow_m`` long that ends at the grasp point, pointing along the
    approach, plus the closing axis (``.closing``, ``.opening_m``) as a
    black segment where the pose has them.  arrows: more arrows, an (K, 2, 3)
    array of (start, vector) in metres.

    The axes show camera coordinates in metres, with the Y and Z axes
    reversed, so that for a camera looking down on a table the table is
    horizontal and objects stand up from it (up is toward the camera).  The
    vertical axis is stretched to at least 30 % of the widest, so heights of
    a few centimetres stay visible.  elev, azim: the view angles (degrees),
    as ``Axes3D.view_init``.  ax: a 3-D axes to draw into (``projection='3d'``);
    None makes a new figure of ``figsize`` inches.  title: the axes' title.
    point_size: the marker area (points^2).  The plane, the points and the
    arrows are drawn in that order, each over the one before (not sorted by
    depth, which would hide the points under the plane's patch).

    >>> rng = np.random.default_rng(0)
    >>> pts = np.c_[rng.uniform(-0.2, 0.2, (500, 2)), np.full(500, 0.7)]
    >>> fig = draw_point_cloud(pts, plane=[0, 0, -1, 0.7], arrows=[[[0, 0, 0.6], [0, 0, 0.1]]])
    >>> fig.axes[0].name
    '3d'
    """
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    pts, col = _cloud_points(points, colors, stride, max_points)
    arrow_m = float(arrow_m)
    if not np.isfinite(arrow_m) or arrow_m <= 0:
        raise ValueError(f"arrow_m: expected a positive length in metres, got {arrow_m!r}")
    extra = np.zeros((0, 2, 3))
    if arrows is not None:
        extra = np.asarray(arrows, dtype=np.float64)
        if extra.ndim != 3 or extra.shape[1:] != (2, 3) or not np.all(np.isfinite(extra)):
            raise ValueError(f"arrows: expected a finite (K, 2, 3) array of (start, vector), got shape {extra.shape}")
    pose_arrows, jaws = _pose_arrows(poses, arrow_m) if poses is not None else (np.zeros((0, 2, 3)), [])
    all_arrows = np.concatenate([pose_arrows, extra])
    if ax is None:
        fig = plt.figure(figsize=figsize)
        ax = fig.add_subplot(projection="3d")
    elif getattr(ax, "name", None) != "3d":
        raise ValueError("ax: expected a 3-D axes (fig.add_subplot(projection='3d'))")
    else:
        fig = ax.figure
    # draw in a fixed order (plane, points, arrows) rather than by mplot3d's depth sorting, which
    # puts a plane patch in front of the points lying on it
    ax.computed_zorder = False

    if plane is not None:
        patch = Poly3DCollection([_plane_patch(plane, pts)], alpha=0.2, facecolor=(0.2, 0.5, 1.0),
                                 edgecolor=(0.1, 0.3, 0.8), zorder=1)
        ax.add_collection3d(patch)
    if len(pts):
        if col is None:
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=pts[:, 2], cmap="viridis_r", s=point_size, linewidths=0,
                       depthshade=False, zorder=2)
        else:
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=col, s=point_size, linewidths=0, depthshade=False, zorder=2)
    if len(all_arrows):
        s, v = all_arrows[:, 0], all_arrows[:, 1]
        ax.quiver(s[:, 0], s[:, 1], s[:, 2], v[:, 0], v[:, 1], v[:, 2], color=(0.85, 0.1, 0.1), linewidth=2,
                  arrow_length_ratio=0.25, zorder=3)
    for seg in jaws:
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="k", linewidth=2.5, zorder=4)

    # limits from everything drawn; then Y and Z reversed (up = toward the camera)
    every = [pts] + [all_arrows[:, 0], all_arrows[:, 0] + all_arrows[:, 1]] + jaws
    every = np.concatenate([e.reshape(-1, 3) for e in every if np.size(e)]) if any(np.size(e) for e in every) \
        else np.zeros((1, 3))
    lo, hi = every.min(axis=0), every.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    pad = 0.02 * span
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(hi[1] + pad[1], lo[1] - pad[1])
    ax.set_zlim(hi[2] + pad[2], lo[2] - pad[2])
    ax.set_box_aspect((span[0], span[1], max(span[2], 0.3 * max(span[0], span[1]))))
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z, depth (m)")
    ax.view_init(elev=float(elev), azim=float(azim))
    if title:
        ax.set_title(title)
    return fig
