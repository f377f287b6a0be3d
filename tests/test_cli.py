"""The command line: ``python -m course_lib data|train|evaluate|doctor``."""

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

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


def test_evaluate_says_which_split_it_scored_and_why(capsys):
    """The baseline is fitted on the train side, so the CLI scores the 6 held-out images of tiny's
    32 (image-wise, 80 % train) and says why; notebook 01 scores all 32, which --split all does."""
    from course_lib.datasets import splits

    n_test = len(splits.image_wise(32, ratio=0.8, seed=0)[1])
    assert main(["evaluate", "--data", "tiny"]) == 0
    out = capsys.readouterr().out
    assert f"{n_test} images, test split of 32 (image-wise" in out
    assert "why this split: mask_centre is fitted on the 26 train images" in out
    assert "--split all" in out and "notebook 01" in out
    assert main(["evaluate", "--data", "tiny", "--split", "all"]) == 0
    out = capsys.readouterr().out
    assert "32 images, all split of 32" in out
    assert re.search(r"accuracy \(jaccard\): [0-9.]+  \(\d+/32\)", out)  # the accuracy counts all 32 images


def test_evaluate_unknown_model_names_the_argument(capsys):
    assert main(["evaluate", "--data", "tiny", "--model", "nope"]) == 2
    assert "--model" in capsys.readouterr().err


def test_evaluate_unknown_dataset_is_a_clear_error(capsys):
    assert main(["evaluate", "--data", "no-such-set"]) == 2
    assert "no-such-set" in capsys.readouterr().err


def test_help_lists_each_command_once_and_speaks_of_what_exists():
    res = subprocess.run([sys.executable, "-m", "course_lib", "--help"], capture_output=True, text=True)
    assert res.returncode == 0
    lines = res.stdout.splitlines()
    for command in ("data", "train", "evaluate", "doctor"):
        assert sum(line.split()[:1] == [command] for line in lines) == 1, res.stdout
    assert "`" not in res.stdout and "arrive with" not in res.stdout and "grade" not in res.stdout


@pytest.mark.parametrize("command", [["data"], ["train"], ["train", "lenz"], ["evaluate"], ["doctor"]])
def test_help_has_no_rst_markup(command):
    res = subprocess.run([sys.executable, "-m", "course_lib", *command, "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "`" not in res.stdout, res.stdout


BAD_ARGUMENTS = [
    (["data", "--size", "99999999999999999999"], "--size"),
    (["data", "--size", "-3"], "--size"),
    (["data", "--size", "medium"], "--size"),
    (["data", "--size", "2", "--sequences", "99999999999"], "--sequences"),
    (["train", "lenz", "--threads", "-2"], "--threads"),
    (["train", "lenz", "--epochs", "-1"], "--epochs"),
    (["train", "lenz", "--ratio", "1.5"], "--ratio"),
    (["evaluate", "--top-k", "0"], "--top-k"),
    (["evaluate", "--model", "nope"], "--model"),
    (["evaluate", "--seed", "x"], "--seed"),
]


@pytest.mark.parametrize("argv, flag", BAD_ARGUMENTS)
def test_bad_arguments_fail_at_once_in_one_line_naming_the_flag(argv, flag, capsys):
    """Checked while parsing: no banner, one line on stderr naming the option, exit status 2."""
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and flag in err, err


def test_a_library_error_is_one_line_without_a_traceback():
    res = subprocess.run([sys.executable, "-m", "course_lib", "evaluate", "--data", "no-such-set"],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1 and "no-such-set" in res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""


@pytest.mark.parametrize("where", ["under-a-file", "proc"])
def test_an_unwritable_checkpoint_is_refused_before_training(where, tmp_path, capsys):
    if where == "proc":
        if not Path("/proc/self").is_dir():
            pytest.skip("no /proc on this system")
        out = Path("/proc/lenz.pt")
    else:
        (tmp_path / "a-file").write_text("not a folder")
        out = tmp_path / "a-file" / "lenz.pt"
    assert main(["train", "lenz", "--data", "tiny", "--out", str(out)]) == 2
    printed, err = capsys.readouterr()
    assert printed == ""  # no "training the Lenz detector" banner: nothing started
    assert err.startswith("error: --out: cannot write") and str(out) in err and err.count("\n") == 1
    assert not out.exists()


def test_data_into_a_foreign_folder_is_refused_before_the_banner(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("mine")
    assert main(["data", "--size", "2", "--out", str(tmp_path), "--no-progress"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "not a GraspLab build" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_ctrl_c_prints_how_to_resume_and_exits_130(tmp_path):
    """A real SIGINT while data builds: one line that says to run the same command again, status 130."""
    out = tmp_path / "set"
    cmd = [sys.executable, "-m", "course_lib", "data", "--size", "200", "--sequences", "0", "--out", str(out),
           "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.rglob("pcd*r.png")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, "the build ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines() == ["interrupted: the build is resumable: run the same command again to finish it"]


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


# The cheapest settings that still exercise every stage: 2 training scenes, 1 validation and 1 held-out scene,
# 8-unit networks on 12-px patches, one epoch each; --ratio 0.95 leaves 2 test scenes of tiny for evaluate.
TINY_LENZ = ["--data", "tiny", "--scenes", "2", "--val-scenes", "1", "--test-scenes", "1", "--patch-size", "12",
             "--small-sizes", "8,8", "--large-sizes", "8,8", "--pretrain-epochs", "1", "--epochs", "1",
             "--hard-negatives", "0", "--random-negatives", "12", "--unlabelled", "4", "--threads", "1",
             "--ratio", "0.95", "--no-progress"]


def test_train_lenz_writes_a_checkpoint_that_evaluate_reads(tmp_path, capsys):
    out = tmp_path / "lenz.pt"
    assert main(["train", "lenz", "--out", str(out), "--seed", "3", "--label-smoothing", "0.1"] + TINY_LENZ) == 0
    printed = capsys.readouterr().out
    assert "seed 3" in printed and "object-wise split" in printed
    assert "held-out top-1 accuracy (cascade" in printed and "wrote" in printed
    assert out.is_file()
    from course_lib.lenz.detector import LenzDetector

    det = LenzDetector.from_checkpoint(out)
    assert det.size == 12 and det.info["n_train_scenes"] == 2 and det.info["seed"] == 3
    assert det.info["label_smoothing"] == 0.1
    # a second run refuses to replace it, before it trains
    stamp = out.stat().st_mtime_ns
    assert main(["train", "lenz", "--out", str(out)] + TINY_LENZ) == 2
    refused = capsys.readouterr()
    assert "--overwrite" in refused.err and refused.out == ""
    assert out.stat().st_mtime_ns == stamp
    # evaluate --model lenz
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(out), "--seed", "3",
                 "--ratio", "0.95"]) == 0
    printed = capsys.readouterr().out
    assert "top-1 accuracy (jaccard)" in printed and "object-wise" in printed and "note:" not in printed
    # it scores the test side of the split the detector was trained on, and says so when the seeds differ
    from course_lib import datasets
    from course_lib.lenz.detector import split_scenes

    n_test = len(split_scenes(datasets.load("tiny"), seed=3, ratio=0.95)["test"])
    assert f"{n_test} images, test split" in printed
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(out), "--ratio", "0.95"]) == 0
    assert "trained on the split of seed 3" in capsys.readouterr().out


def test_evaluate_lenz_without_a_checkpoint_names_the_path(tmp_path, capsys):
    missing = tmp_path / "none.pt"
    assert main(["evaluate", "--data", "tiny", "--model", "lenz", "--checkpoint", str(missing)]) == 2
    assert "none.pt" in capsys.readouterr().err
