"""Tests for course_lib.lenz.search: the sliding window, the cascade and the closed loop.

Masks are drawn with cv2 (bars, ellipses); score functions are plain numpy
functions with a known optimum, so nothing here needs a network.
"""

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.grasp import normalize_angle, to_corners
from course_lib.lenz.closed_loop import angle_mean_std, closed_loop_search, geometry_seeds
from course_lib.lenz.search import (
    DEFAULT_ANGLES_DEG,
    SearchResult,
    cascade_search,
    exhaustive_search,
    grasp_size_grid,
    lenz_step_px,
    mask_fraction,
    sliding_window_candidates,
    valid_candidates,
)
from course_lib.lenz.vote import neighbourhood_vote
from course_lib.metrics import angle_diff
from course_lib.segmentation import Segment

FEW = settings(max_examples=12, deadline=None)


def ellipse_mask(shape, centre, axes, angle_deg):
    m = np.zeros(shape, np.uint8)
    cv2.ellipse(m, (int(centre[0]), int(centre[1])), (int(axes[0]), int(axes[1])), angle_deg, 0, 360, 1, -1)
    return m.astype(bool)


def bar_mask(shape=(120, 160), x=(40, 120), y=(50, 70)):
    m = np.zeros(shape, bool)
    m[y[0]:y[1], x[0]:x[1]] = True
    return m


def segment(mask, graspable=True):
    ys, xs = np.nonzero(mask)
    return Segment(mask=mask, bbox=(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
                   min_rect=((0.0, 0.0), (0.1, 0.02), 0.0), rect_corners_px=np.zeros((4, 2)), height_m=0.03,
                   graspable=graspable, reason="" if graspable else "short side 0.1 m > max opening 0.08 m",
                   n_pixels=int(mask.sum()), n_valid=int(mask.sum()), centroid_px=(float(xs.mean()), float(ys.mean())))


def raster_fraction(g, mask):
    """Fraction of the rectangle's rasterised pixels (cv2.fillPoly at 4x resolution) on the mask."""
    up = 4
    big = np.repeat(np.repeat(mask, up, 0), up, 1)
    out = []
    for c in to_corners(g):
        poly = np.zeros(big.shape, np.uint8)
        # pixel (i, j) of the mask covers [j - 0.5, j + 0.5): at 4x, sub-pixel k covers x = (k + 0.5) / 4 - 0.5
        pts = np.rint((c + 0.5) * up - 0.5).astype(np.int32)
        cv2.fillPoly(poly, [pts], 1)
        p = poly.astype(bool)
        out.append((p & big).sum() / max(p.sum(), 1))
    return np.array(out)


# --------------------------------------------------------------------------
# the sliding window


def test_angles_are_lenz_twelve_in_our_convention():
    """0, 15, ..., 165 deg become theta in [-90, 90): 0..75 stay, 90..165 become -90..-15."""
    m = ellipse_mask((200, 200), (100, 100), (50, 50), 0)
    g = sliding_window_candidates([m], m.shape)
    deg = sorted(set(np.round(np.degrees(g[:, 4])).astype(int).tolist()))
    assert deg == list(range(-90, 90, 15))
    assert len(DEFAULT_ANGLES_DEG) == 12
    assert np.all((g[:, 4] >= -np.pi / 2) & (g[:, 4] < np.pi / 2))


@FEW
@given(cx=st.integers(10, 150), cy=st.integers(10, 110), a=st.integers(8, 40), b=st.integers(5, 25),
       angle=st.integers(0, 179))
def test_every_candidate_is_half_on_the_mask_and_inside_the_image(cx, cy, a, b, angle):
    """Checked against an independent rasterisation (cv2.fillPoly at 4x); 0.12 of slack for its pixel steps.

    Objects may touch the border, where many rectangles must be dropped for a corner outside."""
    shape = (120, 160)
    m = ellipse_mask(shape, (cx, cy), (a, b), angle)
    g = sliding_window_candidates([m], shape, widths_px=(16.0, 28.0), heights_px=(12.0,))
    if len(g) == 0:
        return
    c = to_corners(g)
    assert np.all((c[..., 0] >= 0) & (c[..., 0] <= shape[1] - 1) & (c[..., 1] >= 0) & (c[..., 1] <= shape[0] - 1))
    pick = np.random.default_rng(0).permutation(len(g))[:60]
    assert np.all(raster_fraction(g[pick], m) >= 0.5 - 0.12)
    assert np.all(mask_fraction(g, m) >= 0.5)


def test_no_good_rectangle_is_left_out():
    """Completeness: every grid rectangle inside the image that lies 65 % or more on the mask is a candidate."""
    shape = (100, 130)
    m = ellipse_mask(shape, (60, 50), (30, 12), 30)
    step = 6.0
    got = sliding_window_candidates([m], shape, step_px=step, widths_px=(20.0,), heights_px=(10.0,))
    xs, ys = np.arange(0, 130, step), np.arange(0, 100, step)
    X, Y, T = np.meshgrid(xs, ys, np.radians(np.arange(0, 180, 15)), indexing="ij")
    allg = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 20.0), np.full(X.size, 10.0),
                            normalize_angle(T.ravel())])
    c = to_corners(allg)
    inside = np.all((c[..., 0] >= 0) & (c[..., 0] <= 129) & (c[..., 1] >= 0) & (c[..., 1] <= 99), axis=1)
    allg = allg[inside]
    near = allg[np.hypot(allg[:, 0] - 60, allg[:, 1] - 50) < 40]
    good = near[raster_fraction(near, m) >= 0.65]
    assert len(good) > 20
    have = {tuple(np.round(r, 6)) for r in got}
    assert all(tuple(np.round(r, 6)) in have for r in good)


