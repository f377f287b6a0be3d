"""The command line: ``python -m course_lib data|train|evaluate|doctor``."""

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from course_lib.__main__ import main
from cli_helpers import table_row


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
    from course_lib.datasets import load

    n_pos = sum(len(s["grasps"]) > 0 for s in load("tiny"))  # only scenes with a positive count, as in Cornell
    assert f"{32 - n_pos} of the 32 images have no positive grasp and are left out" in out
    assert re.search(rf"accuracy \(jaccard\): [0-9.]+  \(\d+/{n_pos}\)", out)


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
    # train rpn and evaluate --model rpn_* (issue 11)
    (["train", "rpn", "--modality", "rgbdd"], "--modality"),
    (["train", "rpn", "--modality", "RGB"], "--modality"),
    (["train", "rpn", "--scales", "4,x"], "--scales"),
    (["train", "rpn", "--scales", "0,8"], "--scales"),
    (["train", "rpn", "--scales", "8,8,16"], "--scales"),
    (["train", "rpn", "--scales", "4,1000"], "--scales"),
    (["train", "rpn", "--scales", ""], "--scales"),
    (["train", "rpn", "--epochs", "0"], "--epochs"),
    (["train", "rpn", "--batch-size", "-1"], "--batch-size"),
    (["train", "rpn", "--lr", "0"], "--lr"),
    (["train", "rpn", "--lr", "nan"], "--lr"),
    (["train", "rpn", "--ratio", "1"], "--ratio"),
    (["train", "rpn", "--device", "gpu"], "--device"),
    (["train", "rpn", "--threads", "0"], "--threads"),
    (["train", "rpn", "--fold-by", "scene"], "--fold-by"),
    (["evaluate", "--model", "rpn_rgbx"], "--model"),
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


# --------------------------------------------------------------------------- issue 10: evaluate's new reports


