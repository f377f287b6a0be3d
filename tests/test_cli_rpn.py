"""The command line of the oriented-anchor two-stage detector: ``train rpn`` and ``evaluate --model rpn_<modality>``.

The real runs train on a few tiny scenes for one epoch at one thread: they check the plumbing (split, checkpoint,
resume, held-out report, evaluate reading the file), not the accuracy, which the benchmark measures.
"""

import re
import subprocess
import sys

import pytest

from course_lib.__main__ import DETECTORS, RESUME_HINT, RPN_MODALITIES, main
from cli_helpers import table_row

# The cheapest run that still goes through every stage: 2 training scenes, 1 validation and 2 held-out scenes,
# one epoch, one thread.
TINY_RPN = ["--data", "tiny", "--scenes", "2", "--val-scenes", "1", "--test-scenes", "2", "--epochs", "1",
            "--threads", "1", "--no-progress"]


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag``'s value replaced."""
    i = argv.index(flag)
    return argv[: i + 1] + [value] + argv[i + 2:]


# --------------------------------------------------------------------------- help and argument checks
def test_train_rpn_help_names_every_option_without_markup():
    res = subprocess.run([sys.executable, "-m", "course_lib", "train", "rpn", "--help"], capture_output=True,
                         text=True)
    assert res.returncode == 0 and "`" not in res.stdout, res.stdout
    assert "usage: python -m course_lib train rpn" in res.stdout
    for flag in ("--modality", "--data", "--out", "--overwrite", "--resume", "--epochs", "--batch-size", "--lr",
                 "--seed", "--scales", "--scenes", "--no-augment", "--device", "--threads", "--no-progress",
                 "--fold", "--folds", "--fold-by"):
        assert flag in res.stdout, flag
    assert "{rgb,depth,rgd,rgbd}" in res.stdout and "data/checkpoints/rpn_MODALITY.pt" in res.stdout


