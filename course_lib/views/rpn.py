"""Seeing the oriented-anchor detector work: the pictures of notebook 06 (imports torch).

Every function here is pure: numpy images and arrays (and, for the stages,
what a detector returned) in, a new (H, W, 3) uint8 RGB image, numbers or
``(png_bytes, html)`` out; the inputs are left alone.  The anchor explorer
of :mod:`course_lib.widgets` makes one call into :func:`anchor_explorer_view`
per change, after :func:`anchor_explorer_settings` has checked its arguments.

* anchors: :data:`SCALE_SETS` and :data:`ANGLE_SETS` (what the explorer
  offers: the paper's scale-set ablation and subsets of its six angles),
  :func:`cell_anchors` (the anchors of one feature-map cell, read out of
  ``oriented_anchors`` by its index rule), :func:`anchor_view`,
  :func:`anchor_report_html`;
* assignment: :func:`positives_of` (the positive anchors one ground-truth
  grasp got from ``assign_targets``) and :func:`assignment_view`;
* the detector's stages: :func:`pipeline_view` (the four stages of the
  paper on one image: the feature map, the RPN's scores, the rotated ROI
  align grid of :func:`roi_grid_points`, the second stage's grasps) and
  :func:`stages_view` (the rectangles after the RPN, after rotated NMS,
  after the second stage);
* the four input modes: :func:`input_view` (what each stream reads) and
  :func:`modalities_view` (each modality's best grasp on one scene);
* the output: :func:`best_per_object_view` (the paper's top-1: above 0.7,
  then the best rectangle per object).

Colours: anchors by scale (:func:`scale_colours`, the same colour for a
scale in every figure), proposals by score (blue 0 to red 1, the 'turbo'
map of :func:`course_lib.views.lenz.drawing.score_rgb`), ground truth green
as in :mod:`course_lib.views.metric`.
"""

from __future__ import annotations

import math
from typing import Mapping

import cv2
import numpy as np
import torch

from course_lib import viz
from course_lib.checks import check_choice, check_float, check_int, check_numbers
from course_lib.detection.anchors import ANGLES, BASE_SIZE_PX, RATIOS, SCALES, feature_size, oriented_anchors
from course_lib.detection.matching import assign_targets
from course_lib.grasp import as_grasps
from course_lib.metrics import angle_diff
from course_lib.rpn import MODALITIES, STRIDE, depth_to_255, model_input
from course_lib.views.lenz.drawing import (close_up, draw_by_score, score_rgb, stack_rows, with_title, zoom_image,
                                           zoomed_grasps)
from course_lib.views.metric import (GT_JAW_COLOR, GT_OPENING_COLOR, PRED_JAW_COLOR, PRED_OPENING_COLOR,
                                     compare_to_gts, draw_comparison)

__all__ = ["SCALE_SETS", "ANGLE_SETS", "SCALE_COLOURS", "scale_colours", "cell_of", "cell_anchors", "anchor_view",
           "anchor_report_html", "anchor_explorer_settings", "anchor_explorer_view", "positives_of", "assignment_view",
           "roi_grid_points", "pipeline_view", "stages_view", "input_view", "modalities_view", "best_per_object_view"]

#: The anchor-scale sets of the paper's Table 1 ablation, by the label the explorer shows.
SCALE_SETS = {"(8, 16, 32)": (8, 16, 32), "(4, 8, 16)": (4, 8, 16), "(4, 8, 16, 32)": (4, 8, 16, 32)}


def _angle_label(angles) -> str:
    return ", ".join(f"{math.degrees(a):.0f}°" for a in angles)


#: The paper's six anchor angles and three subsets of them (the same stored values, in ANGLES' order), by label.
ANGLE_SETS = {f"all six ({_angle_label(ANGLES)})": tuple(ANGLES),
              f"three ({_angle_label(ANGLES[1::2])})": tuple(ANGLES[1::2]),
              f"two ({_angle_label((ANGLES[1], ANGLES[4]))})": (ANGLES[1], ANGLES[4]),
              f"one ({_angle_label(ANGLES[1:2])})": (ANGLES[1],)}

#: The colours of the paper's four anchor scales in every figure (RGB; none green, the ground truth's colour).
SCALE_COLOURS = {4: (255, 150, 0), 8: (235, 40, 235), 16: (0, 190, 255), 32: (255, 240, 60)}


# ----------------------------------------------------------------------------- anchors


