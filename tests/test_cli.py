"""The command line: ``python -m course_lib data|train|evaluate|doctor``."""

import subprocess
import sys

import pytest

from course_lib.__main__ import main


def test_data_builds_then_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["data", "--size", "2", "--sequences", "1", "--out", str(out), "--no-progress"]) == 0
    assert len(list((out / "sequences").iterdir())) == 1
    assert len(list(out.rglob("pcd*r.png"))) == 2
    (out / "notes.txt").write_text("mine")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["data", "--size", "2", "--out", str(other), "--no-progress"]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "mine"


def test_evaluate_prints_accuracy_and_the_threshold_table(capsys):
    assert main(["evaluate", "--data", "tiny", "--split", "test", "--seed", "0"]) == 0
    out = capsys.readouterr().out
    assert "top-1 accuracy (jaccard)" in out
    assert "seed 0" in out
    assert "IoU > 0.35" in out and "< 10 deg" in out


def test_evaluate_unknown_model_names_the_argument(capsys):
    assert main(["evaluate", "--data", "tiny", "--model", "nope"]) == 2
    assert "--model" in capsys.readouterr().err


def test_evaluate_unknown_dataset_is_a_clear_error(capsys):
    assert main(["evaluate", "--data", "no-such-set"]) == 2
    assert "no-such-set" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["data", "train", "evaluate", "doctor"])
def test_every_command_has_help(command):
    res = subprocess.run([sys.executable, "-m", "course_lib", command, "--help"], capture_output=True, text=True)
    assert res.returncode == 0
    assert "usage: python -m course_lib " + command in res.stdout


def test_doctor_reports_open3d_state(capsys):
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Open3D: ")


def test_train_lenz_has_help():
    res = subprocess.run([sys.executable, "-m", "course_lib", "train", "lenz", "--help"], capture_output=True, text=True)
    assert res.returncode == 0
    assert "usage: python -m course_lib train lenz" in res.stdout
    for flag in ("--overwrite", "--seed", "--scenes", "--epochs", "--small-sizes", "--large-sizes", "--no-pretrain",
                 "--label-smoothing"):
        assert flag in res.stdout


TINY_LENZ = ["--data", "tiny", "--scenes", "4", "--val-scenes", "2", "--test-scenes", "2", "--patch-size", "12",
             "--small-sizes", "8,8", "--large-sizes", "8,8", "--pretrain-epochs", "1", "--epochs", "1",
             "--hard-negatives", "0", "--random-negatives", "12", "--unlabelled", "4", "--threads", "1",
             "--no-progress"]


def test_train_lenz_writes_a_checkpoint_that_evaluate_reads(tmp_path, capsys):
    out = tmp_path / "lenz.pt"
    assert main(["train", "lenz", "--out", str(out), "--seed", "3", "--label-smoothing", "0.1"] + TINY_LENZ) == 0
    printed = capsys.readouterr().out
    assert "seed 3" in printed and "object-wise split" in printed
    assert "held-out top-1 accuracy (cascade" in printed and "wrote" in printed
    assert out.is_file()
    from course_lib.lenz.detector import LenzDetector

    det = LenzDetector.from_checkpoint(out)
    assert det.size == 12 and det.info["n_train_scenes"] == 4 and det.info["seed"] == 3
    assert det.info["label_smoothing"] == 0.1
    # a second run refuses to replace it
    stamp = out.stat().st_mtime_ns
    assert main(["train", "lenz", "--out", str(out)] + TINY_LENZ) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert out.stat().st_mtime_ns == stamp
    # evaluate --model lenz
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(out), "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    assert "top-1 accuracy (jaccard)" in printed and "object-wise" in printed and "note:" not in printed
    # it scores the test side of the split the detector was trained on, and says so when the seeds differ
    from course_lib import datasets
    from course_lib.lenz.detector import split_scenes

    n_test = len(split_scenes(datasets.load("tiny"), seed=3)["test"])
    assert f"{n_test} images, test split" in printed
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(out)]) == 0
    assert "trained on the split of seed 3" in capsys.readouterr().out


def test_evaluate_lenz_without_a_checkpoint_names_the_path(tmp_path, capsys):
    missing = tmp_path / "none.pt"
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(missing)]) == 2
    assert "none.pt" in capsys.readouterr().err