def test_grid_step_scales_with_the_image():
    """Lenz's 10 px at 480 rows: 5.42 px at 260 rows, 20 px at 960; centres sit on multiples of the step."""
    assert lenz_step_px((480, 640)) == 10.0
    assert lenz_step_px((960, 1280)) == 20.0
    assert lenz_step_px((260, 346)) == pytest.approx(10 * 260 / 480)
    for shape in ((120, 160), (240, 320)):
        scale = shape[0] / 120
        m = bar_mask(shape, x=(int(40 * scale), int(120 * scale)), y=(int(50 * scale), int(70 * scale)))
        g = sliding_window_candidates([m], shape, widths_px=(12.0 * scale,), heights_px=(8.0 * scale,))
        step = lenz_step_px(shape)
        for col in (0, 1):
            k = g[:, col] / step
            assert np.allclose(k, np.rint(k))
        spacing = np.diff(np.unique(g[:, 0])).min()
        assert spacing == pytest.approx(step)


def test_only_pairs_with_w_at_least_h():
    """widths (6, 10, 14) x heights (8, 12): only (10, 8), (14, 8), (14, 12) qualify."""
    m = bar_mask()
    g = sliding_window_candidates([m], m.shape, widths_px=(6, 10, 14), heights_px=(8, 12))
    assert np.all(g[:, 2] >= g[:, 3])
    assert {(float(w), float(h)) for w, h in g[:, 2:4]} == {(10.0, 8.0), (14.0, 8.0), (14.0, 12.0)}


def test_search_covers_graspable_segments_and_says_which():
    a = bar_mask(x=(10, 60), y=(20, 40))
    b = bar_mask(x=(90, 150), y=(70, 90))
    c = bar_mask(x=(10, 40), y=(90, 110))
    segs = [segment(a), segment(b, graspable=False), segment(c)]
    g, seg = sliding_window_candidates(segs, a.shape, return_segments=True)
    assert set(seg.tolist()) == {0, 2}
    assert np.all(mask_fraction(g[seg == 0], a) >= 0.5)
    assert np.all(mask_fraction(g[seg == 2], c) >= 0.5)
    _, seg_all = sliding_window_candidates(segs, a.shape, return_segments=True, graspable_only=False)
    assert set(seg_all.tolist()) == {0, 1, 2}
    assert len(sliding_window_candidates([], a.shape)) == 0
    # the same object twice: each rectangle once, credited to the first
    g2, seg2 = sliding_window_candidates([segment(a), segment(a)], a.shape, return_segments=True)
    assert len(g2) == len(g[seg == 0]) and set(seg2.tolist()) == {0}