def scale_colours(scales) -> np.ndarray:
    """One RGB colour per anchor scale, the same for a scale in every figure: (S, 3) uint8.

    Scales 4, 8, 16 and 32 have their :data:`SCALE_COLOURS`; any other
    scale takes a :func:`course_lib.viz.palette` colour, by its rank among
    the other scales given.

    >>> scale_colours((8, 16)).tolist()
    [[235, 40, 235], [0, 190, 255]]
    """
    others = sorted({float(s) for s in scales} - set(map(float, SCALE_COLOURS)))
    extra = viz.palette(len(others))
    rows = [SCALE_COLOURS[float(s)] if float(s) in SCALE_COLOURS else extra[others.index(float(s))] for s in scales]
    return np.array(rows, dtype=np.uint8).reshape(-1, 3)


def _check_scales(scales, name: str = "scales") -> tuple[float, ...]:
    return check_numbers(np.atleast_1d(scales), name, positive=True)


def _check_angles(angles, name: str = "angles") -> tuple[float, ...]:
    return check_numbers(np.atleast_1d(angles), name)


def cell_of(xy_px, stride: int = STRIDE) -> tuple[int, int]:
    """The feature-map cell (column, row) whose anchors are centred nearest to an image point.

    xy_px: (x, y) in image pixels.  Cell (column c, row r) has its anchors
    centred at ((c + 0.5) stride, (r + 0.5) stride), so the point lies in
    cell (floor(x / stride), floor(y / stride)).

    >>> cell_of((17.0, 3.9))
    (2, 0)
    """
    return int(math.floor(float(xy_px[0]) / stride)), int(math.floor(float(xy_px[1]) / stride))


def cell_anchors(feature_hw, position, scales=SCALES, angles=ANGLES, ratios=RATIOS, stride: int = STRIDE,
                 base_size: float = BASE_SIZE_PX) -> np.ndarray:
    """The anchors of one feature-map cell, as ``oriented_anchors`` lays them out: (A, 5) float64.

    feature_hw: (Hf, Wf) of the feature map.  position: the cell (column x,
    row y).  scales, angles (radians), ratios (w / h), stride (image pixels
    per cell) and base_size: as
    :func:`course_lib.detection.anchors.oriented_anchors`.  The rows are
    that function's rows ``(y Wf + x) A ... (y Wf + x + 1) A - 1``, with A =
    scales x ratios x angles, the angle varying fastest.

    >>> a = cell_anchors((33, 44), (2, 1), scales=(4,), angles=(0.0,))
    >>> a[0, :2].tolist(), round(float(a[0, 2] * a[0, 3]) ** 0.5, 3)    # centre (20, 12); size 1.5 x 4
    ([20.0, 12.0], 6.0)
    """
    hf, wf = (check_int(v, f"feature_hw[{i}]", low=1) for i, v in enumerate(feature_hw))
    x = check_int(position[0], "position[0] (the cell's column)", low=0, high=wf - 1)
    y = check_int(position[1], "position[1] (the cell's row)", low=0, high=hf - 1)
    scales, angles = _check_scales(scales), _check_angles(angles)
    per_cell = len(scales) * len(ratios) * len(angles)
    # one cell is enough to read the layout from: a 1 x 1 map shifted to the cell's centre
    one = oriented_anchors((1, 1), stride, scales=scales, ratios=ratios, angles=angles, base_size=base_size)
    out = np.asarray(one, dtype=np.float64).reshape(per_cell, 5).copy()
    out[:, 0] += x * stride
    out[:, 1] += y * stride
    return out


def _lattice(img: np.ndarray, feature_hw, stride: int, cell, colour=(255, 255, 255)) -> np.ndarray:
    """Dots at every anchor centre, and the chosen cell's stride x stride square outlined (in place)."""
    hf, wf = feature_hw
    cy = ((np.arange(hf) + 0.5) * stride).astype(int)
    cx = ((np.arange(wf) + 0.5) * stride).astype(int)
    yy, xx = np.meshgrid(cy, cx, indexing="ij")
    ok = (yy < img.shape[0]) & (xx < img.shape[1])
    img[yy[ok], xx[ok]] = (0.5 * img[yy[ok], xx[ok]] + 0.5 * np.array(colour)).astype(np.uint8)
    x0, y0 = cell[0] * stride, cell[1] * stride
    cv2.rectangle(img, (x0, y0), (x0 + stride - 1, y0 + stride - 1), colour, 1)
    return img


