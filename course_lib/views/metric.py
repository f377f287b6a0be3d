"""Seeing the rectangle metric: one prediction against the ground truth.

The rectangle metric (Jiang 2011, used by Lenz 2015 and after) counts a
predicted grasp as correct when some ground-truth rectangle has both

* Jaccard index (IoU) with it above 25 %, and
* an angle difference below 30 degrees (modulo 180 degrees).

:func:`compare_to_gts` gives the numbers, :func:`report_html` writes them as a
small HTML report, :func:`draw_comparison` draws predictions over the ground
truth, and :func:`metric_view` gives both a picture and the report in one
call, which is what the metric explorer widget needs
(:func:`explorer_start` checks its arguments and places its first
prediction).
:func:`shift_sweep` and :func:`rotation_sweep` move a rectangle step by step,
to plot how fast IoU falls.
"""

from __future__ import annotations

import html

import numpy as np

from course_lib import metrics
from course_lib.checks import check_int, check_rgb
from course_lib.grasp import as_grasps, normalize_angle
from course_lib.viz import draw_grasps, to_png

__all__ = [
    "GT_JAW_COLOR",
    "GT_OPENING_COLOR",
    "PRED_JAW_COLOR",
    "PRED_OPENING_COLOR",
    "compare_to_gts",
    "report_html",
    "metric_view",
    "explorer_start",
    "draw_comparison",
    "shift_sweep",
    "rotation_sweep",
]

#: Ground truth: green jaws, pale green opening edges.
GT_JAW_COLOR = (0, 200, 0)
GT_OPENING_COLOR = (150, 255, 150)
#: The prediction: red jaws, blue opening edges (the papers' colours).
PRED_JAW_COLOR = (255, 0, 0)
PRED_OPENING_COLOR = (0, 80, 255)


def _one_grasp(g, name: str = "pred") -> np.ndarray:
    p = as_grasps(g, name)
    if p.shape[0] != 1:
        raise ValueError(f"{name}: expected one grasp [x, y, w, h, theta], got {p.shape[0]}")
    return p[:, :5]


def compare_to_gts(pred, gts, iou_thr: float = 0.25, angle_thr_deg: float = 30.0) -> dict:
    """Score one predicted grasp against every ground-truth grasp.

    pred: (5,) or (1, 5) ``[x, y, w, h, theta]`` (pixels, radians; a sixth
    score column is ignored).  gts: (M, 5).  Thresholds: a gt "matches" when
    IoU > ``iou_thr`` and the angle difference < ``angle_thr_deg`` degrees.

    Returns a dict:

    * ``iou``: (M,) float64 IoU with each gt; ``angle_deg``: (M,) angle
      differences in degrees, in [0, 90];
    * ``best``: the index of the gt reported on: the matching gt with the
      highest IoU if any matches, else the gt with the highest IoU
      (-1 when there are no gts);
    * ``passed``: bool, the verdict of :func:`course_lib.metrics.grasp_correct`;
    * ``iou_thr``, ``angle_thr_deg``: the thresholds used.

    >>> r = compare_to_gts([50, 50, 40, 20, 0.0], [[50, 50, 40, 20, np.pi]])
    >>> round(float(r["iou"][0]), 6), float(r["angle_deg"][0]), r["best"], r["passed"]
    (1.0, 0.0, 0, True)
    """
    p = _one_grasp(pred)
    g = as_grasps(gts, "gts")[:, :5]
    iou_thr = float(iou_thr)
    angle_thr_deg = float(angle_thr_deg)
    if g.shape[0] == 0:
        return {"iou": np.zeros(0), "angle_deg": np.zeros(0), "best": -1, "passed": False,
                "iou_thr": iou_thr, "angle_thr_deg": angle_thr_deg}
    iou = np.asarray(metrics.iou(p, g), dtype=np.float64)[0]
    angle_deg = np.degrees(np.asarray(metrics.angle_diff(p, g), dtype=np.float64)[0])
    match = (iou > iou_thr) & (angle_deg < angle_thr_deg)
    best = int(np.argmax(np.where(match, iou, -1.0))) if match.any() else int(np.argmax(iou))
    passed = bool(np.asarray(metrics.grasp_correct(p, g, iou_thr=iou_thr, angle_thr_deg=angle_thr_deg))[0])
    return {"iou": iou, "angle_deg": angle_deg, "best": best, "passed": passed,
            "iou_thr": iou_thr, "angle_thr_deg": angle_thr_deg}