def test_bad_arguments_name_themselves():
    m = bar_mask()
    with pytest.raises(ValueError, match=r"segments\[0\]"):
        sliding_window_candidates([m], (50, 50))
    with pytest.raises(ValueError, match="widths_px"):
        sliding_window_candidates([m], m.shape, widths_px=(-3,))
    with pytest.raises(ValueError, match="widths_px, heights_px"):
        sliding_window_candidates([m], m.shape, widths_px=(5,), heights_px=(10,))
    with pytest.raises(ValueError, match="step_px"):
        sliding_window_candidates([m], m.shape, step_px=0)
    with pytest.raises(ValueError, match="min_mask_fraction"):
        sliding_window_candidates([m], m.shape, min_mask_fraction=1.5)


def test_mask_fraction_golden_values():
    """Columns 0..9 cover x in [-0.5, 9.5).  A rectangle over x in [5.5, 13.5] is half on them (samples at
    6, 7, ..., 13).  One over x in [-4, 4] has its 8 columns of samples at -3.5, -2.5, ..., 3.5; the five
    from -0.5 on land on pixels 0..4 (on the mask), the three left of the image do not count: 5/8."""
    m = np.zeros((20, 20), bool)
    m[:, :10] = True
    g = np.array([[9.5, 10, 8, 4, 0.0], [5, 10, 4, 4, 0.0], [15, 10, 4, 4, 0.0], [9.5, 10, 8, 4, np.pi / 2]])
    # the last is turned upright: x in [7.5, 11.5], half on the mask again
    assert mask_fraction(g, m).tolist() == [0.5, 1.0, 0.0, 0.5]
    edge = mask_fraction([[0.0, 10.0, 8.0, 4.0, 0.0]], m)[0]
    assert edge == 5 / 8
    assert valid_candidates([[0.0, 10.0, 8.0, 4.0, 0.0]], m, m.shape).tolist() == [False]  # a corner outside


def test_size_grid_is_quantiles():
    """The k-th of n values is the 100 (k + 0.5) / n-th percentile: for w = 1..100 and n = 4, the
    12.5th, 37.5th, 62.5th and 87.5th percentiles, 13.375, 38.125, 62.875, 87.625 (rounded to 0.1)."""
    g = np.column_stack([np.zeros(100), np.zeros(100), np.arange(1, 101.0), np.full(100, 9.0), np.zeros(100)])
    w, h = grasp_size_grid(g, n_widths=4, n_heights=2)
    assert w == (13.4, 38.1, 62.9, 87.6)
    assert h == (9.0,)  # repeats are dropped
    with pytest.raises(ValueError, match="grasps"):
        grasp_size_grid(np.zeros((0, 5)))


# --------------------------------------------------------------------------
# the grid searches