def test_evaluate_prints_top1_at_iou_025_and_035_with_mask_pca_beside(capsys):
    """The summary table has the two thresholds outside checks use, for the model and the mask_pca rule."""
    assert main(["evaluate", "--data", "tiny", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"scenes\s+IoU > 0\.25\s+IoU > 0\.35", out)
    centre = table_row(out, "test split (split seed 0, set seed 0)", "mask_centre")
    pca = table_row(out, "test split (split seed 0, set seed 0)", "mask_pca")
    assert len(centre) == len(pca) == 2 and all(0 <= v <= 1 for v in centre + pca)
    assert centre[1] <= centre[0] and pca[1] <= pca[0]  # a stricter IoU never scores more
    assert main(["evaluate", "--data", "tiny", "--baseline", "none", "--iou", "0.3", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "mask_pca" not in out and re.search(r"IoU > 0\.30", out)


def test_evaluate_mask_pca_model(capsys):
    assert main(["evaluate", "--data", "tiny", "--model", "mask_pca", "--split", "all", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "evaluating 'mask_pca'" in out and re.search(r"top-1 accuracy \(jaccard\): [0-9.]+", out)
    assert len(table_row(out, "all split (split seed 0", "mask_pca")) == 2


def test_evaluate_reports_the_fresh_test_set_beside_the_split(monkeypatch, capsys):
    """--fresh on scores datasets.ensure('test') too (here a stand-in: the tiny set itself, built from seed 0),
    counting only scenes with a positive grasp, and prints its seed beside the split's."""
    from course_lib import datasets

    calls = []

    def fake_ensure(name, progress=True, split=None):
        calls.append((name, progress))
        return datasets.load("tiny")

    monkeypatch.setattr(datasets, "ensure", fake_ensure, raising=False)
    assert main(["evaluate", "--data", "tiny", "--fresh", "on", "--fresh-scenes", "5", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert calls == [("test", False)]
    assert "fresh-seed test set" in out and "5 scenes with a positive grasp scored" in out
    assert "test split (split seed 0, set seed 0)" in out  # the split seed and the set's build seed
    row = table_row(out, "fresh test set (set seed 0)", "mask_centre")
    assert len(row) == 2
    assert len(table_row(out, "fresh test set (set seed 0)", "mask_pca")) == 2
    calls.clear()
    assert main(["evaluate", "--data", "tiny", "--no-progress"]) == 0  # auto: not for tiny
    assert calls == [] and "fresh" not in capsys.readouterr().out


def test_evaluate_on_a_jacquard_folder(tmp_path, capsys):
    """A real-layout Jacquard folder: found by its file names, cropped to 256 x 192 and resized to the
    synthetic 260 x 346, K (Jacquard's assumed camera) mapped and printed.  mask_pca's rule fits these bars'
    labels (across the bar at its centre), so it scores every scene; the old CLI could not read the folder."""
    from real_folders import write_jacquard

    write_jacquard(tmp_path, n_models=2, per_model=2, shape=(256, 256))
    assert main(["evaluate", "--data", str(tmp_path), "--model", "mask_pca", "--baseline", "mask_centre",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "jacquard folder" in out and "all 4 images" in out
    assert "box (x0, y0, w, h) = (0, 32, 256, 192) of 256 x 256" in out
    assert "resized to 260 x 346 (synthetic_default geometry" in out
    assert "K: jacquard_assumed_60deg" in out
    assert table_row(out, "jacquard", "mask_pca") == [1.0, 1.0]
    assert len(table_row(out, "jacquard", "mask_centre")) == 2
    assert main(["evaluate", "--data", str(tmp_path), "--jacquard-depth", "stereo", "--fold", "1", "--folds", "2",
                 "--fold-by", "object", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "fold 1 of 2 (object-wise, seed 0): 2 test images" in out


def test_evaluate_lenz_on_a_jacquard_folder(tmp_path, capsys):
    """The shipped Lenz detector runs on a 1024 x 1024 Jacquard scene brought to its 260 x 346 geometry."""
    from real_folders import write_jacquard

    write_jacquard(tmp_path, n_models=1, per_model=1, shape=(1024, 1024))
    assert main(["evaluate", "--data", str(tmp_path), "--model", "lenz", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "box (x0, y0, w, h) = (0, 127, 1024, 769) of 1024 x 1024" in out
    assert len(table_row(out, "jacquard", "lenz")) == 2 and len(table_row(out, "jacquard", "mask_pca")) == 2


def test_evaluate_on_a_cornell_folder_with_its_folds(tmp_path, capsys):
    """A real-layout Cornell copy (point clouds, GG-CNN range TIFFs, z.txt, no meta.json): depth from the point
    cloud, K fitted to it, and image- or object-wise folds of splits."""
    from real_folders import write_cornell

    write_cornell(tmp_path)
    assert main(["evaluate", "--data", str(tmp_path), "--model", "mask_pca", "--fold", "0", "--folds", "3",
                 "--fold-by", "object", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "cornell folder" in out and "fold 0 of 3 (object-wise, seed 0): 2 test images" in out
    assert "K: pointcloud_fit (fx 70.0, fy 70.0, cx 31.5, cy 23.5)" in out and "depth from pointcloud" in out
    assert len(table_row(out, "cornell", "mask_pca")) == 2
    assert main(["evaluate", "--data", str(tmp_path), "--fold", "2", "--folds", "3", "--no-progress"]) == 0
    assert "fold 2 of 3 (image-wise, seed 0): 2 test images" in capsys.readouterr().out


def test_evaluate_folder_errors_name_the_argument(tmp_path, capsys):
    from real_folders import write_cornell

    write_cornell(tmp_path / "c", n=3)
    assert main(["evaluate", "--data", str(tmp_path / "c"), "--fold", "3", "--folds", "3"]) == 2
    assert "--fold: 3 is not one of the 3 folds" in capsys.readouterr().err
    (tmp_path / "c" / "z.txt").unlink()
    assert main(["evaluate", "--data", str(tmp_path / "c"), "--fold", "0", "--folds", "3", "--fold-by", "object"]) == 2
    assert "z.txt" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("x")
    assert main(["evaluate", "--data", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "--data" in err and "Jacquard" in err and "Cornell" in err
    assert main(["evaluate", "--data", "tiny", "--iou", "0.25,2"]) == 2
    assert "--iou" in capsys.readouterr().err


def test_train_lenz_passes_the_penalty_form(tmp_path, monkeypatch, capsys):
    """--penalty reaches train_lenz (default 'lenz', Lenz 2015's form; 'weighted_l1' is GraspLab's old one)."""
    from course_lib.lenz import training

    seen = []

    def stop(*args, **kwargs):
        seen.append(kwargs.get("penalty"))
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "train_lenz", stop)
    for flags, want in (([], "lenz"), (["--penalty", "weighted_l1"], "weighted_l1")):
        assert main(["train", "lenz", "--data", "tiny", "--out", str(tmp_path / "x.pt"), "--no-progress", *flags]) == 130
        assert seen[-1] == want
    assert main(["train", "lenz", "--penalty", "l2"]) == 2 and "--penalty" in capsys.readouterr().err