def _draw_anchors(img: np.ndarray, anchors: np.ndarray, colours: np.ndarray, thickness: int) -> np.ndarray:
    for g, c in zip(anchors[::-1], colours[::-1]):  # the first (smallest) on top
        img = viz.draw_grasps(img, g[None, :5], jaw_color=c, opening_color=c, thickness=thickness, labels=False)
    return img


def anchor_view(rgb, position, scales=SCALES, angles=ANGLES, ratios=RATIOS, stride: int = STRIDE,
                base_size: float = BASE_SIZE_PX, gts=None, zoom: int = 3) -> np.ndarray:
    """The anchors of one feature-map cell over the image, and a close-up of them.

    rgb: (H, W, 3) uint8.  position: the cell (column, row) on the stride-
    ``stride`` feature map of ``feature_size((H, W), stride)``.  scales,
    angles, ratios, base_size: the anchor set (as ``oriented_anchors``).
    gts: optional (M, 5) ground truth drawn thin in green, to compare sizes.
    Left: the whole image, a dot at every anchor centre of the map, the
    cell outlined and its anchors drawn; right: the box around them
    magnified ``zoom`` times.  Each anchor is drawn in its scale's colour
    (:func:`scale_colours`), all its edges alike.
    Returns (H', W', 3) uint8.

    >>> img = anchor_view(np.zeros((64, 80, 3), np.uint8), (4, 3), scales=(4, 8))
    >>> img.dtype, img.shape[0] >= 64
    (dtype('uint8'), True)
    """
    base = viz.as_rgb(rgb, "rgb")
    hw = feature_size(base.shape[:2], stride)
    a = cell_anchors(hw, position, scales, angles, ratios, stride, base_size)
    colours = np.repeat(scale_colours(_check_scales(scales)), len(a) // len(_check_scales(scales)), axis=0)
    g = np.zeros((0, 5)) if gts is None else as_grasps(gts, "gts")[:, :5]
    full = viz.draw_grasps(base, g, jaw_color=GT_JAW_COLOR, opening_color=GT_OPENING_COLOR, thickness=1,
                           labels=False)
    full = _draw_anchors(_lattice(full, hw, stride, position), a, colours, thickness=1)
    reach = float(np.max(np.hypot(a[:, 2], a[:, 3]))) / 2 + 2
    square = np.array([[a[0, 0], a[0, 1], 2 * reach, 2 * reach, 0.0]])
    crop, x0, y0, z = close_up(base, square, zoom, 0)
    near = viz.draw_grasps(crop, zoomed_grasps(g, x0, y0, z), jaw_color=GT_JAW_COLOR,
                           opening_color=GT_OPENING_COLOR, thickness=1, labels=False)
    near = _draw_anchors(near, zoomed_grasps(a, x0, y0, z), colours, thickness=2)
    return viz.side_by_side(with_title(full, f"cell ({position[0]}, {position[1]}) of the {hw[0]} x {hw[1]} map"),
                            with_title(near, f"its {len(a)} anchors, x{z}"), pad=6)


def anchor_report_html(image_hw, position, scales=SCALES, angles=ANGLES, ratios=RATIOS, stride: int = STRIDE,
                       base_size: float = BASE_SIZE_PX) -> str:
    """A short HTML account of one cell's anchors: how many, where, and their sizes.

    image_hw: (H, W) of the image.  The other arguments as
    :func:`anchor_view`.  The numbers sit in spans a test can read:
    ``class="per-location"`` (anchors per cell), ``class="total"`` (on the
    whole map), ``class="centre"`` (the centre in pixels) and, per scale,
    ``class="size-<scale>"`` (w x h in pixels).

    >>> html = anchor_report_html((260, 346), (0, 0))
    >>> 'class="per-location">24<' in html, 'class="total">34848<' in html
    (True, True)
    """
    scales, angles = _check_scales(scales), _check_angles(angles)
    hw = feature_size(image_hw, stride)
    a = cell_anchors(hw, position, scales, angles, ratios, stride, base_size)
    per = len(a)
    colours = scale_colours(scales)
    rows = []
    for i, s in enumerate(scales):
        w, h = a[i * len(ratios) * len(angles), 2:4]
        sw = "#%02x%02x%02x" % tuple(int(v) for v in colours[i])
        rows.append(f'<tr><td><span style="color:{sw}">&#9632;</span> scale {s:g}</td>'
                    f'<td><span class="size-{s:g}">{w:.1f} x {h:.1f}</span> px</td></tr>')
    deg = ", ".join(f"{math.degrees(t):.0f}&deg;" for t in angles)
    return (f'<div><b><span class="per-location">{per}</span> anchors at this cell</b> = {len(scales)} scales x '
            f"{len(ratios)} ratio{'s' if len(ratios) > 1 else ''} (w/h {', '.join(f'{r:g}' for r in ratios)}) x "
            f"{len(angles)} angles ({deg})<br>"
            f'centre <span class="centre">({a[0, 0]:g}, {a[0, 1]:g})</span> px; '
            f'<span class="total">{per * hw[0] * hw[1]}</span> anchors on the {hw[0]} x {hw[1]} map '
            f"(stride {stride} px)<table>{''.join(rows)}</table>"
            f"<small>size sqrt(w h) = {base_size:g} px x scale</small></div>")


def anchor_explorer_settings(sample, scales=SCALES, angles=ANGLES, position=None, stride: int = STRIDE) -> dict:
    """The anchor explorer's arguments, checked and completed.

    sample: a sample dict with ``rgb`` ((H, W, 3) uint8; ``grasps``, where
    present, are drawn for comparison), or the rgb image itself.  scales:
    one of :data:`SCALE_SETS`' values or labels.  angles: one of
    :data:`ANGLE_SETS`' values or labels.  position: the starting cell
    (column, row); None: the cell under the first ground-truth grasp's
    centre (the map's middle without one).  stride: image pixels per cell.

    Returns a dict: ``rgb``, ``gts`` ((M, 5)), ``feature_hw``, ``scales``,
    ``angles`` (the tuples), ``position`` and ``stride``.

    >>> s = anchor_explorer_settings(np.zeros((260, 346, 3), np.uint8), scales="(4, 8, 16)")
    >>> s["feature_hw"], s["scales"], s["position"]
    ((33, 44), (4, 8, 16), (22, 16))
    """
    if isinstance(sample, dict):
        if "rgb" not in sample:
            raise ValueError("sample: expected a sample dict with 'rgb', or an (H, W, 3) uint8 image")
        rgb, gts = sample["rgb"], sample.get("grasps", np.zeros((0, 5)))
    else:
        rgb, gts = sample, np.zeros((0, 5))
    rgb = viz.as_rgb(rgb, "sample['rgb']")
    gts = as_grasps(gts, "sample['grasps']")[:, :5]
    stride = check_int(stride, "stride", low=1)
    scales = SCALE_SETS[scales] if isinstance(scales, str) and scales in SCALE_SETS else tuple(scales)
    check_choice(scales, "scales", tuple(SCALE_SETS.values()))
    angles = ANGLE_SETS[angles] if isinstance(angles, str) and angles in ANGLE_SETS else tuple(angles)
    check_choice(angles, "angles", tuple(ANGLE_SETS.values()))
    hw = feature_size(rgb.shape[:2], stride)
    if position is None:
        position = cell_of(gts[0, :2], stride) if len(gts) else (hw[1] // 2, hw[0] // 2)
        position = (min(max(position[0], 0), hw[1] - 1), min(max(position[1], 0), hw[0] - 1))
    if len(position) != 2:
        raise ValueError(f"position: expected a cell (column, row), got {position!r}")
    position = (check_int(position[0], "position[0] (the cell's column)", low=0, high=hw[1] - 1),
                check_int(position[1], "position[1] (the cell's row)", low=0, high=hw[0] - 1))
    return {"rgb": rgb, "gts": gts, "feature_hw": hw, "scales": scales, "angles": angles, "position": position,
            "stride": stride}


def anchor_explorer_view(rgb, position, scales=SCALES, angles=ANGLES, stride: int = STRIDE,
                         gts=None) -> tuple[bytes, str]:
    """What the anchor explorer shows: ``(png_bytes, html)`` of :func:`anchor_view` and :func:`anchor_report_html`.

    >>> png, html = anchor_explorer_view(np.zeros((64, 80, 3), np.uint8), (1, 1), scales=(8,), angles=(0.0,))
    >>> png[:4], 'class="per-location">1<' in html
    (b'\\x89PNG', True)
    """
    img = anchor_view(rgb, position, scales, angles, stride=stride, gts=gts)
    return viz.to_png(img), anchor_report_html(np.shape(rgb)[:2], position, scales, angles, stride=stride)


# ----------------------------------------------------------------------------- target assignment


def positives_of(labels, matched, gt_index: int) -> np.ndarray:
    """The indices of the anchors ``assign_targets`` made positive for one ground-truth grasp: (P,) int64.

    labels, matched: the first two of ``assign_targets``' results ((N,),
    torch or numpy).  gt_index: the gt.  An anchor positive for several gts
    counts for the one it was matched to.

    >>> positives_of(np.array([1, 0, 1, 1, -1]), np.array([0, 0, 1, 0, 0]), 0).tolist()
    [0, 3]
    """
    lab = np.asarray(labels).reshape(-1)
    mat = np.asarray(matched).reshape(-1)
    if lab.shape != mat.shape:
        raise ValueError(f"labels, matched: expected the same (N,) shape, got {lab.shape} and {mat.shape}")
    gt_index = check_int(gt_index, "gt_index", low=0)
    return np.flatnonzero((lab == 1) & (mat == gt_index)).astype(np.int64)


def assignment_view(rgb, anchors, gts, gt_index: int, angle_gate_deg: float = 15.0, zoom: int = 4,
                    window_px: int = 64, **assign_kw) -> np.ndarray:
    """The positive anchors one ground-truth grasp gets, in a close-up: ``assign_targets`` made visible.

    rgb: (H, W, 3) uint8.  anchors: (N, 5) every anchor of the image
    (torch or numpy).  gts: (M, 5) ground truth; gt_index: the one shown.
    angle_gate_deg and assign_kw: passed to
    :func:`course_lib.detection.matching.assign_targets` (so a gate of 90
    shows what IoU alone would pick).  The close-up is a square of at least
    ``window_px`` image pixels around the gt (more where the gt is larger),
    magnified ``zoom`` times: the gt in green, its positive anchors coloured
    by how well their angle agrees with it (red: the gt's angle, blue: 90
    degrees off; the best agreeing on top).  The title gives the count and
    the largest angle difference.  Returns (H', W', 3) uint8.
    """
    g = as_grasps(gts, "gts")[:, :5]
    gt_index = check_int(gt_index, "gt_index", low=0, high=len(g) - 1)
    window_px = check_int(window_px, "window_px", low=8)
    a = np.asarray(anchors, dtype=np.float64)
    labels, matched, _ = assign_targets(anchors, g, angle_gate_deg=angle_gate_deg, **assign_kw)
    pos = positives_of(labels, matched, gt_index)
    one = g[gt_index:gt_index + 1]
    d = np.degrees(angle_diff(a[pos], one)[:, 0]) if len(pos) else np.zeros(0)
    side = max(float(window_px), float(np.hypot(one[0, 2], one[0, 3])) + 16.0)
    crop, x0, y0, _ = close_up(viz.as_rgb(rgb, "rgb"), np.array([[one[0, 0], one[0, 1], side, side, 0.0]]), 1, 0)
    z = check_int(zoom, "zoom", low=1)
    crop = zoom_image(crop, z)
    img = draw_comparison(crop, np.zeros((0, 5)), zoomed_grasps(one, x0, y0, z), best=0)
    img = draw_by_score(img, zoomed_grasps(a[pos], x0, y0, z), 1.0 - d / 90.0, 0.0, 1.0)
    worst = f", max {d.max():.0f} deg off" if len(d) else ""
    return with_title(img, f"gate {angle_gate_deg:g} deg: {len(pos)} positive{'s' if len(pos) != 1 else ''}{worst}")


# ----------------------------------------------------------------------------- the stages


def _heat(values: np.ndarray, image_hw, stride: int, lo: float, hi: float) -> np.ndarray:
    """An (Hf, Wf) map as an (H, W, 3) turbo image, each cell a stride x stride block (cropped to the image)."""
    hf, wf = values.shape
    rgb = score_rgb(values.reshape(-1), lo, hi).reshape(hf, wf, 3)
    return np.ascontiguousarray(zoom_image(rgb, stride)[:image_hw[0], :image_hw[1]])


def roi_grid_points(roi, output_size: int = 7) -> np.ndarray:
    """The bin centres of a rotated ROI align grid over one rectangle: (S, S, 2) image (x, y), row i, column j.

    roi: ``[x, y, w, h, theta]``.  As ``detection.roi_align``: column j runs
    along the opening ``u = (cos t, -sin t)``, row i along the jaw ``v = (sin t,
    cos t)``, bin (i, j) centred at ``(x, y) + w ((j + 0.5) / S - 0.5) u + h ((i + 0.5) / S - 0.5) v``.

    >>> roi_grid_points([10, 20, 14, 7, 0.0])[0, 0].tolist()   # top-left bin: 6 px left of the centre, 3 px up
    [4.0, 17.0]
    """
    g = as_grasps(roi, "roi")[0]
    s = check_int(output_size, "output_size", low=1)
    t = (np.arange(s) + 0.5) / s - 0.5
    u = np.array([math.cos(g[4]), -math.sin(g[4])])
    v = np.array([math.sin(g[4]), math.cos(g[4])])
    return g[:2] + g[2] * t[None, :, None] * u + g[3] * t[:, None, None] * v


def _centred_crop(rgb: np.ndarray, centre, side: int):
    """A side x side crop centred on ``centre`` (x, y), grey beyond the image: (crop, x0, y0), x0, y0 may be < 0."""
    x0 = int(round(float(centre[0]))) - side // 2
    y0 = int(round(float(centre[1]))) - side // 2
    padded = np.pad(rgb, ((side, side), (side, side), (0, 0)), constant_values=128)
    return np.ascontiguousarray(padded[y0 + side:y0 + 2 * side, x0 + side:x0 + 2 * side]), x0, y0


def pipeline_view(detector, sample: dict, stages: Mapping[str, np.ndarray] | None = None,
                  top_final: int = 5) -> np.ndarray:
    """The four stages of the detector on one image, as pictures: two rows of panels.

    detector: a :class:`course_lib.rpn.TwoStageGraspDetector`; sample: a
    sample dict with what its modality reads (and ``grasps`` to draw in
    green).  stages: ``detector.stages(sample)`` if already computed.  Top
    row: the input (:func:`input_view`); 1. the backbone's stride-8 feature
    map p3, each cell coloured by the length of its feature vector (blue
    short, red long); 2. the RPN: each cell coloured by its best anchor's
    grasp probability, over the image (blue 0, red the image's highest,
    given in the title).  Bottom row: 3. the best proposal
    after NMS (red and blue), magnified, inside the region the second stage
    pools (white: ``detector.roi_regions``, the proposal with its sides
    enlarged for context), with the ``roi_size`` x ``roi_size`` bin centres
    of rotated ROI align on it (the first bin row in white: it runs along
    the opening); 4. the
    second stage's best ``top_final`` grasps (red jaws, blue opening) over
    the ground truth.  The detector runs without gradients; its train/eval
    mode is restored.  Returns (H', W', 3) uint8.
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    top_final = check_int(top_final, "top_final", low=1)
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    hgt, wid = rgb.shape[:2]
    g = as_grasps(sample.get("grasps", np.zeros((0, 5))), "sample['grasps']")[:, :5]
    was_training = detector.training
    detector.eval()
    try:
        with torch.no_grad():
            p3, logits, _ = detector(model_input(sample, detector.modality)[None].to(detector.device))
        if stages is None:
            stages = detector.stages(sample)
    finally:
        detector.train(was_training)
    feat = torch.linalg.vector_norm(p3[0].float(), dim=0).cpu().numpy()
    hf, wf = feat.shape
    prob = torch.sigmoid(logits[0].float()).reshape(hf, wf, -1).amax(-1).cpu().numpy()
    features = _heat(feat, (hgt, wid), STRIDE, float(feat.min()), float(max(feat.max(), feat.min() + 1e-6)))
    top_prob = float(max(prob.max(), 1e-6))
    scores = cv2.addWeighted(_heat(prob, (hgt, wid), STRIDE, 0.0, top_prob), 0.6, rgb, 0.4, 0.0)
    nms = as_grasps(stages["nms"], "stages['nms']", width=6)
    final = as_grasps(stages["final"], "stages['final']", width=6)
    top = [with_title(input_view(sample, detector.modality), f"input ({detector.modality})"),
           with_title(features, f"1. backbone: p3, {hf} x {wf} x {p3.shape[1]}"),
           with_title(scores, f"2. RPN: best anchor probability per cell, 0 to {top_prob:.2f}")]
    if len(nms):
        best = nms[:1, :5]
        region = np.asarray(detector.roi_regions(torch.as_tensor(best)), dtype=np.float64)
        side = int(math.ceil(max(float(np.hypot(region[0, 2], region[0, 3])) + 8.0, 32.0)))
        crop, x0, y0 = _centred_crop(rgb, best[0, :2], side)
        z = max(1, min(hgt // side, wid // side, 8))
        roi = viz.draw_grasps(zoom_image(crop, z), zoomed_grasps(region, x0, y0, z), jaw_color=(255, 255, 255),
                              opening_color=(255, 255, 255), thickness=1, labels=False)
        roi = viz.draw_grasps(roi, zoomed_grasps(best, x0, y0, z), jaw_color=PRED_JAW_COLOR,
                              opening_color=PRED_OPENING_COLOR, thickness=2, labels=False)
        pts = (roi_grid_points(region[0], detector.roi_size) - [x0, y0]) * z + (z - 1) / 2
        for i, row in enumerate(pts):
            for x, y in row:
                cv2.circle(roi, (int(round(x)), int(round(y))), 2, (255, 255, 255) if i == 0 else (255, 220, 0), -1)
        third = with_title(roi, f"3. ROI align: best proposal ({nms[0, 5]:.2f}), x{z}")
    else:
        third = with_title(rgb, "3. ROI align: no proposal")
    answer = draw_comparison(rgb, final[:top_final, :5], g)
    bottom = [third, with_title(answer, f"4. second stage: best {min(top_final, len(final))} of {len(final)}")]
    return stack_rows(viz.side_by_side(*top, pad=6), viz.side_by_side(*bottom, pad=6), pad=6)


def stages_view(sample: dict, stages: Mapping[str, np.ndarray], max_rpn: int = 200, top_final: int = 5,
                gts=None) -> np.ndarray:
    """The detector's rectangles after each stage, side by side, coloured by score.

    sample: the sample dict (``rgb``).  stages: ``TwoStageGraspDetector.stages``'
    dict, with (N, 6) ``'rpn'`` (the proposals before NMS), ``'nms'`` (after
    rotated NMS) and ``'final'`` (the second stage's rectangles, best
    first).  max_rpn: the best ``max_rpn`` proposals are drawn (all are
    counted).  top_final: the second stage's best few are drawn thicker.
    gts: (M, 5) ground truth drawn thin in green (default the sample's).
    Scores run blue (0) to red (1).  Returns (H', W', 3) uint8: three
    panels, each titled with its stage and count.
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    for key in ("rpn", "nms", "final"):
        if key not in stages:
            raise ValueError(f"stages: expected the keys 'rpn', 'nms' and 'final', missing {key!r}")
    max_rpn = check_int(max_rpn, "max_rpn", low=1)
    top_final = check_int(top_final, "top_final", low=0)
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    g = as_grasps(sample.get("grasps", np.zeros((0, 5))) if gts is None else gts, "gts")[:, :5]
    base = viz.draw_grasps(rgb, g, jaw_color=GT_JAW_COLOR, opening_color=GT_OPENING_COLOR, thickness=1,
                           labels=False)
    titles = {"rpn": "after the RPN", "nms": "after rotated NMS", "final": "after the second stage"}
    panels = []
    for key in ("rpn", "nms", "final"):
        p = as_grasps(stages[key], f"stages[{key!r}]", width=6)
        p = p[np.argsort(-p[:, 5], kind="stable")]
        shown = p[:max_rpn] if key == "rpn" else p
        img = draw_by_score(base, shown[:, :5], shown[:, 5], 0.0, 1.0)
        if key == "final" and top_final and len(p):
            best = p[:top_final]
            img = draw_by_score(img, best[:, :5], best[:, 5], 0.0, 1.0, thickness=2)
        more = f", best {len(shown)} drawn" if len(shown) < len(p) else ""
        panels.append(with_title(img, f"{titles[key]}: {len(p)}{more}"))
    return viz.side_by_side(*panels, pad=6)


# ----------------------------------------------------------------------------- the input modes


def input_view(sample: dict, modality: str) -> np.ndarray:
    """What one input mode feeds the network, as a picture: (H, W, 3) uint8.

    sample: a sample dict with ``rgb`` and ``depth``.  modality: one of
    ``course_lib.rpn.MODALITIES``: 'rgb' (the colour image), 'depth' (the
    depth as the network reads it, ``rpn.depth_to_255``, in grey: missing
    readings black), 'rgd' (red and green kept, blue replaced by that
    depth) or 'rgbd' (the two streams, colour above, depth below, each at
    half size).
    """
    check_choice(modality, "modality", MODALITIES)
    if not isinstance(sample, dict) or "rgb" not in sample or "depth" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb' and 'depth'")
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    d = np.clip(np.rint(np.asarray(depth_to_255(sample["depth"]), dtype=np.float64)), 0, 255).astype(np.uint8)
    if modality == "rgb":
        return rgb
    if modality == "depth":
        return np.repeat(d[:, :, None], 3, axis=2)
    if modality == "rgd":
        return np.dstack([rgb[:, :, 0], rgb[:, :, 1], d])
    hgt, wid = rgb.shape[:2]
    half = (wid // 2, (hgt - 2) // 2)
    top = cv2.resize(rgb, half, interpolation=cv2.INTER_AREA)
    bottom = cv2.resize(np.repeat(d[:, :, None], 3, axis=2), half, interpolation=cv2.INTER_AREA)
    out = np.full_like(rgb, 255)
    x0 = (wid - half[0]) // 2
    out[:half[1], x0:x0 + half[0]] = top
    out[hgt - half[1]:, x0:x0 + half[0]] = bottom
    return out


def modalities_view(sample: dict, predictions: Mapping[str, np.ndarray]) -> np.ndarray:
    """Each input mode's input and its best grasp on one scene: two rows, one column per modality.

    sample: a sample dict with ``rgb``, ``depth`` and ``grasps``.
    predictions: modality -> that detector's (N, 6) output, best first
    (its first row is drawn; an empty output draws nothing).  Top row: what
    the modality reads (:func:`input_view`); bottom row: its best grasp
    (red jaws, blue opening) over the ground truth (green), titled with the
    score and the rectangle metric's verdict (IoU > 0.25, angle < 30 deg).
    Returns (H', W', 3) uint8.
    """
    if not predictions:
        raise ValueError("predictions: expected at least one modality's predictions")
    g = as_grasps(sample.get("grasps", np.zeros((0, 5))), "sample['grasps']")[:, :5]
    inputs, answers = [], []
    for name, pred in predictions.items():
        inputs.append(with_title(input_view(sample, name), f"{name}: the input"))
        p = as_grasps(pred, f"predictions[{name!r}]", width=6)[:1]
        img = draw_comparison(viz.as_rgb(sample["rgb"]), p[:, :5], g)
        if len(p):
            verdict = "PASS" if compare_to_gts(p[0, :5], g)["passed"] else "FAIL"
            text = f"{name}: best {p[0, 5]:.2f}, {verdict}"
        else:
            text = f"{name}: no grasp"
        answers.append(with_title(img, text))
    return stack_rows(viz.side_by_side(*inputs, pad=6), viz.side_by_side(*answers, pad=6), pad=6)


# ----------------------------------------------------------------------------- the output


def best_per_object_view(sample: dict, predictions, chosen, threshold: float = 0.7) -> np.ndarray:
    """The paper's output rule in two panels: every rectangle above the threshold, then the best per object.

    sample: a sample dict with ``rgb`` (``objects`` masks are tinted lightly
    where present, ``grasps`` drawn green).  predictions: the detector's
    (N, 6) output, best first.  chosen: ``rpn.best_per_object``'s (K, 6)
    rows.  threshold: the probability the left panel keeps (the paper's
    0.7).  Left: the predictions above it, coloured by score (blue 0, red
    1); right: the chosen rectangles over the ground truth, the best of
    them thicker.  Returns (H', W', 3) uint8.
    """
    if not isinstance(sample, dict) or "rgb" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb'")
    threshold = check_float(threshold, "threshold", low=0.0, high=1.0)
    p = as_grasps(predictions, "predictions", width=6)
    c = as_grasps(chosen, "chosen", width=6)
    rgb = viz.as_rgb(sample["rgb"], "sample['rgb']")
    if sample.get("objects"):
        rgb = viz.draw_masks(rgb, sample["objects"], alpha=0.2, labels=False)
    g = as_grasps(sample.get("grasps", np.zeros((0, 5))), "sample['grasps']")[:, :5]
    above = p[p[:, 5] > threshold]
    left = draw_by_score(rgb, above[:, :5], above[:, 5], 0.0, 1.0)
    right = draw_comparison(rgb, np.zeros((0, 5)), g)
    for rows, thickness in ((c[1:], 1), (c[:1], 2)):  # the top-1 last, on top
        right = viz.draw_grasps(right, rows[:, :5], jaw_color=PRED_JAW_COLOR, opening_color=PRED_OPENING_COLOR,
                                thickness=thickness, labels=False)
    return viz.side_by_side(with_title(left, f"{len(above)} of {len(p)} above {threshold:g}"),
                            with_title(right, f"best per object: {len(c)}"), pad=6)