def test_exhaustive_and_cascade_rank_and_count_exactly():
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(0, 100, (300, 2)), np.full(300, 10.0), np.full(300, 5.0), np.zeros(300)])
    calls = {"small": 0, "large": 0}

    def small(x):
        calls["small"] += len(x)
        return x[:, 0] / 100

    def large(x):
        calls["large"] += len(x)
        return x[:, 1] / 100

    res = cascade_search(g, small, large, segment=np.arange(300) % 3, n_rerank=40)
    assert calls == {"small": 300, "large": 40}
    assert res.evaluations == {"small": 300, "large": 40} and res.n_evaluations == 340
    top40 = g[np.argsort(-g[:, 0])[:40]]
    assert np.allclose(res.grasps[0, :5], top40[np.argmax(top40[:, 1])])
    assert np.all(np.diff(res.grasps[:, 5]) <= 0) and len(res.grasps) == 40
    assert res.first_stage.shape == (300, 6)
    assert np.array_equal(res.segment, (np.argsort(-g[:, 0])[:40] % 3)[np.argsort(-top40[:, 1], kind="stable")])
    voted = cascade_search(g, small, large, n_rerank=40, vote_step_px=5.0)
    assert np.allclose(np.sort(voted.probability), np.sort(res.probability))
    assert np.all(np.diff(voted.grasps[:, 5]) <= 0) and np.all(voted.grasps[:, 5] <= voted.probability)
    ex = exhaustive_search(g, large, top_k=10)
    assert ex.n_evaluations == 300 and len(ex.grasps) == 10
    assert ex.grasps[0, 5] == pytest.approx(g[:, 1].max() / 100)
    with pytest.raises(ValueError, match="score_small"):
        cascade_search(g, lambda x: np.zeros(3), large)
    with pytest.raises(ValueError, match="SearchResult"):
        SearchResult(np.zeros((0, 6)), np.zeros(0, np.int64), {}, "cascade").best


# --------------------------------------------------------------------------
# the closed loop


@FEW
@given(centre=st.floats(-1.0, 1.0), spread=st.floats(0.5, 10.0), seed=st.integers(0, 1000))
def test_angle_mean_wraps_with_period_pi(centre, spread, seed):
    """Angles scattered around any centre (including across +-90 deg) average back to it."""
    rng = np.random.default_rng(seed)
    mu = centre * np.pi / 2
    t = normalize_angle(mu + np.radians(rng.uniform(-spread, spread, 50)))
    m, s = angle_mean_std(t)
    assert abs(float(normalize_angle(m - mu))) < np.radians(spread) / 2 + 1e-9
    assert s <= np.radians(spread) + 1e-9
    m89, s89 = angle_mean_std(np.radians([89.0, -89.0]))
    assert abs(abs(np.degrees(m89)) - 90) < 1e-9 and np.degrees(s89) == pytest.approx(1.0)


def test_geometry_seeds_open_across_the_short_axis():
    """A 60 x 10 px bar along x: across seeds open at +-90 deg with w = 10 + 0.3 h or 10 + 0.8 h, spread
    along x over the middle 80 % (x from 40 - 24 to 40 + 24, near 15.5 .. 63.5 for the 60 px from 10 to 69)."""
    m = bar_mask((60, 80), x=(10, 70), y=(25, 35))
    s = geometry_seeds(m, heights_px=(8.0,), n_along=5)
    across = s[np.abs(np.abs(np.degrees(s[:, 4])) - 90) < 1e-6]
    assert len(across) == 10
    assert np.allclose(sorted(set(np.round(across[:, 2], 3))), [10 + 0.3 * 8, 10 + 0.8 * 8], atol=1.01)
    assert across[:, 0].min() == pytest.approx(39.5 - 0.4 * 60, abs=1.0)
    along = s[np.abs(np.degrees(s[:, 4])) < 1e-6]
    assert len(along) == 1 and along[0, 2] == pytest.approx(60 + 4, abs=1.01)


def bump(x0=80.0, y0=60.0, theta0_deg=88.0, w0=24.0):
    """A score with one optimum, at theta0 near 90 deg so that good samples wrap to -90."""
    t0 = np.radians(theta0_deg)

    def f(g):
        d2 = (g[:, 0] - x0) ** 2 + (g[:, 1] - y0) ** 2
        da = angle_diff(g[:, :5], np.array([[x0, y0, w0, 8.0, t0]]))[:, 0]
        sizes = np.log(g[:, 2] / w0) ** 2 / 0.18 + np.log(g[:, 3] / 8.0) ** 2 / 0.18
        return np.exp(-d2 / (2 * 8.0 ** 2) - da ** 2 / (2 * np.radians(20) ** 2) - sizes)

    return f, np.array([x0, y0, w0, 8.0, t0])


