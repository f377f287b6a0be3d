"""Motion sequences: the camera of one synthetic scene slides parallel to the table.

``moving_scene`` draws the scene and its motion (speed and direction from
the seed's motion stream); ``render_sequence`` renders the high-rate
luminance frames an event camera sees, and full RGB-D samples with labels
at a lower rate (as in the NeuroGrasp set-up).
"""

from __future__ import annotations

import numpy as np

from course_lib.datasets.synthetic import render
from course_lib.datasets.synthetic.arguments import (SCENE_DEFAULTS, check_frame_count, check_number, check_seed,
                                                     scene_args)
from course_lib.datasets.synthetic.scene import Scene, luminance_dn, make_scene, object_dicts, render_view, scene_meta
from course_lib.datasets.synthetic.seeds import MOTION, SENSOR, stream

__all__ = ["render_sequence", "moving_scene", "camera_at"]


def moving_scene(seed: int, duration_s: float, speed_mm_s, direction_deg, light, shadows, size, shape,
                 scene_options: dict, speed_range_mm_s=(10.0, 50.0)) -> tuple[Scene, float, float, np.ndarray]:
    """The scene of a camera moving for ``duration_s``: (scene, speed mm/s, direction deg, velocity (2,) m/s).

    Speed (default drawn uniformly in ``speed_range_mm_s``) and direction
    (default drawn in 0-360 deg) come from the seed's motion stream; see
    render_sequence.
    """
    unknown = sorted(set(scene_options) - set(SCENE_DEFAULTS))
    if unknown:
        raise ValueError(f"scene_options: unknown options {unknown}; render_scene takes {sorted(SCENE_DEFAULTS)}")
    opts = {**SCENE_DEFAULTS, **scene_options}
    shape, kw = scene_args(size, shape, light, shadows, **opts)

    motion = stream(seed, MOTION)
    u_speed, u_dir = motion.random(2)
    lo, hi = speed_range_mm_s
    speed = lo + (hi - lo) * u_speed if speed_mm_s is None else check_number(speed_mm_s, "speed_mm_s", positive=False)
    direction = (360.0 * u_dir if direction_deg is None
                 else check_number(direction_deg, "direction_deg", -np.inf, positive=False))
    velocity = speed / 1000.0 * np.array([np.cos(np.radians(direction)), np.sin(np.radians(direction))])
    travel = float(np.hypot(*velocity) * duration_s)
    return make_scene(seed, shape, travel_m=travel, **kw), float(speed), float(direction), velocity


def camera_at(scene: Scene, velocity: np.ndarray, t_s: float) -> np.ndarray:
    """The camera centre (3,) at time t_s of a camera moving at ``velocity`` (m/s) parallel to the table."""
    return scene.C0 + np.array([velocity[0] * t_s, velocity[1] * t_s, 0.0])


