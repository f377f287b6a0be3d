"""Event-camera samples and sequences: a moving camera's luminance frames fed to the DVS emulator.

``render_event_sample`` gives one RGB-D sample with the events of the
window before its RGB frame; ``render_event_sequence`` a NeuroGrasp-style
sequence, RGB frames at 30 Hz and every event between them.  The emulator
(``dvs.DVSEmulator``, a preset or a copy of an instance) is seeded from the
scene seed's own stream, so the output is deterministic.  Windows are
half-open, ``t0 <= t < t1``, as everywhere in course_lib.
"""

from __future__ import annotations

import numpy as np

from course_lib.checks import check_int
from course_lib.datasets.synthetic import render
from course_lib.datasets.synthetic.arguments import (MAX_RENDERED_FRAMES, check_frame_count, check_light, check_number,
                                                     check_seed)
from course_lib.datasets.synthetic.motion import camera_at, moving_scene
from course_lib.datasets.synthetic.scene import Scene, luminance_dn, sample_at, scene_meta
from course_lib.datasets.synthetic.seeds import EVENTS, SENSOR, stream
from course_lib.events import slice_time

__all__ = ["render_event_sample", "render_event_sequence", "emulator_for", "emulate_motion", "EVENT_WINDOW_MS",
           "EVENT_WARMUP_MS", "EVENT_RATE_HZ", "SEQUENCE_RGB_RATE_HZ", "EVENT_SPEED_MM_S"]

EVENT_WINDOW_MS = 33.0  # one RGB frame period at 30 Hz, so a sample sees what a sequence frame sees
EVENT_WARMUP_MS = 10.0  # emulated before the window: the emulator's start is not in the sample
EVENT_RATE_HZ = 1000.0  # rendered frames per second fed to the emulator
SEQUENCE_RGB_RATE_HZ = 30.0  # RGB frames of a sequence, as in NeuroGrasp
EVENT_SPEED_MM_S = (50.0, 150.0)  # default camera speeds of event samples (see render_event_sample)
EMULATE_CHUNK = 50  # rendered frames per emulator call: bounds the memory of long sequences


def emulator_params(emu) -> dict:
    """The constructor arguments (but seed) of a DVSEmulator, read from its attributes of the same names."""
    import inspect

    names = [n for n in inspect.signature(type(emu).__init__).parameters if n not in ("self", "seed")]
    missing = [n for n in names if not hasattr(emu, n)]
    if missing:
        raise ValueError(f"emulator: cannot read its parameters {missing} to make a seeded copy; pass a preset name")
    params = {}
    for n in names:
        v = getattr(emu, n)
        params[n] = v.item() if isinstance(v, np.generic) else v
    return params


def emulator_for(emulator, seed: int):
    """A fresh ``dvs.DVSEmulator`` seeded from the scene seed, and its description for meta.

    emulator: a preset name of ``DVSEmulator.from_preset`` or a DVSEmulator,
    whose parameters are copied (the instance itself is not run, so its
    state and seed are left alone).
    """
    from course_lib import dvs

    emu_seed = int(np.random.SeedSequence(seed, spawn_key=(EVENTS,)).generate_state(1, np.uint32)[0])
    if isinstance(emulator, str):
        try:
            emu = dvs.DVSEmulator.from_preset(emulator, seed=emu_seed)
        except (KeyError, ValueError) as err:
            raise ValueError(f"emulator: {emulator!r} is not a preset of dvs.DVSEmulator.from_preset ({err})") from None
        preset = emulator
    elif isinstance(emulator, dvs.DVSEmulator):
        emu, preset = dvs.DVSEmulator(**emulator_params(emulator), seed=emu_seed), None
    else:
        raise ValueError(f"emulator: expected a preset name (e.g. 'davis346') or a dvs.DVSEmulator, got {emulator!r}")
    return emu, {"preset": preset, "seed": emu_seed, **emulator_params(emu)}


