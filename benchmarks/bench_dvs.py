"""DVS emulator: speed against a re-implementation of v2e's EventEmulator, the issue's targets, timestamp exactness.

The peer is **a re-implementation of v2e's ``EventEmulator``**, not v2e
itself: v2e (Hu, Liu, Delbruck, CVPRW 2021) cannot be installed here, so
``benchmarks/v2e_reimpl.py`` re-implements its ``generate_events`` loop from
v2e's source (torch on the CPU, float32, one full-frame pass per event
iteration, shot noise per iteration, leak, low-pass, refractory period).
Every figure beside it says "v2e re-impl".  Both run on one thread
(``python -m benchmarks`` pins torch and numpy to one), on the same frames,
with the same parameters.

Modes, each timed as the best process CPU time of a few runs, ours and the
peer's alternately (so that the load of a shared machine falls on both alike;
both are single-threaded, and CPU time leaves out the waits for a core):

* **1 kHz**: ``synthetic.render_sequence`` frames at 1 kHz (a camera sliding
  over a tabletop at 150 mm/s), 1 s (0.2 s with ``--quick``);
* **30 Hz**: the same scene rendered at 30 Hz (video rate, no upsampling),
  2 s (61 frames, also with ``--quick``): edges jump pixels between frames,
  so pixels fire several events per interval;
* each with v2e's **'clean'** and **'noisy'** parameter presets
  (``DVSEmulator.from_preset``; the peer gets the same numbers).

The issue asks for >= 3x the peer in every mode.  Rendering is not timed.  Short
runs weigh the emulators' start-up (drawing the threshold patterns) more, so
the ratios of a few dozen frames are lower than those of a second.
Also: per-pixel event counts of the two with equal fixed thresholds
(Pearson r), the issue's throughput targets, and timestamp errors on
per-pixel log-linear ramps with closed-form crossings ``t_k = k C / |r|``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._harness import Row, best_time
from benchmarks.v2e_reimpl import V2EReimplEmulator
from course_lib.dvs import DVSEmulator
from course_lib.eventtypes import empty_events

PEER = "v2e re-impl (not v2e)"


def v2e_to_events(raw: np.ndarray) -> np.ndarray:
    """The peer's (N, 4) float32 [t s, x, y, p] as ``EVENT_DTYPE``, t rounded to the microsecond, sorted."""
    ev = empty_events(len(raw))
    ev["t"] = np.rint(raw[:, 0].astype(np.float64) * 1e6).astype(np.int64)
    ev["x"], ev["y"], ev["p"] = raw[:, 1], raw[:, 2], raw[:, 3]
    return ev[np.argsort(ev["t"], kind="stable")]


def _ramp_scene(n_pix=4096, n_frames=101, dt_us=1000, seed=0):
    """Per-pixel log-linear ramps: frames (T, 64, 64) and each pixel's signed log rate r (1/us).

    |r| is uniform in 2..8 per second (up or down), starts uniform in 50..110 DN: over 0.1 s
    every pixel stays above 20 DN, in the log region of lin_log, where t_k = k C / |r| holds.
    """
    rng = np.random.default_rng(seed)
    side = int(np.sqrt(n_pix))
    rate = rng.uniform(2.0, 8.0, side * side) * rng.choice([-1.0, 1.0], side * side) * 1e-6
    i0 = rng.uniform(50.0, 110.0, side * side)
    t = np.arange(n_frames, dtype=np.int64) * dt_us
    frames = i0[None, :] * np.exp(rate[None, :] * t[:, None])
    return frames.reshape(n_frames, side, side), t, rate.reshape(side, side)


def _timestamp_error_us(ev, rate, c) -> float:
    """Mean |t - t_k| over events, t_k = k * c / |r| for the k-th event of its pixel."""
    w = rate.shape[1]
    pix = ev["y"].astype(np.int64) * w + ev["x"]
    order = np.lexsort((ev["t"], pix))
    pix, t = pix[order], ev["t"][order]
    starts = np.r_[0, np.flatnonzero(np.diff(pix)) + 1]
    k = np.arange(pix.size) - np.repeat(starts, np.diff(np.r_[starts, pix.size])) + 1
    t_true = k * c / np.abs(rate.ravel()[pix])
    return float(np.mean(np.abs(t - t_true)))


def _counts(ev, shape) -> np.ndarray:
    return np.bincount(ev["y"].astype(np.int64) * shape[1] + ev["x"], minlength=shape[0] * shape[1])


