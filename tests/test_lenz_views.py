"""Tests for course_lib.views.lenz (the pictures of notebook 05) and its two widgets.

Pictures are checked pixel by pixel where a colour means something (a
masked entry is a checker grey, +vmax is pure red, a faded filter tile is
light grey); numbers in the reports are checked against the library
functions they describe (``whiten``, ``sliding_window_candidates``).
Widgets are driven by ``.value`` and read through ``.image.value`` /
``.report.value``, never an Output.
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from course_lib import widgets
from course_lib.views import lenz as V
from course_lib.views.lenz import drawing, inputs
from course_lib.lenz.detector import LenzDetector
from course_lib.lenz.patches import extract_patches, lenz_channels
from course_lib.lenz.search import DEFAULT_HEIGHTS_PX, closed_loop_search, exhaustive_search, sliding_window_candidates
from course_lib.lenz.ssae import GraspScorer, SparseAutoencoder
from course_lib.lenz.whitening import feature_groups, fit_whitening, whiten

FEW = settings(max_examples=20, deadline=None)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _num(html: str, cls: str) -> float:
    m = re.search(rf'class="{cls}">([^<]*)<', html)
    assert m, (cls, html)
    return float(m.group(1))


def _scene(seed: int = 0):
    """A hand-made RGB-D scene: a table at 0.7 m with one box (60 x 24 px, 4 cm tall) and a hole in its depth."""
    h, w = 80, 120
    rgb = np.full((h, w, 3), 60, np.uint8)
    depth = np.full((h, w), 0.7, np.float32)
    mask = np.zeros((h, w), bool)
    mask[28:52, 30:90] = True
    rgb[mask] = (200, 40, 40)
    depth[mask] = 0.66
    depth[30:44, 52:62] = 0.0  # missing readings on the box, under grasp 0
    K = np.array([[150.0, 0, w / 2], [0, 150.0, h / 2], [0, 0, 1]])
    grasps = np.array([[60.0, 40.0, 24.0, 18.0, np.pi / 2], [40.0, 40.0, 34.0, 8.0, np.pi / 2]])
    return {"rgb": rgb, "depth": depth, "K": K, "grasps": grasps,
            "objects": [{"id": 1, "class": "box", "mask": mask}]}


@pytest.fixture(scope="module")
def scene():
    return _scene()


@pytest.fixture(scope="module")
def stats(scene):
    """Lenz whitening fitted on patches of a few rectangles of the scene (12 x 12 patches)."""
    ch, ok = lenz_channels(scene["rgb"], scene["depth"], scene["K"])
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(40, 80, 40), rng.uniform(32, 48, 40), rng.uniform(16, 40, 40),
                         rng.uniform(6, 12, 40), rng.uniform(-1.5, 1.5, 40)])
    P, M = extract_patches(ch, g, 12, valid=ok)
    return fit_whitening(P, M, "lenz")


def _random_scorer(stats, hidden=(6, 4), seed=0):
    groups = feature_groups(stats)
    first = SparseAutoencoder(stats.n_features, hidden[0], groups=groups, modality_names=stats.modality_names,
                              patch_size=stats.size, seed=seed)
    second = SparseAutoencoder(hidden[0], hidden[1], decoder="sigmoid", seed=seed + 1)
    scorer = GraspScorer([first, second])
    with torch.no_grad():
        scorer.out.weight.normal_(0, 3.0, generator=torch.Generator().manual_seed(seed))
    return scorer.eval()


@pytest.fixture(scope="module")
def detector(stats):
    """A LenzDetector with small random networks: cheap, and its scores vary with the rectangle."""
    return LenzDetector(stats, _random_scorer(stats, seed=0), _random_scorer(stats, seed=5),
                        search={"widths_px": [16.0, 24.0, 32.0], "heights_px": [8.0], "step_px": 4.0,
                                "segments": "all"})


# ----------------------------------------------------------------------------- colours


def test_diverging_rgb_golden_values():
    """-vmax blue, 0 white, +vmax/2 half-way to red (255, 127.5 -> 128, 128), beyond vmax clipped, NaN white."""
    c = V.diverging_rgb(np.array([-4.0, -2.0, 0.0, 1.0, 2.0, 9.0, np.nan]), vmax=2.0)
    assert c.tolist() == [[0, 0, 255], [0, 0, 255], [255, 255, 255], [255, 128, 128], [255, 0, 0], [255, 0, 0],
                          [255, 255, 255]]
    with pytest.raises(ValueError, match="vmax"):
        V.diverging_rgb([1.0], vmax=0)


def test_score_rgb_runs_from_blue_to_red():
    c = V.score_rgb(np.linspace(0, 1, 11)).astype(int)
    assert c.shape == (11, 3)
    assert c[0, 2] > c[0, 0] and c[-1, 0] > c[-1, 2]
    assert np.array_equal(V.score_rgb([-1.0, 2.0]), V.score_rgb([0.0, 1.0]))  # clipped to [lo, hi]
    with pytest.raises(ValueError, match="lo, hi"):
        V.score_rgb([0.5], lo=1.0, hi=1.0)


# ----------------------------------------------------------------------------- mask scaling


def test_mask_scale_factor_golden():
    """A 4 x 4 channel with 12 of 16 visible: f = 0.75, factor 1/0.75; 4 of 16: f = 0.25, floored at 0.6."""
    m = np.zeros((1, 3, 4, 4), bool)
    m[0, 0] = True
    m[0, 1, 1:] = True
    m[0, 2, 0] = True
    assert V.visible_fractions(m).tolist() == [[1.0, 0.75, 0.25]]
    assert np.allclose(V.mask_scale_factors(m), [[1.0, 1 / 0.75, 1 / 0.6]])
    assert np.allclose(V.mask_scale_factors(m, min_visible=0.2), [[1.0, 1 / 0.75, 4.0]])
    with pytest.raises(ValueError, match="min_visible"):
        V.mask_scale_factors(m, min_visible=0.0)
    with pytest.raises(ValueError, match="masks"):
        V.visible_fractions(m.astype(np.uint8))


@FEW
@given(seed=st.integers(0, 10_000), p_visible=st.floats(0.05, 1.0))
def test_mask_scale_factors_are_what_whiten_multiplies_by(seed, p_visible):
    """whiten(mask_scaling=True) / whiten(mask_scaling=False) on the visible entries is the factor, per channel."""
    rng = np.random.default_rng(seed)
    P = rng.normal(0.7, 0.05, (3, 7, 5, 5)).astype(np.float32)
    M = rng.random(P.shape) < p_visible
    stats = fit_whitening(P, np.ones(P.shape, bool), "lenz")
    on, vis = whiten(P, M, stats, mask_scaling=True)
    off, _ = whiten(P, M, stats, mask_scaling=False)
    factor = np.repeat(V.mask_scale_factors(M, stats.min_visible), 25, axis=1)
    big = vis & (np.abs(off) > 1e-3)
    assert np.allclose(on[big], off[big] * factor[big], rtol=1e-5)
    assert np.all(on[~vis] == 0) and np.all(off[~vis] == 0)


# ----------------------------------------------------------------------------- one patch, per channel


def test_patch_channels_view_layout_and_colours():
    """2 channels of 4 x 4 at zoom 2, pad 3: each tile is 8 x 8; the header is 16 px, rows are 8 px apart by 3.

    Channel 0, row 'patch': columns 0-1 hold 0 (black), 2-3 hold 1 (white).
    Channel 1: the top two rows are masked (checker greys) in every row; its
    whitened values are +3 = +vmax, pure red.
    """
    P = np.zeros((2, 4, 4), np.float32)
    P[0, :, 2:] = 1.0
    M = np.ones(P.shape, bool)
    M[1, :2] = False
    X = np.zeros((2, 4, 4), np.float32)
    X[1] = 3.0
    X[1, :2] = 0.0
    img = V.patch_channels_view(P, M, whitened=X.reshape(-1), channel_names=["a", "b"], zoom=2, pad=3, vmax=3.0)
    left = drawing.ROW_LABEL_W
    top_patch, top_white = drawing.LABEL_H + 3, drawing.LABEL_H + 3 + 8 + 3
    tile = lambda top, ch: img[top:top + 8, left + ch * 11:left + ch * 11 + 8]  # noqa: E731
    assert np.all(tile(top_patch, 0)[:, :4] == 0) and np.all(tile(top_patch, 0)[:, 4:] == 255)
    greys = {tuple(c) for c in V.MASKED_COLORS}
    for top in (top_patch, top_white):
        assert {tuple(c) for c in tile(top, 1)[:4].reshape(-1, 3)} <= greys
    assert np.all(tile(top_white, 1)[4:] == [255, 0, 0])
    assert np.all(tile(top_white, 0) == 255)  # whitened 0: white
    # a dict gives one row per entry, and no whitening gives no colour bar
    two = V.patch_channels_view(P, M, {"on": X, "off": X / 2}, ["a", "b"], zoom=2, pad=3)
    assert two.shape[0] == img.shape[0] + 8 + 3
    assert V.patch_channels_view(P, M, None, ["a", "b"], zoom=2, pad=3).shape[1] < img.shape[1]


@pytest.mark.parametrize("kwargs, word", [
    ({"patch": np.zeros((2, 4, 5))}, "patch"),
    ({"mask": np.ones((2, 4, 4), np.uint8)}, "mask"),
    ({"mask": np.ones((3, 4, 4), bool)}, "mask"),
    ({"whitened": np.zeros(31)}, "whitened"),
    ({"channel_names": ["a"]}, "channel_names"),
    ({"zoom": 0}, "zoom"),
])
def test_patch_channels_view_rejects_bad_input(kwargs, word):
    args = {"patch": np.zeros((2, 4, 4)), "mask": np.ones((2, 4, 4), bool), "whitened": np.zeros(32),
            "channel_names": ["a", "b"]}
    args.update(kwargs)
    zoom = args.pop("zoom", 2)
    with pytest.raises(ValueError, match=word):
        V.patch_channels_view(args["patch"], args["mask"], args["whitened"], args["channel_names"], zoom=zoom)


# ----------------------------------------------------------------------------- whitening_view and its explorer


def test_whitening_view_reports_whitens_scale_factors(scene, stats):
    g = scene["grasps"][0]
    ch, ok = lenz_channels(scene["rgb"], scene["depth"], scene["K"])
    _, M = extract_patches(ch, g[None], stats.size, valid=ok)
    want = V.mask_scale_factors(M, stats.min_visible)[0]
    frac = V.visible_fractions(M)[0]
    assert frac.min() < 0.6 < frac.max()  # the box's depth hole and the padding make it worth seeing
    png_on, on = V.whitening_view(scene, g, stats, True)
    png_off, off = V.whitening_view(scene, g, stats, False, channels=(ch, ok))
    for i in range(stats.n_channels):
        assert _num(on, f"scale-{i}") == pytest.approx(want[i], abs=5e-4)
        assert _num(off, f"scale-{i}") == 1.0
        assert _num(on, f"frac-{i}") == pytest.approx(frac[i], abs=5e-4) == _num(off, f"frac-{i}")
    assert 'class="mask-scaling">on<' in on and 'class="mask-scaling">off<' in off
    assert png_on != png_off
    assert png_on == V.whitening_view(scene, g, stats, True, channels=(ch, ok))[0]  # channels given or not
    with pytest.raises(ValueError, match="stats"):
        V.whitening_view(scene, g, {"kind": "lenz"}, True)
    with pytest.raises(ValueError, match="grasp"):
        V.whitening_view(scene, scene["grasps"], stats, True)


def test_whitening_explorer_toggle_and_grasp_picker(scene, stats):
    app = widgets.whitening_explorer(scene, stats)
    assert isinstance(app, widgets.WhiteningExplorer) and app.mask_scaling.value is True
    on_img, on = app.image.value, app.report.value
    scaled = [_num(on, f"scale-{i}") for i in range(stats.n_channels)]
    assert max(scaled) > 1.0
    app.mask_scaling.value = False
    assert [_num(app.report.value, f"scale-{i}") for i in range(stats.n_channels)] == [1.0] * stats.n_channels
    assert app.image.value != on_img
    app.mask_scaling.value = True
    assert app.report.value == on and app.image.value == on_img
    app.grasp.value = 1
    assert app.report.value != on
    assert app.report.value == V.whitening_view(scene, scene["grasps"][1], stats, True)[1]
    assert _png(app.image.value).shape[0] >= scene["rgb"].shape[0]  # the scene, then the close-up and the grid


@pytest.mark.parametrize("change, word", [
    ({"grasps": np.zeros((0, 5))}, "sample"),
    ({"depth": None}, "sample"),
    ({"grasp_index": 2}, "grasp_index"),
])
def test_whitening_explorer_rejects_bad_input(scene, stats, change, word):
    sample = dict(scene)
    index = change.pop("grasp_index", 0)
    for k, v in change.items():
        if v is None:
            sample.pop(k)
        else:
            sample[k] = v
    with pytest.raises(ValueError, match=word):
        widgets.whitening_explorer(sample, stats, grasp_index=index)


# ----------------------------------------------------------------------------- filters


def test_filters_view_fades_the_modalities_a_unit_does_not_use():
    """3 units over depth (1 channel), colour YUV (3) and normals (3) of 2 x 2 patches (D = 28).

    Unit 0 only has weights into depth, unit 1 into all three, unit 2 only
    into normals.  modality_usage: [[T, F, F], [T, T, T], [F, F, T]], so the
    grids' titles count 2, 1 and 2 users, and the tiles of unused modalities
    are faded: light grey (200 +- 32), never below 168 or above 232.
    """
    groups = np.repeat([0, 1, 1, 1, 2, 2, 2], 4)
    ae = SparseAutoencoder(28, 3, groups=groups, modality_names=["depth", "colour YUV", "normals"], patch_size=2)
    w = np.zeros((3, 28), np.float32)
    rng = np.random.default_rng(0)
    w[0, groups == 0] = rng.normal(size=4)
    w[1] = rng.normal(size=28)
    w[2, groups == 2] = rng.normal(size=12)
    with torch.no_grad():
        ae.weight_param.copy_(torch.from_numpy(w))
    img = V.filters_view(ae, zoom=2, ncols=3)
    assert img.dtype == np.uint8
    # the grids side by side: depth tiles 4 px wide, colour 4 (RGB), normals 4 (RGB); 3 columns + 4 borders
    grid_w = 3 * 4 + 4
    top = drawing.title_height(inputs.FILTER_TITLE_SCALE) + 2 + 1
    def tile(grid, unit):  # noqa: E306
        x0 = grid * (grid_w + 8) + 1 + unit * 5
        return img[top:top + 4, x0:x0 + 4].astype(int)
    for grid, unit in [(1, 0), (2, 0), (0, 2), (1, 2)]:
        assert tile(grid, unit).min() >= 168 and tile(grid, unit).max() <= 232, (grid, unit)
    for grid, unit in [(0, 0), (0, 1), (1, 1), (2, 1), (2, 2)]:
        t = tile(grid, unit)
        assert t.min() < 100 or t.max() > 250, (grid, unit)  # full contrast: the largest weight reaches an end
    with pytest.raises(ValueError):
        V.filters_view("not a network")


def test_filters_view_draws_yuv_filters_in_rgb():
    """A unit with weight +1 on Y only responds to R, G, B with 0.299, 0.587, 0.114: the RGB tile is greenest."""
    groups = np.repeat([0, 1, 1, 1, 2, 2, 2], 1)
    ae = SparseAutoencoder(7, 1, groups=groups, modality_names=["depth", "colour YUV", "normals"], patch_size=1)
    with torch.no_grad():
        ae.weight_param.copy_(torch.tensor([[0.5, 1.0, 0, 0, 0.5, 0, 0]]))
    rgb = inputs._yuv_to_rgb_filters(np.array([1.0, 0.0, 0.0]).reshape(1, 3, 1, 1))[0, :, 0, 0]
    assert np.allclose(rgb, [0.299, 0.587, 0.114], atol=1e-6)
    img = V.filters_view(ae, zoom=1, ncols=1)
    as_yuv = V.filters_view(ae, zoom=1, ncols=1, yuv_as_rgb=False)
    assert not np.array_equal(img, as_yuv)


# ----------------------------------------------------------------------------- the heat map


def test_score_heatmap_is_the_sliding_windows_scores_on_its_grid(scene):
    """Each candidate's centre pixel (centres are on the 4 px grid, integers) carries its own score;
    pixels whose nearest grid point has no candidate are NaN; the candidates are exactly the sliding
    window's rows of this angle and size."""
    mask = scene["objects"][0]["mask"]
    shape = mask.shape
    score = lambda g: 0.5 + 0.4 * np.sin(g[:, 0] / 7.0) * np.cos(g[:, 1] / 5.0)  # noqa: E731
    hm, cand = V.score_heatmap(score, scene, mask, 90, 24, 8, step_px=4, return_candidates=True)
    assert hm.shape == shape
    every = sliding_window_candidates([mask], shape, angles_deg=[90], step_px=4, widths_px=[24], heights_px=[8])
    assert np.array_equal(cand[:, :5], every)
    xs, ys = cand[:, 0].astype(int), cand[:, 1].astype(int)
    assert np.allclose(hm[ys, xs], score(cand))
    assert np.allclose(cand[:, 5], score(cand))
    assert np.isnan(hm[0, 0]) and np.isnan(hm[-1, -1])
    assert np.count_nonzero(np.isfinite(hm)) >= len(cand) * 16 * 0.9  # about one 4 x 4 block per candidate


