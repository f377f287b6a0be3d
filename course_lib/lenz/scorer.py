"""The grasp scorer: a pre-trained stack of autoencoders with a logistic unit on top, fine-tuned on labels.

Lenz, Lee & Saxena (IJRR 2015): after greedy pre-training
(``course_lib.lenz.ssae.pretrain_stack``), the encoders are kept, one
logistic output unit is put on top, and the whole network is fine-tuned on
graspable / not-graspable patches, with the pre-training's weight penalties
kept (:func:`fine_tune`).  :func:`scorer_state` / :func:`scorer_from_state`
turn a scorer into plain values and tensors for a checkpoint and back.

>>> import numpy as np
>>> from course_lib.lenz.ssae import SparseAutoencoder
>>> s = GraspScorer([SparseAutoencoder(6, 3, seed=0)])
>>> s.score(np.zeros((2, 6), np.float32)).tolist()     # an untrained scorer says 0.5
[0.5, 0.5]
"""

from __future__ import annotations

import copy
from typing import Sequence

import numpy as np
import torch
from torch import nn

from course_lib.lenz.ssae import SparseAutoencoder, check_features, check_visibility
from course_lib.train import FitConfig, History, fit, load_model_state

__all__ = ["GraspScorer", "fine_tune", "scorer_state", "scorer_from_state"]

_STATE_KIND = "GraspScorer"
_STATE_VERSION = 1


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
        x = check_features(X)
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
    weight decay and, for a layer pre-trained with ``structured=True``, its
    structured penalty (Lenz's multimodal group regularisation, or the
    layer's ``penalty`` form), scaled as in pre-training.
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
    x = check_features(X)
    if x.shape[1] != scorer.n_in:
        raise ValueError(f"X: expected {scorer.n_in} features per row, got {x.shape[1]}")
    t = _check_labels(y, x.shape[0], "y")
    v = check_visibility(V, x.shape)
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
        xv = check_features(val[0], "val[0]")
        if xv.shape[1] != scorer.n_in:
            raise ValueError(f"val[0]: expected {scorer.n_in} features per row, got {xv.shape[1]}")
        val_data = (xv, _check_labels(val[1], xv.shape[0], "val[1]"))

        def metric(model, vd):
            return {"accuracy": float(((model(vd[0]) > 0).float() == vd[1]).float().mean())}

    cfg = FitConfig(epochs=epochs, optimizer=optimizer, lr=lr, batch_size=bs, seed=seed, progress=progress,
                    desc="fine-tune")
    hist = fit(scorer, loss, (x, t), cfg, checkpoint=checkpoint, resume=resume, overwrite=overwrite,
               val_data=val_data, metric_fn=metric,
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
# checkpoint state
# --------------------------------------------------------------------------


def _architecture(scorer: GraspScorer) -> dict:
    return {"layers": [layer.config() for layer in scorer.layers]}


def _legacy_layer_config(cfg: dict, where: str) -> dict:
    """A layer config written before issue 10, in today's terms.

    Those configs name no ``penalty``: their structured penalty was GraspLab's size-weighted L1
    of each modality's max, so they load with ``penalty='weighted_l1'`` (and their recorded
    ``structured_weight``).  Their ``share_filters=True`` meant tying the channels inside each
    modality (R = G = B), which no longer exists: ValueError, retrain.
    """
    if "penalty" in cfg:
        return cfg
    if cfg.get("share_filters"):
        raise ValueError(f"{where}: this layer was trained with GraspLab's old within-modality filter tying "
                         "(share_filters before issue 10, R = G = B), which was replaced by Wang's colour-depth "
                         "sharing; retrain it")
    return {**cfg, "penalty": "weighted_l1"}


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


def scorer_from_state(state: dict, where: str = "state") -> GraspScorer:
    """Rebuild a :class:`GraspScorer` (in eval mode) from :func:`scorer_state`'s dict.

    ValueError naming ``where`` (and the layer or tensor) for a state that
    does not describe a scorer: a wrong kind or version, an unknown or bad
    layer setting, a missing, extra or wrongly shaped tensor.

    >>> s = GraspScorer([SparseAutoencoder(4, 2, seed=0)])
    >>> s2 = scorer_from_state(scorer_state(s))
    >>> bool(torch.equal(s2.layers[0].weight, s.layers[0].weight))
    True
    """
    if not isinstance(state, dict) or state.get("kind") != _STATE_KIND:
        raise ValueError(f"{where}: not a GraspScorer state (expected the dict of scorer_state)")
    if state.get("version") != _STATE_VERSION:
        raise ValueError(f"{where}: version {state.get('version')!r}, this code reads version {_STATE_VERSION}")
    configs = state.get("layers")
    if not isinstance(configs, (list, tuple)) or not configs:
        raise ValueError(f"{where}: 'layers' must be a non-empty list of layer configs")
    layers = []
    for i, cfg in enumerate(configs):
        if not isinstance(cfg, dict):
            raise ValueError(f"{where}: layers[{i}]: expected a dict of settings, got {type(cfg).__name__}")
        cfg = _legacy_layer_config(cfg, f"{where}: layers[{i}]")
        try:
            layers.append(SparseAutoencoder(**cfg))
        except (TypeError, ValueError) as err:  # an unknown or mistyped setting
            raise ValueError(f"{where}: layers[{i}]: bad layer config ({err})") from None
    try:
        scorer = GraspScorer(layers)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    load_model_state(scorer, state.get("state_dict"), f"{where}: state_dict")
    return scorer.eval()