def report_html(result: dict) -> str:
    """A short HTML report of :func:`compare_to_gts`'s result.

    Shows the IoU with the reported gt, the angle difference in degrees, a tick
    or cross beside each against its threshold, and the verdict: the word PASS
    or FAIL in a ``<span class="verdict">`` (the other word never appears).

    >>> r = {"iou": np.array([0.5]), "angle_deg": np.array([40.0]), "best": 0,
    ...      "passed": False, "iou_thr": 0.25, "angle_thr_deg": 30.0}
    >>> "FAIL" in report_html(r), "PASS" in report_html(r)
    (True, False)
    """
    best = int(result["best"])
    verdict = "PASS" if result["passed"] else "FAIL"
    colour = "#1a7f1a" if result["passed"] else "#b00020"
    head = f'<b>Rectangle metric: <span class="verdict" style="color:{colour}">{verdict}</span></b>'
    if best < 0:
        return f"<div>{head}<br>no ground-truth grasps to compare with</div>"
    iou = float(result["iou"][best])
    ang = float(result["angle_deg"][best])
    ok_iou = "&#10003;" if iou > result["iou_thr"] else "&#10007;"
    ok_ang = "&#10003;" if ang < result["angle_thr_deg"] else "&#10007;"
    n = len(result["iou"])
    rows = (
        f"<tr><td>IoU with gt {best} (of {n})</td><td>{iou:.3f}</td>"
        f"<td>&gt; {result['iou_thr']:.2f} {ok_iou}</td></tr>"
        f"<tr><td>angle difference</td><td>{ang:.1f}&deg;</td>"
        f"<td>&lt; {result['angle_thr_deg']:.0f}&deg; {ok_ang}</td></tr>"
    )
    return f"<div>{head}<table>{rows}</table><small>{html.escape('both must hold for some gt')}</small></div>"


def metric_view(rgb, pred, gts, iou_thr: float = 0.25, angle_thr_deg: float = 30.0) -> tuple[bytes, str]:
    """Picture and report of one prediction under the rectangle metric.

    rgb: (H, W, 3) uint8.  pred: one grasp ``[x, y, w, h, theta]`` (pixels,
    radians).  gts: (M, 5) ground truth.  The image shows every gt in green
    (the reported one thicker) and the prediction in red and blue.

    Returns ``(png_bytes, html_str)``: the image as PNG bytes (an
    ``ipywidgets.Image`` value) and :func:`report_html` of
    :func:`compare_to_gts`.

    >>> png, report = metric_view(np.zeros((100, 100, 3), np.uint8),
    ...                           [52, 50, 40, 20, 0.1], [[50, 50, 40, 20, 0.0]])
    >>> png[:4], "PASS" in report
    (b'\\x89PNG', True)
    """
    p = _one_grasp(pred)
    g = as_grasps(gts, "gts")[:, :5]
    result = compare_to_gts(p, g, iou_thr=iou_thr, angle_thr_deg=angle_thr_deg)
    best = result["best"] if result["best"] >= 0 else None
    return to_png(draw_comparison(rgb, p, g, best=best)), report_html(result)