def test_train_help_and_evaluate_help_list_the_rpn():
    res = subprocess.run([sys.executable, "-m", "course_lib", "train", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and re.search(r"^\s+rpn\s", res.stdout, re.M), res.stdout
    res = subprocess.run([sys.executable, "-m", "course_lib", "evaluate", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "`" not in res.stdout
    assert all(f"rpn_{m}:" in " ".join(res.stdout.split()) for m in RPN_MODALITIES), res.stdout


def test_the_cli_knows_the_detectors_modalities():
    from course_lib import rpn

    assert tuple(RPN_MODALITIES) == tuple(rpn.MODALITIES)
    assert {f"rpn_{m}" for m in rpn.MODALITIES} <= set(DETECTORS)


def test_scales_are_read_ascending(monkeypatch, tmp_path):
    """--scales 16,4,8 trains with (4, 8, 16): the anchors' order is the scales' order, so one spelling."""
    from course_lib import rpn_training

    seen = {}

    def stop(samples, modality, **kwargs):
        seen.update(kwargs, modality=modality, n=len(samples))
        raise KeyboardInterrupt

    monkeypatch.setattr(rpn_training, "train_rpn", stop)
    argv = ["train", "rpn", "--data", "tiny", "--modality", "depth", "--out", str(tmp_path / "d.pt"),
            "--scales", "16,4,8", "--no-augment", "--no-progress"]
    assert main(argv) == 130
    assert seen["scales"] == (4, 8, 16) and seen["modality"] == "depth" and seen["augment"] is False
    assert seen["device"] == "cpu" and seen["seed"] == 0 and seen["checkpoint"] == tmp_path / "d.training.pt"
    assert not {"epochs", "batch_size", "lr"} & set(seen)  # left to train_rpn's defaults when not given
    assert main(argv + ["--epochs", "3", "--batch-size", "2", "--lr", "0.01"]) == 130
    assert (seen["epochs"], seen["batch_size"], seen["lr"]) == (3, 2, 0.01)


def test_ctrl_c_says_train_rpn_resumes(monkeypatch, tmp_path, capsys):
    from course_lib import rpn_training

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rpn_training, "train_rpn", stop)
    assert main(["train", "rpn", "--data", "tiny", "--out", str(tmp_path / "x.pt"), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "interrupted: " + RESUME_HINT["train rpn"] and "--resume" in err
    assert "does not resume" in RESUME_HINT["train lenz"]


def test_an_existing_out_or_training_state_is_refused_before_anything_starts(tmp_path, capsys):
    out = tmp_path / "rpn.pt"
    out.write_bytes(b"mine")
    assert main(["train", "rpn", "--data", "tiny", "--out", str(out)]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and err.count("\n") == 1 and str(out) in err and "--overwrite" in err
    # a finished detector has no training state left to continue
    assert main(["train", "rpn", "--data", "tiny", "--out", str(out), "--resume"]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and "--resume" in err and "rpn.training.pt" in err and "--overwrite" in err
    assert main(["train", "rpn", "--data", "tiny", "--out", str(out), "--resume", "--overwrite"]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and "pick one" in err
    assert out.read_bytes() == b"mine"
    # an interrupted run's training state is not replaced without --overwrite either
    state = tmp_path / "other.training.pt"
    state.write_bytes(b"state")
    assert main(["train", "rpn", "--data", "tiny", "--out", str(tmp_path / "other.pt")]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and str(state) in err and "--resume" in err and "--overwrite" in err
    assert state.read_bytes() == b"state"


@pytest.mark.parametrize("argv, says", [
    (["--data", "test"], "--data test"),
    (["--data", "no-such-set"], "no-such-set"),
    (["--fold", "1"], "--fold"),
])
def test_data_errors_come_before_training(argv, says, tmp_path, capsys):
    out = tmp_path / "x.pt"
    base = ["--data", "tiny"] if argv[0] != "--data" else []
    assert main(["train", "rpn", "--out", str(out), "--no-progress"] + base + argv) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and err.startswith("error: ") and says in err and err.count("\n") == 1, err
    assert not out.exists()


def test_device_cuda_is_refused_where_there_is_no_gpu(tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert main(["train", "rpn", "--data", "tiny", "--device", "cuda", "--out", str(tmp_path / "x.pt")]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and "--device cuda" in err and "CPU" in err


def test_evaluate_rpn_without_its_checkpoint_names_the_path_and_the_command(tmp_path, capsys):
    missing = tmp_path / "none.pt"
    assert main(["evaluate", "--data", "tiny", "--model", "rpn_rgd", "--checkpoint", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "none.pt" in err and "train rpn --modality rgd" in err


# --------------------------------------------------------------------------- real runs on tiny
def test_train_rpn_writes_a_checkpoint_that_evaluate_reads_and_resumes(tmp_path, capsys):
    from course_lib import datasets
    from course_lib.rpn import TwoStageGraspDetector
    from course_lib.rpn_training import split_scenes

    out = tmp_path / "rpn_rgb.pt"
    assert main(["train", "rpn", "--modality", "rgb", "--out", str(out), "--seed", "3", "--scales", "8,16"]
                + TINY_RPN) == 0
    printed = capsys.readouterr().out
    parts = split_scenes(32, seed=3, ratio=0.8, val_fraction=0.1)
    assert "seed 3" in printed and "modality rgb" in printed and "anchor scales 8,16" in printed
    assert (f"image-wise split, seed 3, 80% train, 10% of it for validation: {len(parts['train'])} train (2 used), "
            f"{len(parts['val'])} validation (1 used), {len(parts['test'])} test scenes") in printed
    assert re.search(r"held-out accuracy \(rectangle metric\): top-1 [0-9.]+ \(\d+/2\), top-5 [0-9.]+ \(\d+/2\)",
                     printed), printed
    assert "wrote " + str(out) in printed
    det = TwoStageGraspDetector.from_checkpoint(out)
    assert det.info["modality"] == "rgb" and det.info["seed"] == 3 and tuple(det.info["scales"]) == (8, 16)
    assert det.info["split"]["seed"] == 3 and det.info["split"]["n_train"] == 2
    assert 0.0 <= det.info["test_top1"] <= det.info["test_top5"] <= 1.0

    # evaluate --model rpn_rgb scores the test side of the split it was trained on, top-5, mask_pca beside
    assert main(["evaluate", "--data", "tiny", "--model", "rpn_rgb", "--checkpoint", str(out), "--seed", "3",
                 "--top-k", "5", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    n_scored = sum(len(datasets.load("tiny")[int(i)]["grasps"]) > 0 for i in parts["test"])
    assert f"{len(parts['test'])} images, test split of 32 (image-wise, as train rpn splits" in printed
    assert "note:" not in printed and "top-5 accuracy (jaccard)" in printed
    row = table_row(printed, "test split (split seed 3", "rpn_rgb")
    assert len(row) == 2 and row[1] <= row[0]
    assert len(table_row(printed, "test split (split seed 3", "mask_pca")) == 2
    assert re.search(rf"rpn_rgb\s+{n_scored}\s", printed)
    # ... and says so when the split seed differs from the one it was trained on
    assert main(["evaluate", "--data", "tiny", "--model", "rpn_rgb", "--checkpoint", str(out), "--no-progress"]) == 0
    assert "trained on the split of seed 3" in capsys.readouterr().out
    # the wrong modality for the file is refused, naming the right one
    assert main(["evaluate", "--data", "tiny", "--model", "rpn_depth", "--checkpoint", str(out)]) == 2
    assert "rpn_rgb" in capsys.readouterr().err

    # the training state is gone once the detector is written
    assert not (tmp_path / "rpn_rgb.training.pt").exists()


def test_train_rpn_resumes_an_interrupted_run(tmp_path, monkeypatch, capsys):
    """Ctrl-C after the first epoch (here: while the detector is written) leaves the training state beside --out;
    --resume goes on from it to the second epoch and writes the detector."""
    from course_lib.rpn import TwoStageGraspDetector

    out, state = tmp_path / "rpn_depth.pt", tmp_path / "rpn_depth.training.pt"
    argv = ["train", "rpn", "--modality", "depth", "--out", str(out), "--no-augment"]
    real_save = TwoStageGraspDetector.save

    def interrupted(self, path, overwrite=False):
        raise KeyboardInterrupt

    monkeypatch.setattr(TwoStageGraspDetector, "save", interrupted)
    assert main(argv + TINY_RPN) == 130
    assert "--resume" in capsys.readouterr().err
    assert state.is_file() and not out.exists()
    monkeypatch.setattr(TwoStageGraspDetector, "save", real_save)
    assert main(argv + ["--resume"] + _with(TINY_RPN, "--epochs", "2")) == 0
    printed = capsys.readouterr().out
    assert f"resuming from {state}" in printed and "wrote" in printed
    assert TwoStageGraspDetector.from_checkpoint(out).info["epochs"] == 2
    assert not state.exists()
    # a resumed run must repeat the modality and scales
    monkeypatch.setattr(TwoStageGraspDetector, "save", interrupted)
    assert main(argv + ["--overwrite"] + TINY_RPN) == 130
    capsys.readouterr()
    assert main(_with(argv, "--modality", "rgb") + ["--resume"] + TINY_RPN) == 2
    err = capsys.readouterr().err
    assert "modality depth" in err and "--modality" in err


def test_train_rpn_on_a_cornell_folder_fold(tmp_path, capsys):
    """A real-layout Cornell folder: the train side of an object-wise fold, brought to 260 x 346; evaluate on the
    same folder says which fold's held-out side is fair."""
    from real_folders import write_cornell

    write_cornell(tmp_path / "cornell")
    out = tmp_path / "rpn_depth.pt"
    assert main(["train", "rpn", "--modality", "depth", "--data", str(tmp_path / "cornell"), "--fold", "1",
                 "--folds", "3", "--fold-by", "object", "--epochs", "1", "--threads", "1", "--no-progress",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "cornell folder, fold 1 of 3 (object-wise, seed 0)" in printed and "260 x 346" in printed
    assert "4 train (4 used), 0 validation (0 used), 2 test scenes" in printed
    assert re.search(r"top-1 [0-9.]+ \(\d+/2\)", printed), printed
    assert main(["evaluate", "--data", str(tmp_path / "cornell"), "--model", "rpn_depth", "--checkpoint", str(out),
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "note: the checkpoint was trained on the train side of fold 1 of 3" in printed
    assert "--fold 1 --folds 3 --fold-by object" in printed
    assert len(table_row(printed, "cornell", "rpn_depth")) == 2
    assert main(["evaluate", "--data", str(tmp_path / "cornell"), "--model", "rpn_depth", "--checkpoint", str(out),
                 "--fold", "1", "--folds", "3", "--fold-by", "object", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "note:" not in printed and "fold 1 of 3 (object-wise, seed 0): 2 test images" in printed
