"""Tests for course_lib.lenz.whitening: Lenz's case-wise whitening, Wang's per-modality variant, the state."""

import io
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.datasets.synthetic import render_scene
from course_lib.lenz.patches import channel_layout, extract_patches, lenz_channels, wang_channels
from course_lib.lenz.whitening import WhiteningStats, feature_groups, fit_whitening, whiten


def _golden_pair():
    """Two 2 x 2 Lenz patches (7 channels, F = 4 features each), all valid.
    A: depth [1.00, 1.00, 1.02, 1.02], Y = 0;  B: depth 0.5 everywhere, Y = 1; every other channel 0."""
    P = np.zeros((2, 7, 2, 2), np.float32)
    P[0, 0] = [[1.00, 1.00], [1.02, 1.02]]
    P[1, 0] = 0.5
    P[1, 1] = 1.0
    return P, np.ones(P.shape, bool)


def _random_batch(rng, n, kind="lenz", size=4, p_valid=0.8):
    c = len(channel_layout(kind)[0])
    P = rng.normal(size=(n, c, size, size)).astype(np.float32)
    P[:, 0] = 0.7 + 0.05 * P[:, 0]   # a depth-like first channel
    M = rng.random(P.shape) < p_valid
    return P, M


def test_lenz_golden_values_by_hand():
    """Step 1 (depth per patch): A has mean 1.01 and std 0.01, so (d - 1.01) / max(0.01, 0.01) = [-1, -1, 1, 1];
    B is flat (std 0 < 10 mm floor), so 0.  Step 2: the per-feature depth means are [-0.5, -0.5, 0.5, 0.5];
    A deviates by [-0.5, -0.5, 0.5, 0.5], B by the opposite, so the pooled depth std is 0.5 and A whitens to
    [-1, -1, 1, 1], B to [1, 1, -1, -1].  Y: the feature means are 0.5, the std 0.5, so A -> -1, B -> +1.
    The other channels never vary: mean 0, scale 1, whitened 0.  All visible: no mask scaling."""
    P, M = _golden_pair()
    stats = fit_whitening(P, M, kind="lenz")
    np.testing.assert_allclose(stats.feature_mean[:4], [-0.5, -0.5, 0.5, 0.5], atol=1e-5)
    np.testing.assert_allclose(stats.feature_mean[4:8], 0.5, atol=1e-6)
    np.testing.assert_allclose(stats.channel_scale, [0.5, 0.5, 1, 1, 1, 1, 1], atol=1e-5)
    X, V = whiten(P, M, stats)
    assert X.shape == (2, 28) and X.dtype == np.float32 and V.dtype == bool and V.all()
    np.testing.assert_allclose(X[0, :4], [-1, -1, 1, 1], atol=1e-4)
    np.testing.assert_allclose(X[1, :4], [1, 1, -1, -1], atol=1e-4)
    np.testing.assert_allclose(X[0, 4:8], -1, atol=1e-5)
    np.testing.assert_allclose(X[1, 4:8], 1, atol=1e-5)
    np.testing.assert_allclose(X[:, 8:], 0, atol=1e-6)


def test_mask_scaling_golden_values():
    """With the golden statistics, a patch whose Y is 1 (whitened (1 - 0.5) / 0.5 = 1) and 3 of 4 Y entries
    visible: fraction 0.75 >= 0.6, so the visible ones become 1 / 0.75 = 1.3333 and the masked one 0.  With one
    of four visible, the fraction 0.25 is floored at 0.6: 1 / 0.6 = 1.6667.  mask_scaling=False leaves 1."""
    P, M = _golden_pair()
    stats = fit_whitening(P, M)
    Q = P[1:].repeat(2, axis=0)
    N = np.ones(Q.shape, bool)
    N[0, 1, 1, 1] = False
    N[1, 1] = [[True, False], [False, False]]
    X, V = whiten(Q, N, stats)
    np.testing.assert_allclose(X[0, 4:8], [4 / 3, 4 / 3, 4 / 3, 0], atol=1e-5)
    np.testing.assert_allclose(X[1, 4:8], [1 / 0.6, 0, 0, 0], atol=1e-5)
    assert V[0, 4:8].tolist() == [True, True, True, False]
    X0, _ = whiten(Q, N, stats, mask_scaling=False)
    np.testing.assert_allclose(X0[0, 4:8], [1, 1, 1, 0], atol=1e-5)
    np.testing.assert_allclose(X0[1, 4:8], [1, 0, 0, 0], atol=1e-5)