def emulate_motion(scene: Scene, velocity, rate_hz: float, n_steps: int, rgb_steps, emu):
    """Render frames k = 0..n_steps at t = k / rate_hz while the camera moves and feed them to ``emu``.

    The frames go to the emulator in chunks (its state carries over), so
    memory stays bounded.  Full samples (``scene.sample_at``, sensor-noise stream j
    for the j-th) are rendered at the steps ``rgb_steps``.  Returns (events
    sorted by t, t_us (n_steps + 1,) int64, samples).
    """
    from course_lib.eventtypes import as_events

    t_s = np.arange(n_steps + 1) / rate_hz
    t_us = np.rint(t_s * 1e6).astype(np.int64)
    rgb_pos = {int(k): j for j, k in enumerate(rgb_steps)}
    events, samples = [], []
    for start in range(0, n_steps + 1, EMULATE_CHUNK):
        stop = min(start + EMULATE_CHUNK, n_steps + 1)
        frames = np.empty((stop - start, *scene.shape), np.float32)
        for k in range(start, stop):
            C = camera_at(scene, velocity, t_s[k])
            view = render.cast(scene.objects, scene.K, scene.R, C, scene.rays)
            frames[k - start] = luminance_dn(scene, view)
            if k in rgb_pos:
                samples.append(sample_at(scene, C, stream(scene.seed, SENSOR, rgb_pos[k]), view))
        events.append(emu.emulate(frames, t_us[start:stop]))
    return as_events(np.concatenate(events), "the emulator's events"), t_us, samples


def window_events(ev: np.ndarray, t0: int, t1: int) -> np.ndarray:
    """A copy of the events with t0 <= t < t1 (the window of a frame at t1)."""
    return slice_time(ev, t0, t1, check=False).copy()


def motion_meta(scene, C, speed, direction, velocity, rate_hz, emulator_meta) -> dict:
    meta = scene_meta(scene, C)
    meta.update(source="synthetic-events", sensor_size=tuple(scene.shape), speed_mm_s=speed, direction_deg=direction,
                velocity_m_s=[float(v) for v in velocity], rate_hz=float(rate_hz), emulator=emulator_meta)
    return meta


