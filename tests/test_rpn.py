"""The two-stage grasp detector (course_lib.rpn): inputs, shapes of every stage, fusion, output format, checkpoints."""

import numpy as np
import pytest
import torch

from course_lib.datasets import load
from course_lib.rpn import (CONFIGS, DEFAULT_SETTINGS, MODALITIES, TwoStageGraspDetector, best_per_object,
                            depth_to_255, model_input)


@pytest.fixture(scope="module")
def scene():
    return load("tiny")[0]


def _small(sample, h=64, w=80):
    """A crop of a sample (the networks are fully convolutional; a small input keeps the tests fast)."""
    return {"rgb": np.ascontiguousarray(sample["rgb"][100:100 + h, 150:150 + w]),
            "depth": np.ascontiguousarray(sample["depth"][100:100 + h, 150:150 + w]), "K": sample["K"]}


# --------------------------------------------------------------------------- input


def test_depth_to_255_golden():
    """Valid readings 0.5, 0.6, 0.7 (+ a missing one): percentiles 1 and 99 are 0.502 and 0.698, so
    0.5 -> 0 (clipped), 0.6 -> 127.5, 0.7 -> 255 (clipped); the missing reading stays 0."""
    d = np.array([[0.5, 0.6], [0.7, 0.0]], np.float32)
    out = depth_to_255(d)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, [[0, 127.5], [255, 0]], atol=1e-3)
    assert not depth_to_255(np.zeros((3, 3), np.float32)).any()  # nothing valid: all 0


def test_depth_to_255_refuses_nan():
    with pytest.raises(ValueError, match="depth"):
        depth_to_255(np.full((2, 2), np.nan, np.float32))


@pytest.mark.parametrize("modality, channels", [("rgb", 3), ("depth", 1), ("rgd", 3), ("rgbd", 6)])
def test_model_input_channels(scene, modality, channels):
    x = model_input(scene, modality)
    assert x.shape == (channels, 260, 346) and x.dtype == torch.float32
    assert -2.01 <= float(x.min()) and float(x.max()) <= 2.01  # (v / 255 - 0.5) / 0.25
    d = (torch.from_numpy(depth_to_255(scene["depth"])) / 255 - 0.5) / 0.25
    r = (torch.from_numpy(scene["rgb"].astype(np.float32)) / 255 - 0.5) / 0.25
    if modality == "rgd":  # R, G, then depth in place of B
        assert torch.allclose(x[0], r[..., 0]) and torch.allclose(x[1], r[..., 1]) and torch.allclose(x[2], d)
    if modality == "rgbd":
        assert torch.allclose(x[2], r[..., 2]) and all(torch.allclose(x[c], d) for c in (3, 4, 5))


def test_model_input_names_missing_key(scene):
    with pytest.raises(ValueError, match="depth"):
        model_input({"rgb": scene["rgb"], "K": scene["K"]}, "rgd")
    with pytest.raises(ValueError, match="modality"):
        model_input(scene, "rgbe")


# --------------------------------------------------------------------------- shapes


@pytest.mark.parametrize("modality", MODALITIES)
def test_stage_shapes_every_modality(scene, modality):
    det = TwoStageGraspDetector(modality).eval()
    x = model_input(_small(scene), modality)[None]
    with torch.no_grad():
        p3, logits, deltas = det(x)
    assert p3.shape == (1, CONFIGS["course"]["fpn_channels"], 8, 10)
    assert det.n_anchors == 24  # 4 scales x 1 ratio x 6 angles
    assert logits.shape == (1, 8 * 10 * 24) and deltas.shape == (1, 8 * 10 * 24, 5)
    assert det.anchors(p3.shape[-2:]).shape == (8 * 10 * 24, 5)
    props = det.propose(logits, deltas, det.anchors(p3.shape[-2:]), x.shape[-2:], 300, 50)
    boxes, scores = props[0]
    assert boxes.shape[1] == 5 and 0 < len(boxes) <= 50 and scores.shape == (len(boxes),)
    cls, reg = det.second_stage(det.feature_maps(x), [boxes])
    assert cls.shape == (len(boxes),) and reg.shape == (len(boxes), 5)