def render_sequence(seed: int, *, duration_s: float = 0.1, rate_hz: float = 1000.0, speed_mm_s=None,
                    direction_deg=None, rgb_rate_hz: float = 30.0, light: str = "light", shadows=False,
                    size="davis", shape=None, **scene_options) -> dict:
    """The scene of ``seed`` seen by a camera sliding parallel to the table.

    The scene is ``render_scene(seed, ...)``'s (the same objects, textures
    and camera height and tilt); only the camera moves, at ``speed_mm_s``
    (default drawn in 10-50 mm/s) along ``direction_deg`` (default drawn;
    0 is table +x, which moves the image content left), as in the NeuroGrasp
    set-up.  ``scene_options`` are render_scene's (families, n_objects,
    camera_height_m, tilt_deg, touching, max_opening_m, jaw_m, margin_m,
    framing, preset, table_pattern), with render_scene's defaults (the
    default framing mix; framing='table' keeps the camera near top-down).

    Frames are rendered at ``rate_hz`` (use 1 kHz or more for event
    emulation) at t = 0, 1/rate, ... up to ``duration_s`` inclusive; RGB
    frames at ``rgb_rate_hz``, on the nearest high-rate frame.

    Returns a dict:

    * ``frames`` (T, H, W) float32: linear luminance as the sensor sees it,
      in digital numbers 0..255 (gain and vignetting applied, clipped at
      255), noise-free and not quantised -- the DVS emulator adds its own
      noise; ``t_us`` (T,) int64 microseconds;
    * ``rgb_frames`` (F, H, W, 3) uint8 with sensor noise, ``rgb_t_us``
      (F,) int64 and ``rgb_index`` (F,) their positions in ``frames``;
    * ``labels``: F arrays (M_f, 5) of positive grasps at each RGB frame,
      ``label_ids``: F arrays (M_f,) int64, the index of each grasp in the
      scene's grasp list (the same physical grasp has the same index in
      every frame), ``neg_labels``: F arrays (M'_f, 5);
    * ``depth`` (F, H, W) float32 metres (noisy, 0.0 missing) and
      ``instances`` (F, H, W) uint16 at each RGB frame; ``objects_per_frame``:
      F lists of object dicts (as render_scene's, masks of that frame);
    * ``K`` 3x3; ``meta``: render_scene's meta at t = 0 plus
      ``speed_mm_s``, ``direction_deg``, ``velocity_m_s`` [vx, vy] (table
      frame), ``duration_s``, ``rate_hz``, ``rgb_rate_hz``.

    With less than 1 cm of travel the first RGB frame equals render_scene's
    image of the same seed and options pixel for pixel (further travel needs
    a larger table texture).

    >>> seq = render_sequence(1, duration_s=0.01)
    >>> seq["frames"].shape, seq["t_us"][:3].tolist(), seq["rgb_t_us"].tolist()
    ((11, 260, 346), [0, 1000, 2000], [0])
    """
    seed = check_seed(seed)
    duration_s = check_number(duration_s, "duration_s")
    rate_hz = check_number(rate_hz, "rate_hz")
    rgb_rate_hz = check_number(rgb_rate_hz, "rgb_rate_hz")
    if rgb_rate_hz > rate_hz:
        raise ValueError(f"rgb_rate_hz: {rgb_rate_hz} is above rate_hz {rate_hz}; RGB frames lie on the high-rate grid")
    check_frame_count(duration_s * rate_hz + 1, "duration_s")
    scene, speed, direction, velocity = moving_scene(seed, duration_s, speed_mm_s, direction_deg, light, shadows,
                                                     size, shape, scene_options)

    t_s, t_us, rgb_index = _frame_times(duration_s, rate_hz, rgb_rate_hz)
    frames, at_rgb = _render_frames(scene, seed, velocity, t_s, rgb_index)
    meta = scene_meta(scene, scene.C0)
    meta.update(speed_mm_s=float(speed), direction_deg=float(direction), velocity_m_s=[float(v) for v in velocity],
                duration_s=float(duration_s), rate_hz=float(rate_hz), rgb_rate_hz=float(rgb_rate_hz),
                frames_unit="linear luminance, digital numbers 0..255, noise-free")
    return {
        "frames": frames,
        "t_us": t_us,
        "rgb_frames": np.stack(at_rgb["rgb"]),
        "rgb_t_us": t_us[rgb_index],
        "rgb_index": rgb_index,
        "labels": at_rgb["labels"],
        "label_ids": at_rgb["label_ids"],
        "neg_labels": at_rgb["neg_labels"],
        "depth": np.stack(at_rgb["depth"]),
        "instances": np.stack(at_rgb["instances"]),
        "objects_per_frame": at_rgb["objects"],
        "K": scene.K.copy(),
        "meta": meta,
    }


def _frame_times(duration_s: float, rate_hz: float, rgb_rate_hz: float):
    """render_sequence's frame times: (t_s (T,) seconds, t_us (T,) int64, rgb_index (F,) int64 into them)."""
    n_frames = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    t_s = np.arange(n_frames) / rate_hz
    t_us = np.rint(t_s * 1e6).astype(np.int64)
    n_rgb = int(np.floor(duration_s * rgb_rate_hz + 1e-9)) + 1
    rgb_index = np.unique(np.minimum(np.rint(np.arange(n_rgb) * rate_hz / rgb_rate_hz).astype(np.int64), n_frames - 1))
    return t_s, t_us, rgb_index


def _render_frames(scene: Scene, seed: int, velocity, t_s, rgb_index) -> tuple[np.ndarray, dict]:
    """The luminance frames (T, H, W) float32 at the times t_s, and the full renders at ``rgb_index``.

    The j-th full render takes its sensor noise from stream (SENSOR, j) of
    the seed.  Returns (frames, {"rgb", "depth", "instances", "labels",
    "label_ids", "neg_labels", "objects": one list entry per RGB frame}).
    """
    frames = np.empty((len(t_s), *scene.shape), np.float32)
    at_rgb = {key: [] for key in ("rgb", "depth", "instances", "labels", "label_ids", "neg_labels", "objects")}
    rgb_set = {int(k): j for j, k in enumerate(rgb_index)}
    for k in range(len(t_s)):
        C = camera_at(scene, velocity, t_s[k])
        view = render.cast(scene.objects, scene.K, scene.R, C, scene.rays)
        frames[k] = luminance_dn(scene, view)
        if k in rgb_set:
            out = render_view(scene, C, stream(seed, SENSOR, rgb_set[k]), view)
            at_rgb["rgb"].append(out["rgb"])
            at_rgb["depth"].append(out["depth"])
            at_rgb["instances"].append(out["instances"])
            at_rgb["labels"].append(out["grasps"])
            at_rgb["label_ids"].append(out["grasp_index"].astype(np.int64))
            at_rgb["neg_labels"].append(out["neg_grasps"])
            at_rgb["objects"].append(object_dicts(scene, out["instances"]))
    return frames, at_rgb
