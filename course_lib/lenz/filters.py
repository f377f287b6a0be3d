"""What the first autoencoder layer learned: its filters as images, and which modalities each unit uses.

Lenz, Lee & Saxena (IJRR 2015, fig. 5) show the first-layer weights of
their network as small images per modality, and count how many modalities
each unit uses (the structured penalty drives units to few).  These are the
functions behind those figures in notebook 05.

>>> from course_lib.lenz.ssae import SparseAutoencoder
>>> ae = SparseAutoencoder(2 * 9, 4, groups=[0] * 9 + [1] * 9, seed=0)
>>> modality_usage(ae).shape
(4, 2)
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch

from course_lib.lenz.scorer import GraspScorer
from course_lib.lenz.ssae import SparseAutoencoder

__all__ = ["first_layer_filters", "filter_grid", "modality_usage"]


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