def test_score_heatmap_of_all_sizes_is_the_best_per_position(scene, detector):
    """w None: every (w, h) of the detector's grid (16/24/32 x 8); each pixel holds the largest of the
    one-size maps (NaN only where every one-size map is NaN)."""
    mask = scene["objects"][0]["mask"]
    ch = detector.channels(scene)
    hm_all, cand = V.score_heatmap(detector, scene, mask, 30, channels=ch, return_candidates=True)
    one = np.stack([V.score_heatmap(detector, scene, mask, 30, w, 8.0, channels=ch) for w in (16.0, 24.0, 32.0)])
    with np.errstate(all="ignore"):
        want = np.where(np.isnan(one).all(axis=0), np.nan, np.nanmax(np.where(np.isnan(one), -np.inf, one), axis=0))
    assert np.array_equal(np.isnan(hm_all), np.isnan(want))
    assert np.allclose(hm_all[~np.isnan(want)], want[~np.isnan(want)])
    assert set(cand[:, 2].tolist()) == {16.0, 24.0, 32.0}


def test_score_heatmap_with_a_detector_uses_its_network(scene, detector):
    mask = scene["objects"][0]["mask"]
    hm, cand = V.score_heatmap(detector, scene, mask, 0, 24, return_candidates=True)
    ch, ok = detector.channels(scene)
    assert np.allclose(cand[:, 5], detector.score(ch, ok, cand[:, :5], "large"))
    assert np.all(cand[:, 3] == 8.0)  # h: the detector's jaw size
    small = V.score_heatmap(detector, scene, mask, 0, 24, net="small", channels=(ch, ok))
    assert not np.allclose(np.nan_to_num(small), np.nan_to_num(hm))
    with pytest.raises(ValueError, match="sample"):
        V.score_function(detector)
    with pytest.raises(ValueError, match="w, h"):
        V.heatmap_candidates(mask, mask.shape, 0, 6, 8)
    with pytest.raises(ValueError, match="segment"):
        V.score_heatmap(detector, scene, np.zeros((3, 3), bool), 0, 24)


