"""Notebook 05's figures of the search: score heat maps, the cascade, the closed loop, their costs, the final grasp.

* :func:`score_heatmap` / :func:`heatmap_view` score the sliding window's
  rectangles of one angle over position (:func:`heatmap_strip`: several
  angles side by side); :func:`heatmap_explorer_settings` checks the
  heat-map explorer's arguments, and :func:`segment_classes` names each
  segment from the sample's object masks;
* :func:`cascade_view` draws the cascade's two stages,
  :func:`closed_loop_views` the closed loop's rounds one by one, and
  :func:`evaluations_html` puts the searches' network evaluations side by
  side (from ``LenzDetector.explain``);
* :func:`final_view`: the prediction over the ground truth.

The module is a little over 500 lines: the heat maps and the searches are
read together in the notebook, and share the detector and segment helpers.

A "detector" here is a :class:`~course_lib.lenz.detector.LenzDetector`
(:func:`is_detector`) or a plain ``score_fn(grasps (N, 5)) -> (N,)``.
"""

from __future__ import annotations

import html as _html
from typing import Callable, Mapping, Sequence

import cv2
import numpy as np

from course_lib import viz
from course_lib.checks import check_int
from course_lib.grasp import as_grasps
from course_lib.lenz.search import (DEFAULT_HEIGHTS_PX, DEFAULT_WIDTHS_PX, SearchResult, lenz_step_px,
                                    sliding_window_candidates)
from course_lib.views.lenz.drawing import (CAPTION_SCALE, ELITE_COLOR, MEAN_COLOR, close_up, draw_by_score,
                                           score_rgb, with_caption, with_title, zoom_image,
                                           zoomed_grasps)
from course_lib.views.metric import draw_comparison

__all__ = ["is_detector", "score_function", "search_setting", "heatmap_candidates", "score_heatmap", "heatmap_view",
           "heatmap_strip", "segment_classes", "HEATMAP_ANGLES_DEG", "heatmap_explorer_settings", "cascade_view",
           "closed_loop_views", "evaluations_html", "final_view"]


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
    padded by this many pixels (None: the whole image); a crop narrower than
    200 px or than its title is magnified by repeating its pixels, the
    smallest whole factor that reaches both; each is titled above.  For a detector the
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
    maps, titles = [], []
    for a in angles:
        img, cand = _heatmap_image(detector, sample, segment, a, w, h, step_px, net, channels, alpha)
        maps.append(img[y0:y1, x0:x1])
        titles.append(f"{a:g} deg, best {cand[:, 5].max():.2f}" if len(cand) else f"{a:g} deg, nothing fits")
    # small crops magnified (pixels repeated), to at least 200 px and to their title's width
    need = max(200, max(cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, CAPTION_SCALE, 1)[0][0] + 6 for t in titles))
    zoom = max(1, -(-need // max(x1 - x0, 1))) if x1 - x0 < need else 1
    return viz.side_by_side(*[with_title(zoom_image(m, zoom), t, CAPTION_SCALE) for m, t in zip(maps, titles)], pad=4)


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
    left = draw_by_score(base, top[:, :5], top[:, 5], 0.0, 1.0)
    left = with_caption(left, f"small net: {len(fs)} scored, best {len(top)} kept")
    g = result.grasps[:n]
    p = g[:, 5] if result.probability is None else np.asarray(result.probability, dtype=np.float64)[:n]
    right = draw_by_score(base, g[:, :5], p, 0.0, 1.0)
    if len(g):
        right = draw_by_score(right, g[:5, :5], p[:5], 0.0, 1.0, thickness=2)
        right = viz.draw_grasps(right, g[:1, :5], jaw_color=MEAN_COLOR, opening_color=MEAN_COLOR, thickness=2,
                                labels=False)
    right = with_caption(right, f"large net: {len(result.grasps)} re-scored, winner p = {p[0]:.2f}" if len(g)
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
        img = draw_by_score(base, g, s, lo, hi)
        if "elites" in entry and len(entry["elites"]):
            img = viz.draw_grasps(img, as_grasps(entry["elites"], f"history[{i}]['elites']")[:, :5],
                                  jaw_color=ELITE_COLOR, opening_color=ELITE_COLOR, thickness=1, labels=False)
        if "means" in entry and len(entry["means"]):
            img = viz.draw_grasps(img, as_grasps(entry["means"], f"history[{i}]['means']")[:, :5],
                                  jaw_color=MEAN_COLOR, opening_color=MEAN_COLOR, thickness=2, labels=False)
        best = f", best {s.max():.2f}" if len(s) else ""
        out.append(with_caption(img, f"round {entry.get('iteration', i)}: {len(g)} scored ({total} in all){best}"))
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
    crop, x0, y0, z = close_up(rgb, p, zoom, margin_px)
    close = draw_comparison(crop, zoomed_grasps(p, x0, y0, z), zoomed_grasps(g, x0, y0, z))
    return viz.side_by_side(full, close, pad=6)
