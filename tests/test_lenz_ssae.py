"""Tests for course_lib.lenz.ssae: the sparse autoencoder, its penalties, the stack and the scorer.

All data are synthetic arrays that follow the patch contract (X (N, D) float32,
V (N, D) bool, groups (D,) int64, channel-major (C, size, size) layout).
"""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.lenz.filters import filter_grid, first_layer_filters, modality_usage
from course_lib.lenz.scorer import GraspScorer, fine_tune, scorer_from_state, scorer_state
from course_lib.lenz.ssae import (
    SIZES,
    STRUCTURED_WEIGHT,
    SparseAutoencoder,
    pretrain_stack,
    smoothed_l1,
    soft_max,
    structured_penalty,
)

FEW = settings(max_examples=15, deadline=None)

# Lenz's form on planted data (D = 96): the penalty is scaled by 1/D like every term, so the default
# (chosen for D = 4032 patches) is about 10x stronger here; tests about other things use this weight
PLANTED_WEIGHT = 0.03


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def planted(n=600, size=4, channels=(0, 0, 1, 1, 2, 2), per_modality=4, seed=0):
    """Patches made of sources that each live in one modality.

    Each of the ``per_modality`` sources of a modality is a random pattern over
    that modality's inputs only; an example switches each source on with
    probability 0.2 at a positive random amplitude, adds a little noise, and
    the features are standardised (as the whitening would).  Units that
    specialise to one modality can reconstruct such data well.
    Returns X (n, D) float32 and groups (D,) int64, D = len(channels) * size^2.
    """
    rng = np.random.default_rng(seed)
    groups = np.repeat(np.asarray(channels, dtype=np.int64), size * size)
    d = groups.size
    patterns = []
    for r in np.unique(groups):
        for _ in range(per_modality):
            a = rng.normal(size=d) * (groups == r)
            patterns.append(a / np.linalg.norm(a))
    patterns = np.array(patterns)
    k = len(patterns)
    z = np.abs(rng.normal(size=(n, k))) * (rng.random((n, k)) < 0.2)
    x = z @ patterns * math.sqrt(d / (0.2 * k)) + 0.1 * rng.normal(size=(n, d))
    x = (x - x.mean(0)) / x.std(0)
    return x.astype(np.float32), groups


# --------------------------------------------------------------------------
# the penalties
# --------------------------------------------------------------------------


def test_smoothed_l1_by_hand():
    """sqrt(x^2 + eps) summed, with eps = 0.64: sqrt(0.64) + 2 sqrt(0.36 + 0.64) = 0.8 + 1 + 1 = 2.8."""
    x = torch.tensor([0.0, 0.6, -0.6])
    assert float(smoothed_l1(x, eps=0.64)) == pytest.approx(2.8, abs=1e-6)


def test_sparsity_term_by_hand():
    """With W = 0 and b = 0 every unit outputs h = sigmoid(0) = 0.5; with eps = 0.75,
    sqrt(0.25 + 0.75) = 1 per unit, so the term is (sparsity / D) * H = (3 / 4) * 2 = 1.5."""
    ae = SparseAutoencoder(4, 2, sparsity=3.0, eps=0.75, seed=0)
    with torch.no_grad():
        ae.weight_param.zero_()
    with torch.no_grad():
        terms = ae.loss_terms(torch.randn(5, 4, generator=torch.Generator().manual_seed(0)))
        assert float(terms["sparsity"]) == pytest.approx(1.5, abs=1e-6)
        ae.sparsity = 6.0
        assert float(ae.loss_terms(torch.zeros(5, 4))["sparsity"]) == pytest.approx(3.0, abs=1e-6)


@FEW
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=40), st.floats(1.0, 1e4))
def test_soft_max_within_its_bound(values, sharpness):
    """max(v) <= logsumexp(a v) / a <= max(v) + log(n) / a."""
    v = torch.tensor(values, dtype=torch.float64)
    m = float(soft_max(v, sharpness))
    top = max(values)
    assert top - 1e-9 <= m <= top + math.log(len(values)) / sharpness + 1e-9


