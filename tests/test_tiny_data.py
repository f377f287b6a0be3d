"""data/tiny is what the generator makes today: a change to the renderer or the emulator that
would change the committed data fails here, with the command that rebuilds it."""

import json
from pathlib import Path

import numpy as np

from course_lib.datasets import cornell, neurograsp
from course_lib.datasets import synthetic as sy

TINY = Path(__file__).resolve().parent.parent / "data" / "tiny"
REBUILD = ("data/tiny is stale: rebuild it with `rm -r data/tiny/0* data/tiny/sequences && "
           "python -c \"from course_lib.datasets import synthetic; synthetic.build('data/tiny', 'tiny', seed=0)\"`")


def _manifest():
    return json.loads((TINY / "manifest.json").read_text())


def test_a_tiny_scene_renders_again_from_its_seed():
    entry = _manifest()["scenes"][3]
    stored = cornell.load_sample(TINY, entry["index"])
    again = sy.render_scene(entry["seed"], light=entry["light"], shadows=entry["shadows"])
    assert np.array_equal(stored["rgb"], again["rgb"]), REBUILD
    np.testing.assert_allclose(stored["depth"], again["depth"], atol=2.0 ** -12, err_msg=REBUILD)


def test_a_tiny_sequence_emulates_again_from_its_seed():
    entry = _manifest()["sequences"][1]
    stored = neurograsp.load_events(TINY / entry["path"] / "events.txt")
    again = sy.render_event_sequence(entry["seed"], entry["light"], n_rgb_frames=entry["n_frames"],
                                     emulator=entry["emulator"], shadows=entry["shadows"])["events"]
    assert len(stored) > 0
    assert np.array_equal(stored, again[again["t"] <= stored["t"].max()]), REBUILD


def test_the_tiny_manifest_is_what_build_writes_today(tmp_path):
    """The committed manifest, byte for byte, is the one ``build('data/tiny', 'tiny', seed=0)`` writes when it
    finishes (so the format marker and ``"status": "complete"`` that ``datasets.load`` checks are current)."""
    from course_lib.datasets.synthetic import builder, manifest

    n, name = sy.BUILD_SIZES["tiny"], "tiny"
    doc = builder._new_manifest(n, name, 0, builder._scene_entries(0, n),
                                builder._sequence_entries(0, sy.SEQUENCE_COUNTS["tiny"], name))
    manifest.write_manifest(tmp_path, manifest.with_status(doc, manifest.COMPLETE))
    assert manifest.is_complete(_manifest())
    assert (TINY / "manifest.json").read_bytes() == (tmp_path / "manifest.json").read_bytes(), REBUILD
