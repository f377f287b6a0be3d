"""Lenz's stacked sparse autoencoder and the grasp scorer fine-tuned from it.

Lenz, Lee & Saxena (IJRR 2015) score a candidate grasp rectangle with a small
two-layer network.  The layers are first pre-trained, one at a time and
without labels, as sparse autoencoders on whitened grasp patches; then a
logistic unit is put on top and the whole network is fine-tuned on
graspable / not-graspable labels.  This module is that network:

* :class:`SparseAutoencoder`: one layer.  Sigmoid hidden units
  ``h = sigmoid(x W^T + b)``, tied weights (the decoder is ``W^T``, the same
  parameter), and a reconstruction ``x_hat = h W`` (linear, layer 1: whitened
  inputs are real numbers) or ``sigmoid(h W + c)`` (layer 2: its inputs are
  layer-1 codes in (0, 1)).
* :func:`pretrain_stack`: greedy layer-wise pre-training.
* :class:`GraspScorer` and :func:`fine_tune`: the supervised network.
* :func:`first_layer_filters`, :func:`filter_grid`, :func:`modality_usage`:
  what the first layer learned, per modality.

Inputs follow the patch contract of ``course_lib.lenz.patches`` /
``whitening``: ``X`` (N, D) float32 whitened features, D = C*size*size in
channel-major (C, size, size) order; ``V`` (N, D) bool, False for a masked
(missing) input; ``groups`` (D,) int64, the modality of each feature.

The objective
-------------
Per example, the pre-training loss is Lenz's objective divided by D (and
averaged over the examples), so its numbers read like a per-feature error::

    recon      = sum_i V_i (x_hat_i - x_i)^2 / n_visible        (masked inputs do not count)
    sparsity   = (sparsity / D)        * sum_j g(h_j)            g(u) = sqrt(u^2 + eps), smoothed L1
    weight_l1  = (weight_decay_l1 / D) * sum_jk g(W_jk)
    structured = (structured_weight / D) * sum_j sum_r s_r * softmax_{k in r} g(W_jk)   eq. (9)

With every input visible, ``recon`` is the mean squared error over the D
features, i.e. Lenz's summed error divided by D; a partly masked example is
rescaled to the same weight (its error over the visible inputs, divided by how
many there are).  Dividing the sparsity term by the same D keeps its ratio to
the reconstruction error what it is in Lenz's objective, so ``sparsity=3``
means what his lambda = 3 means (for layer 1; :func:`pretrain_stack` gives
the layers above a smaller ``upper_sparsity``).  The weight terms are per
example: Lenz's coefficient for N training patches is ours times N.  Masked
inputs are set to zero before encoding (the whitening does that too), so
neither the loss nor its gradient depends on the value of a masked input.

The multimodal structured penalty (``structured=True``) is Lenz's eq. (9):
for each hidden unit j and modality r, the largest weight magnitude into that
modality, summed over modalities.  A unit pays once per modality it uses,
however many inputs of that modality it uses, which drives each unit to use
few modalities.  The max is smoothed by log-sum-exp with ``sharpness`` alpha,
``softmax(v) = log(sum exp(alpha v)) / alpha``, which lies between ``max(v)``
and ``max(v) + log(n) / alpha`` for n values (:func:`soft_max`).  Each
modality's max is weighted by s_r, by default n_r, the modality's number of
inputs.  A unit whose weights into modality r all have magnitude a then
pays n_r * a, what the L1 norm would charge, so ``structured_weight`` means
the same for any patch size and compares directly with ``weight_decay_l1``.
But a single weight a into modality r also costs n_r * a, and more weights up
to that size cost nothing more: a unit uses a modality broadly or not at
all, and every extra modality it touches adds a term.
(``modality_weights=[1, 1, 1]`` gives the unweighted sum of eq. (9).)
The defaults (``structured_weight=0.01``, ``sharpness=2000``) were chosen on
planted data whose sources each live in one modality (10,000 patches of
24x24 depth + 3 colour + 3 normal channels, D = 4032, 50 units, 10 Adam
epochs): units used 2 modalities on average instead of 3, for a 10% higher
reconstruction error; 0.1 leaves every unit with one modality but a much
worse reconstruction.

Wang et al. (2016) share one spatial filter between the channels of a
modality: ``share_filters=True`` reparameterises the first-layer weights so
that within each modality every channel of unit j has the same size x size
filter (``W[j, c] == W[j, c']`` when channels c and c' have the same group);
the free parameter is one filter per unit per modality.

>>> import numpy as np
>>> X = np.random.default_rng(0).normal(size=(256, 12)).astype(np.float32)
>>> V = np.ones_like(X, dtype=bool)
>>> groups = np.repeat([0, 1, 2], 4)
>>> stack = pretrain_stack(X, V, groups, sizes=(6, 4), epochs=2, progress=False)
>>> [ae.n_hidden for ae in stack]
[6, 4]
>>> scorer = GraspScorer(stack)
>>> p = scorer.score(X[:3])
>>> p.shape, bool(((p > 0) & (p < 1)).all())
((3,), True)
"""

from __future__ import annotations

import copy
import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from course_lib.train import History, fit