def test_heatmap_view_reports_and_draws(scene):
    mask = scene["objects"][0]["mask"]
    score = lambda g: np.clip(g[:, 0] / 120.0, 0, 1)  # noqa: E731 - best at the right end of the box
    png, html = V.heatmap_view(score, scene, mask, 90, 24, 8, step_px=4)
    _, cand = V.score_heatmap(score, scene, mask, 90, 24, 8, step_px=4, return_candidates=True)
    assert _num(html, "n-candidates") == len(cand)
    assert _num(html, "best-score") == pytest.approx(cand[:, 5].max(), abs=5e-4)
    assert _num(html, "theta") == 90
    img = _png(png)
    assert img.shape == scene["rgb"].shape
    assert np.any(np.all(img == V.MEAN_COLOR, axis=-1))  # the best rectangle
    # off the candidates the image is the scene (apart from the outline and the best rectangle)
    assert np.array_equal(img[2, 2], scene["rgb"][2, 2])


def test_heatmap_explorer_theta_changes_the_map(scene):
    """A score that prefers openings across the box (theta 90): moving theta changes image and best score."""
    score = lambda g: np.sin(g[:, 4]) ** 2 * np.exp(-((g[:, 0] - 60) / 20) ** 2)  # noqa: E731
    app = widgets.heatmap_explorer(score, scene, step_px=4.0)
    assert isinstance(app, widgets.HeatmapExplorer)
    assert (app.theta.min, app.theta.max, app.theta.step) == (0, 165, 15)
    assert app.theta.value == 0
    before_img, before = app.image.value, app.report.value
    assert _num(before, "best-score") < 1e-6
    app.theta.value = 90
    assert app.image.value != before_img
    assert _num(app.report.value, "theta") == 90 and _num(app.report.value, "best-score") > 0.9
    assert app.w.value == "all" and "best of" in app.report.value
    n_all = _num(app.report.value, "n-candidates")
    w = app.w.options[-2][1]  # one opening of the default grid; h: its smallest jaw size
    app.w.value = w
    assert 0 < _num(app.report.value, "n-candidates") < n_all
    assert f"w = {w:g} px, h = {min(DEFAULT_HEIGHTS_PX):g} px" in app.report.value
    with pytest.raises(ValueError, match="theta_deg"):
        widgets.heatmap_explorer(score, scene, theta_deg=10)
    with pytest.raises(ValueError, match="segment_index"):
        widgets.heatmap_explorer(score, scene, segment_index=1)
    with pytest.raises(ValueError, match="detector"):
        widgets.heatmap_explorer("no", scene)


