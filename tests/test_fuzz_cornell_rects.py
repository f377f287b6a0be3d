"""Fuzz: Cornell corner files (``cornell.load_rects``) and NeuroGrasp label files (``neurograsp.load_labels``).

Each example mutates a valid file (see tests/fuzz_mutations.py); the loader
must give grasps meeting the conventions of docs/conventions.md or a ValueError /
FileNotFoundError naming the file.
"""

import pytest
from fuzz_mutations import Restore, Tally, fuzz_settings, mutated, run_loader, tally_report, valid_grasps
from hypothesis import given

from course_lib.datasets import cornell, neurograsp

REPO_TINY = __import__("pathlib").Path(__file__).resolve().parent.parent / "data" / "tiny"
TALLY = {"cornell rects": Tally("cornell rects"), "neurograsp labels": Tally("neurograsp labels")}


report = tally_report(*TALLY.values())


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A real cpos file of the tiny set, one with 1-based quirks and a NaN row, and a NeuroGrasp label file."""
    d = tmp_path_factory.mktemp("rects")
    cpos = d / "pcd0002cpos.txt"
    cpos.write_bytes((REPO_TINY / "00" / "pcd0002cpos.txt").read_bytes())
    quirks = d / "pcd0100cneg.txt"
    quirks.write_text("11 21\n15 21\n15 23\n11 23\nNaN NaN\n3 4\n5 6\n7 8\n11 23\n15 23\n15 21\n11 21\n")
    labels = d / "frame_000000.txt"
    labels.write_bytes(next((REPO_TINY / "sequences" / "seq_0000" / "labels").glob("*.txt")).read_bytes())
    return {"cpos": cpos, "quirks": quirks, "labels": labels}


@pytest.mark.parametrize("which", ["cpos", "quirks"])
@fuzz_settings(100)
@given(data=__import__("hypothesis").strategies.data())
def test_fuzz_load_rects(files, which, data):
    path = files[which]
    new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY["cornell rects"], path, lambda: cornell.load_rects(path), valid_grasps)


@fuzz_settings(100)
@given(data=__import__("hypothesis").strategies.data())
def test_fuzz_load_labels(files, data):
    path = files["labels"]
    new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY["neurograsp labels"], path, lambda: neurograsp.load_labels(path), valid_grasps)
