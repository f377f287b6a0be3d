"""Lenz, Lee & Saxena (IJRR 2015)'s grasp detector, with Wang et al. (2016)'s changes as options.

One stage per module, in the order a detection runs:

* ``patches``: the input channels (``lenz_channels``: depth, YUV, normals;
  ``wang_channels``: RGB, XYZ, normals) and ``extract_patches``, which cuts a
  grasp rectangle out as an upright 24 x 24 patch with its validity mask;
* ``whitening``: ``fit_whitening`` and ``whiten`` (Lenz's case-wise scheme
  with the visible-fraction scaling, or Wang's per-modality one);
* ``ssae``: ``SparseAutoencoder``, ``pretrain_stack`` (greedy, unlabelled,
  with the multimodal structured penalty), ``GraspScorer`` and ``fine_tune``;
* ``search``: ``sliding_window_candidates``, ``cascade_search`` (small net,
  then the large net on the best 100) and ``closed_loop_search`` (Wang's
  two-stage closed loop as a cross-entropy loop);
* ``detector``: ``LenzDetector`` (``predict``, ``save``, ``from_checkpoint``)
  and ``train_lenz``;
* ``views``: the figures notebook 05 draws (patches per channel, filters,
  score heat maps, the cascade and the closed-loop rounds, the final grasp).

Names load on first use, so ``import course_lib.lenz`` costs nothing and
only the parts that need torch import it.

>>> from course_lib import lenz
>>> lenz.sliding_window_candidates.__module__
'course_lib.lenz.search'
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    # patches
    "lenz_channels": "patches",
    "wang_channels": "patches",
    "channel_layout": "patches",
    "modality_names": "patches",
    "extract_patches": "patches",
    # whitening
    "WhiteningStats": "whitening",
    "fit_whitening": "whitening",
    "whiten": "whitening",
    "feature_groups": "whitening",
    # the networks
    "SIZES": "ssae",
    "SparseAutoencoder": "ssae",
    "pretrain_stack": "ssae",
    "GraspScorer": "ssae",
    "fine_tune": "ssae",
    "scorer_state": "ssae",
    "scorer_from_state": "ssae",
    "first_layer_filters": "ssae",
    "filter_grid": "ssae",
    "modality_usage": "ssae",
    # the search
    "SearchResult": "search",
    "lenz_step_px": "search",
    "grasp_size_grid": "search",
    "mask_fraction": "search",
    "valid_candidates": "search",
    "sliding_window_candidates": "search",
    "exhaustive_search": "search",
    "cascade_search": "search",
    "angle_mean_std": "search",
    "geometry_seeds": "search",
    "closed_loop_search": "search",
    # the detector
    "DEFAULT_CHECKPOINT": "detector",
    "LenzDetector": "detector",
    "Explanation": "detector",
    "training_rectangles": "detector",
    "unlabelled_rectangles": "detector",
    "train_lenz": "detector",
    "evaluate_detector": "detector",
    "split_scenes": "detector",
    "synthetic_object_ids": "detector",
}
_SUBMODULES = ("patches", "whitening", "ssae", "search", "detector", "views")

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
        return getattr(module, name)
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(__all__) | set(_SUBMODULES))