def test_heatmap_explorer_with_a_detector(scene, detector):
    app = widgets.heatmap_explorer(detector, scene, segments=[scene["objects"][0]["mask"]], w=24.0)
    assert [v for _, v in app.w.options] == ["all", 16.0, 24.0, 32.0] and app.w.value == 24.0
    first = app.image.value
    app.theta.value = 45
    assert app.image.value != first
    expected = V.heatmap_view(detector, scene, scene["objects"][0]["mask"], 45, 24.0)
    assert app.report.value == expected[1] and app.image.value == expected[0]
    app.w.value = "all"
    assert app.report.value == V.heatmap_view(detector, scene, scene["objects"][0]["mask"], 45)[1]
    with pytest.raises(ValueError, match="w"):
        widgets.heatmap_explorer(detector, scene, w=20.0)


# ----------------------------------------------------------------------------- searches


@pytest.fixture(scope="module")
def bar():
    mask = np.zeros((90, 120), bool)
    mask[40:55, 20:100] = True
    rgb = np.zeros((90, 120, 3), np.uint8)
    rgb[mask] = 90
    score = lambda g: np.exp(-np.cos(g[:, 4]) ** 2 - ((g[:, 2] - 24) / 10) ** 2)  # noqa: E731
    return mask, rgb, score