def render_event_sample(seed: int, light: str = "light", *, window_ms: float = EVENT_WINDOW_MS,
                        emulator="davis346", warmup_ms: float = EVENT_WARMUP_MS, rate_hz: float = EVENT_RATE_HZ,
                        speed_mm_s=None, direction_deg=None, shadows=False, size="davis", shape=None,
                        **scene_options) -> dict:
    """An RGB-D grasp sample with the DVS events of the ``window_ms`` before it, drawn from ``seed``.

    The camera slides over the scene of ``seed`` as in render_sequence, at
    ``speed_mm_s`` (default drawn in ``EVENT_SPEED_MM_S``, 50-150 mm/s, from
    the seed's motion stream) along ``direction_deg`` (default drawn).  The
    noise-free luminance is rendered at ``rate_hz`` (use 1 kHz or more) from
    t = 0 and fed to a DVS emulator, in the ``light`` condition: 'light' or
    'dark', where the emulator sees the dark scene's low luminance: pixels
    below the lin-log joint (20 DN) respond linearly and fire fewer events,
    the intensity-dependent photoreceptor low-pass loses a few more, and the
    shot noise, stronger in dark pixels, adds noise events.  The RGB frame is
    taken at t1, the first rendered frame at least ``warmup_ms + window_ms``
    in, and the sample keeps the events of the window
    t1 - window_ms <= t < t1 (half-open, as ``events.slice_time``);
    the ``warmup_ms`` before it keep the emulator's start out of the sample.
    NeuroGrasp integrates the events over a window before each RGB frame;
    the default window, 33 ms, is one frame period at its 30 Hz.

    Why faster than render_sequence's 10-50 mm/s: the camera is 0.4-0.8 m
    up with f = 300 px, so 30 mm/s moves the image about 0.5 px in 33 ms,
    and the davis346 preset's noise (2 Hz shot noise and 0.1 Hz leak per
    pixel, some 3-6 thousand events per window) would drown the edges; at
    50-150 mm/s the image moves 1-4 px per window and the density of events
    near edges is several times that elsewhere.

    emulator: a preset name of ``dvs.DVSEmulator.from_preset`` ('clean',
    'noisy', 'davis346') or a ``dvs.DVSEmulator`` whose parameters are used;
    either way the emulator is seeded from ``seed`` (its own stream), so the
    sample is deterministic, and the 'light' and 'dark' samples of one seed
    show the same scene, motion and pixel thresholds.  ``shadows``, ``size``,
    ``shape`` and ``scene_options`` are render_scene's.

    Returns render_scene's dict for the frame at t1 (``rgb``, ``depth``,
    ``depth_true``, ``K``, ``grasps``, ``grasp_ids``, ``neg_grasps``, ...,
    ``objects`` with the visible masks at t1, ``instances``) plus:

    * ``events``: ``EVENT_DTYPE`` array of the window, sorted by t, t in
      microseconds from the start of the emulation, x < W and y < H;
    * ``t_window_us`` (t0, t1) int microseconds, t1 the RGB frame's time;
    * ``meta``: render_scene's meta at t1 (``camera_C`` is where the camera
      is then) with ``source`` 'synthetic-events', ``sensor_size`` (H, W),
      ``speed_mm_s``, ``direction_deg``, ``velocity_m_s``, ``rate_hz``,
      ``window_ms``, ``warmup_ms`` (the actual lead-in, t0 / 1000),
      ``emulator`` {preset (None for an instance), seed, parameters}.

    Cost: 44 rendered frames at the defaults, about 0.23 s per sample on
    one core, two thirds of it rendering and a third emulating.

    >>> s = render_event_sample(2)
    >>> s["rgb"].shape, s["t_window_us"], s["meta"]["sensor_size"]
    ((260, 346, 3), (10000, 43000), (260, 346))
    >>> bool(np.all((s["events"]["t"] >= 10000) & (s["events"]["t"] < 43000)))
    True
    """
    seed = check_seed(seed)
    window_ms = check_number(window_ms, "window_ms")
    warmup_ms = check_number(warmup_ms, "warmup_ms", positive=False)
    rate_hz = check_number(rate_hz, "rate_hz")
    check_light(light)
    check_frame_count((warmup_ms + window_ms) * rate_hz / 1000.0, "window_ms")
    n_steps = max(int(np.ceil((warmup_ms + window_ms) * rate_hz / 1000.0 - 1e-9)), 1)
    emu, emu_meta = emulator_for(emulator, seed)
    scene, speed, direction, velocity = moving_scene(seed, n_steps / rate_hz, speed_mm_s, direction_deg, light,
                                                     shadows, size, shape, scene_options, EVENT_SPEED_MM_S)
    ev, t_us, (sample,) = emulate_motion(scene, velocity, rate_hz, n_steps, [n_steps], emu)
    t1 = int(t_us[-1])
    t0 = t1 - int(round(window_ms * 1000.0))
    C = camera_at(scene, velocity, n_steps / rate_hz)
    sample["meta"] = motion_meta(scene, C, speed, direction, velocity, rate_hz, emu_meta)
    sample["meta"].update(window_ms=float(window_ms), warmup_ms=t0 / 1000.0)
    sample["events"] = window_events(ev, t0, t1)
    sample["t_window_us"] = (t0, t1)
    return sample


