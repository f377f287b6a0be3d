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

__all__ = ["SHAPES", "SCENE_DEFAULTS", "FRAMINGS", "PRESETS", "MAX_TILT_DEG", "check_framing", "check_seed",
           "check_range", "check_number", "check_light", "check_frame_count", "resolve_shape", "check_families",
           "check_n_objects", "scene_args"]

SHAPES = {"davis": (260, 346), "cornell": (480, 640)}
MAX_TILT_DEG = 50.0  # the largest camera tilt from straight down render_scene accepts

# How the camera frames the table (render_scene's ``framing``).  Each entry gives the ranges drawn from the
# seed when the caller does not fix them:
# * 'table': today's view: 0.4-0.8 m above the table, nearly straight down, 1-5 objects spread over the view;
# * 'oblique': the same heights, tilted 15-45 deg about a random axis, 1-5 objects;
# * 'close': 1-2 objects filling ``coverage`` of the image: the camera height is solved from the objects'
#   footprint area (``scene.make_scene``), tilt 0-30 deg;
# * 'far': Cornell's oblique far view: the camera ``distance_m`` from the table along its optical axis,
#   tilted 30-45 deg so that the image top is the far side (axis 180 +- 15 deg), 1-2 objects near the middle
#   of the view; with Cornell's field of view the range runs ~0.8 m at the bottom to ~1.45 m at the top.
FRAMINGS = {
    "table": dict(camera_height_m=(0.4, 0.8), tilt_deg=(0.0, 4.0), n_objects=(1, 5)),
    "oblique": dict(camera_height_m=(0.4, 0.8), tilt_deg=(15.0, 45.0), n_objects=(1, 5)),
    "close": dict(coverage=(0.10, 0.40), tilt_deg=(0.0, 30.0), n_objects=(1, 2)),
    "far": dict(distance_m=(0.95, 1.1), tilt_deg=(30.0, 45.0), n_objects=(1, 2), axis_deg=(165.0, 195.0)),
}
# render_scene's presets: the image size, the mix of framings drawn per seed (probabilities) and the table.
# None is the default build mix: mostly near top-down (teachable), some oblique and some close views.
PRESETS = {
    None: dict(size=None, mix={"table": 0.6, "oblique": 0.25, "close": 0.15}, table_pattern=None),
    "cornell": dict(size="cornell", mix={"far": 0.5, "close": 0.5}, table_pattern="plain"),
}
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


# the scene options of render_sequence / render_event_sample (render_scene's defaults)
SCENE_DEFAULTS = dict(families=None, n_objects=None, camera_height_m=None, tilt_deg=None, touching=None,
                      max_opening_m=0.08, jaw_m=0.018, margin_m=0.005, framing=None, preset=None,
                      table_pattern=None)


def check_framing(framing, preset) -> dict:
    """The framing mix ``{name: probability}`` of render_scene's ``framing`` and ``preset``.

    framing: None (the preset's mix) or one of FRAMINGS; preset: None or 'cornell'.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset: expected None or one of {[k for k in PRESETS if k]}, got {preset!r}")
    if framing is None:
        return dict(PRESETS[preset]["mix"])
    return {check_choice(framing, "framing", tuple(FRAMINGS)): 1.0}


def scene_args(size, shape, light, shadows, families=None, n_objects=None, camera_height_m=None, tilt_deg=None,
               touching=None, max_opening_m=0.08, jaw_m=0.018, margin_m=0.005, framing=None, preset=None,
               table_pattern=None) -> tuple[tuple[int, int], dict]:
    """render_scene's arguments checked: ((H, W), the keywords of ``scene.make_scene``).

    n_objects, camera_height_m and tilt_deg: None takes the framing's range.
    A preset's size replaces the default size 'davis' (an explicit ``shape`` wins).
    """
    from course_lib.datasets.synthetic.render import TABLE_PATTERNS

    mix = check_framing(framing, preset)
    if PRESETS[preset]["size"] is not None and shape is None and isinstance(size, str) and size == "davis":
        size = PRESETS[preset]["size"]
    if table_pattern is None:
        table_pattern = PRESETS[preset]["table_pattern"]
    else:
        table_pattern = check_choice(table_pattern, "table_pattern", TABLE_PATTERNS)
    check_light(light, ("light", "dark", "random"))
    if shadows not in (True, False, "random"):
        raise ValueError(f"shadows: expected True, False or 'random', got {shadows!r}")
    if touching not in (None, True, False):
        raise ValueError(f"touching: expected None (drawn), True or False, got {touching!r}")
    kw = dict(
        families=check_families(families),
        n_objects=None if n_objects is None else check_n_objects(n_objects),
        camera_height_m=None if camera_height_m is None else check_range(camera_height_m, "camera_height_m", 0.2, 2.0),
        tilt_deg=None if tilt_deg is None else check_range(tilt_deg, "tilt_deg", 0.0, MAX_TILT_DEG),
        framing_mix=mix,
        table_pattern=table_pattern,
        touching=touching,
        light=light,
        shadows=shadows,
        max_opening_m=check_number(max_opening_m, "max_opening_m"),
        jaw_m=check_number(jaw_m, "jaw_m"),
        margin_m=check_number(margin_m, "margin_m", positive=False),
    )
    return resolve_shape(size, shape), kw