__all__ = [
    "SIZES",
    "smoothed_l1",
    "soft_max",
    "structured_penalty",
    "SparseAutoencoder",
    "pretrain_stack",
    "GraspScorer",
    "fine_tune",
    "scorer_state",
    "scorer_from_state",
    "first_layer_filters",
    "filter_grid",
    "modality_usage",
]

#: Hidden-layer sizes of Lenz's two networks: the small one scores every
#: candidate, the large one re-scores the best few.
SIZES = {"small": (50, 50), "large": (200, 200)}

_STATE_KIND = "GraspScorer"
_STATE_VERSION = 1


# --------------------------------------------------------------------------
# the penalties, as pure functions
# --------------------------------------------------------------------------


def smoothed_l1(x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Lenz's smoothed L1 norm, ``sum(sqrt(x^2 + eps))``: a scalar tensor.

    Differentiable everywhere (L-BFGS needs that), within ``sqrt(eps)`` per
    entry of ``sum(|x|)``.

    >>> float(smoothed_l1(torch.tensor([3.0, -4.0]), eps=0.0))
    7.0
    """
    return torch.sqrt(x * x + eps).sum()


def soft_max(values: torch.Tensor, sharpness: float, dim: int = -1) -> torch.Tensor:
    """Smooth maximum along ``dim`` by log-sum-exp: ``log(sum(exp(a v))) / a``.

    For n values it lies in ``[max(v), max(v) + log(n) / sharpness]`` (the
    upper end when all are equal), and its gradient is the softmax of
    ``sharpness * v``: the largest entries get almost all of it.

    >>> v = torch.tensor([0.0, 1.0])
    >>> float(soft_max(v, 100.0)) - 1.0 < math.log(2) / 100.0
    True
    """
    return torch.logsumexp(values * sharpness, dim=dim) / sharpness


def structured_penalty(
    weight: torch.Tensor,
    groups: torch.Tensor,
    sharpness: float,
    eps: float = 1e-6,
    modality_weights: Sequence[float] | None = None,
) -> torch.Tensor:
    """Lenz's multimodal group penalty, eq. (9), smoothed: a scalar tensor.

    weight: (H, D) first-layer weights (row j = hidden unit j).
    groups: (D,) int64 modality of each input.
    Returns ``sum_j sum_r s_r * soft_max_{k: groups[k] == r} g(W_jk)`` with
    ``g(w) = sqrt(w^2 + eps)`` and ``s_r = modality_weights[i]`` for the i-th
    modality, by default n_r, its number of inputs.  Modalities are the
    distinct values of ``groups``, in increasing order.

    A unit with weights ``a`` on 3 inputs of one modality pays about
    ``s_r a``; the same weights spread over 3 modalities pay about
    ``(s_1 + s_2 + s_3) a``.

    >>> W = torch.tensor([[1.0, 1.0, 0.0, 0.0]])
    >>> g = torch.tensor([0, 0, 1, 1])
    >>> round(float(structured_penalty(W, g, sharpness=1e4, eps=0.0, modality_weights=[1, 1])), 3)
    1.0
    >>> round(float(structured_penalty(W, g, sharpness=1e4, eps=0.0)), 3)  # s_r = 2 inputs each
    2.0
    """
    groups = torch.as_tensor(groups, device=weight.device)
    if groups.shape != weight.shape[1:]:
        raise ValueError(f"groups: expected shape ({weight.shape[1]},) for weight {tuple(weight.shape)}, got {tuple(groups.shape)}")
    modalities = torch.unique(groups).tolist()
    if modality_weights is not None and len(modality_weights) != len(modalities):
        raise ValueError(f"modality_weights: {len(modality_weights)} weights for {len(modalities)} modalities")
    mags = torch.sqrt(weight * weight + eps)
    total = weight.new_zeros(())
    for i, r in enumerate(modalities):
        in_r = groups == r
        s_r = float(in_r.sum()) if modality_weights is None else float(modality_weights[i])
        # eq. (9): each unit pays s_r * max_{k in modality r} |W_jk|, the max as a log-sum-exp soft max
        total = total + s_r * soft_max(mags[:, in_r], sharpness, dim=1).sum()
    return total


# --------------------------------------------------------------------------
# one layer
# --------------------------------------------------------------------------


def _tie_index(groups: np.ndarray, patch_size: int) -> tuple[np.ndarray, int]:
    """Column of the free filter parameter that each of the D inputs reads.

    Channel c of the (C, size, size) layout reads slot ``modality rank of c``:
    every channel of a modality shares one size x size filter.
    """
    d = groups.shape[0]
    s2 = patch_size * patch_size
    if d % s2:
        raise ValueError(f"patch_size: D = {d} is not a whole number of {patch_size}x{patch_size} channels")
    per_channel = groups.reshape(d // s2, s2)
    if not (per_channel == per_channel[:, :1]).all():
        c = int(np.nonzero((per_channel != per_channel[:, :1]).any(axis=1))[0][0])
        raise ValueError(f"groups: channel {c} of the (C, {patch_size}, {patch_size}) layout mixes modalities; "
                         "share_filters needs one modality per channel")
    modalities = np.unique(groups)
    slot = np.searchsorted(modalities, per_channel[:, 0])  # (C,) slot of each channel
    index = (slot[:, None] * s2 + np.arange(s2)[None, :]).reshape(-1)
    return index.astype(np.int64), int(modalities.size * s2)


class SparseAutoencoder(nn.Module):
    """One sparse autoencoder layer with tied weights (see the module docstring).

    n_in: D, the number of inputs; n_hidden: H, the number of sigmoid units.
    decoder: ``'linear'`` (x_hat = h W, for whitened real inputs: layer 1) or
        ``'sigmoid'`` (x_hat = sigmoid(h W + c), for inputs in (0, 1): layer 2).
    decoder_bias: a reconstruction bias ``c`` (D,); default: only for the
        sigmoid decoder (whitened inputs have mean zero).
    groups: (D,) int modality of each input, or None (one modality, no
        structured penalty).  modality_names: names of the modalities in
        increasing group order (for the filter views).
    sparsity, weight_decay_l1, structured_weight: the coefficients of the
        objective in the module docstring; ``structured=False`` drops the
        structured term (the ablation).  sharpness: alpha of the smooth max;
        the default suits weights of order 0.01 to 0.1 (the smooth max exceeds
        the true one by at most log(n)/alpha: 0.003 for 500 inputs, 0.004 for
        a 24x24x3 modality).  modality_weights: the s_r, one per modality in
        increasing group order (default: each modality's number of inputs).
    share_filters: Wang's shared filters: one size x size spatial filter per
        unit and modality, used by every channel of that modality (needs
        ``groups`` and ``patch_size``).
    patch_size: the patch side (size); needed by ``share_filters``, and
        recorded for :func:`first_layer_filters`.
    eps: the smoothing of ``g(u) = sqrt(u^2 + eps)``.
    seed: the initial weights, uniform in +-sqrt(6 / (D + H + 1)), are drawn
        from ``torch.Generator().manual_seed(seed)``; biases start at zero.

    Parameters: ``weight_param`` (H, P) and ``bias`` (H,), plus
    ``decoder_bias`` (D,) when enabled.  ``weight`` is the (H, D) matrix the
    encoder and decoder use: ``weight_param`` itself (P = D), or with
    ``share_filters`` its columns gathered by ``tie_index`` (P = modalities *
    size * size).

    >>> ae = SparseAutoencoder(8, 3, groups=[0] * 4 + [1] * 4, seed=0)
    >>> x = torch.zeros(5, 8)
    >>> ae.encode(x).shape, ae(x).shape
    (torch.Size([5, 3]), torch.Size([5, 8]))
    >>> sorted(name for name, _ in ae.named_parameters())
    ['bias', 'weight_param']
    """

    def __init__(
        self,
        n_in: int,
        n_hidden: int,
        *,
        decoder: str = "linear",
        decoder_bias: bool | None = None,
        groups=None,
        modality_names: Sequence[str] | None = None,
        sparsity: float = 3.0,
        weight_decay_l1: float = 1e-3,
        structured: bool = True,
        structured_weight: float = 0.01,
        sharpness: float = 2000.0,
        modality_weights: Sequence[float] | None = None,
        share_filters: bool = False,
        patch_size: int | None = None,
        eps: float = 1e-6,
        seed: int = 0,
    ):
        super().__init__()
        for name, v in (("n_in", n_in), ("n_hidden", n_hidden)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if decoder not in ("linear", "sigmoid"):
            raise ValueError(f"decoder: expected 'linear' or 'sigmoid', got {decoder!r}")
        for name, v in (("sparsity", sparsity), ("weight_decay_l1", weight_decay_l1),
                        ("structured_weight", structured_weight), ("eps", eps)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not (isinstance(sharpness, (int, float)) and math.isfinite(sharpness) and sharpness > 0):
            raise ValueError(f"sharpness: expected a positive number, got {sharpness!r}")
        self.n_in, self.n_hidden = int(n_in), int(n_hidden)
        self.decoder = decoder
        self.sparsity = float(sparsity)
        self.weight_decay_l1 = float(weight_decay_l1)
        self.structured = bool(structured)
        self.structured_weight = float(structured_weight)
        self.sharpness = float(sharpness)
        self.eps = float(eps)
        self.share_filters = bool(share_filters)
        self.patch_size = None if patch_size is None else int(patch_size)

        g = None if groups is None else _check_groups(groups, self.n_in, "groups")
        self.register_buffer("groups", None if g is None else torch.from_numpy(g), persistent=False)
        n_mod = 1 if g is None else int(np.unique(g).size)
        if modality_names is not None:
            modality_names = [str(m) for m in modality_names]
            if len(modality_names) != n_mod:
                raise ValueError(f"modality_names: {len(modality_names)} names for {n_mod} modalities")
        self.modality_names = modality_names
        if modality_weights is not None:
            modality_weights = [float(w) for w in modality_weights]
            if len(modality_weights) != n_mod:
                raise ValueError(f"modality_weights: {len(modality_weights)} weights for {n_mod} modalities")
        self.modality_weights = modality_weights

        if self.share_filters:
            if g is None or self.patch_size is None:
                raise ValueError("share_filters: needs groups and patch_size")
            index, n_free = _tie_index(g, self.patch_size)
            self.register_buffer("tie_index", torch.from_numpy(index), persistent=False)
        else:
            self.register_buffer("tie_index", None, persistent=False)
            n_free = self.n_in

        gen = torch.Generator().manual_seed(int(seed))
        r = _init_range(self)
        self.weight_param = nn.Parameter((torch.rand(self.n_hidden, n_free, generator=gen) * 2 - 1) * r)
        self.bias = nn.Parameter(torch.zeros(self.n_hidden))
        use_c = decoder == "sigmoid" if decoder_bias is None else bool(decoder_bias)
        self.decoder_bias = nn.Parameter(torch.zeros(self.n_in)) if use_c else None

    # --- the network -------------------------------------------------------

    @property
    def weight(self) -> torch.Tensor:
        """(H, D) weights: row j is hidden unit j's filter over the D inputs."""
        if self.tie_index is None:
            return self.weight_param
        return self.weight_param[:, self.tie_index]

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(N, D) inputs -> (N, H) sigmoid activations in (0, 1)."""
        return torch.sigmoid(x @ self.weight.T + self.bias)

    def decode(self, h: torch.Tensor) -> torch.Tensor:
        """(N, H) activations -> (N, D) reconstruction through the tied weights W^T."""
        out = h @ self.weight
        if self.decoder_bias is not None:
            out = out + self.decoder_bias
        return torch.sigmoid(out) if self.decoder == "sigmoid" else out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, D) -> (N, D) reconstruction."""
        return self.decode(self.encode(x))

    # --- the objective -----------------------------------------------------

    def loss_terms(self, x: torch.Tensor, v: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The pre-training objective on a batch: scalar tensors.

        x: (N, D) float inputs; v: (N, D) bool visibility or None (all
        visible).  Masked inputs are zeroed before encoding and left out of
        the error.  Returns ``{'loss', 'recon', 'sparsity', 'weight_l1',
        'structured'}`` with ``loss`` the sum of the other four (see the
        module docstring for their scaling).
        """
        if v is not None:
            x = x.masked_fill(~v, 0.0)
        h = self.encode(x)
        err = (self.decode(h) - x) ** 2
        if v is None:
            recon = err.mean(dim=1)
        else:
            err = err.masked_fill(~v, 0.0)
            recon = err.sum(dim=1) / v.sum(dim=1).clamp(min=1)
        terms = {
            "recon": recon.mean(),
            "sparsity": (self.sparsity / self.n_in) * torch.sqrt(h * h + self.eps).sum(dim=1).mean(),
        }
        terms.update(self.weight_terms())
        terms["loss"] = sum(terms.values())
        return terms

    def weight_terms(self) -> dict[str, torch.Tensor]:
        """The two weight penalties, ``{'weight_l1', 'structured'}`` (scaled by 1/D)."""
        w = self.weight
        out = {"weight_l1": (self.weight_decay_l1 / self.n_in) * smoothed_l1(w, self.eps)}
        if self.structured and self.groups is not None:
            out["structured"] = (self.structured_weight / self.n_in) * structured_penalty(
                w, self.groups, self.sharpness, self.eps, self.modality_weights)
        else:
            out["structured"] = w.new_zeros(())
        return out

    # --- state ---------------------------------------------------------------

    def config(self) -> dict:
        """The constructor arguments as plain values (the seed aside), for checkpoints."""
        return {
            "n_in": self.n_in, "n_hidden": self.n_hidden, "decoder": self.decoder,
            "decoder_bias": self.decoder_bias is not None,
            "groups": None if self.groups is None else self.groups.tolist(),
            "modality_names": self.modality_names, "sparsity": self.sparsity,
            "weight_decay_l1": self.weight_decay_l1, "structured": self.structured,
            "structured_weight": self.structured_weight, "sharpness": self.sharpness,
            "modality_weights": self.modality_weights, "share_filters": self.share_filters,
            "patch_size": self.patch_size, "eps": self.eps,
        }

    def extra_repr(self) -> str:
        return (f"n_in={self.n_in}, n_hidden={self.n_hidden}, decoder={self.decoder!r}, "
                f"structured={self.structured and self.groups is not None}, share_filters={self.share_filters}")


# --------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------


def _check_groups(groups, d: int, name: str) -> np.ndarray:
    g = np.asarray(groups)
    if g.shape != (d,):
        raise ValueError(f"{name}: expected shape ({d},), got {g.shape}")
    if g.size and (not np.issubdtype(g.dtype, np.integer) or g.min() < 0):
        raise ValueError(f"{name}: expected non-negative integer modality ids, got dtype {g.dtype}")
    return g.astype(np.int64)


def _check_x(X, name: str = "X") -> torch.Tensor:
    x = torch.as_tensor(X)
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"{name}: expected an (N, D) array with N, D >= 1, got shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name}: expected floats, got {x.dtype}")
    x = x.to(torch.float32)
    if not torch.isfinite(x).all():
        bad = int(torch.nonzero(~torch.isfinite(x).all(dim=1))[0, 0])
        raise ValueError(f"{name}: row {bad} has a NaN or infinite value")
    return x


def _check_v(V, shape, name: str = "V") -> torch.Tensor | None:
    if V is None:
        return None
    v = torch.as_tensor(V)
    if tuple(v.shape) != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)} (like X), got {tuple(v.shape)}")
    if v.dtype != torch.bool:
        raise ValueError(f"{name}: expected a bool mask (False = masked), got {v.dtype}")
    return v


def _init_range(ae: SparseAutoencoder) -> float:
    """Half-width of the uniform initial weights, sqrt(6 / (D + H + 1))."""
    return math.sqrt(6.0 / (ae.n_in + ae.n_hidden + 1))


def _layer_seed(seed: int, layer: int) -> int:
    return int(np.random.SeedSequence([int(seed), layer]).generate_state(1)[0])


# --------------------------------------------------------------------------
# greedy layer-wise pre-training
# --------------------------------------------------------------------------


def pretrain_stack(
    X,
    V,
    groups,
    sizes: Sequence[int] = SIZES["small"],
    *,
    epochs: int = 20,
    seed: int = 0,
    structured: bool = True,
    sparsity: float = 3.0,
    upper_sparsity: float = 0.3,
    weight_decay_l1: float = 1e-3,
    structured_weight: float = 0.01,
    sharpness: float = 2000.0,
    share_filters: bool = False,
    patch_size: int | None = None,
    modality_names: Sequence[str] | None = None,
    optimizer: str = "adam",
    lr: float | None = None,
    batch_size: int | None = 64,
    progress: bool = True,
) -> list[SparseAutoencoder]:
    """Pre-train a stack of sparse autoencoders greedily, one layer at a time.

    X: (N, D) float32 whitened patches; V: (N, D) bool visibility (None: all
    visible); groups: (D,) int64 modality per feature (None: one modality).
    No labels are used (Lenz, like Wang, pre-trains on unlabelled patches).
    sizes: hidden units per layer, e.g. ``SIZES['small']`` = (50, 50).
    Layer 1 has a linear decoder on X with the masked error, the structured
    penalty (``structured=True``) and optionally Wang's shared filters
    (``share_filters``, needs ``patch_size``); each later layer is trained on
    the codes of the one below, with a sigmoid decoder with bias, the sparsity
    and L1 weight penalties and no structured one.  patch_size: the patch
    side, needed by ``share_filters`` and recorded on layer 1 for
    :func:`first_layer_filters`; modality_names: recorded on layer 1.
    sparsity: the activation penalty of layer 1 (Lenz's lambda = 3);
    upper_sparsity: that of every later layer.  Its inputs are codes in
    (0, 1) whose per-feature variance is about 0.2, not 1, so the same
    lambda would switch it off: on the tiny set's patches, lambda = 3 left
    layer 2's mean activation at 0.001 (every unit dead, its reconstruction
    no better than the mean), 0.3 left it at 0.11 with a 5 times smaller
    reconstruction error.  weight_decay_l1, structured_weight, sharpness:
    see :class:`SparseAutoencoder` (the structured penalty is for layer 1).
    epochs: passes over the data per layer.
    optimizer: ``'adam'`` (default: minibatches of ``batch_size``; 10,000
        patches of D = 4032 into 50 units take one to three seconds per
        epoch on 2 cores) or ``'lbfgs'`` (Lenz's choice: full batch, ``batch_size``
        ignored, each epoch is one L-BFGS step of up to 20 iterations with a
        strong-Wolfe line search; it reaches a lower loss in fewer passes on a
        few thousand patches, but every iteration touches all of them).
    lr: Adam's default is 0.05 * sqrt(6 / (D + H + 1)) for each layer: Adam
        moves each weight by about lr per step, so this is 5% of the initial
        weight range (0.012 for D = 96, H = 12; 0.0019 for D = 4032, H = 50).
        L-BFGS's default is 1.
    seed: layer l is initialised with a seed derived from ``(seed, l)``;
        training is deterministic given the seed (and torch's thread count).
    progress: tqdm bars per layer.

    Returns the list of trained layers (in eval mode), bottom first; each
    has a ``history`` attribute, the :class:`~course_lib.train.History` of
    its pre-training (losses and the recon/sparsity/weight_l1/structured
    terms per epoch).

    >>> X = np.random.default_rng(1).normal(size=(64, 8)).astype(np.float32)
    >>> stack = pretrain_stack(X, None, None, sizes=(4,), epochs=1, progress=False)
    >>> stack[0].weight.shape
    torch.Size([4, 8])
    """
    x = _check_x(X)
    v = _check_v(V, x.shape)
    if groups is not None:
        _check_groups(groups, x.shape[1], "groups")
    sizes = [int(s) for s in sizes]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"sizes: expected one or more hidden sizes >= 1, got {sizes}")
    if optimizer not in ("adam", "lbfgs"):
        raise ValueError(f"optimizer: expected 'adam' or 'lbfgs', got {optimizer!r}")
    bs = None if optimizer == "lbfgs" else batch_size

    def loss(model, batch):
        return model.loss_terms(*batch)

    stack: list[SparseAutoencoder] = []
    inputs = x
    for layer, n_hidden in enumerate(sizes):
        first = layer == 0
        ae = SparseAutoencoder(
            inputs.shape[1], n_hidden,
            decoder="linear" if first else "sigmoid",
            groups=groups if first else None,
            modality_names=modality_names if first else None,
            sparsity=sparsity if first else upper_sparsity, weight_decay_l1=weight_decay_l1,
            structured=structured and first, structured_weight=structured_weight, sharpness=sharpness,
            share_filters=share_filters and first, patch_size=patch_size if first else None,
            seed=_layer_seed(seed, layer),
        )
        data = (inputs, v) if (first and v is not None) else (inputs,)
        layer_lr = lr if lr is not None else (1.0 if optimizer == "lbfgs" else 0.05 * _init_range(ae))
        ae.history = fit(ae, loss, data, epochs, optimizer=optimizer, lr=layer_lr, batch_size=bs,
                         seed=_layer_seed(seed, 100 + layer), progress=progress,
                         desc=f"pre-train layer {layer + 1}/{len(sizes)}")
        ae.eval()
        with torch.no_grad():
            inputs = ae.encode(inputs.masked_fill(~v, 0.0) if (first and v is not None) else inputs)
        stack.append(ae)
    return stack


# --------------------------------------------------------------------------
# the supervised scorer
# --------------------------------------------------------------------------


class GraspScorer(nn.Module):
    """The encoders of a pre-trained stack plus one logistic unit.

    layers: the autoencoders from :func:`pretrain_stack` (copied, so the
        stack itself is not changed by fine-tuning).
    forward(X): (N, D) float32 (masked inputs already zero) -> (N,) logits.
    The logistic unit (``out``) starts at zero weight and bias, so an
    untrained scorer says 0.5 everywhere.

    >>> stack = [SparseAutoencoder(6, 3, seed=0), SparseAutoencoder(3, 2, decoder="sigmoid", seed=1)]
    >>> GraspScorer(stack)(torch.zeros(4, 6)).shape
    torch.Size([4])
    """

    def __init__(self, layers: Sequence[SparseAutoencoder]):
        super().__init__()
        layers = list(layers)
        if not layers or not all(isinstance(l, SparseAutoencoder) for l in layers):
            raise ValueError("layers: expected a non-empty list of SparseAutoencoder")
        for i in range(1, len(layers)):
            if layers[i].n_in != layers[i - 1].n_hidden:
                raise ValueError(f"layers: layer {i} takes {layers[i].n_in} inputs, layer {i - 1} gives {layers[i - 1].n_hidden}")
        self.layers = nn.ModuleList(copy.deepcopy(l) for l in layers)
        self.out = nn.Linear(layers[-1].n_hidden, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    @property
    def n_in(self) -> int:
        return self.layers[0].n_in

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(N, D) -> (N, H_last) top-layer activations."""
        for layer in self.layers:
            x = layer.encode(x)
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, D) -> (N,) logits of 'graspable'."""
        return self.out(self.features(x)).squeeze(1)

    def score(self, X, batch_size: int = 4096) -> np.ndarray:
        """(N, D) whitened patches (numpy or tensor) -> (N,) float64 probabilities of 'graspable'.

        Computed in eval mode without gradients, ``batch_size`` rows at a time.
        """
        x = _check_x(X)
        if x.shape[1] != self.n_in:
            raise ValueError(f"X: expected {self.n_in} features per row, got {x.shape[1]}")
        was = self.training
        self.eval()
        device = self.out.weight.device
        try:
            with torch.no_grad():
                logits = torch.cat([self(x[i:i + batch_size].to(device)).cpu()
                                    for i in range(0, x.shape[0], batch_size)])
        finally:
            self.train(was)
        # the sigmoid in float64: strictly inside (0, 1) for |logit| < 36 (float32 reaches 1.0 at 17)
        return torch.sigmoid(logits.double()).numpy()


def fine_tune(
    scorer: GraspScorer,
    X,
    y,
    V=None,
    *,
    epochs: int = 30,
    seed: int = 0,
    penalties: bool = True,
    optimizer: str = "adam",
    lr: float | None = None,
    batch_size: int | None = 64,
    val: tuple | None = None,
    label_smoothing: float = 0.0,
    checkpoint=None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> History:
    """Supervised fine-tuning of the whole scorer on labelled patches, in place.

    X: (N, D) float32 whitened patches; y: (N,) labels, 1 = graspable, 0 = not
    (bool, int or float 0/1); V: (N, D) bool visibility (masked inputs are
    zeroed) or None.
    Loss: mean binary cross-entropy of the logistic output, plus (with
    ``penalties=True``) each layer's weight penalties as pre-trained: the L1
    weight decay and, for a layer pre-trained with ``structured=True``, the
    structured penalty of eq. (9), scaled as in pre-training.
    label_smoothing: the targets become ``y * (1 - e) + e / 2`` for this e
    in [0, 1) (0: the labels as given), so that the outputs stop short of
    0 and 1.
    optimizer: ``'adam'`` (default: lr 1e-3, minibatches of ``batch_size``)
    or ``'lbfgs'`` (full batch, lr 1).  On the tiny set's 611 training
    patches (24 x 24, Lenz's 7 channels) the defaults of :func:`pretrain_stack`
    and of this function reach about 98% training and 88% held-out accuracy
    in about ten seconds on 2 cores.  val: optional ``(X_val, y_val)``; its loss and accuracy go into
    ``History.val`` every epoch.  checkpoint/resume/overwrite: as in
    :func:`course_lib.train.fit`.

    Returns the :class:`~course_lib.train.History`; ``scorer`` ends in eval mode.
    """
    if not isinstance(scorer, GraspScorer):
        raise ValueError(f"scorer: expected a GraspScorer, got {type(scorer).__name__}")
    x = _check_x(X)
    if x.shape[1] != scorer.n_in:
        raise ValueError(f"X: expected {scorer.n_in} features per row, got {x.shape[1]}")
    t = _check_labels(y, x.shape[0], "y")
    v = _check_v(V, x.shape)
    if v is not None:
        x = x.masked_fill(~v, 0.0)
    if optimizer not in ("adam", "lbfgs"):
        raise ValueError(f"optimizer: expected 'adam' or 'lbfgs', got {optimizer!r}")
    if lr is None:
        lr = 1e-3 if optimizer == "adam" else 1.0
    bs = None if optimizer == "lbfgs" else batch_size

    smooth = float(label_smoothing)
    if not (0.0 <= smooth < 1.0):
        raise ValueError(f"label_smoothing: expected a number in [0, 1), got {label_smoothing!r}")

    def loss(model, batch):
        xb, yb = batch
        target = yb * (1.0 - smooth) + 0.5 * smooth if smooth else yb
        terms = {"bce": nn.functional.binary_cross_entropy_with_logits(model(xb), target)}
        if penalties:
            for layer in model.layers:
                for k, val_ in layer.weight_terms().items():
                    terms[k] = terms.get(k, 0.0) + val_
        terms["loss"] = sum(terms.values())
        return terms

    val_data = metric = None
    if val is not None:
        if not isinstance(val, (tuple, list)) or len(val) != 2:
            raise ValueError("val: expected (X_val, y_val)")
        xv = _check_x(val[0], "val[0]")
        if xv.shape[1] != scorer.n_in:
            raise ValueError(f"val[0]: expected {scorer.n_in} features per row, got {xv.shape[1]}")
        val_data = (xv, _check_labels(val[1], xv.shape[0], "val[1]"))

        def metric(model, vd):
            return {"accuracy": float(((model(vd[0]) > 0).float() == vd[1]).float().mean())}

    hist = fit(scorer, loss, (x, t), epochs, optimizer=optimizer, lr=lr, batch_size=bs, seed=seed,
               checkpoint=checkpoint, resume=resume, overwrite=overwrite, progress=progress,
               desc="fine-tune", val_data=val_data, metric_fn=metric,
               extra=None if checkpoint is None else {"scorer": _architecture(scorer)})
    scorer.eval()
    return hist


def _check_labels(y, n: int, name: str) -> torch.Tensor:
    a = np.asarray(y.detach().cpu() if isinstance(y, torch.Tensor) else y)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) (one label per row of X), got {a.shape}")
    if a.dtype == bool:
        return torch.from_numpy(a.astype(np.float32))
    if not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"{name}: expected 0/1 labels, got dtype {a.dtype}")
    bad = ~np.isin(a, (0, 1))
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise ValueError(f"{name}: labels must be 0 or 1; {name}[{i}] = {a[i]!r}")
    return torch.from_numpy(a.astype(np.float32))


# --------------------------------------------------------------------------
# state
# --------------------------------------------------------------------------


def _architecture(scorer: GraspScorer) -> dict:
    return {"layers": [layer.config() for layer in scorer.layers]}


def scorer_state(scorer: GraspScorer) -> dict:
    """A dict of plain values and tensors that :func:`scorer_from_state` rebuilds from.

    ``{'kind': 'GraspScorer', 'version': 1, 'layers': [config, ...],
    'state_dict': {...}}``: safe for ``torch.save`` and
    ``torch.load(weights_only=True)``.
    """
    if not isinstance(scorer, GraspScorer):
        raise ValueError(f"scorer: expected a GraspScorer, got {type(scorer).__name__}")
    return {"kind": _STATE_KIND, "version": _STATE_VERSION, **_architecture(scorer),
            "state_dict": {k: v.detach().cpu().clone() for k, v in scorer.state_dict().items()}}


def scorer_from_state(state: dict) -> GraspScorer:
    """Rebuild a :class:`GraspScorer` (in eval mode) from :func:`scorer_state`'s dict.

    >>> s = GraspScorer([SparseAutoencoder(4, 2, seed=0)])
    >>> s2 = scorer_from_state(scorer_state(s))
    >>> bool(torch.equal(s2.layers[0].weight, s.layers[0].weight))
    True
    """
    if not isinstance(state, dict) or state.get("kind") != _STATE_KIND:
        raise ValueError("state: not a GraspScorer state (expected the dict of scorer_state)")
    if state.get("version") != _STATE_VERSION:
        raise ValueError(f"state: version {state.get('version')!r}, this code reads version {_STATE_VERSION}")
    layers = [SparseAutoencoder(**dict(cfg)) for cfg in state["layers"]]
    scorer = GraspScorer(layers)
    scorer.load_state_dict(state["state_dict"])
    return scorer.eval()


# --------------------------------------------------------------------------
# what the first layer learned
# --------------------------------------------------------------------------


def _first_layer(ae) -> SparseAutoencoder:
    if isinstance(ae, GraspScorer):
        return ae.layers[0]
    if isinstance(ae, (list, tuple)) and ae and isinstance(ae[0], SparseAutoencoder):
        return ae[0]
    if not isinstance(ae, SparseAutoencoder):
        raise ValueError(f"ae: expected a SparseAutoencoder, a stack or a GraspScorer, got {type(ae).__name__}")
    return ae


def first_layer_filters(ae, size: int | None = None, modality_names: Sequence[str] | None = None) -> dict:
    """The first-layer weights as images, one array per modality.

    ae: a :class:`SparseAutoencoder` (or a stack / :class:`GraspScorer`:
    its first layer).  size: the patch side, D must be C*size*size (default:
    the layer's ``patch_size``, which :func:`pretrain_stack` records).
    modality_names: keys for the modalities in increasing group order
    (default: the layer's own names, else the group ids as ints).
    Returns ``{modality: (H, C_r, size, size) float32}``, the filters of the
    C_r channels of modality r, in channel order.

    >>> ae = SparseAutoencoder(2 * 9, 4, groups=[0] * 9 + [1] * 9, seed=0)
    >>> {k: v.shape for k, v in first_layer_filters(ae, 3, ["depth", "colour"]).items()}
    {'depth': (4, 1, 3, 3), 'colour': (4, 1, 3, 3)}
    """
    ae = _first_layer(ae)
    if size is None:
        if ae.patch_size is None:
            raise ValueError("size: the layer does not know its patch size; pass size")
        size = ae.patch_size
    size = int(size)
    s2 = size * size
    if size < 1 or ae.n_in % s2:
        raise ValueError(f"size: D = {ae.n_in} is not a whole number of {size}x{size} channels")
    n_ch = ae.n_in // s2
    w = ae.weight.detach().cpu().numpy().astype(np.float32).reshape(ae.n_hidden, n_ch, size, size)
    if ae.groups is None:
        ch_group = np.zeros(n_ch, dtype=np.int64)
    else:
        g = ae.groups.cpu().numpy().reshape(n_ch, s2)
        if not (g == g[:, :1]).all():
            raise ValueError(f"size: with size={size} some channel mixes modalities (is size right?)")
        ch_group = g[:, 0]
    modalities = np.unique(ch_group)
    names = modality_names if modality_names is not None else ae.modality_names
    if names is not None and len(names) != modalities.size:
        raise ValueError(f"modality_names: {len(names)} names for {modalities.size} modalities")
    keys = [int(r) for r in modalities] if names is None else list(names)
    return {key: w[:, ch_group == r] for key, r in zip(keys, modalities)}


def filter_grid(filters: np.ndarray, *, ncols: int | None = None, pad: int = 1, zoom: int = 4) -> np.ndarray:
    """Tile filters into one RGB image, mid-grey = 0.

    filters: (H, C, s, s) from :func:`first_layer_filters`.  A 3-channel
    filter is drawn in colour (its channels as R, G, B), any other as its C
    channels side by side in grey.  Each filter is scaled by its own largest
    magnitude to 0..255 around 128.  ncols: filters per row (default about
    sqrt(H)); pad: pixels of white between tiles; zoom: nearest-neighbour
    magnification.
    Returns (rows, cols, 3) uint8.

    >>> filter_grid(np.zeros((6, 1, 5, 5)), ncols=3, pad=1, zoom=1).shape
    (13, 19, 3)
    """
    f = np.asarray(filters, dtype=np.float64)
    if f.ndim != 4 or f.shape[0] == 0:
        raise ValueError(f"filters: expected (H, C, s, s) with H >= 1, got shape {f.shape}")
    n, c, sh, sw = f.shape
    scale = np.abs(f).reshape(n, -1).max(axis=1)
    scale[scale == 0] = 1.0
    img = 128 + 127 * f / scale[:, None, None, None]
    if c == 3:
        tiles = img.transpose(0, 2, 3, 1)  # (n, s, s, 3)
    else:
        tiles = np.repeat(img.transpose(0, 2, 1, 3).reshape(n, sh, c * sw)[..., None], 3, axis=3)
    if zoom > 1:
        tiles = tiles.repeat(zoom, axis=1).repeat(zoom, axis=2)
    th, tw = tiles.shape[1:3]
    ncols = max(1, int(math.ceil(math.sqrt(n))) if ncols is None else int(ncols))
    nrows = -(-n // ncols)
    out = np.full((nrows * (th + pad) + pad, ncols * (tw + pad) + pad, 3), 255.0)
    for i in range(n):  # a loop over filters, not pixels
        r, q = divmod(i, ncols)
        y0, x0 = pad + r * (th + pad), pad + q * (tw + pad)
        out[y0:y0 + th, x0:x0 + tw] = tiles[i]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def modality_usage(ae, threshold: float = 0.25) -> np.ndarray:
    """Which modalities each first-layer unit uses: (H, R) bool.

    Unit j uses modality r when its largest weight magnitude into r is at
    least ``threshold`` times its largest weight magnitude overall.  Columns
    are the modalities in increasing group order.
    ``modality_usage(ae).sum(1).mean()`` is the average number of modalities
    per unit.

    >>> ae = SparseAutoencoder(4, 1, groups=[0, 0, 1, 1])
    >>> with torch.no_grad():
    ...     _ = ae.weight_param.copy_(torch.tensor([[1.0, 0.0, 0.1, 0.0]]))
    >>> modality_usage(ae)
    array([[ True, False]])
    """
    ae = _first_layer(ae)
    w = np.abs(ae.weight.detach().cpu().numpy())
    g = np.zeros(ae.n_in, dtype=np.int64) if ae.groups is None else ae.groups.cpu().numpy()
    per_mod = np.stack([w[:, g == r].max(axis=1) for r in np.unique(g)], axis=1)  # (H, R)
    top = per_mod.max(axis=1, keepdims=True)
    return per_mod >= threshold * np.where(top > 0, top, np.inf)