def render_event_sequence(seed: int, light: str = "light", *, n_rgb_frames: int = 3,
                          rgb_rate_hz: float = SEQUENCE_RGB_RATE_HZ, emulator="davis346",
                          rate_hz: float = EVENT_RATE_HZ, speed_mm_s=None, direction_deg=None, shadows=False,
                          size="davis", shape=None, **scene_options) -> dict:
    """A NeuroGrasp-style sequence: RGB frames at ``rgb_rate_hz`` and the DVS events between them.

    The motion, scene, light condition and emulator are render_event_sample's.
    The emulation starts at t = 0 (the emulator's first frame) and runs to
    the last RGB frame; the RGB frames are at j / rgb_rate_hz for j = 1 ..
    ``n_rgb_frames`` (on the nearest rendered frame), so each has a full
    frame period of events before it: frame j's window is half-open,
    t_{j-1} <= t < t_j (t_0 = 0), as ``neurograsp.load_sequence`` cuts it.
    An event stamped at exactly t_j belongs to frame j + 1's window, so the
    stream ends before the last frame: the events the emulator stamps at
    exactly ``rgb_t_us[-1]`` (crossings in its last half microsecond,
    rounded up, and shot noise) would be in no window and are left out.
    (GraspLab's choice; the alternative, a closed last window, would make
    the last frame the only one whose window includes its own time.)

    Returns a dict ready for ``neurograsp.save_sequence``:

    * ``rgb_frames`` (F, H, W, 3) uint8, ``rgb_t_us`` (F,) int64,
      ``depth`` (F, H, W) float32 metres (0.0 missing), ``instances``
      (F, H, W) uint16;
    * ``labels``: F arrays (M_f, 5) of positive grasps, ``neg_labels``: F
      arrays of negatives, ``objects_per_frame``: F lists of object dicts;
    * ``events``: the events of all the windows, ``EVENT_DTYPE`` sorted,
      0 <= t < rgb_t_us[-1];
    * ``K`` 3x3, ``sensor_size`` (H, W);
    * ``meta``: render_event_sample's meta at t = 0 (``camera_C`` the
      start) plus ``rgb_rate_hz`` and ``duration_s``.

    >>> q = render_event_sequence(2, n_rgb_frames=2)
    >>> q["rgb_frames"].shape, q["rgb_t_us"].tolist(), q["sensor_size"]
    ((2, 260, 346, 3), [33000, 67000], (260, 346))
    """
    seed = check_seed(seed)
    n_rgb_frames = check_int(n_rgb_frames, "n_rgb_frames", low=1, high=MAX_RENDERED_FRAMES)
    rate_hz = check_number(rate_hz, "rate_hz")
    rgb_rate_hz = check_number(rgb_rate_hz, "rgb_rate_hz")
    if rgb_rate_hz > rate_hz:
        raise ValueError(f"rgb_rate_hz: {rgb_rate_hz} is above rate_hz {rate_hz}; RGB frames lie on the high-rate grid")
    check_light(light)
    check_frame_count(n_rgb_frames * rate_hz / rgb_rate_hz, "n_rgb_frames")
    rgb_steps = np.rint(np.arange(1, int(n_rgb_frames) + 1) * rate_hz / rgb_rate_hz).astype(np.int64)
    n_steps = int(rgb_steps[-1])
    emu, emu_meta = emulator_for(emulator, seed)
    scene, speed, direction, velocity = moving_scene(seed, n_steps / rate_hz, speed_mm_s, direction_deg, light,
                                                     shadows, size, shape, scene_options, EVENT_SPEED_MM_S)
    ev, t_us, samples = emulate_motion(scene, velocity, rate_hz, n_steps, rgb_steps, emu)
    ev = window_events(ev, 0, int(t_us[n_steps]))  # half-open: what the frame windows tile
    meta = motion_meta(scene, scene.C0, speed, direction, velocity, rate_hz, emu_meta)
    meta.update(rgb_rate_hz=float(rgb_rate_hz), duration_s=n_steps / rate_hz)
    return {
        "rgb_frames": np.stack([s["rgb"] for s in samples]),
        "rgb_t_us": t_us[rgb_steps],
        "depth": np.stack([s["depth"] for s in samples]),
        "instances": np.stack([s["instances"] for s in samples]),
        "labels": [s["grasps"] for s in samples],
        "neg_labels": [s["neg_grasps"] for s in samples],
        "objects_per_frame": [s["objects"] for s in samples],
        "events": ev,
        "K": scene.K.copy(),
        "sensor_size": tuple(scene.shape),
        "meta": meta,
    }