def test_full_size_anchor_count(scene):
    det = TwoStageGraspDetector("rgb").eval()
    with torch.no_grad():
        p3, logits, _ = det(model_input(scene, "rgb")[None])
    assert p3.shape[-2:] == (33, 44) and logits.shape == (1, 33 * 44 * 24)


@pytest.mark.parametrize("config, backbone", [("paper", "resnet"), ("course", "vgg16"), ("paper", "vgg16")])
def test_paper_config_and_vgg_forward_small_input(config, backbone):
    det = TwoStageGraspDetector("rgb", config=config, backbone=backbone).eval()
    x = torch.zeros(1, 3, 48, 64)
    with torch.no_grad():
        out = det.detect(x)
        p3, logits, _ = det(x)
    assert p3.shape == (1, CONFIGS[config]["fpn_channels"], 6, 8)
    assert logits.shape == (1, 6 * 8 * 24)
    assert out[0].shape[1] == 6


def test_rgbd_fuses_two_streams(scene):
    det = TwoStageGraspDetector("rgbd").eval()
    assert len(det.streams) == 2 and det.fuse.in_channels == 2 * det.fuse.out_channels
    w0 = det.streams[0].body.state_dict()
    w1 = det.streams[1].body.state_dict()
    assert any(not torch.equal(w0[k], w1[k]) for k in w0 if w0[k].is_floating_point())  # distinct seeds
    x = model_input(_small(scene), "rgbd")[None]
    with torch.no_grad():
        base = det.features(x)
        rgb_changed, depth_changed = x.clone(), x.clone()
        rgb_changed[:, :3] += 1.0
        depth_changed[:, 3:] += 1.0
        assert not torch.allclose(det.features(rgb_changed), base)  # both streams reach the fused map
        assert not torch.allclose(det.features(depth_changed), base)
        # the fusion is the concatenation of the two streams' p3 through the 1x1 conv
        both = torch.cat([det.streams[0](x[:, :3])[0], det.streams[1](x[:, 3:])[0]], 1)
        assert torch.allclose(torch.relu(det.fuse(both)), base)


def test_features_refuse_wrong_channels():
    det = TwoStageGraspDetector("depth")
    with pytest.raises(ValueError, match="x: expected"):
        det.features(torch.zeros(1, 3, 32, 32))


# --------------------------------------------------------------------------- output


def _assert_predictions(p):
    assert p.ndim == 2 and p.shape[1] == 6 and p.dtype == np.float64
    assert len(p) <= DEFAULT_SETTINGS["top_k"]
    assert np.all(np.diff(p[:, 5]) <= 0)  # best first
    assert np.all((-np.pi / 2 <= p[:, 4]) & (p[:, 4] < np.pi / 2))
    assert np.all(p[:, 2:4] > 0) and np.all((p[:, 5] > 0) & (p[:, 5] < 1))


@pytest.mark.parametrize("modality", ["rgb", "depth"])
def test_predict_format(scene, modality):
    det = TwoStageGraspDetector(modality)
    p = det.predict(scene)
    assert len(p) > 0
    _assert_predictions(p)
    assert det.training  # predict restores the module's mode


def test_stages(scene):
    det = TwoStageGraspDetector("rgb")
    st = det.stages(scene)
    assert set(st) == {"anchors", "rpn", "nms", "final"}
    assert st["anchors"].shape == (33 * 44 * 24, 5)
    assert 0 < len(st["rpn"]) <= DEFAULT_SETTINGS["pre_nms_test"] and st["rpn"].shape[1] == 6
    assert np.all((st["rpn"][:, 0] >= 0) & (st["rpn"][:, 0] < 346) & (st["rpn"][:, 1] >= 0) & (st["rpn"][:, 1] < 260))
    assert 0 < len(st["nms"]) <= DEFAULT_SETTINGS["post_nms_test"]
    np.testing.assert_array_equal(st["final"], det.predict(scene))
    for k in ("rpn", "nms"):
        assert np.all(np.diff(st[k][:, 5]) <= 0)


