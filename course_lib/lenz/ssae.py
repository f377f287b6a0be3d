"""Lenz's stacked sparse autoencoder: one layer, its objective, and greedy pre-training.

Lenz, Lee & Saxena (IJRR 2015) score a candidate grasp rectangle with a small
two-layer network.  The layers are first pre-trained, one at a time and
without labels, as sparse autoencoders on whitened grasp patches; then a
logistic unit is put on top and the whole network is fine-tuned on
graspable / not-graspable labels.  This module is the unsupervised part:

* :class:`SparseAutoencoder`: one layer.  Sigmoid hidden units
  ``h = sigmoid(x W^T + b)``, tied weights (the decoder is ``W^T``, the same
  parameter), and a reconstruction ``x_hat = h W`` (linear, layer 1: whitened
  inputs are real numbers) or ``sigmoid(h W + c)`` (layer 2: its inputs are
  layer-1 codes in (0, 1)).
* the penalties of its objective (:func:`smoothed_l1`, :func:`soft_max`,
  :func:`structured_penalty`, Lenz's multimodal group regularisation), as
  pure functions;
* :func:`pretrain_stack`: greedy layer-wise pre-training.

The supervised network (``GraspScorer``, ``fine_tune``, its checkpoint
state) is ``course_lib.lenz.scorer``; what the first layer learned
(``first_layer_filters``, ``filter_grid``, ``modality_usage``) is
``course_lib.lenz.filters``.  Both stay importable from here.

This module is longer than 500 lines because the objective's derivation
(below) is the part of Lenz's paper a student reads here, beside the code.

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
    structured = (structured_weight / D) * sum_j sum_r log(1 + l0_scale * m_jr^2)   (Lenz's form)
                 m_jr = max_{k in r} |W_jk|, smoothed (below)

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

The multimodal structured penalty (``structured=True``)
--------------------------------------------------------
Lenz, Lee & Saxena, "Deep learning for detecting robotic grasps", IJRR 34
(2015), the multimodal group regularisation: a hidden unit should use few
modalities, so the penalty *counts* the modalities each unit uses.  Unit j
uses modality r as much as its largest weight into r, and a smooth L0 of
that largest weight counts it::

    f(W) = sum_j sum_r log(1 + lambda * max_{i in r} W_ij^2)     (penalty='lenz', the default)

with no weighting by the modality's size: a modality of 576 inputs and one
of 1728 cost the same to use.  lambda is ``l0_scale``.  A weight well above
``1 / sqrt(lambda)`` costs about ``log(lambda m^2)``, which grows only
logarithmically in m (L0-like: "used"), one near 0 costs about
``lambda m^2`` (unused); the gradient,
``2 lambda m / (1 + lambda m^2)``, is largest at ``m = 1 / sqrt(lambda)``
and falls off above, so a unit's *weaker* modality is pushed to zero harder
than its strong one (an L1 pushes both equally).  As in Lenz's released
MATLAB (``logSumExpL0Cost``), the max is a log-sum-exp soft max of the
smoothed magnitudes ``g(W) = sqrt(W^2 + eps)`` with ``sharpness`` alpha
(his ``lseScale``), minus its value at W = 0 so that an unused modality
costs exactly 0 (:func:`soft_max`: within ``log(n) / alpha`` of the max).
Lenz's code sets lseScale 200, l0Scale 1e15 and a coefficient of 0.01 for
pre-training (300, 5e4 and N * 1e-6 in fine-tuning), for his own scaling of
the objective and of the weights; for ours (whitened 24 x 24 patches, every
term divided by D) the defaults ``l0_scale=1e4``, ``structured_weight=0.3``
and ``sharpness=2000`` are GraspLab's choice: on notebook 05's patches 0.3
nudges units toward fewer modalities and 3 times that leaves about two per
unit (see :class:`SparseAutoencoder`).

``penalty='weighted_l1'`` is GraspLab's own variant (the default before
issue 10, not Lenz's form): ``sum_j sum_r s_r * max_{k in r} |W_jk|``, an
L1 of the max weighted by s_r, by default n_r, the modality's number of
inputs (``modality_weights`` sets the s_r).  A unit whose weights into
modality r all have magnitude a then pays n_r * a, what the L1 norm would
charge; it charges big modalities more and so pushes units toward the
smallest one (depth).  Checkpoints trained before issue 10 record no
``penalty`` and load with this form (``scorer_from_state``).

Wang's shared filters (``share_filters=True``)
----------------------------------------------
Wang et al. (2016), on their 9 channels (R G B, depth as X Y Z, surface
normals): the colour and the depth modality are related, so the first layer
has a set of shared-weight filters applied to both the colour and the depth
modality, while the surface normals are learned separately.  Here the first
``n_shared`` units of layer 1 are shared filters: a shared unit's weights
into the second modality of ``shared_modalities`` (default (0, 1): XYZ) are
its weights into the first (RGB), channel for channel (R with X, G with Y,
B with Z, pixel for pixel), one free parameter for both; its weights into
the normals are its own.  The other units are free in every modality.
Where Wang are silent we chose: half of the units are shared (``n_shared``
default ``ceil(H / 2)``), and a shared unit sums its two responses, as a
convolution filter over stacked channels does: ``h = sigmoid(w . x_colour +
w . x_depth + w_n . x_normals + b)``, so the same content in the colour or
in the depth block gives the same response.  (Before issue 10 GraspLab tied
the channels *inside* each modality instead, R = G = B, which lost colour;
that tying is gone.)

>>> import numpy as np
>>> X = np.random.default_rng(0).normal(size=(256, 12)).astype(np.float32)
>>> V = np.ones_like(X, dtype=bool)
>>> groups = np.repeat([0, 1, 2], 4)
>>> stack = pretrain_stack(X, V, groups, sizes=(6, 4), epochs=2, progress=False)
>>> [ae.n_hidden for ae in stack]
[6, 4]
>>> from course_lib.lenz.scorer import GraspScorer
>>> scorer = GraspScorer(stack)
>>> p = scorer.score(X[:3])
>>> p.shape, bool(((p > 0) & (p < 1)).all())
((3,), True)
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from course_lib.train import FitConfig, fit

__all__ = [
    "SIZES",
    "PENALTIES",
    "L0_SCALE",
    "STRUCTURED_WEIGHT",
    "smoothed_l1",
    "soft_max",
    "structured_penalty",
    "SparseAutoencoder",
    "pretrain_stack",
    "check_groups",
    "check_features",
    "check_visibility",
]

# moved (issue 9): the supervised scorer to course_lib.lenz.scorer, the filter views to
# course_lib.lenz.filters; still importable from here
_MOVED = {
    "GraspScorer": "scorer", "fine_tune": "scorer", "scorer_state": "scorer", "scorer_from_state": "scorer",
    "first_layer_filters": "filters", "filter_grid": "filters", "modality_usage": "filters",
}


def __getattr__(name: str):
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(f"course_lib.lenz.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: Hidden-layer sizes of Lenz's two networks: the small one scores every
#: candidate, the large one re-scores the best few.
SIZES = {"small": (50, 50), "large": (200, 200)}

#: The forms of the structured penalty: Lenz's smooth L0 of each modality's largest weight, and
#: GraspLab's own size-weighted L1 of it (see the module docstring).
PENALTIES = ("lenz", "weighted_l1")

#: lambda of Lenz's log(1 + lambda m^2): weights above 1 / sqrt(lambda) = 0.01 count as "used"
#: (whitened inputs; our initial weights are up to 0.038 for D = 4032).  Ours: the paper gives none.
L0_SCALE = 1e4

#: structured_weight's default for each form (ours; see SparseAutoencoder).
STRUCTURED_WEIGHT = {"lenz": 0.3, "weighted_l1": 0.01}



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
    *,
    penalty: str = "lenz",
    l0_scale: float = L0_SCALE,
) -> torch.Tensor:
    """The multimodal structured penalty on first-layer weights, smoothed: a scalar tensor.

    weight: (H, D) first-layer weights (row j = hidden unit j).
    groups: (D,) int64 modality of each input; modalities are the distinct
    values, in increasing order.  sharpness: alpha of the soft max
    (:func:`soft_max`); eps: the smoothing of ``g(w) = sqrt(w^2 + eps)``.

    ``penalty='lenz'`` (Lenz, Lee & Saxena 2015, IJRR, the multimodal group
    regularisation; see the module docstring): ``sum_j sum_r log(1 +
    l0_scale * m_jr^2)``, ``m_jr = soft_max_{k in r} g(W_jk) - soft_max(g(0))``
    (the smooth max of unit j's weight magnitudes into modality r, 0 when
    they are all 0), with no weighting by modality size.
    ``modality_weights`` must be None.

    ``penalty='weighted_l1'`` (GraspLab's own variant, not Lenz's form):
    ``sum_j sum_r s_r * soft_max_{k in r} g(W_jk)`` with ``s_r =
    modality_weights[i]`` for the i-th modality, by default n_r, its number
    of inputs.

    Raises ValueError for a bad penalty name, groups of the wrong shape or
    modality weights that do not fit.

    >>> W = torch.tensor([[0.5, -1.0, 0.0, 0.0, 2.0]])
    >>> g = torch.tensor([0, 0, 1, 1, 2])
    >>> round(float(structured_penalty(W, g, sharpness=1e6, eps=0.0, l0_scale=1.0)), 4)  # log 2 + 0 + log 5
    2.3026
    >>> W = torch.tensor([[1.0, 1.0, 0.0, 0.0]]); g = torch.tensor([0, 0, 1, 1])
    >>> round(float(structured_penalty(W, g, sharpness=1e4, eps=0.0, penalty='weighted_l1')), 3)  # s_r = 2
    2.0
    """
    if penalty not in PENALTIES:
        raise ValueError(f"penalty: expected one of {PENALTIES}, got {penalty!r}")
    groups = torch.as_tensor(groups, device=weight.device)
    if groups.shape != weight.shape[1:]:
        raise ValueError(f"groups: expected shape ({weight.shape[1]},) for weight {tuple(weight.shape)}, got {tuple(groups.shape)}")
    modalities = torch.unique(groups).tolist()
    if penalty == "lenz" and modality_weights is not None:
        raise ValueError("modality_weights: only penalty='weighted_l1' weights the modalities (Lenz's form does not)")
    if modality_weights is not None and len(modality_weights) != len(modalities):
        raise ValueError(f"modality_weights: {len(modality_weights)} weights for {len(modalities)} modalities")
    mags = torch.sqrt(weight * weight + eps)
    total = weight.new_zeros(())
    for i, r in enumerate(modalities):
        in_r = groups == r
        n_r = int(in_r.sum())
        top = soft_max(mags[:, in_r], sharpness, dim=1)  # (H,) smooth max_{k in r} |W_jk|
        if penalty == "lenz":
            # the soft max of an all-zero row, subtracted so that an unused modality costs 0 (Lenz's code)
            m = top - (math.sqrt(eps) + math.log(n_r) / sharpness)
            # Lenz 2015, multimodal group regularisation: sum_j sum_r log(1 + lambda * max_{i in r} W_ij^2)
            total = total + torch.log1p(l0_scale * m * m).sum()
        else:
            s_r = float(n_r) if modality_weights is None else float(modality_weights[i])
            # GraspLab's variant: each unit pays s_r * max_{k in r} |W_jk| (an L1 of the max, weighted by size)
            total = total + s_r * top.sum()
    return total


# --------------------------------------------------------------------------
# one layer
# --------------------------------------------------------------------------


def _wang_tie_index(groups: np.ndarray, shared_modalities) -> np.ndarray:
    """(D,) column of the layer's weight that each input of a shared unit reads.

    Inputs of the second shared modality read the first modality's columns, k-th input with
    k-th input (channel-major order: channel for channel, pixel for pixel); every other input
    reads its own column.
    """
    try:
        a, b = (int(m) for m in shared_modalities)
    except (TypeError, ValueError):
        raise ValueError(f"shared_modalities: expected two modality ids, got {shared_modalities!r}") from None
    present = set(np.unique(groups).tolist())
    if a == b or a not in present or b not in present:
        raise ValueError(f"shared_modalities: expected two different modalities of groups {sorted(present)}, "
                         f"got {(a, b)}")
    cols_a, cols_b = np.flatnonzero(groups == a), np.flatnonzero(groups == b)
    if cols_a.size != cols_b.size:
        raise ValueError(f"shared_modalities: modality {a} has {cols_a.size} inputs and modality {b} "
                         f"{cols_b.size}; a shared filter needs the same number in both")
    index = np.arange(groups.size, dtype=np.int64)
    index[cols_b] = cols_a
    return index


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
        structured term (the ablation).
    penalty: the structured penalty's form, ``'lenz'`` (Lenz 2015's smooth
        L0 of each modality's largest weight, the default) or
        ``'weighted_l1'`` (GraspLab's own size-weighted L1 of it).
    structured_weight: None picks the form's default,
        ``STRUCTURED_WEIGHT[penalty]`` (ours; the paper's coefficient is for
        its own scaling of the objective).
    l0_scale: lambda of Lenz's ``log(1 + lambda m^2)`` (``'lenz'`` only).
    sharpness: alpha of the smooth max; the default suits weights of order
        0.01 to 0.1 (the smooth max exceeds the true one by at most
        log(n)/alpha: 0.003 for 500 inputs, 0.004 for a 24x24x3 modality).
    modality_weights: the s_r of ``'weighted_l1'``, one per modality in
        increasing group order (default: each modality's number of inputs).
    share_filters: Wang's shared filters: the first ``n_shared`` units read
        the two ``shared_modalities`` (default (0, 1): Wang's RGB and XYZ)
        through one filter, channel for channel; needs ``groups`` with the
        same number of inputs in both.  n_shared: how many units share
        (default ``ceil(H / 2)``; ours, Wang do not say).
    patch_size: the patch side (size), recorded for :func:`first_layer_filters`.
    eps: the smoothing of ``g(u) = sqrt(u^2 + eps)``.
    seed: the initial weights, uniform in +-sqrt(6 / (D + H + 1)), are drawn
        from ``torch.Generator().manual_seed(seed)``; biases start at zero.

    Parameters: ``weight_param`` (H, D) and ``bias`` (H,), plus
    ``decoder_bias`` (D,) when enabled.  ``weight`` is the (H, D) matrix the
    encoder and decoder use: ``weight_param`` itself, or with
    ``share_filters`` the shared units' rows gathered by ``tie_index`` (their
    columns of the second shared modality are unused and stay 0).

    Raises ValueError for a bad size, decoder, coefficient, penalty name or
    sharing layout.

    >>> ae = SparseAutoencoder(8, 3, groups=[0] * 4 + [1] * 4, seed=0)
    >>> x = torch.zeros(5, 8)
    >>> ae.encode(x).shape, ae(x).shape
    (torch.Size([5, 3]), torch.Size([5, 8]))
    >>> sorted(name for name, _ in ae.named_parameters())
    ['bias', 'weight_param']
    >>> wang = SparseAutoencoder(6, 4, groups=[0, 0, 1, 1, 2, 2], share_filters=True, seed=0)
    >>> w = wang.weight.detach()
    >>> bool(torch.equal(w[:2, 0:2], w[:2, 2:4])), bool(torch.equal(w[2:, 0:2], w[2:, 2:4]))  # 2 of 4 shared
    (True, False)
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
        penalty: str = "lenz",
        structured_weight: float | None = None,
        l0_scale: float = L0_SCALE,
        sharpness: float = 2000.0,
        modality_weights: Sequence[float] | None = None,
        share_filters: bool = False,
        n_shared: int | None = None,
        shared_modalities: Sequence[int] = (0, 1),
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
        if penalty not in PENALTIES:
            raise ValueError(f"penalty: expected one of {PENALTIES}, got {penalty!r}")
        if structured_weight is None:
            structured_weight = STRUCTURED_WEIGHT[penalty]
        for name, v in (("sparsity", sparsity), ("weight_decay_l1", weight_decay_l1),
                        ("structured_weight", structured_weight), ("eps", eps)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        for name, v in (("sharpness", sharpness), ("l0_scale", l0_scale)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        self.n_in, self.n_hidden = int(n_in), int(n_hidden)
        self.decoder = decoder
        self.sparsity = float(sparsity)
        self.weight_decay_l1 = float(weight_decay_l1)
        self.structured = bool(structured)
        self.penalty = penalty
        self.structured_weight = float(structured_weight)
        self.l0_scale = float(l0_scale)
        self.sharpness = float(sharpness)
        self.eps = float(eps)
        self.share_filters = bool(share_filters)
        self.patch_size = None if patch_size is None else int(patch_size)

        g = None if groups is None else check_groups(groups, self.n_in, "groups")
        self.register_buffer("groups", None if g is None else torch.from_numpy(g), persistent=False)
        n_mod = 1 if g is None else int(np.unique(g).size)
        if modality_names is not None:
            modality_names = [str(m) for m in modality_names]
            if len(modality_names) != n_mod:
                raise ValueError(f"modality_names: {len(modality_names)} names for {n_mod} modalities")
        self.modality_names = modality_names
        if modality_weights is not None:
            if penalty != "weighted_l1":
                raise ValueError("modality_weights: only penalty='weighted_l1' weights the modalities")
            modality_weights = [float(w) for w in modality_weights]
            if len(modality_weights) != n_mod:
                raise ValueError(f"modality_weights: {len(modality_weights)} weights for {n_mod} modalities")
        self.modality_weights = modality_weights

        self.shared_modalities = tuple(int(m) for m in shared_modalities) if self.share_filters else None
        if self.share_filters:
            if g is None:
                raise ValueError("share_filters: needs groups (the modality of each input)")
            index = _wang_tie_index(g, self.shared_modalities)
            n_shared = -(-self.n_hidden // 2) if n_shared is None else n_shared
            if isinstance(n_shared, bool) or not isinstance(n_shared, (int, np.integer)) or not (
                    0 <= n_shared <= self.n_hidden):
                raise ValueError(f"n_shared: expected an int in [0, {self.n_hidden}], got {n_shared!r}")
            self.n_shared = int(n_shared)
            self.register_buffer("tie_index", torch.from_numpy(index), persistent=False)
        else:
            self.n_shared = 0
            self.register_buffer("tie_index", None, persistent=False)

        gen = torch.Generator().manual_seed(int(seed))
        r = _init_range(self)
        w0 = (torch.rand(self.n_hidden, self.n_in, generator=gen) * 2 - 1) * r
        if self.tie_index is not None:  # the shared units' unused columns: 0, so the state reads plainly
            unused = self.tie_index != torch.arange(self.n_in)
            w0[: self.n_shared, unused] = 0.0
        self.weight_param = nn.Parameter(w0)
        self.bias = nn.Parameter(torch.zeros(self.n_hidden))
        use_c = decoder == "sigmoid" if decoder_bias is None else bool(decoder_bias)
        self.decoder_bias = nn.Parameter(torch.zeros(self.n_in)) if use_c else None

    # --- the network -------------------------------------------------------

    @property
    def weight(self) -> torch.Tensor:
        """(H, D) weights: row j is hidden unit j's filter over the D inputs."""
        if self.tie_index is None or self.n_shared == 0:
            return self.weight_param
        # Wang's shared filters: a shared unit reads its second shared modality through the first's weights
        shared = self.weight_param[: self.n_shared][:, self.tie_index]
        return torch.cat([shared, self.weight_param[self.n_shared:]], dim=0)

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
                w, self.groups, self.sharpness, self.eps, self.modality_weights, penalty=self.penalty,
                l0_scale=self.l0_scale)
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
            "modality_names": None if self.modality_names is None else list(self.modality_names),
            "sparsity": self.sparsity,
            "weight_decay_l1": self.weight_decay_l1, "structured": self.structured,
            "penalty": self.penalty, "structured_weight": self.structured_weight, "l0_scale": self.l0_scale,
            "sharpness": self.sharpness,
            "modality_weights": None if self.modality_weights is None else list(self.modality_weights),
            "share_filters": self.share_filters, "n_shared": self.n_shared,
            "shared_modalities": None if self.shared_modalities is None else list(self.shared_modalities),
            "patch_size": self.patch_size, "eps": self.eps,
        }

    def extra_repr(self) -> str:
        return (f"n_in={self.n_in}, n_hidden={self.n_hidden}, decoder={self.decoder!r}, "
                f"structured={self.structured and self.groups is not None}, penalty={self.penalty!r}, "
                f"share_filters={self.share_filters}, n_shared={self.n_shared}")