def test_closed_loop_finds_the_optimum_with_far_fewer_evaluations():
    shape = (120, 160)
    m = bar_mask(shape, x=(30, 130), y=(48, 72))
    f, opt = bump()
    calls = []

    def counted(g):
        calls.append(len(g))
        return f(g)

    res = closed_loop_search(counted, [m], shape, seed=0)
    # on the grid (the default) it finds the grid's best cell, a subset of the cells scored once each
    grid = sliding_window_candidates([m], shape)
    assert np.allclose(res.best[:5], grid[np.argmax(f(grid))])
    cells = {tuple(np.round(r, 6)) for r in grid}
    assert all(tuple(np.round(r, 6)) in cells for r in res.grasps[:, :5])
    assert len({tuple(np.round(r, 6)) for r in res.grasps[:, :5]}) == len(res.grasps)
    # every rectangle asked about is counted, once per round
    assert res.n_evaluations == sum(calls) == len(res.grasps) == sum(len(h["scores"]) for h in res.history)
    assert len(calls) == len(res.history) == 6
    assert res.n_evaluations * 8 <= len(grid)
    # off the grid it converges on the optimum itself
    free = closed_loop_search(f, [m], shape, seed=0, snap_to_grid=False)
    best = free.best
    assert np.hypot(best[0] - opt[0], best[1] - opt[1]) < 3.0
    assert np.degrees(angle_diff(best[None, :5], opt[None])[0, 0]) < 8.0
    assert abs(np.log(best[2] / opt[2])) < 0.15
    assert free.n_evaluations * 8 <= len(grid)
    # the wrap: some good samples sit near +88 deg, others across at -90 .. -87
    late = np.concatenate([h["candidates"] for h in free.history[3:]])
    assert (np.degrees(late[:, 4]) > 80).any() and (np.degrees(late[:, 4]) < -80).any()


def test_closed_loop_is_seeded_and_keeps_its_history():
    shape = (120, 160)
    m = bar_mask(shape, x=(30, 130), y=(48, 72))
    f, _ = bump()
    a = closed_loop_search(f, [m], shape, seed=3, n_iter=3)
    b = closed_loop_search(f, [m], shape, seed=3, n_iter=3)
    c = closed_loop_search(f, [m], shape, seed=4, n_iter=3)
    assert np.array_equal(a.grasps, b.grasps)
    assert not np.array_equal(a.history[1]["candidates"], c.history[1]["candidates"])
    assert len(a.history) == 4
    for h in a.history[:-1]:
        assert h["means"].shape[1] == 5 and h["stds"].shape == h["means"].shape
        assert 1 <= len(h["means"]) <= 4 and h["weights"].shape == (len(h["means"]),)
        assert h["elites"].shape[1] == 6
    for prev, nxt in zip(a.history[:-1], a.history[1:]):
        # the elites are the best so far: never worse than the previous round's best
        assert prev["elites"][0, 5] == pytest.approx(max(prev["scores"].max(), prev["elites"][0, 5]))
        assert np.all(valid_candidates(nxt["candidates"], m, shape))
    assert "means" not in a.history[-1]
    assert a.first_stage.shape == (a.n_evaluations, 6)


def test_closed_loop_without_objects_scores_nothing():
    res = closed_loop_search(lambda g: np.ones(len(g)), [], (50, 60), seed=0)
    assert res.n_evaluations == 0 and res.grasps.shape == (0, 6)
    with pytest.raises(ValueError, match="elite_frac"):
        closed_loop_search(lambda g: np.ones(len(g)), [], (50, 60), elite_frac=0)