def explorer_start(sample: dict, gt_index: int = 0, offset=(3.0, 2.0, 5.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The metric explorer's inputs: ``(rgb, gts (M, 5), start (5,))``, its arguments checked.

    sample: a sample dict with ``rgb`` ((H, W, 3) uint8) and ``grasps``
    ((M, 5) ground truth, M >= 1).  gt_index: the gt the prediction starts
    from.  offset: (dx px, dy px, dtheta degrees) added to that gt, so the
    starting prediction is near it (and usually passes); the centre is kept
    inside the image and theta normalised to [-pi/2, pi/2).

    >>> rgb, gts, start = explorer_start({"rgb": np.zeros((80, 100, 3), np.uint8),
    ...                                   "grasps": np.array([[50, 40, 30, 12, 0.0]])})
    >>> start.round(4).tolist()
    [53.0, 42.0, 30.0, 12.0, 0.0873]
    """
    if not isinstance(sample, dict) or "rgb" not in sample or "grasps" not in sample:
        raise ValueError("sample: expected a sample dict with 'rgb' and 'grasps'")
    rgb = check_rgb(np.asarray(sample["rgb"]), "sample['rgb']")
    gts = as_grasps(sample["grasps"], "sample['grasps']")[:, :5]
    if gts.shape[0] == 0:
        raise ValueError("sample: 'grasps' is empty; the explorer needs at least one ground-truth grasp")
    k = check_int(gt_index, "gt_index", low=0, high=gts.shape[0] - 1)
    off = np.asarray(offset, dtype=np.float64)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ValueError(f"offset: expected (dx_px, dy_px, dtheta_deg), got {offset!r}")
    start = gts[k].copy()
    hgt, wid = rgb.shape[:2]
    start[0] = np.clip(start[0] + off[0], 0.0, wid)
    start[1] = np.clip(start[1] + off[1], 0.0, hgt)
    start[4] = normalize_angle(start[4] + np.radians(off[2]))
    return rgb, gts, start


def draw_comparison(rgb, pred, gts, best=None) -> np.ndarray:
    """Ground truth in green, predictions in red (jaws) and blue (opening) on top.

    rgb: (H, W, 3) uint8.  pred: (N, 5) or scored (N, 6) grasps (pixels,
    radians; scores are not printed).  gts: (M, 5).  best: the index of a gt
    to draw thicker (e.g. ``compare_to_gts(...)["best"]``), or None.
    Returns a new (H, W, 3) uint8 image.

    >>> img = draw_comparison(np.zeros((60, 80, 3), np.uint8), [[40, 30, 20, 10, 0.0]], [[40, 30, 40, 20, 0.0]])
    >>> img[30, 20].tolist()   # the gt's left jaw (x = 40 - 20), green, anti-aliased
    [0, 182, 0]
    """
    p = as_grasps(pred, "pred")[:, :5]
    g = as_grasps(gts, "gts")[:, :5]
    img = draw_grasps(rgb, g, jaw_color=GT_JAW_COLOR, opening_color=GT_OPENING_COLOR, thickness=1, labels=False)
    if best is not None:
        if int(best) != best or not 0 <= best < g.shape[0]:
            raise ValueError(f"best: expected None or a gt index in [0, {g.shape[0]}), got {best!r}")
        img = draw_grasps(img, g[int(best)], jaw_color=GT_JAW_COLOR,
                          opening_color=GT_OPENING_COLOR, thickness=2, labels=False)
    return draw_grasps(img, p, jaw_color=PRED_JAW_COLOR, opening_color=PRED_OPENING_COLOR, thickness=2, labels=False)


def shift_sweep(grasp, shifts_px, direction: str = "opening") -> np.ndarray:
    """Copies of one grasp moved along its own opening or jaw direction.

    grasp: (5,) or (1, 5) ``[x, y, w, h, theta]``.  shifts_px: (S,) distances
    in pixels.  direction: 'opening' moves along the opening edge p0 -> p1
    (theta), 'jaw' along the jaw edge p1 -> p2.  Returns (S, 5) float64.

    >>> shift_sweep([10, 10, 4, 2, 0.0], [0, 3])[:, :2].tolist()
    [[10.0, 10.0], [13.0, 10.0]]
    """
    g = _one_grasp(grasp, "grasp")[0]
    s = np.asarray(shifts_px, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(s)):
        raise ValueError("shifts_px: contains NaN or inf")
    t = g[4]
    if direction == "opening":
        d = np.array([np.cos(t), -np.sin(t)])
    elif direction == "jaw":
        d = np.array([np.sin(t), np.cos(t)])
    else:
        raise ValueError(f"direction: expected 'opening' or 'jaw', got {direction!r}")
    out = np.repeat(g[None], s.shape[0], axis=0)
    out[:, :2] += s[:, None] * d[None]
    return out


def rotation_sweep(grasp, angles_deg) -> np.ndarray:
    """Copies of one grasp turned about its centre by each angle.

    grasp: (5,) or (1, 5) ``[x, y, w, h, theta]``.  angles_deg: (S,) turns in
    degrees, counter-clockwise on screen.  Returns (S, 5) float64 with theta
    normalised to [-pi/2, pi/2).

    >>> np.degrees(rotation_sweep([10, 10, 4, 2, 0.0], [30, 100])[:, 4]).round(6).tolist()
    [30.0, -80.0]
    """
    g = _one_grasp(grasp, "grasp")[0]
    a = np.asarray(angles_deg, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(a)):
        raise ValueError("angles_deg: contains NaN or inf")
    out = np.repeat(g[None], a.shape[0], axis=0)
    out[:, 4] = normalize_angle(g[4] + np.radians(a))
    return out