def test_closed_loop_views_one_image_per_round(bar):
    mask, rgb, score = bar
    res = closed_loop_search(score, [mask], mask.shape, n_iter=3, seed=0)
    imgs = V.closed_loop_views(res.history, rgb)
    assert len(imgs) == len(res.history) == 4
    for i, im in enumerate(imgs):
        assert im.shape == rgb.shape and im.dtype == np.uint8
        has_mean = np.any(np.all(im == V.MEAN_COLOR, axis=-1))
        assert has_mean == ("means" in res.history[i])  # the last round fits nothing
    assert not np.array_equal(imgs[0], imgs[1])
    with pytest.raises(ValueError, match="history"):
        V.closed_loop_views([{"candidates": np.zeros((2, 5))}], rgb)


def test_cascade_view_and_evaluation_table(bar):
    from course_lib.lenz.search import cascade_search

    mask, rgb, score = bar
    cands = sliding_window_candidates([mask], mask.shape)
    casc = cascade_search(cands, lambda g: 0.5 * score(g), score, n_rerank=20)
    img = V.cascade_view(casc, rgb)
    assert img.shape == (90, 2 * 120 + 4, 3)
    magenta = np.all(img == V.MEAN_COLOR, axis=-1)
    assert magenta[:, 124:].any() and not magenta[:, :120].any()  # the winner, on the right only
    loop = closed_loop_search(score, [mask], mask.shape, seed=0)
    table = V.evaluations_html({"exhaustive": exhaustive_search(cands, score), "cascade": casc, "closed loop": loop,
                                "stats": {"n_small": 5, "n_large": 7, "n_evaluations": 12, "seconds": {"total": 0.5}}})
    assert _num(table, "total-exhaustive") == len(cands)
    assert _num(table, "total-cascade") == len(cands) + 20
    assert _num(table, "total-closed_loop") == loop.n_evaluations < len(cands)
    assert _num(table, "total-stats") == 12 and "0.50" in table
    pair = V.evaluations_html({"cascade": (casc, {"n_evaluations": 1, "seconds": {"total": 0.25}})})
    assert _num(pair, "total-cascade") == len(cands) + 20 and "0.25" in pair
    with pytest.raises(ValueError, match="result"):
        V.cascade_view(loop, rgb)
    with pytest.raises(ValueError, match="results"):
        V.evaluations_html({"x": 3})