def test_weighted_l1_spread_unit_pays_more_than_concentrated_unit():
    """GraspLab's own form (penalty='weighted_l1'). Two units with the same weights (six entries
    of 0.1, L1 mass 0.6): unit A puts two in each of 3 modalities, unit B all six in modality 0.
    With eps = 0 and a sharp max (error <= log(8) / 1e5), each modality costs
    s_r * 0.1 with s_r = 1 (modality_weights), so A pays 0.3 and B pays 0.1."""
    groups = torch.tensor([0] * 8 + [1] * 8 + [2] * 8)
    a = torch.zeros(24)
    a[[0, 1, 8, 9, 16, 17]] = 0.1
    b = torch.zeros(24)
    b[:6] = 0.1
    assert float(a.abs().sum()) == pytest.approx(float(b.abs().sum()))
    kw = dict(sharpness=1e5, eps=0.0, modality_weights=[1.0, 1.0, 1.0], penalty="weighted_l1")
    pa = float(structured_penalty(a[None], groups, **kw))
    pb = float(structured_penalty(b[None], groups, **kw))
    bound = 3 * math.log(8) / 1e5
    assert 0.3 <= pa <= 0.3 + bound
    assert 0.1 <= pb <= 0.1 + bound
    # the default s_r is the modality's size (8 here): the same ratio
    pa8 = float(structured_penalty(a[None], groups, sharpness=1e5, eps=0.0, penalty="weighted_l1"))
    pb8 = float(structured_penalty(b[None], groups, sharpness=1e5, eps=0.0, penalty="weighted_l1"))
    assert pa8 == pytest.approx(8 * pa) and pb8 == pytest.approx(8 * pb)


@FEW
@given(st.integers(0, 10_000))
def test_weighted_l1_gradient_is_one_push_per_modality(seed):
    """The gradient of s_r * softmax_k g(W_jk) over modality r is s_r * softmax weights * g'(W):
    its absolute values sum to about s_r (1 here) per unit and modality, however many
    inputs the modality has, and the largest weight gets the most of it."""
    rng = np.random.default_rng(seed)
    groups = torch.from_numpy(np.repeat([0, 1, 2], [3, 10, 30]))
    w = rng.uniform(0.05, 0.5, size=(4, 43)) * rng.choice([-1, 1], size=(4, 43))
    w = torch.tensor(w, requires_grad=True)
    structured_penalty(w, groups, sharpness=200.0, eps=1e-12, modality_weights=[1.0, 1.0, 1.0],
                       penalty="weighted_l1").backward()
    for r in range(3):
        g = w.grad[:, groups == r].abs()
        assert torch.allclose(g.sum(1), torch.ones(4, dtype=torch.float64), atol=1e-6)
        top = w.detach()[:, groups == r].abs().argmax(1)
        assert torch.equal(g.argmax(1), top)


def test_lenz_penalty_by_hand():
    """Lenz 2015's multimodal group regularisation, sum_j sum_r log(1 + lambda max_{i in r} W_ij^2),
    on W with modalities {0, 1}, {2, 3}, {4}, lambda = 1, eps = 0 and a sharp max (alpha = 1e6):

        unit 0: [0.5, -1.0 | 0, 0 | 2.0]  -> log(1 + 1) + log(1 + 0) + log(1 + 4) = log 10 = 2.302585
        unit 1: [0, 0 | 3.0, 0 | 0]       -> 0 + log(1 + 9) + 0                    = log 10 = 2.302585
        total 2 log 10 = 4.605170;  with lambda = 4: unit 0 = log(5) + log(17) = 4.442651.

    (Today's code charged n_r max|W| = 2 * 1 + 0 + 1 * 2 = 4 for unit 0.)"""
    g = torch.tensor([0, 0, 1, 1, 2])
    W = torch.tensor([[0.5, -1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 3.0, 0.0, 0.0]], dtype=torch.float64)
    kw = dict(sharpness=1e6, eps=0.0)
    assert float(structured_penalty(W, g, l0_scale=1.0, **kw)) == pytest.approx(2 * math.log(10), rel=1e-5)
    assert float(structured_penalty(W[:1], g, l0_scale=4.0, **kw)) == pytest.approx(math.log(5) + math.log(17), rel=1e-5)
    assert float(structured_penalty(W[:1], g, l0_scale=1.0, penalty="lenz", **kw)) == pytest.approx(math.log(10),
                                                                                                    rel=1e-5)
    # an unused modality costs exactly nothing, also with the default smoothing (eps, soft max)
    assert float(structured_penalty(torch.zeros(3, 5), g, sharpness=2000.0)) == pytest.approx(0.0, abs=1e-9)