def test_depth_std_floor_is_ten_millimetres():
    """A patch with depth [0.700, 0.702, 0.704, 0.706] has std 2.24 mm < 10 mm: step 1 divides by 0.01, so
    the entries are (d - 0.703) / 0.01 = [-0.3, -0.1, 0.1, 0.3] before the (identity) later steps."""
    names, groups = channel_layout("lenz")
    stats = WhiteningStats("lenz", 2, names, groups, ("depth", "colour YUV", "normals"),
                           feature_mean=np.zeros(28), channel_scale=np.ones(7), per_patch_channels=(0,))
    P = np.zeros((1, 7, 2, 2), np.float32)
    P[0, 0] = [[0.700, 0.702], [0.704, 0.706]]
    X, _ = whiten(P, np.ones(P.shape, bool), stats)
    np.testing.assert_allclose(X[0, :4], [-0.3, -0.1, 0.1, 0.3], atol=1e-4)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), p_valid=st.floats(0.05, 1.0), kind=st.sampled_from(["lenz", "wang"]))
def test_masked_entries_are_zero_and_scaling_is_by_visible_fraction(seed, p_valid, kind):
    """Property: masked entries are exactly 0, V is the flattened mask, X is finite, and the ratio of the
    scaled to the unscaled output on visible entries is 1 / max(visible fraction of the channel, 0.6)."""
    rng = np.random.default_rng(seed)
    P, M = _random_batch(rng, 30, kind, p_valid=p_valid)
    stats = fit_whitening(P, M, kind=kind)
    X, V = whiten(P, M, stats)
    X0, _ = whiten(P, M, stats, mask_scaling=False)
    assert np.all(np.isfinite(X))
    np.testing.assert_array_equal(V, M.reshape(30, -1))
    assert np.all(X[~V] == 0)
    frac = M.reshape(30, M.shape[1], -1).mean(axis=2)
    want = np.repeat(1 / np.maximum(frac, 0.6), 16, axis=1)
    np.testing.assert_allclose(X[V], (X0 * want)[V], rtol=1e-5, atol=1e-6)


def test_batch_equals_each_patch_alone():
    """No batch statistics leak in: whitening 40 patches at once equals whitening each alone."""
    rng = np.random.default_rng(3)
    P, M = _random_batch(rng, 40)
    stats = fit_whitening(P, M)
    X, V = whiten(P, M, stats)
    for i in (0, 7, 39):
        Xi, Vi = whiten(P[i:i + 1], M[i:i + 1], stats)
        np.testing.assert_array_equal(Xi[0], X[i])
        np.testing.assert_array_equal(Vi[0], V[i])