def _best_pair(ours, peer, repeat: int) -> tuple[float, float]:
    """Best CPU times (s) of two callables, run alternately ``repeat`` times.

    Process CPU time, not wall time: both run on one thread, and on a shared
    machine the wall clock also counts the time spent waiting for a core.
    """
    best = [float("inf"), float("inf")]
    for _ in range(repeat):
        for i, fn in enumerate((ours, peer)):
            t0 = time.process_time()
            fn()
            best[i] = min(best[i], time.process_time() - t0)
    return best[0], best[1]


def _speed_rows(frames, t, mode: str, repeat: int) -> list[Row]:
    rows = []
    for preset in ("clean", "noisy"):
        params = DVSEmulator.from_preset(preset, seed=1).params
        n_ours = len(DVSEmulator(**params).emulate(frames, t))
        n_peer = len(V2EReimplEmulator.from_params(params, seed=1).emulate(frames, t))
        s_ours, s_peer = _best_pair(lambda: DVSEmulator(**params).emulate(frames, t),
                                    lambda: V2EReimplEmulator.from_params(params, seed=1).emulate(frames, t), repeat)
        rows.append(Row(f"dvs {mode} {preset}: emulate (CPU s)", s_ours, "s", PEER, s_peer, higher_is_better=False,
                        target=3.0, note=(f"{len(frames)} frames 260x346, v2e's '{preset}' preset in both; "
                                          f"{n_ours} vs {n_peer} events; peer re-implements v2e's EventEmulator, "
                                          "v2e itself cannot be installed here")))
    return rows


def run(quick: bool) -> list[Row]:
    from course_lib.datasets import synthetic as sy

    repeat = 1 if quick else 3
    duration = 0.2 if quick else 1.0
    seq = sy.render_sequence(0, duration_s=duration, speed_mm_s=150.0)  # 1 kHz, 260 x 346 float32 DN
    frames, t = seq["frames"], seq["t_us"]
    seq30 = sy.render_sequence(0, duration_s=2.0, rate_hz=30.0, speed_mm_s=150.0)  # 61 frames, cheap to render
    rows = (_speed_rows(frames, t, "1 kHz", max(repeat, 2))
            + _speed_rows(seq30["frames"], seq30["t_us"], "30 Hz", 3 if quick else 5))  # short runs: more repeats

    # counts: equal fixed thresholds (sigma 0), noise off; the two lin-logs differ only below 20 DN
    ours = DVSEmulator(sigma_thres=0.0).emulate(frames, t)
    peer = v2e_to_events(V2EReimplEmulator(sigma_thres=0.0).emulate(frames, t))
    r = float(np.corrcoef(_counts(ours, frames.shape[1:]), _counts(peer, frames.shape[1:]))[0, 1])
    rows.append(Row("dvs per-pixel counts vs v2e re-impl (r)", r, "", "identical counts", 1.0,
                    higher_is_better=True, note=f"1 kHz, C = 0.2 fixed, noise off; {len(ours)} vs {len(peer)} events"))

    px_updates = (len(frames) - 1) * frames[0].size
    s_clean = best_time(lambda: DVSEmulator(sigma_thres=0.0).emulate(frames, t), repeat=repeat)
    rows.append(Row("dvs pixel-updates/s vs target", px_updates / s_clean / 1e6, "M/s", "target 20M/s", 20.0,
                    higher_is_better=True, target=1.0, note="one core, noise off, 1 kHz"))
    n_noisy = len(DVSEmulator.from_preset("davis346", seed=1).emulate(frames, t))
    s_noisy = best_time(lambda: DVSEmulator.from_preset("davis346", seed=1).emulate(frames, t), repeat=repeat)
    rows.append(Row("dvs 1 s of 1 kHz DAVIS346, all noise", s_noisy / duration, "s", "target 5 s", 5.0,
                    higher_is_better=False, target=1.0,
                    note=("davis346 preset: mismatch, 300 Hz low-pass, leak, shot noise, 1 ms refractory; "
                          f"{n_noisy} events" + ("; quick: 0.2 s measured, x5" if quick else ""))))

    c = 0.2
    for label, (ramp, t_ramp, rate) in (("1 kHz", _ramp_scene()), ("30 Hz", _ramp_scene(n_frames=4, dt_us=33_333,
                                                                                         seed=1))):
        err_ours = _timestamp_error_us(DVSEmulator(sigma_thres=0.0).emulate(ramp, t_ramp), rate, c)
        err_peer = _timestamp_error_us(v2e_to_events(V2EReimplEmulator(sigma_thres=0.0).emulate(ramp, t_ramp)),
                                       rate, c)
        rows.append(Row(f"dvs timestamp error, {label} ramps", err_ours, "us", PEER + " shared instants", err_peer,
                        higher_is_better=False,
                        note="mean |t - t_k| over all events, 64x64 pixels with random log slopes, 0.1 s"))
    return rows