@FEW
@given(st.integers(1, 60), st.floats(0.05, 2.0))
def test_lenz_penalty_does_not_scale_with_modality_size(n_r, a):
    """One weight a in a modality of n_r inputs costs log(1 + lambda a^2) whatever n_r is (no weighting
    by modality size; today's form charged n_r * a). The sharp soft max with the zero-row value
    subtracted differs from the true max by at most log(n_r) / alpha."""
    g = torch.tensor([0] * n_r + [1] * 5)
    w = torch.zeros(1, n_r + 5, dtype=torch.float64)
    w[0, 0] = a
    got = float(structured_penalty(w, g, sharpness=1e7, eps=0.0, l0_scale=1.0))
    assert got == pytest.approx(math.log1p(a * a), rel=1e-4, abs=1e-6)
    big = torch.zeros(1, 10 * n_r + 5, dtype=torch.float64)
    big[0, 0] = a
    got_big = float(structured_penalty(big, torch.tensor([0] * (10 * n_r) + [1] * 5), sharpness=1e7, eps=0.0,
                                       l0_scale=1.0))
    assert got_big == pytest.approx(got, rel=1e-4, abs=1e-6)


def test_lenz_penalty_pushes_a_units_weaker_modality_to_zero():
    """A unit with a strong depth weight (1.0) and a weak colour weight (0.2), modalities of equal
    size, lambda = 100. The gradient of log(1 + lambda m^2) is 2 lambda m / (1 + lambda m^2):
    2 * 100 * 0.2 / (1 + 4) = 8.0 for the weak weight and 2 * 100 * 1 / 101 = 1.980 for the strong
    one, so the weak modality gets the bigger push (an L1, like the weighted_l1 form, pushes both by
    the same n_r). 50 plain gradient steps on the penalty alone (step 0.002) take the weak weight
    to ~0 while the strong one keeps most of its size (it loses about 0.004 a step)."""
    g = torch.tensor([0, 0, 1, 1])
    w = torch.tensor([[1.0, 0.0, 0.2, 0.0]], dtype=torch.float64, requires_grad=True)
    kw = dict(sharpness=1e5, eps=1e-12, l0_scale=100.0)
    structured_penalty(w, g, **kw).backward()
    assert float(w.grad[0, 2]) == pytest.approx(8.0, rel=1e-3)
    assert float(w.grad[0, 0]) == pytest.approx(200 / 101, rel=1e-3)
    for _ in range(50):
        w.grad = None
        structured_penalty(w, g, **kw).backward()
        with torch.no_grad():
            w -= 0.002 * w.grad
    weak, strong = abs(float(w.detach()[0, 2])), float(w.detach()[0, 0])
    assert weak < 0.01 and strong > 0.7


def test_structured_penalty_bad_arguments():
    g = torch.tensor([0, 0, 1])
    with pytest.raises(ValueError, match="^penalty: "):
        structured_penalty(torch.zeros(1, 3), g, 10.0, penalty="l1")
    with pytest.raises(ValueError, match="^modality_weights: "):
        structured_penalty(torch.zeros(1, 3), g, 10.0, modality_weights=[1, 1])  # Lenz's form has none
    with pytest.raises(ValueError, match="^penalty: "):
        SparseAutoencoder(3, 2, groups=[0, 0, 1], penalty="eq9")
    with pytest.raises(ValueError, match="^l0_scale: "):
        SparseAutoencoder(3, 2, groups=[0, 0, 1], l0_scale=0.0)


def test_layer_defaults_to_lenz_form_and_its_weight():
    ae = SparseAutoencoder(3, 2, groups=[0, 0, 1])
    assert ae.penalty == "lenz" and ae.structured_weight == STRUCTURED_WEIGHT["lenz"]
    old = SparseAutoencoder(3, 2, groups=[0, 0, 1], penalty="weighted_l1")
    assert old.structured_weight == STRUCTURED_WEIGHT["weighted_l1"] == 0.01
    w = torch.tensor([[0.3, 0.0, 0.1], [0.0, 0.0, 0.0]])
    with torch.no_grad():
        ae.weight_param.copy_(w)
        want = ae.structured_weight / 3 * float(structured_penalty(w, torch.tensor([0, 0, 1]), ae.sharpness, ae.eps))
        assert float(ae.weight_terms()["structured"]) == pytest.approx(want, rel=1e-6)


# --------------------------------------------------------------------------
# one layer
# --------------------------------------------------------------------------