def test_neighbourhood_vote_counts_the_27_cells():
    """A rectangle with its 26 grid neighbours all at p = 0.5 and itself at 0.9 votes (0.9 + 26 * 0.5) / 27;
    a neighbour in the corner of that block sees 8 of its 27 cells filled (itself and 7 others)."""
    step = 4.0
    t = np.radians([-15.0, 0.0, 15.0])
    cells = np.array([[20 + i * step, 20 + j * step, 10, 5, a] for i in (-1, 0, 1) for j in (-1, 0, 1) for a in t])
    p = np.full(len(cells), 0.5)
    centre = int(np.flatnonzero((cells[:, 0] == 20) & (cells[:, 1] == 20) & (cells[:, 4] == 0))[0])
    p[centre] = 0.9
    v = neighbourhood_vote(cells, p, step)
    assert v[centre] == pytest.approx((0.9 + 26 * 0.5) / 27)
    corner = int(np.flatnonzero((cells[:, 0] == 16) & (cells[:, 1] == 16) & (np.isclose(cells[:, 4], t[0])))[0])
    assert v[corner] == pytest.approx((0.9 + 7 * 0.5) / 27)
    # other sizes and far cells do not count; angles wrap at +-90 deg
    other = np.array([[20, 20, 14, 5, 0.0], [20 + 2 * step, 20, 10, 5, 0.0]])
    assert np.allclose(neighbourhood_vote(np.concatenate([cells[[centre]], other]), [0.9, 1, 1], step)[0], 0.9 / 27)
    wrap = np.array([[0, 0, 10, 5, np.radians(-90.0)], [0, 0, 10, 5, np.radians(75.0)]])
    assert np.allclose(neighbourhood_vote(wrap, [1.0, 1.0], step), 2 / 27)


def test_completion_round_scores_the_best_cells_missing_neighbours():
    shape = (120, 160)
    m = bar_mask(shape, x=(30, 130), y=(48, 72))
    f, _ = bump()
    plain = closed_loop_search(f, [m], shape, seed=0)
    done = closed_loop_search(f, [m], shape, seed=0, n_complete=5)
    step = lenz_step_px(shape)
    grid = sliding_window_candidates([m], shape)
    # the rounds before it are the same search; the completion round comes last and is marked
    assert len(done.history) == len(plain.history) + 1 and done.history[-1]["completion"]
    last = done.history[-1]
    assert done.n_evaluations == plain.n_evaluations + len(last["scores"]) > plain.n_evaluations
    # it scores valid, not yet scored grid cells, one step from one of the 5 best in x, y and angle
    before = {tuple(np.round(r, 6)) for h in plain.history for r in h["candidates"]}
    cells = {tuple(np.round(r, 6)) for r in grid}
    new = [tuple(np.round(r, 6)) for r in last["candidates"]]
    assert all(c in cells and c not in before for c in new) and len(set(new)) == len(new)
    best = plain.grasps[:5, :5]
    dt = np.radians(15.0)
    for c in last["candidates"]:
        near = ((np.abs(best[:, 0] - c[0]) <= step + 1e-6) & (np.abs(best[:, 1] - c[1]) <= step + 1e-6)
                & (angle_diff(best, c[None])[:, 0] <= dt + 1e-6) & (best[:, 2] == c[2]) & (best[:, 3] == c[3]))
        assert near.any()
    # so the vote around the best cell sees every valid neighbour of it scored
    b = plain.grasps[0, :5]
    ring = grid[(np.abs(grid[:, 0] - b[0]) <= step + 1e-6) & (np.abs(grid[:, 1] - b[1]) <= step + 1e-6)
                & (angle_diff(grid, b[None])[:, 0] <= dt + 1e-6) & (grid[:, 2] == b[2]) & (grid[:, 3] == b[3])]
    scored = before | set(new)
    assert all(tuple(np.round(r, 6)) in scored for r in ring)
    with pytest.raises(ValueError, match="n_complete"):
        closed_loop_search(f, [m], shape, seed=0, n_complete=-1)


