"""Widget callbacks: one ``views.events.encoding_view`` call per encoding on 1 M events at 260 x 346.

The event-window explorer redraws on every slider step, so one update (cut
the window, encode it, colour it, PNG-encode it) must take at most 150 ms
(the issue's budget) on one core (``python -m benchmarks`` pins numeric
libraries to one thread).  The window covers the whole stream, so all 1 M
events are encoded: the worst case.

The events are realistic and sorted: the DVS emulator ('noisy' preset:
mismatch, low-pass, leak and shot noise) on a synthetic table scene seen by
a camera sliding at 0.4 m/s (edges of objects and table texture, plus
noise), with the stream repeated back to back in time until it holds 1 M
events.
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Row, best_time

SENSOR = (260, 346)
TARGET_MS = 150.0


def realistic_events(n: int, duration_s: float = 0.1, seed: int = 3) -> np.ndarray:
    """``n`` sorted EVENT_DTYPE events of an emulated moving scene (tiled in time to reach n)."""
    from course_lib.datasets import synthetic
    from course_lib.dvs import DVSEmulator

    seq = synthetic.render_sequence(seed, duration_s=duration_s, speed_mm_s=400.0)
    base = DVSEmulator.from_preset("noisy", seed=seed).emulate(seq["frames"], seq["t_us"])
    if base.size == 0:  # pragma: no cover - the scene always moves
        raise RuntimeError("the emulator gave no events")
    span = int(seq["t_us"][-1]) + 1
    reps = -(-n // base.size)
    tiles = []
    for r in range(reps):
        tile = base.copy()
        tile["t"] += r * span
        tiles.append(tile)
    return np.concatenate(tiles)[:n]


def run(quick: bool) -> list[Row]:
    from course_lib.views import events as event_views

    n = 1_000_000
    ev = realistic_events(n, duration_s=0.05 if quick else 0.1)
    t_end = int(ev["t"][-1])
    window = t_end - int(ev["t"][0]) + 1  # the whole stream
    repeat = 3 if quick else 7
    rows = []
    for enc in event_views.ENCODINGS:
        event_views.encoding_view(ev, SENSOR, t_end, window, enc)  # warm-up
        ms = 1000.0 * best_time(lambda e=enc: event_views.encoding_view(ev, SENSOR, t_end, window, e), repeat=repeat)
        rows.append(Row(f"encoding_view {enc}, 1M events 260x346", ms, "ms", f"target {TARGET_MS:.0f} ms",
                        TARGET_MS, higher_is_better=False, target=1.0,
                        note=f"slice + encode + colour + PNG, best of {repeat}"))
    return rows