def test_layer1_weights_are_tied_and_layer2_has_a_decoder_bias():
    x, groups = planted(n=64)
    stack = pretrain_stack(x, None, groups, sizes=(6, 4), epochs=1, progress=False)
    ae1, ae2 = stack
    p1 = dict(ae1.named_parameters())
    assert sorted(p1) == ["bias", "weight_param"]
    assert p1["weight_param"].shape == (6, x.shape[1])
    h = torch.rand(3, 6, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert torch.equal(ae1.decode(h), h @ ae1.weight_param)  # decoder = W^T (x_hat = h W)
        ae1.weight_param.add_(1.0)  # one parameter: the encoder sees the change too
        assert torch.equal(ae1.encode(torch.ones(1, x.shape[1])),
                           torch.sigmoid(torch.ones(1, x.shape[1]) @ ae1.weight_param.T + ae1.bias))
    assert ae1.sparsity == 3.0 and ae2.sparsity == 0.3  # the defaults: sparsity, upper_sparsity
    p2 = dict(ae2.named_parameters())
    assert sorted(p2) == ["bias", "decoder_bias", "weight_param"]
    assert p2["decoder_bias"].shape == (6,)
    h2 = torch.rand(3, 4, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        assert torch.equal(ae2.decode(h2), torch.sigmoid(h2 @ ae2.weight_param + ae2.decoder_bias))


@FEW
@given(st.integers(0, 10_000))
def test_masked_inputs_do_not_change_loss_or_gradient(seed):
    """Changing X where V is False leaves every loss term and every gradient unchanged."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(20, 24)).astype(np.float32)
    v = rng.random((20, 24)) < 0.6
    v[0] = False  # an example with nothing visible counts zero, without NaN
    x2 = np.where(v, x, rng.normal(scale=100.0, size=x.shape)).astype(np.float32)
    ae = SparseAutoencoder(24, 5, groups=np.repeat([0, 1], 12), seed=seed)
    grads = []
    for xi in (x, x2):
        ae.zero_grad()
        terms = ae.loss_terms(torch.from_numpy(xi), torch.from_numpy(v))
        terms["loss"].backward()
        grads.append(({k: float(t.detach()) for k, t in terms.items()}, [p.grad.clone() for p in ae.parameters()]))
    assert grads[0][0] == grads[1][0]
    assert all(torch.equal(a, b) for a, b in zip(grads[0][1], grads[1][1]))
    assert math.isfinite(grads[0][0]["loss"])


def test_all_visible_mask_equals_no_mask():
    x = torch.randn(10, 8, generator=torch.Generator().manual_seed(3))
    ae = SparseAutoencoder(8, 3, seed=1)
    with torch.no_grad():
        a = ae.loss_terms(x, torch.ones(10, 8, dtype=torch.bool))["recon"]
        b = ae.loss_terms(x)["recon"]
    assert float(a) == pytest.approx(float(b), rel=1e-6)


def test_masked_error_is_mean_over_visible_inputs_by_hand():
    """W = 0, no decoder bias: x_hat = 0, so each example's error is the mean of x^2 over
    its visible inputs: row 0 sees [1, 2] -> (1 + 4) / 2 = 2.5; row 1 sees [3] -> 9.
    recon = (2.5 + 9) / 2 = 5.75."""
    ae = SparseAutoencoder(3, 2, seed=0)
    with torch.no_grad():
        ae.weight_param.zero_()
    x = torch.tensor([[1.0, 2.0, 50.0], [3.0, -7.0, 8.0]])
    v = torch.tensor([[True, True, False], [True, False, False]])
    with torch.no_grad():
        assert float(ae.loss_terms(x, v)["recon"]) == pytest.approx(5.75)


def test_pretraining_decreases_reconstruction_error():
    x, groups = planted(n=400)
    v = np.random.default_rng(0).random(x.shape) < 0.9
    ae = pretrain_stack(x, v, groups, sizes=(12,), epochs=15, structured_weight=PLANTED_WEIGHT, progress=False)[0]
    recon = ae.history.terms["recon"]
    assert len(recon) == 15
    assert recon[-1] < 0.8 * recon[0]
    fresh = SparseAutoencoder(x.shape[1], 12, groups=groups, seed=123)
    xt, vt = torch.from_numpy(x), torch.from_numpy(v)
    with torch.no_grad():
        assert float(ae.loss_terms(xt, vt)["recon"]) < 0.8 * float(fresh.loss_terms(xt, vt)["recon"])


def test_structured_penalty_makes_units_use_fewer_modalities():
    """Planted data whose sources each live in one modality, L-BFGS as Lenz: with the
    structured penalty each unit's weights concentrate in fewer modalities (a modality
    counts when its largest weight is >= 30% of the unit's largest).  Seeded; with Lenz's form
    at 0.3 seed 0 gave 1.67 modalities per unit against 2.58 without; with GraspLab's
    weighted_l1 at 0.06, 0.6 to 1.2 fewer over seeds 0-4. We ask for 0.3 fewer."""
    x, groups = planted(n=600, seed=0)
    used = {}
    for structured, kw in ((True, dict(structured_weight=0.3)),
                           ("weighted_l1", dict(penalty="weighted_l1", structured_weight=0.06)), (False, {})):
        ae = pretrain_stack(x, None, groups, sizes=(12,), epochs=8, optimizer="lbfgs",
                            structured=bool(structured), progress=False, **kw)[0]
        used[structured] = modality_usage(ae, 0.3).sum(1).mean()
    assert used[True] <= used[False] - 0.3
    assert used["weighted_l1"] <= used[False] - 0.3


def test_structured_false_drops_the_term():
    x, groups = planted(n=32)
    on = SparseAutoencoder(x.shape[1], 4, groups=groups, seed=0)
    off = SparseAutoencoder(x.shape[1], 4, groups=groups, structured=False, seed=0)
    xt = torch.from_numpy(x)
    with torch.no_grad():
        assert float(on.loss_terms(xt)["structured"]) > 0
        assert float(off.loss_terms(xt)["structured"]) == 0
        assert float(on.loss_terms(xt)["recon"]) == float(off.loss_terms(xt)["recon"])


def wang_layout(size=3):
    """Wang's 9 channels, channel-major: R G B (modality 0), X Y Z (1), Nx Ny Nz (2)."""
    return np.repeat(np.array([0, 0, 0, 1, 1, 1, 2, 2, 2]), size * size)


def test_wang_shared_filter_gives_the_same_response_on_colour_and_depth():
    """Wang's sharing: a shared unit's X, Y, Z weights are its R, G, B weights, channel for channel, so
    one patch content put in the colour block (depth and normals 0) or in the depth block (colour and
    normals 0) gives the same activation. A free unit (the second half) sees them differently, and
    the normal block of a shared unit is its own. On today's code share_filters tied R = G = B instead."""
    groups = wang_layout(3)
    ae = SparseAutoencoder(81, 6, groups=groups, share_filters=True, seed=0)
    assert ae.n_shared == 3  # ceil(6 / 2)
    content = torch.randn(4, 27, generator=torch.Generator().manual_seed(1))  # 4 patches of 3 channels x 3 x 3
    in_colour, in_depth = torch.zeros(4, 81), torch.zeros(4, 81)
    in_colour[:, :27] = content
    in_depth[:, 27:54] = content
    with torch.no_grad():
        h_c, h_d = ae.encode(in_colour), ae.encode(in_depth)
    assert torch.allclose(h_c[:, :3], h_d[:, :3], atol=1e-6, rtol=0)  # the same up to summation order
    assert not torch.allclose(h_c[:, 3:], h_d[:, 3:])
    w = ae.weight.detach().reshape(6, 9, 3, 3)
    for c in range(3):  # R = X, G = Y, B = Z per shared unit; R != G (colour is kept)
        assert torch.equal(w[:3, c], w[:3, 3 + c])
    assert not torch.equal(w[:3, 0], w[:3, 1])
    assert not torch.equal(w[:3, 6], w[:3, 0])  # normals: free
    # the gradient reaches the one shared parameter from both modalities; the unused block stays 0
    x = torch.randn(16, 81, generator=torch.Generator().manual_seed(2))
    ae.loss_terms(x)["loss"].backward()
    grad = ae.weight_param.grad
    assert torch.count_nonzero(grad[:3, 27:54]) == 0 and torch.count_nonzero(ae.weight_param.detach()[:3, 27:54]) == 0
    assert torch.count_nonzero(grad[:3, :27]) == 27 * 3


def test_wang_sharing_survives_pretraining_and_a_checkpoint():
    x = np.random.default_rng(0).normal(size=(64, 81)).astype(np.float32)
    stack = pretrain_stack(x, None, wang_layout(3), sizes=(5, 3), epochs=2, share_filters=True, n_shared=2,
                           patch_size=3, modality_names=["RGB", "depth XYZ", "normals"], progress=False)
    w = stack[0].weight.detach()
    assert torch.equal(w[:2, :27], w[:2, 27:54]) and not torch.equal(w[2:, :27], w[2:, 27:54])
    filters = first_layer_filters(stack[0])
    assert np.array_equal(filters["RGB"][:2], filters["depth XYZ"][:2])
    back = scorer_from_state(scorer_state(GraspScorer(stack)))
    assert back.layers[0].n_shared == 2 and back.layers[0].shared_modalities == (0, 1)
    assert np.array_equal(back.score(x), GraspScorer(stack).score(x))


def test_share_filters_bad_layouts():
    with pytest.raises(ValueError, match="^share_filters: needs groups"):
        SparseAutoencoder(18, 2, share_filters=True)
    with pytest.raises(ValueError, match="^shared_modalities: modality 0 has 9 inputs and modality 1 27"):
        SparseAutoencoder(63, 2, groups=np.repeat([0, 1, 1, 1, 2, 2, 2], 9), share_filters=True)  # Lenz's layout
    with pytest.raises(ValueError, match="^shared_modalities: expected two different"):
        SparseAutoencoder(81, 2, groups=wang_layout(3), share_filters=True, shared_modalities=(0, 3))
    with pytest.raises(ValueError, match="^n_shared: "):
        SparseAutoencoder(81, 2, groups=wang_layout(3), share_filters=True, n_shared=3)


def test_old_checkpoint_configs_load_with_their_penalty():
    """A layer config written before issue 10 has no 'penalty': it was trained with GraspLab's
    n_r max|W| form, and loads as penalty='weighted_l1'; its share_filters=True meant the old R = G = B
    tying, which is gone: a clear error."""
    scorer = GraspScorer([SparseAutoencoder(6, 2, groups=[0, 0, 1, 1, 2, 2], penalty="weighted_l1", seed=0)])
    state = scorer_state(scorer)
    for key in ("penalty", "l0_scale", "n_shared", "shared_modalities"):
        del state["layers"][0][key]
    back = scorer_from_state(state)
    assert back.layers[0].penalty == "weighted_l1" and back.layers[0].structured_weight == 0.01
    state["layers"][0]["share_filters"] = True
    with pytest.raises(ValueError, match="layers\\[0\\]: .*old within-modality filter tying"):
        scorer_from_state(state)


# --------------------------------------------------------------------------
# determinism
# --------------------------------------------------------------------------


def test_same_seed_same_weights_different_seed_different():
    x, groups = planted(n=128)
    before = torch.get_rng_state()
    a = pretrain_stack(x, None, groups, sizes=(6, 4), epochs=3, seed=7, progress=False)
    b = pretrain_stack(x, None, groups, sizes=(6, 4), epochs=3, seed=7, progress=False)
    c = pretrain_stack(x, None, groups, sizes=(6, 4), epochs=3, seed=8, progress=False)
    assert torch.equal(torch.get_rng_state(), before)  # the global generator is untouched
    for la, lb, lc in zip(a, b, c):
        assert torch.equal(la.weight, lb.weight) and torch.equal(la.bias, lb.bias)
        assert not torch.equal(la.weight, lc.weight)


# --------------------------------------------------------------------------
# the scorer
# --------------------------------------------------------------------------


def test_fine_tune_separates_a_planted_linear_problem():
    x, groups = planted(n=600)
    w = np.random.default_rng(5).normal(size=x.shape[1])
    y = (x @ w > 0).astype(np.int64)
    stack = pretrain_stack(x, None, groups, sizes=(12, 8), epochs=3, structured_weight=PLANTED_WEIGHT, progress=False)
    scorer = GraspScorer(stack)
    assert np.allclose(scorer.score(x), 0.5)  # the logistic unit starts at zero
    hist = fine_tune(scorer, x, y, epochs=50, lr=1e-2, batch_size=200, progress=False,
                     val=(x[:100], y[:100]))
    p = scorer.score(x)
    assert p.shape == (600,) and p.dtype == np.float64
    assert ((p > 0) & (p < 1)).all()
    assert ((p > 0.5) == y).mean() > 0.95
    assert len(hist.loss) == 50 and len(hist.val["accuracy"]) == 50
    assert hist.loss[-1] < hist.loss[0]
    # fine-tuning changed the scorer's copy, not the stack
    assert not torch.equal(scorer.layers[0].weight, stack[0].weight)


def test_label_smoothing_keeps_the_outputs_off_0_and_1():
    """With targets y * (1 - e) + e / 2 the loss is lowest at p = e / 2 and 1 - e / 2: on a separable
    problem the plain labels drive the outputs further out than smoothed ones, which stay inside
    about [0.05, 0.95] for e = 0.2; both still separate the classes."""
    x, groups = planted(n=400)
    y = (x[:, 0] > 0).astype(np.int64)
    stack = pretrain_stack(x, None, groups, sizes=(8,), epochs=2, structured_weight=PLANTED_WEIGHT, progress=False)
    plain, smooth = GraspScorer(stack), GraspScorer(stack)
    fine_tune(plain, x, y, epochs=60, lr=1e-2, seed=1, progress=False)
    fine_tune(smooth, x, y, epochs=60, lr=1e-2, seed=1, label_smoothing=0.2, progress=False)
    p, q = plain.score(x), smooth.score(x)
    assert ((q > 0.5) == y).mean() > 0.9 and ((p > 0.5) == y).mean() > 0.9
    assert q.max() < 0.97 and q.min() > 0.03
    assert p.max() > q.max() and p.min() < q.min()
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="label_smoothing"):
            fine_tune(GraspScorer(stack), x, y, epochs=1, label_smoothing=bad, progress=False)


def test_fine_tune_is_deterministic():
    x, groups = planted(n=100)
    y = (x[:, 0] > 0).astype(np.float32)
    stack = pretrain_stack(x, None, groups, sizes=(4,), epochs=1, progress=False)
    s1, s2 = GraspScorer(stack), GraspScorer(stack)
    fine_tune(s1, x, y, epochs=2, seed=3, progress=False)
    fine_tune(s2, x, y, epochs=2, seed=3, progress=False)
    assert np.array_equal(s1.score(x), s2.score(x))


def test_scorer_state_round_trip(tmp_path):
    x, groups = planted(n=64)
    stack = pretrain_stack(x, None, groups, sizes=(6, 3), epochs=1, share_filters=True, patch_size=4,
                           modality_names=["colour", "depth", "normals"], progress=False)
    scorer = GraspScorer(stack)
    fine_tune(scorer, x, (x[:, 0] > 0), epochs=1, progress=False)
    path = tmp_path / "scorer.pt"
    torch.save(scorer_state(scorer), path)
    back = scorer_from_state(torch.load(path, weights_only=True))
    assert np.array_equal(back.score(x), scorer.score(x))
    assert back.layers[0].share_filters and back.layers[0].modality_names == ["colour", "depth", "normals"]
    assert back.layers[0].penalty == "lenz" and back.layers[0].n_shared == 3
    assert torch.equal(back.layers[0].groups, scorer.layers[0].groups)
    with pytest.raises(ValueError, match="state"):
        scorer_from_state({"kind": "something else"})


def test_sizes():
    assert SIZES == {"small": (50, 50), "large": (200, 200)}


# --------------------------------------------------------------------------
# what the first layer learned
# --------------------------------------------------------------------------


def test_first_layer_filters_layout():
    """Feature k = c * s^2 + row * s + col of unit j is filters[modality][j, c', row, col],
    c' its rank among the modality's channels."""
    channels = np.array([0, 1, 1, 1, 2])
    groups = np.repeat(channels, 16)
    ae = SparseAutoencoder(80, 3, groups=groups, seed=0)
    f = first_layer_filters(GraspScorer([ae]), 4)
    assert list(f) == [0, 1, 2]
    assert f[0].shape == (3, 1, 4, 4) and f[1].shape == (3, 3, 4, 4) and f[2].shape == (3, 1, 4, 4)
    w = ae.weight.detach().numpy()
    assert f[1][2, 1, 3, 0] == w[2, 2 * 16 + 3 * 4 + 0]
    assert f[2][0, 0, 1, 2] == w[0, 4 * 16 + 1 * 4 + 2]
    with pytest.raises(ValueError, match="size"):
        first_layer_filters(ae, 3)


def test_filter_grid():
    """Two 2x2 colour filters, zoom 1, pad 1, ncols 2: (1 + 2 + 1) x (1 + 2 + 1 + 2 + 1) pixels.
    A filter's largest magnitude maps to 255 (positive) or 1 (negative), zero to 128; padding is white."""
    f = np.zeros((2, 3, 2, 2))
    f[0, 0, 0, 0] = 2.0
    f[1, 2, 1, 1] = -0.5
    img = filter_grid(f, ncols=2, pad=1, zoom=1)
    assert img.shape == (4, 7, 3) and img.dtype == np.uint8
    assert tuple(img[1, 1]) == (255, 128, 128)
    assert tuple(img[2, 5]) == (128, 128, 1)
    assert tuple(img[0, 0]) == (255, 255, 255)
    grey = filter_grid(np.zeros((3, 2, 2, 2)), pad=0, zoom=2)  # 2 channels side by side, 2 per row
    assert grey.shape == (2 * 4, 2 * 8, 3)


def test_modality_usage_by_hand():
    """Unit 0: maxima 1.0 / 0.2 / 0.5 per modality -> with threshold 0.3 it uses 0 and 2."""
    ae = SparseAutoencoder(6, 2, groups=[0, 0, 1, 1, 2, 2], seed=0)
    with torch.no_grad():
        ae.weight_param.copy_(torch.tensor([[1.0, -0.1, 0.2, 0.0, 0.0, -0.5],
                                            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]))
    u = modality_usage(ae, 0.3)
    assert u.tolist() == [[True, False, True], [False, False, False]]


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


def test_bad_inputs_name_the_argument():
    x, groups = planted(n=16)
    with pytest.raises(ValueError, match="V: expected shape"):
        pretrain_stack(x, np.ones((16, 3), bool), groups, sizes=(2,), epochs=1, progress=False)
    with pytest.raises(ValueError, match="V: expected a bool"):
        pretrain_stack(x, np.ones(x.shape), groups, sizes=(2,), epochs=1, progress=False)
    with pytest.raises(ValueError, match="groups"):
        pretrain_stack(x, None, groups[:-1], sizes=(2,), epochs=1, progress=False)
    bad = x.copy()
    bad[3, 5] = np.nan
    with pytest.raises(ValueError, match="X: row 3"):
        pretrain_stack(bad, None, groups, sizes=(2,), epochs=1, progress=False)
    scorer = GraspScorer(pretrain_stack(x, None, groups, sizes=(2,), epochs=1, progress=False))
    with pytest.raises(ValueError, match=r"y: labels must be 0 or 1; y\[1\]"):
        fine_tune(scorer, x, np.array([0, 2] + [0] * 14), epochs=1, progress=False)
    with pytest.raises(ValueError, match="y: expected shape"):
        fine_tune(scorer, x, np.zeros(15), epochs=1, progress=False)
    with pytest.raises(ValueError, match="X: expected 96 features"):
        scorer.score(x[:, :10])
    with pytest.raises(ValueError, match="optimizer"):
        pretrain_stack(x, None, groups, sizes=(2,), epochs=1, optimizer="rmsprop", progress=False)


# --------------------------------------------------------------------------
# the training recipe passes the penalty form and Wang's sharing on
# --------------------------------------------------------------------------


def test_recipe_plumbs_penalty_and_wang_sharing_into_the_first_layer():
    """LenzRecipe(penalty=..., share_filters=None) reaches layer 1 of both stacks: Lenz's form by
    default, GraspLab's by name; Wang's channels share colour and depth filters by default, Lenz's
    cannot (their depth and YUV differ in size)."""
    from course_lib.lenz.training import LenzRecipe, pretrain_networks
    from course_lib.lenz.whitening import fit_whitening, whiten

    rng = np.random.default_rng(0)
    for kind, n_ch in (("lenz", 7), ("wang", 9)):
        P = rng.normal(size=(40, n_ch, 4, 4)).astype(np.float32)
        M = np.ones(P.shape, bool)
        stats = fit_whitening(P, M, kind)
        X, V = whiten(P, M, stats)
        for penalty in ("lenz", "weighted_l1"):
            recipe = LenzRecipe(kind=kind, size=4, small_sizes=(4, 2), large_sizes=(4, 2), pretrain_epochs=1,
                                penalty=penalty, progress=False)
            assert recipe.share_filters is (kind == "wang")
            for pretrain in (True, False):
                stacks = pretrain_networks(X, V, stats, LenzRecipe(**{**recipe.__dict__, "pretrain": pretrain}))
                first = stacks["small"][0]
                assert first.penalty == penalty and first.share_filters is (kind == "wang")
                assert first.structured_weight == STRUCTURED_WEIGHT[penalty]
                if kind == "wang":
                    w = first.weight.detach()
                    assert torch.equal(w[:2, :48], w[:2, 48:96])  # RGB block == XYZ block for 2 of 4 units
    recipe = LenzRecipe(kind="lenz", size=4, small_sizes=(4,), large_sizes=(4,), pretrain_epochs=1,
                        structured_weight=0.07, progress=False)
    P = rng.normal(size=(40, 7, 4, 4)).astype(np.float32)
    stats = fit_whitening(P, np.ones(P.shape, bool), "lenz")
    X, V = whiten(P, np.ones(P.shape, bool), stats)
    assert pretrain_networks(X, V, stats, recipe)["large"][0].structured_weight == 0.07
    with pytest.raises(ValueError, match="^share_filters: "):
        LenzRecipe(kind="lenz", share_filters=True)
    with pytest.raises(ValueError, match="^penalty: "):
        LenzRecipe(penalty="eq9")