def test_both_votes_need_the_two_networks_to_agree():
    """On a grid, both nets like a broad hill on the left and a single spike on the right, the large
    net the spike most: Lenz's arg-max takes the spike, the votes take the hill (the spike has no
    good neighbours), and the score is exactly the mean of the two votes."""
    step = 4.0
    xs, ys = np.meshgrid(np.arange(0, 80, step), np.arange(0, 40, step))
    g = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 10.0), np.full(xs.size, 5.0), np.zeros(xs.size)])
    hill = np.exp(-np.hypot(g[:, 0] - 20, g[:, 1] - 20) / 8)
    spike = (g[:, 0] == 60) & (g[:, 1] == 20)
    small = lambda x: np.where((x[:, 0] == 60) & (x[:, 1] == 20), 0.99, np.exp(-np.hypot(x[:, 0] - 20, x[:, 1] - 20) / 8))  # noqa: E731
    large = lambda x: np.where((x[:, 0] == 60) & (x[:, 1] == 20), 1.0, 0.9 * np.exp(-np.hypot(x[:, 0] - 20, x[:, 1] - 20) / 8))  # noqa: E731
    plain = cascade_search(g, small, large, n_rerank=10)
    assert np.allclose(plain.best[:2], [60, 20])  # Lenz's arg-max takes the spike
    both = cascade_search(g, small, large, n_rerank=10, vote_step_px=step, both_vote=True)
    assert np.allclose(both.best[:2], [20, 20])
    # the score is the mean of the large vote over the finalists and the small vote over everything
    fin = both.grasps[:, :5]
    want = 0.5 * (neighbourhood_vote(fin, both.probability, step) + neighbourhood_vote(g, small(g), step, at=fin))
    assert np.allclose(both.grasps[:, 5], want)
    # `at` votes for other rectangles over the given ones' neighbourhoods
    assert np.allclose(neighbourhood_vote(g, hill, step, at=g[spike]), neighbourhood_vote(g, hill, step)[spike])
    assert neighbourhood_vote(g, hill, step, at=np.zeros((0, 5))).shape == (0,)


# --------------------------------------------------------------------------
# the fast paths of the closed loop (issue 10: wall-clock), each held to its plain form


def test_mask_fraction_on_a_stack_of_masks_equals_each_mask_alone():
    """One call over every segment of an image (an (S, H, W) stack and each rectangle's segment) gives what
    ``mask_fraction`` gives each rectangle on its own mask; so does ``valid_candidates``."""
    shape = (90, 120)
    masks = [bar_mask(shape, x=(10, 60), y=(20, 40)), ellipse_mask(shape, (85, 60), (25, 12), 30),
             bar_mask(shape, x=(30, 50), y=(10, 80))]  # the last overlaps the first
    rng = np.random.default_rng(5)
    g = np.column_stack([rng.uniform(0, 120, 300), rng.uniform(0, 90, 300), rng.uniform(4, 40, 300),
                         rng.uniform(3, 15, 300), rng.uniform(-np.pi / 2, np.pi / 2, 300)])
    seg = rng.integers(0, 3, 300)
    one = np.array([mask_fraction(g[i:i + 1], masks[seg[i]])[0] for i in range(len(g))])
    assert np.array_equal(mask_fraction(g, np.stack(masks), segment=seg), one)
    ok = np.array([valid_candidates(g[i:i + 1], masks[seg[i]], shape)[0] for i in range(len(g))])
    assert np.array_equal(valid_candidates(g, np.stack(masks), shape, segment=seg), ok)
    assert 0 < ok.sum() < len(ok)
    with pytest.raises(ValueError, match="segment"):
        mask_fraction(g, np.stack(masks), segment=seg[:5])
    with pytest.raises(ValueError, match="segment"):
        mask_fraction(g, np.stack(masks), segment=seg + 3)


