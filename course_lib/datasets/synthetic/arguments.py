"""Argument checks of the synthetic generator's public functions: sizes, ranges, families, counts.

``scene_args`` turns render_scene's scene arguments into the checked
keywords of ``scene.make_scene``; ``SCENE_DEFAULTS`` are their defaults
(render_sequence and render_event_sample take them as ``scene_options``).
Every failure is a ValueError whose message starts with the argument's name;
numbers and seeds go through ``course_lib.checks``.
"""

from __future__ import annotations

import numpy as np

from course_lib.checks import MAX_SENSOR_SIDE, check_choice, check_float, check_seed
from course_lib.datasets.synthetic.shapes import FAMILIES

__all__ = ["SHAPES", "SCENE_DEFAULTS", "check_seed", "check_range", "check_number", "check_light", "check_frame_count",
           "resolve_shape",
           "check_families", "check_n_objects", "scene_args"]

SHAPES = {"davis": (260, 346), "cornell": (480, 640)}
MAX_SIDE_PX = MAX_SENSOR_SIDE  # the largest image side render_scene makes (the largest sensor side)
MAX_RENDERED_FRAMES = 20_000  # the most frames one motion call renders: 20 s at 1 kHz (render_sequence keeps them all)


def check_range(value, name: str, lo: float, hi: float) -> tuple[float, float]:
    """A number or a (low, high) pair inside [lo, hi], as a (low, high) pair of floats."""
    try:
        pair = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        pair = np.zeros(0)
    if pair.ndim == 0:
        pair = np.array([pair, pair])
    if pair.shape != (2,) or not np.all(np.isfinite(pair)) or pair[0] > pair[1] or pair[0] < lo or pair[1] > hi:
        raise ValueError(f"{name}: expected a number or a (low, high) pair within [{lo}, {hi}], got {value!r}")
    return float(pair[0]), float(pair[1])


def check_number(value, name: str, lo: float = 0.0, positive: bool = True) -> float:
    """A finite float > lo (positive) or >= lo (``checks.check_float``), or ValueError naming ``name``."""
    v = check_float(value, name, low=lo)
    if positive and v <= lo:
        raise ValueError(f"{name}: expected a finite number > {lo}, got {value!r}")
    return v


def check_frame_count(n_frames: float, name: str) -> None:
    """ValueError naming ``name`` if a call would render more than MAX_RENDERED_FRAMES frames (``n_frames``)."""
    if not n_frames <= MAX_RENDERED_FRAMES:
        raise ValueError(f"{name}: asks for {n_frames:.4g} rendered frames; at most MAX_RENDERED_FRAMES = "
                         f"{MAX_RENDERED_FRAMES} per call (20 s at 1 kHz)")


def check_light(light, allowed=("light", "dark")) -> str:
    """The light condition ``light`` if it is one of ``allowed``, or ValueError naming 'light'."""
    return check_choice(light, "light", allowed)


def resolve_shape(size, shape) -> tuple[int, int]:
    """The image (H, W) of render_scene's ``size`` ('davis', 'cornell' or (H, W)), or ``shape`` if given.

    Each side must be 16..MAX_SIDE_PX pixels.
    """
    if shape is not None:
        size = shape
    if isinstance(size, str):
        if size not in SHAPES:
            raise ValueError(f"size: expected one of {list(SHAPES)} or an (H, W) pair, got {size!r}")
        return SHAPES[size]
    try:
        h, w = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size: expected one of {list(SHAPES)} or an (H, W) pair, got {size!r}") from None
    if h < 16 or w < 16:
        raise ValueError(f"size: images must be at least 16 x 16 pixels, got {(h, w)}")
    if h > MAX_SIDE_PX or w > MAX_SIDE_PX:
        raise ValueError(f"size: images may be at most {MAX_SIDE_PX} x {MAX_SIDE_PX} pixels, got {(h, w)}")
    return h, w


def check_families(families) -> tuple[str, ...]:
    """render_scene's ``families``: None (all of FAMILIES), a name or a non-empty list of names."""
    if families is None:
        return FAMILIES
    if isinstance(families, str):
        families = [families]
    families = tuple(families)
    bad = [f for f in families if f not in FAMILIES]
    if not families or bad:
        raise ValueError(f"families: expected a non-empty list from {list(FAMILIES)}, got {list(families)!r}")
    return families


def check_n_objects(n_objects) -> tuple[int, int]:
    """render_scene's ``n_objects``: an int or an inclusive (low, high) pair within 1..8."""
    pair = np.atleast_1d(np.asarray(n_objects, dtype=object))
    if pair.shape == (1,):
        pair = np.array([pair[0], pair[0]], dtype=object)
    ok = pair.shape == (2,) and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in pair)
    if not ok or not 1 <= pair[0] <= pair[1] <= 8:
        raise ValueError(f"n_objects: expected an integer or a (low, high) pair within 1..8, got {n_objects!r}")
    return int(pair[0]), int(pair[1])


SCENE_DEFAULTS = dict(families=None, n_objects=(1, 5), camera_height_m=(0.4, 0.8), tilt_deg=(0.0, 4.0),
                      touching=None, max_opening_m=0.08, jaw_m=0.018, margin_m=0.005)


def scene_args(size, shape, light, shadows, families, n_objects, camera_height_m, tilt_deg, touching,
               max_opening_m, jaw_m, margin_m) -> tuple[tuple[int, int], dict]:
    """render_scene's arguments checked: ((H, W), the keywords of ``scene.make_scene``)."""
    check_light(light, ("light", "dark", "random"))
    if shadows not in (True, False, "random"):
        raise ValueError(f"shadows: expected True, False or 'random', got {shadows!r}")
    if touching not in (None, True, False):
        raise ValueError(f"touching: expected None (drawn), True or False, got {touching!r}")
    kw = dict(
        families=check_families(families),
        n_objects=check_n_objects(n_objects),
        camera_height_m=check_range(camera_height_m, "camera_height_m", 0.2, 2.0),
        tilt_deg=check_range(tilt_deg, "tilt_deg", 0.0, 20.0),
        touching=touching,
        light=light,
        shadows=shadows,
        max_opening_m=check_number(max_opening_m, "max_opening_m"),
        jaw_m=check_number(jaw_m, "jaw_m"),
        margin_m=check_number(margin_m, "margin_m", positive=False),
    )
    return resolve_shape(size, shape), kw