def test_best_per_object():
    m = np.zeros((10, 10), bool)
    m[:, :5] = True
    s = {"objects": [{"id": 1, "class": "a", "mask": m}, {"id": 2, "class": "b", "mask": ~m}]}
    p = np.array([[2, 2, 4, 2, 0, .9], [3, 3, 4, 2, 0, .8], [7, 2, 4, 2, 0, .75], [8, 8, 4, 2, 0, .5]])
    out = best_per_object(p, s)
    np.testing.assert_array_equal(out, p[[0, 2]])  # the best of object 1, the best of object 2 above 0.7
    assert best_per_object(p, s, threshold=0.95).shape == (0, 6)
    np.testing.assert_array_equal(best_per_object(p, {}), p[:1])  # no objects: one object, its best
    off = np.array([[20, 20, 4, 2, 0, .99]])  # on no object's mask: dropped
    assert best_per_object(off, s).shape == (0, 6)
    with pytest.raises(ValueError, match="threshold"):
        best_per_object(p, s, threshold=2)
    with pytest.raises(ValueError, match="pred"):
        best_per_object(p[::-1], s)


# --------------------------------------------------------------------------- checkpoints


def test_save_load_round_trip_identical(tmp_path, scene):
    det = TwoStageGraspDetector("rgbd", info={"note": "test"})
    path = det.save(tmp_path / "rpn.pt")
    before = det.predict(scene)
    back = TwoStageGraspDetector.from_checkpoint(path)
    np.testing.assert_array_equal(back.predict(scene), before)
    assert back.info["note"] == "test" and back.arch() == det.arch()
    assert path.stat().st_size <= 5 * 1024 * 1024  # rgbd is the largest course model
    raw = torch.load(path, weights_only=True)  # plain tensors and values only
    assert raw["weights"]["box_head.fc1.weight"].dtype == torch.float16
    with pytest.raises(FileExistsError):
        det.save(path)


def test_from_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.pt"):
        TwoStageGraspDetector.from_checkpoint(tmp_path / "nothing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        TwoStageGraspDetector.from_checkpoint(bad)
    from course_lib.train import write_state

    write_state(tmp_path / "other.pt", {"format": "something else"})
    with pytest.raises(ValueError, match="other.pt: not a TwoStageGraspDetector"):
        TwoStageGraspDetector.from_checkpoint(tmp_path / "other.pt")
    state = TwoStageGraspDetector("rgb").state()
    state["weights"]["box_head.fc1.weight"] = state["weights"]["box_head.fc1.weight"][:3]
    write_state(tmp_path / "cut.pt", state)
    with pytest.raises(ValueError, match="cut.pt.*box_head.fc1.weight"):
        TwoStageGraspDetector.from_checkpoint(tmp_path / "cut.pt")


@pytest.mark.parametrize("kwargs, name", [
    ({"modality": "rgbx"}, "modality"), ({"config": "huge"}, "config"), ({"backbone": "resnet18"}, "backbone"),
    ({"scales": []}, "scales"), ({"scales": (4, -8)}, "scales"), ({"angles": "0"}, "angles"),
    ({"ratios": (0,)}, "ratios"), ({"base_size": 0}, "base_size"), ({"settings": {"nms": 1}}, "settings"),
    ({"settings": {"rpn_nms_iou": 1.5}}, "rpn_nms_iou"), ({"settings": {"top_k": 0}}, "top_k"),
    ({"seed": -1}, "seed"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TwoStageGraspDetector(**kwargs)


def test_predict_names_missing_input(scene):
    with pytest.raises(ValueError, match="depth"):
        TwoStageGraspDetector("depth").predict({"rgb": scene["rgb"], "K": scene["K"]})
    with pytest.raises(ValueError, match="sample"):
        TwoStageGraspDetector("rgb").predict(scene["rgb"])


def test_scales_change_the_anchor_count():
    assert TwoStageGraspDetector("rgb", scales=(8, 16, 32)).n_anchors == 18
    assert TwoStageGraspDetector("rgb", scales=(4, 8, 16), angles=(0.0, 1.0)).n_anchors == 6