def test_final_view_draws_prediction_and_gts(scene):
    """The full image keeps the scene's size; the close-up is the prediction's box (+ margin) magnified."""
    pred = np.array([[60.0, 40.0, 36.0, 10.0, np.pi / 2, 0.9], [10, 10, 5, 5, 0, 0.1]])
    img = V.final_view(scene, pred)
    full = img[:, :120]
    assert img.shape[0] == 80
    green = np.all(full == (0, 200, 0), axis=-1)
    red = np.all(full == (255, 0, 0), axis=-1)
    assert green.any() and red.any()
    # only the first prediction is drawn: nothing red near (10, 10)
    assert not red[:20, :20].any()
    # the close-up: theta 90 opens vertically, so the box is x 55..65, y 22..58; with the 24 px margin it is
    # x 31..89 (59 px) and y 0..79 (80 rows, clipped), and zoom 3 is lowered to 1 (80 rows fill the image)
    assert img.shape[1] == 120 + 6 + 59
    assert np.array_equal(img[:, 126:], V.final_view(scene, pred, zoom=1)[:, 126:])
    with pytest.raises(ValueError, match="prediction"):
        V.final_view(scene, np.zeros((0, 6)))


def test_heatmap_strip_crops_each_angle_to_the_segment(scene):
    """The box spans x 30..89, y 28..51; padded by 10 px: 80 x 44 px crops, magnified ceil(200 / 80) = 3 times
    (to at least 200 px, wider than each title), each under its title strip, 3 panels 4 px apart."""
    mask = scene["objects"][0]["mask"]
    score = lambda g: np.sin(g[:, 4]) ** 2  # noqa: E731
    strip = V.heatmap_strip(score, scene, mask, angles_deg=(0, 45, 90), step_px=4, crop_px=10)
    title = drawing.title_height(V.CAPTION_SCALE) + 2
    assert strip.shape == (title + 3 * 44, 3 * 240 + 2 * 4, 3)
    panels = [strip[title:, k * 244:k * 244 + 240] for k in range(3)]
    assert not np.array_equal(panels[0], panels[2])
    assert np.array_equal(panels[0][::3, ::3], panels[0][2::3, 2::3])  # pixels repeated, not resampled
    full = V.heatmap_strip(score, scene, mask, angles_deg=[90], step_px=4, crop_px=None)
    zoom = -(-200 // scene["rgb"].shape[1]) if scene["rgb"].shape[1] < 200 else 1
    assert full.shape == (title + zoom * scene["rgb"].shape[0], zoom * scene["rgb"].shape[1], 3)