def test_fit_ignores_masked_entries():
    """Masked training entries, however wild, change no statistic; only valid ones count."""
    rng = np.random.default_rng(5)
    P, M = _random_batch(rng, 50)
    a = fit_whitening(P, M)
    Q = P.copy()
    Q[~M] = 1e6
    Q[0, 1][~M[0, 1]] = np.nan
    b = fit_whitening(Q, M)
    np.testing.assert_allclose(a.feature_mean, b.feature_mean, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(a.channel_scale, b.channel_scale, rtol=1e-6)


def test_training_features_come_out_standardised():
    """On the training set itself (all valid), each whitened Lenz channel has mean 0 per feature and pooled
    std 1 (the definition of the fitted statistics)."""
    rng = np.random.default_rng(6)
    P, M = _random_batch(rng, 200, p_valid=1.0)
    P[:, 2] *= 5.0
    stats = fit_whitening(P, M)
    X, _ = whiten(P, M, stats)
    X = X.reshape(200, 7, 16)
    np.testing.assert_allclose(X.mean(axis=0), 0, atol=1e-5)
    np.testing.assert_allclose(np.sqrt((X ** 2).mean(axis=(0, 2))), 1, rtol=1e-4)


def test_wang_uses_one_deviation_per_modality():
    """Wang: R, G, B have stds 1, 2, 3 about means 0.1, 0.2, 0.3 (one mean per channel); the colour modality's
    deviation pools them: sqrt((1 + 4 + 9) / 3) = 2.1602, shared by the three channels (Lenz would keep 1, 2,
    3).  The per-channel means are removed, not per-feature ones."""
    rng = np.random.default_rng(7)
    n = 4000
    P = np.zeros((n, 9, 2, 2), np.float32)
    for c, (mu, sd) in enumerate([(0.1, 1.0), (0.2, 2.0), (0.3, 3.0)]):
        z = rng.normal(size=(n, 4))
        z = (z - z.mean()) / z.std()   # exactly mean 0, std 1 over the channel's entries
        P[:, c] = (mu + sd * z).reshape(n, 2, 2)
    P[:, 3:] = rng.normal(size=(n, 6, 2, 2))
    M = np.ones(P.shape, bool)
    stats = fit_whitening(P, M, kind="wang")
    np.testing.assert_allclose(stats.channel_scale[:3], np.sqrt(14 / 3), rtol=1e-4)
    np.testing.assert_allclose(stats.feature_mean.reshape(9, 4)[:3], [[0.1] * 4, [0.2] * 4, [0.3] * 4], atol=1e-5)
    for g in range(3):
        sel = stats.channel_groups == g
        assert np.ptp(stats.channel_scale[sel]) == 0
    assert stats.per_patch_channels == ()
    lenz_like = fit_whitening(P[:, :7], M[:, :7], kind="lenz", per_patch_channels=())
    np.testing.assert_allclose(lenz_like.channel_scale[:3], [1, 2, 3], rtol=1e-3)


def test_state_round_trip_json_and_torch_weights_only():
    """to_state is plain values: it survives json and torch.save / torch.load(weights_only=True), and the
    rebuilt statistics whiten identically; from_state also takes numpy arrays and tensors."""
    import torch

    rng = np.random.default_rng(8)
    P, M = _random_batch(rng, 30)
    stats = fit_whitening(P, M)
    X, _ = whiten(P, M, stats)
    state = stats.to_state()
    again = WhiteningStats.from_state(json.loads(json.dumps(state)))
    np.testing.assert_array_equal(whiten(P, M, again)[0], X)
    buf = io.BytesIO()
    torch.save({"whitening": state}, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=True)["whitening"]
    back = WhiteningStats.from_state(loaded)
    np.testing.assert_array_equal(back.feature_mean, stats.feature_mean)
    np.testing.assert_array_equal(whiten(P, M, back)[0], X)
    as_tensors = dict(state, feature_mean=torch.tensor(state["feature_mean"]),
                      channel_scale=np.asarray(state["channel_scale"]))
    np.testing.assert_allclose(whiten(P, M, WhiteningStats.from_state(as_tensors))[0], X, rtol=1e-6)
    assert (back.kind, back.size, back.n_fit) == ("lenz", 4, 30)


def test_from_state_rejects_bad_state():
    rng = np.random.default_rng(9)
    P, M = _random_batch(rng, 5)
    state = fit_whitening(P, M).to_state()
    with pytest.raises(ValueError, match="feature_mean"):
        WhiteningStats.from_state({k: v for k, v in state.items() if k != "feature_mean"})
    with pytest.raises(ValueError, match="feature_mean"):
        WhiteningStats.from_state(dict(state, feature_mean=state["feature_mean"][:-1]))
    with pytest.raises(ValueError, match="channel_scale"):
        WhiteningStats.from_state(dict(state, channel_scale=[0.0] * 7))
    with pytest.raises(ValueError, match="state"):
        WhiteningStats.from_state([1, 2])


def test_feature_groups_match_the_channel_layout():
    """Channel-major order: feature k belongs to channel k // S^2, so its group is that channel's."""
    for kind in ("lenz", "wang"):
        names, groups = channel_layout(kind)
        fg = feature_groups(kind, 3)
        assert fg.dtype == np.int64 and fg.shape == (len(names) * 9,)
        np.testing.assert_array_equal(fg, groups[np.arange(fg.size) // 9])
    rng = np.random.default_rng(10)
    P, M = _random_batch(rng, 5, "wang", size=3)
    stats = fit_whitening(P, M, kind="wang")
    np.testing.assert_array_equal(feature_groups(stats), feature_groups("wang", 3))
    with pytest.raises(ValueError, match="size"):
        feature_groups("lenz")
    with pytest.raises(ValueError, match="size"):
        feature_groups(stats, 4)


def test_bad_input_names_the_argument():
    rng = np.random.default_rng(11)
    P, M = _random_batch(rng, 5)
    stats = fit_whitening(P, M)
    with pytest.raises(ValueError, match="patches"):
        whiten(P[:, :6], M[:, :6], stats)
    with pytest.raises(ValueError, match="patches"):
        whiten(P[:, :, :3, :3], M[:, :, :3, :3], stats)
    with pytest.raises(ValueError, match="masks"):
        whiten(P, M.astype(np.uint8), stats)
    with pytest.raises(ValueError, match="masks"):
        whiten(P, M[:4], stats)
    with pytest.raises(ValueError, match="stats"):
        whiten(P, M, stats.to_state())
    bad = P.copy()
    bad[0, 0, 0, 0] = np.nan
    Mv = M.copy()
    Mv[0, 0, 0, 0] = True
    with pytest.raises(ValueError, match="patches"):
        whiten(bad, Mv, stats)
    with pytest.raises(ValueError, match="kind"):
        fit_whitening(P, M, kind="rgbd")
    with pytest.raises(ValueError, match="patches"):
        fit_whitening(P, M, kind="wang")   # 7 channels are not a Wang stack
    with pytest.raises(ValueError, match="min_depth_std_m"):
        fit_whitening(P, M, min_depth_std_m=0)


@pytest.mark.parametrize("kind", ["lenz", "wang"])
def test_end_to_end_on_synthetic_scenes(kind):
    """Channels -> patches of the scene's grasps -> fit on two scenes -> whiten a third: (N, D) finite
    features, D = C * 24 * 24, groups matching; each patch's masked features are 0."""
    make = lenz_channels if kind == "lenz" else wang_channels
    batches = []
    for seed in range(3):
        s = render_scene(seed)
        ch, ok = make(s["rgb"], s["depth"], s["K"])
        batches.append(extract_patches(ch, s["grasps"], 24, valid=ok, kind=kind))
    stats = fit_whitening(np.concatenate([b[0] for b in batches[:2]]), np.concatenate([b[1] for b in batches[:2]]),
                          kind=kind)
    X, V = whiten(*batches[2], stats)
    c = 7 if kind == "lenz" else 9
    assert X.shape == (len(batches[2][0]), c * 576) and np.all(np.isfinite(X))
    assert np.all(X[~V] == 0) and V.any()
    assert feature_groups(stats).shape == (c * 576,)


# ----------------------------------------------------------------------------- found by mutation testing
# (`make mutants MUTANTS=whitening`): each test below fails on at least one mutant the tests above let live.
LENZ_NAMES, LENZ_GROUPS = channel_layout("lenz")
LENZ_MODALITIES = ("depth", "colour YUV", "normals")


def _stats(**changes):
    """A valid 1 x 1 Lenz WhiteningStats, with ``changes`` applied to its arguments."""
    args = dict(kind="lenz", size=1, channel_names=LENZ_NAMES, channel_groups=LENZ_GROUPS,
                modality_names=LENZ_MODALITIES, feature_mean=np.zeros(7), channel_scale=np.ones(7),
                per_patch_channels=(0,))
    return WhiteningStats(**{**args, **changes})


def test_stats_accept_plain_values_and_store_arrays_of_the_right_dtype_and_shape():
    s = _stats(channel_groups=[[float(g)] for g in LENZ_GROUPS], feature_mean=[[0.5]] * 7,
               channel_scale=np.ones((7, 1), np.float64), channel_names=[np.str_(n) for n in LENZ_NAMES],
               modality_names=list(LENZ_MODALITIES), per_patch_channels=[np.int64(0)])
    assert s.channel_groups.dtype == np.int64 and s.channel_groups.shape == (7,)
    assert s.feature_mean.dtype == np.float32 and s.feature_mean.shape == (7,)
    assert s.channel_scale.dtype == np.float32 and s.channel_scale.shape == (7,)
    assert s.channel_names == LENZ_NAMES and s.modality_names == LENZ_MODALITIES
    assert all(type(n) is str for n in s.channel_names + s.modality_names)
    assert s.per_patch_channels == (0,) and s.size == 1 and s.min_visible == 0.6


@pytest.mark.parametrize("changes, message", [
    (dict(kind="rgbd"), "kind: expected 'lenz' or 'wang', got 'rgbd'"),
    (dict(size=0, feature_mean=np.zeros(0)), "size: expected a positive patch side, got 0"),
    (dict(channel_groups=LENZ_GROUPS[:6]), r"channel_groups: expected 7 groups, got shape \(6,\)"),
    (dict(channel_groups=[0, 1, 1, 1, 2, 2, 3]), "channel_groups: every group must index modality_names"),
    (dict(channel_groups=[0, 1, 1, 1, 2, 2, -1]), "channel_groups: every group must index modality_names"),
    (dict(feature_mean=np.zeros(8)), r"feature_mean: expected shape \(7,\), got \(8,\)"),
    (dict(channel_scale=[1.0] * 6 + [0.0]), "channel_scale: expected 7 positive values"),
    (dict(feature_mean=[0.0] * 6 + [np.inf]), "feature_mean, channel_scale: must be finite"),
    (dict(per_patch_channels=(7,)), r"per_patch_channels: \(7,\) must index the 7 channels"),
    (dict(per_patch_channels=(-1,)), r"per_patch_channels: \(-1,\) must index the 7 channels"),
    (dict(min_patch_std=0.0), r"min_patch_std must be > 0 and min_visible in \(0, 1\]"),
    (dict(min_visible=0.0), r"min_patch_std must be > 0 and min_visible in \(0, 1\]"),
    (dict(min_visible=1.5), r"min_patch_std must be > 0 and min_visible in \(0, 1\]"),
])
def test_stats_refuse_each_bad_field_with_its_message(changes, message):
    with pytest.raises(ValueError, match="^" + message):
        _stats(**changes)


def test_stats_accept_the_edges_of_each_range():
    """size 1, min_visible exactly 1, a group index just below len(modality_names), channel C - 1."""
    s = _stats(min_visible=1.0, per_patch_channels=(6,), channel_groups=[0, 1, 1, 1, 2, 2, 2])
    assert s.min_visible == 1.0 and s.per_patch_channels == (6,) and s.n_features == 7


def test_state_carries_its_version_and_refuses_another():
    state = _stats().to_state()
    assert state["version"] == 1
    assert WhiteningStats.from_state({k: v for k, v in state.items() if k != "version"}).kind == "lenz"
    with pytest.raises(ValueError, match=r"^state\['version'\]: expected 1, got 2$"):
        WhiteningStats.from_state(dict(state, version=2))
    with pytest.raises(ValueError, match="got list"):
        WhiteningStats.from_state([1, 2])


def test_state_from_tensors_that_need_grad_and_numpy_scalars():
    """Tensors are detached before numpy sees them; the floors come back as Python floats."""
    torch = pytest.importorskip("torch")
    state = _stats().to_state()
    state["feature_mean"] = torch.zeros(7, requires_grad=True)
    state["channel_scale"] = torch.ones(7, requires_grad=True)
    state["min_patch_std"], state["min_visible"] = np.float64(0.02), np.float32(0.5)
    s = WhiteningStats.from_state(state)
    assert s.feature_mean.dtype == np.float32 and np.all(s.channel_scale == 1)
    assert type(s.min_patch_std) is float and s.min_patch_std == 0.02
    assert type(s.min_visible) is float and s.min_visible == 0.5


def test_wang_state_round_trip_with_no_per_patch_channel():
    rng = np.random.default_rng(20)
    P, M = _random_batch(rng, 6, "wang", size=2)
    s = fit_whitening(P, M, kind="wang")
    t = WhiteningStats.from_state(json.loads(json.dumps(s.to_state())))
    assert t.per_patch_channels == () and t.kind == "wang"
    np.testing.assert_array_equal(t.feature_mean, s.feature_mean)


def test_shape_and_dtype_checks_say_what_they_got():
    rng = np.random.default_rng(21)
    P, M = _random_batch(rng, 3)
    stats = fit_whitening(P, M)
    for bad in (P[:, :, :, :3], P[0]):
        with pytest.raises(ValueError, match=r"^patches: expected an \(N, C, S, S\) batch, got shape"):
            whiten(bad, np.ones(bad.shape, bool), stats)
    with pytest.raises(ValueError, match=r"^patches: expected an \(N, C, S, S\) batch"):
        whiten(P[:, :0], M[:, :0], stats)
    with pytest.raises(ValueError, match="^patches: expected a numeric array, got dtype <U"):
        whiten(P.astype(str), M, stats)
    with pytest.raises(ValueError, match="^patches: the statistics are for 7 channels, the patches have 6$"):
        whiten(P[:, :6], M[:, :6], stats)
    with pytest.raises(ValueError, match=r"^patches: the statistics are for 4 x 4 patches, got 3 x 3$"):
        whiten(P[:, :, :3, :3], M[:, :, :3, :3], stats)
    with pytest.raises(ValueError, match=r"^patches: a valid \(unmasked\) entry is NaN or inf$"):
        whiten(np.full(P.shape, np.inf, np.float32), M | True, stats)
    with pytest.raises(ValueError, match="^stats: expected WhiteningStats .*, got dict$"):
        whiten(P, M, stats.to_state())
    # integer patches are numeric: accepted, and whitened as their float values
    Pi = np.round(P * 10).astype(np.int16)
    np.testing.assert_array_equal(whiten(Pi, M, stats)[0], whiten(Pi.astype(np.float32), M, stats)[0])


def test_one_channel_and_one_pixel_patches_pass_the_shape_check():
    from course_lib.lenz import whitening

    p, m = whitening._check_shapes(np.zeros((2, 1, 1, 1)), np.ones((2, 1, 1, 1), bool))
    assert p.shape == (2, 1, 1, 1) and m.dtype == bool


def test_fit_on_one_patch_of_one_pixel_keeps_the_floors_it_was_given():
    P = np.arange(7, dtype=np.float32).reshape(1, 7, 1, 1)
    s = fit_whitening(P, np.ones(P.shape, bool), min_depth_std_m=0.02, min_visible=0.5, per_patch_channels=[0])
    assert s.size == 1 and s.n_fit == 1 and s.min_patch_std == 0.02 and s.min_visible == 0.5
    assert s.per_patch_channels == (0,)
    np.testing.assert_array_equal(s.feature_mean, [0, 1, 2, 3, 4, 5, 6])  # depth: one valid entry -> 0
    np.testing.assert_array_equal(feature_groups("lenz", 1), LENZ_GROUPS)


@pytest.mark.parametrize("kwargs, message", [
    (dict(per_patch_channels="depth"), "^per_patch_channels: expected channel indices or 'auto', got 'depth'$"),
    (dict(per_patch_channels=["a"]), r"^per_patch_channels: expected channel indices, got \['a'\]$"),
    (dict(per_patch_channels=[7]), r"^per_patch_channels: \(7,\) must index the 7 channels$"),
    (dict(per_patch_channels=[-1]), r"^per_patch_channels: \(-1,\) must index the 7 channels$"),
    (dict(min_visible=0), "^min_visible: expected a fraction in \\(0, 1\\], got 0$"),
    (dict(min_visible=1.01), "^min_visible: expected a fraction in \\(0, 1\\], got 1.01$"),
])
def test_fit_refuses_bad_options_with_their_message(kwargs, message):
    rng = np.random.default_rng(22)
    P, M = _random_batch(rng, 3)
    with pytest.raises(ValueError, match=message):
        fit_whitening(P, M, **kwargs)


def test_fit_refuses_an_empty_batch_and_accepts_min_visible_one():
    P = np.zeros((0, 7, 2, 2), np.float32)
    with pytest.raises(ValueError, match="^patches: need at least one training patch$"):
        fit_whitening(P, np.ones(P.shape, bool))
    rng = np.random.default_rng(23)
    P, M = _random_batch(rng, 3)
    assert fit_whitening(P, M, min_visible=1).min_visible == 1.0


@pytest.mark.parametrize("kind", ["lenz", "wang"])
def test_means_count_only_valid_entries_and_unseen_ones_are_zero(kind):
    """Masked entries hold 1e6: a feature seen once has that one value as its mean (Lenz), a channel
    seen once its value (Wang); a feature or channel never valid has mean 0 and scale 1, without a
    division warning (RuntimeWarnings are errors in course_lib)."""
    c = len(channel_layout(kind)[0])
    P = np.full((3, c, 2, 2), 1e6, np.float32)
    M = np.zeros(P.shape, bool)
    P[:, 1], M[:, 1] = 2.0, True  # channel 1 valid everywhere, value 2
    P[0, 2, 0, 0], M[0, 2, 0, 0] = 5.0, True  # channel 2: one valid entry, in one patch
    s = fit_whitening(P, M, kind=kind, per_patch_channels=())
    mean = s.feature_mean.reshape(c, 4)
    np.testing.assert_array_equal(mean[1], 2.0)
    if kind == "lenz":
        np.testing.assert_array_equal(mean[2], [5.0, 0.0, 0.0, 0.0])
    else:
        np.testing.assert_array_equal(mean[2], 5.0)
    np.testing.assert_array_equal(mean[3:], 0.0)  # never valid
    np.testing.assert_array_equal(s.channel_scale[3:], 1.0)
    X, V = whiten(P, M, s)
    assert np.all(X[~V] == 0) and np.all(np.isfinite(X))


def test_depth_normalisation_of_a_patch_with_one_or_no_valid_depth():
    """One valid depth entry: its deviation from its own mean is 0; no valid entry: all zero, no warning."""
    rng = np.random.default_rng(24)
    P, _ = _random_batch(rng, 4)
    M = np.ones(P.shape, bool)
    M[0, 0] = False
    M[0, 0, 1, 1] = True          # patch 0: one valid depth entry
    M[1, 0] = False               # patch 1: none
    from course_lib.lenz.whitening import patch_depth_normalise

    x = np.where(M, P, 0).reshape(4, 7, 16).astype(np.float32)
    patch_depth_normalise(x, M.reshape(4, 7, 16), [0], 0.01)
    np.testing.assert_array_equal(x[0, 0], 0.0)
    np.testing.assert_array_equal(x[1, 0], 0.0)
    # a patch with many valid depths (std about 0.04 m, above the 10 mm floor) comes out with mean 0 and std 1
    assert abs(float(x[2, 0].mean())) < 1e-5 and abs(float(x[2, 0].std()) - 1.0) < 1e-4


def test_feature_groups_of_one_pixel_patches():
    np.testing.assert_array_equal(feature_groups("wang", 1), channel_layout("wang")[1])
    with pytest.raises(ValueError, match="^size: expected a positive patch side, got 0$"):
        feature_groups("wang", 0)