def test_corners_inside_agrees_with_to_corners():
    """The closed loop's corner test computes the corners of ``course_lib.grasp.to_corners`` without building
    them: the same floats, so the same answer, also on rectangles that touch the image edge exactly."""
    from course_lib.lenz.search import corners_inside

    rng = np.random.default_rng(2)
    n = 20000
    g = np.column_stack([rng.uniform(-5, 60, n).round(1), rng.uniform(-5, 60, n).round(0),
                         rng.integers(1, 30, n).astype(float), rng.integers(1, 20, n).astype(float),
                         rng.choice(np.deg2rad(np.arange(-90, 90, 15)), n)])
    c = to_corners(g)
    h, w = 50, 55
    ref = np.all((c[..., 0] >= 0) & (c[..., 0] <= w - 1) & (c[..., 1] >= 0) & (c[..., 1] <= h - 1), axis=1)
    assert np.array_equal(corners_inside(g, (h, w)), ref)
    edge = np.array([[2.0, 1.0, 4.0, 2.0, 0.0], [52.0, 48.0, 4.0, 2.0, 0.0], [53.0, 48.0, 4.0, 2.0, 0.0]])
    assert corners_inside(edge, (h, w)).tolist() == [True, True, False]  # corners on 0 and on W - 1 count


def test_vectorised_mixture_sampling_matches_the_plain_loop():
    """``_sample_mixture`` draws every component at once; for one component (no grid) it draws the very numbers
    the plain per-component loop draws, so the two return the same rectangles.  With several components each
    gets its count (or fewer), only valid rectangles, on its own segment."""
    from course_lib.lenz import closed_loop as cl

    shape = (120, 160)
    masks = {0: bar_mask(shape, x=(30, 130), y=(48, 72)), 1: ellipse_mask(shape, (60, 25), (20, 8), 0)}
    comp = cl._Component(np.array([80.0, 60.0, math.radians(80), math.log(24), math.log(8)]),
                         np.array([6.0, 4.0, 0.3, 0.2, 0.1]), 1.0, 0)
    fast = cl._sample_mixture([comp], np.array([40]), masks, shape, 0.5, np.random.default_rng(7))
    plain = cl._sample_mixture_plain([comp], np.array([40]), masks, shape, 0.5, np.random.default_rng(7))
    assert np.array_equal(fast[0], plain[0]) and np.array_equal(fast[1], plain[1]) and len(fast[0]) == 40
    other = cl._Component(np.array([60.0, 25.0, 0.0, math.log(14), math.log(6)]),
                          np.array([3.0, 2.0, 0.2, 0.1, 0.1]), 1.0, 1)
    g, seg = cl._sample_mixture([comp, other], np.array([30, 12]), masks, shape, 0.5, np.random.default_rng(1))
    assert np.bincount(seg, minlength=2).tolist() == [30, 12]
    for k in (0, 1):
        assert np.all(valid_candidates(g[seg == k], masks[k], shape))


def test_coarse_seeds_are_valid_cells_of_the_coarse_grid():
    """Round 0 draws its grid seeds from the coarse grid (twice the step, every other angle) without testing
    every cell: they are distinct, valid cells of that grid, as many as asked, and seeded."""
    from course_lib.lenz import closed_loop as cl

    shape = (120, 160)
    m = bar_mask(shape, x=(30, 130), y=(48, 72))
    cfg = cl._loop_settings(shape, n_iter=5, elite_frac=0.15, n_samples=96, n_grid_seed=48, max_components=4,
                            n_complete=0, angles_deg=DEFAULT_ANGLES_DEG, widths_px=(9.2, 15.6, 29.8),
                            heights_px=(8.0,), step_px=None, snap_to_grid=True, min_mask_fraction=0.5, pad_px=20.0)
    coarse = sliding_window_candidates([m], shape, angles_deg=list(DEFAULT_ANGLES_DEG)[::2],
                                       step_px=2 * cfg.step, widths_px=(9.2, 15.6, 29.8), heights_px=(8.0,))
    bbox = (30, 48, 130, 72)
    a = cl._coarse_seeds(m, bbox, cfg, np.random.default_rng(0))
    b = cl._coarse_seeds(m, bbox, cfg, np.random.default_rng(0))
    cells = {tuple(np.round(r, 6)) for r in coarse}
    assert len(a) == 48 and np.array_equal(a, b) and len(coarse) > 48
    assert len({tuple(np.round(r, 6)) for r in a}) == 48 and all(tuple(np.round(r, 6)) in cells for r in a)