# --------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------


def check_groups(groups, d: int, name: str) -> np.ndarray:
    g = np.asarray(groups)
    if g.shape != (d,):
        raise ValueError(f"{name}: expected shape ({d},), got {g.shape}")
    if g.size and (not np.issubdtype(g.dtype, np.integer) or g.min() < 0):
        raise ValueError(f"{name}: expected non-negative integer modality ids, got dtype {g.dtype}")
    return g.astype(np.int64)


def check_features(X, name: str = "X") -> torch.Tensor:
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


def check_visibility(V, shape, name: str = "V") -> torch.Tensor | None:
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
    penalty: str = "lenz",
    sparsity: float = 3.0,
    upper_sparsity: float = 0.3,
    weight_decay_l1: float = 1e-3,
    structured_weight: float | None = None,
    l0_scale: float = L0_SCALE,
    sharpness: float = 2000.0,
    share_filters: bool = False,
    n_shared: int | None = None,
    shared_modalities: Sequence[int] = (0, 1),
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
    penalty (``structured=True``; ``penalty`` 'lenz', Lenz's form, or
    'weighted_l1', ours) and optionally Wang's shared filters
    (``share_filters``, ``n_shared``, ``shared_modalities``: colour and depth
    XYZ of Wang's channels); each later layer is trained on
    the codes of the one below, with a sigmoid decoder with bias, the sparsity
    and L1 weight penalties and no structured one.  patch_size: the patch
    side, recorded on layer 1 for :func:`first_layer_filters`;
    modality_names: recorded on layer 1.
    sparsity: the activation penalty of layer 1 (Lenz's lambda = 3);
    upper_sparsity: that of every later layer.  Its inputs are codes in
    (0, 1) whose per-feature variance is about 0.2, not 1, so the same
    lambda would switch it off: on the tiny set's patches, lambda = 3 left
    layer 2's mean activation at 0.001 (every unit dead, its reconstruction
    no better than the mean), 0.3 left it at 0.11 with a 5 times smaller
    reconstruction error.  weight_decay_l1, structured_weight (None: the
    form's default), l0_scale, sharpness: see :class:`SparseAutoencoder`
    (the structured penalty is for layer 1).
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
    x = check_features(X)
    v = check_visibility(V, x.shape)
    if groups is not None:
        check_groups(groups, x.shape[1], "groups")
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
            structured=structured and first, penalty=penalty, structured_weight=structured_weight,
            l0_scale=l0_scale, sharpness=sharpness,
            share_filters=share_filters and first, n_shared=n_shared, shared_modalities=shared_modalities,
            patch_size=patch_size if first else None,
            seed=_layer_seed(seed, layer),
        )
        data = (inputs, v) if (first and v is not None) else (inputs,)
        layer_lr = lr if lr is not None else (1.0 if optimizer == "lbfgs" else 0.05 * _init_range(ae))
        ae.history = fit(ae, loss, data, FitConfig(epochs=epochs, optimizer=optimizer, lr=layer_lr, batch_size=bs,
                                                   seed=_layer_seed(seed, 100 + layer), progress=progress,
                                                   desc=f"pre-train layer {layer + 1}/{len(sizes)}"))
        ae.eval()
        with torch.no_grad():
            inputs = ae.encode(inputs.masked_fill(~v, 0.0) if (first and v is not None) else inputs)
        stack.append(ae)
    return stack
