"""Tests for course_lib.lenz.detector: predictions, checkpoints, training rectangles and a tiny training run.

A tiny detector (patch size 12, networks of 8 + 8 hidden units, one or two
epochs) is trained once on six scenes of data/tiny; nothing here asserts an
accuracy, only that every stage runs and its outputs are well formed.  The
shipped checkpoint, data/checkpoints/lenz.pt, is loaded and run on a tiny
scene.
"""

import numpy as np
import pytest
import torch

from course_lib.datasets import load
from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector
from course_lib.lenz.evaluation import evaluate_detector
from course_lib.lenz.rectangles import training_rectangles, unlabelled_rectangles
from course_lib.lenz.search import lenz_step_px, mask_fraction
from course_lib.lenz.training import split_scenes, synthetic_object_ids, train_lenz
from course_lib.lenz.vote import neighbourhood_vote
from course_lib.metrics import grasp_correct

TINY_TRAIN = dict(size=12, small_sizes=(8, 8), large_sizes=(8, 8), pretrain_epochs=1, finetune_epochs=2,
                  n_random=16, n_unlabelled=4, hard_negative_rounds=1, hard_negative_scenes=2,
                  hard_negative_epochs=1, progress=False)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny():
    ds = load("tiny")
    return [ds[i] for i in range(len(ds))]


@pytest.fixture(scope="module")
def detector(tiny, one_torch_thread):
    notes = []
    det = train_lenz(tiny[:6], val_samples=tiny[6:8], seed=0, log=notes.append, **TINY_TRAIN)
    det.notes = notes
    return det


def a_scene(tiny):
    """A test scene with an object the segmentation calls graspable (data/tiny's scene 10)."""
    return tiny[10]


# --------------------------------------------------------------------------
# predict


@pytest.mark.parametrize("search", ["cascade", "exhaustive", "closed_loop"])
def test_predict_returns_sorted_probabilities_with_counts(detector, tiny, search):
    s = a_scene(tiny)
    ex = detector.explain(s, search)
    p = ex.predictions
    assert np.array_equal(p, detector.predict(s, search))  # predict is explain's rows, and keeps no state
    assert p.ndim == 2 and p.shape[1] == 6 and 0 < len(p) <= 100
    assert np.all(np.isfinite(p))
    assert np.all((p[:, 5] > 0) & (p[:, 5] < 1))
    assert np.all(np.diff(p[:, 5]) <= 0)
    assert np.all((p[:, 4] >= -np.pi / 2) & (p[:, 4] < np.pi / 2))
    st = ex.stats
    assert st["search"] == search and st["n_evaluations"] == st["n_small"] + st["n_large"]
    if search == "cascade":
        assert st["n_small"] == st["n_candidates"] > 100 and st["n_large"] == 100
    elif search == "exhaustive":
        assert st["n_small"] == 0 and st["n_large"] == st["n_candidates"]
    else:  # the small net drives the loop, the large one re-scores its best 100
        assert st["n_small"] > 100 and st["n_large"] == 100
        assert st["n_small"] == len(ex.result.first_stage)
    # every prediction lies at least half on a searched segment
    segs = detector.searched(detector.segments(s))
    union = np.logical_or.reduce([sg.mask for sg in segs])
    assert np.all(mask_fraction(p[:, :5], union) >= 0.5)
    # the scores are neighbourhood votes of the large network's probabilities, which are kept beside them,
    # averaged (cascade, closed loop) with the small network's vote over every rectangle it scored
    res = ex.result
    prob = res.probability
    ch, ok = detector.channels(s)
    assert np.allclose(detector.score(ch, ok, p[:5, :5], "large"), prob[:5], rtol=1e-5, atol=1e-9)
    step = lenz_step_px(s["depth"].shape)
    fin = res.grasps[:, :5]
    expected = neighbourhood_vote(fin, prob, step)
    if search != "exhaustive":
        fs = res.first_stage
        assert np.allclose(detector.score(ch, ok, fs[:5, :5], "small"), fs[:5, 5], rtol=1e-5, atol=1e-9)
        expected = 0.5 * (expected + neighbourhood_vote(fs[:, :5], fs[:, 5], step, at=fin))
    assert np.allclose(res.grasps[:, 5], expected)


def test_without_the_vote_the_score_is_the_probability(detector, tiny):
    plain = LenzDetector(detector.whitening, detector.small, detector.large, search={**detector.search, "vote": False})
    ex_plain = plain.explain(a_scene(tiny), "cascade")
    p = ex_plain.predictions
    assert np.array_equal(p[:, 5], ex_plain.result.probability)
    ex_voted = detector.explain(a_scene(tiny), "cascade")
    voted = ex_voted.predictions
    assert np.allclose(np.sort(p[:, 5]), np.sort(ex_voted.result.probability))
    assert not np.array_equal(voted[:, 5], p[:, 5])
    # vote_small=False: the large network's vote alone
    large_only = LenzDetector(detector.whitening, detector.small, detector.large,
                              search={**detector.search, "vote_small": False})
    ex_q = large_only.explain(a_scene(tiny), "cascade")
    q, res = ex_q.predictions, ex_q.result
    assert np.allclose(q[:, 5], neighbourhood_vote(res.grasps[:, :5], res.probability, lenz_step_px(a_scene(tiny)["depth"].shape)))
    assert not np.allclose(np.sort(q[:, 5]), np.sort(voted[:, 5]))


def test_closed_loop_asks_far_fewer_questions_than_the_grid(detector, tiny):
    s = a_scene(tiny)
    n_grid = detector.explain(s, "exhaustive").stats["n_evaluations"]
    loop = detector.explain(s, "closed_loop")
    assert loop.stats["n_evaluations"] * 4 < n_grid
    history = loop.result.history
    rounds = [h for h in history if not h.get("completion")]
    assert len(rounds) == detector.search["closed_loop_iter"] + 1
    # with the vote on, one last round scores the best cells' grid neighbours
    assert detector.search["vote"] and history[-1].get("completion")
    assert sum(len(h["scores"]) for h in history) == loop.stats["n_small"]


def test_evaluate_detector_passes_the_loop_seed(detector, tiny):
    """evaluate_detector's seed reaches the closed loop: one seed repeats its evaluations, another
    draws other rectangles (so another count of evaluations on data/tiny's scene 8); the grid searches
    ignore it.  One scene shows both."""
    scenes = tiny[8:9]
    a = evaluate_detector(detector, scenes, "closed_loop", seed=0)
    assert evaluate_detector(detector, scenes, "closed_loop", seed=0)["evaluations"] == a["evaluations"]
    assert evaluate_detector(detector, scenes, "closed_loop", seed=1)["evaluations"] != a["evaluations"]
    ex = [evaluate_detector(detector, scenes, "exhaustive", seed=k) for k in (0, 5)]
    assert ex[0]["evaluations"] == ex[1]["evaluations"] and ex[0]["accuracy"] == ex[1]["accuracy"]


def test_predict_without_objects_is_empty(detector, tiny):
    s = dict(a_scene(tiny))
    depth = np.full(s["depth"].shape, 0.7, np.float32)  # a bare table, square to the camera
    ex = detector.explain({**s, "depth": depth}, "cascade")
    assert ex.predictions.shape == (0, 6)
    assert ex.stats["n_evaluations"] == 0


def test_bad_arguments_name_themselves(detector, tiny, tmp_path):
    with pytest.raises(ValueError, match="search"):
        detector.predict(a_scene(tiny), "sideways")
    with pytest.raises(ValueError, match="net"):
        detector.score(np.zeros((4, 4, 7), np.float32), np.ones((4, 4, 7), bool), np.zeros((1, 5)), "medium")
    with pytest.raises(ValueError, match="sample"):
        detector.predict({"rgb": a_scene(tiny)["rgb"]})
    with pytest.raises(ValueError, match="small"):
        LenzDetector(detector.whitening, detector.large.__class__([l for l in detector.small.layers[1:]]),
                     detector.large)
    with pytest.raises(ValueError, match="search"):
        LenzDetector(detector.whitening, detector.small, detector.large, search={"stride": 3})


def test_fallback_searches_every_segment_only_when_none_is_graspable(detector):
    class Seg:
        def __init__(self, graspable):
            self.graspable = graspable

    a, b, c = Seg(False), Seg(True), Seg(False)
    assert detector.searched([a, b, c]) == [b]
    assert detector.searched([a, c]) == [a, c]
    strict = LenzDetector(detector.whitening, detector.small, detector.large, search={"segments": "graspable"})
    assert strict.searched([a, c]) == []


class _MaskSeg:
    def __init__(self, mask, graspable):
        self.mask, self.graspable = mask, graspable


def test_table_sized_segments_are_never_searched(detector, tiny):
    """Issue 10 (oblique, far views): segmentation may return table-sized segments, and the old fallback
    searched them when nothing was graspable, so the top grasp could land in an image corner, off every
    object.  Now a segment over ``max_segment_fraction`` of the image is the table: with a small object
    beside it only the object is searched, and with the table alone there is nothing to search and predict
    returns no grasp (fails on the old code: it searched both)."""
    s = a_scene(tiny)
    shape = s["depth"].shape
    table = np.zeros(shape, bool)
    table[:, : shape[1] * 3 // 4] = True  # 75 % of the image, corners included
    obj = np.zeros(shape, bool)
    obj[150:175, 250:300] = True
    big, small = _MaskSeg(table, False), _MaskSeg(obj, False)
    assert detector.searched([big, small]) == [small]
    assert detector.searched([big, _MaskSeg(obj, True)])[0].mask is obj
    for search in ("cascade", "closed_loop", "exhaustive"):
        p = detector.predict(s, search, segments=[big, small])
        assert len(p) and np.all(mask_fraction(p[:, :5], obj) >= 0.5), search
        ex = detector.explain(s, search, segments=[big])
        assert ex.predictions.shape == (0, 6) and ex.stats["n_segments"] == 0 and ex.stats["n_evaluations"] == 0
    everything = LenzDetector(detector.whitening, detector.small, detector.large, search={"segments": "all"})
    assert everything.searched([big, small]) == [big, small]
    with pytest.raises(ValueError, match="max_segment_fraction"):
        LenzDetector(detector.whitening, detector.small, detector.large, search={"max_segment_fraction": 1.5})


@pytest.mark.parametrize("seed", [0, 3])
def test_oblique_far_cornell_views_get_grasps_on_the_objects(detector, seed):
    """A 'cornell'-sized scene seen obliquely from a metre away (objects a few % of the frame): every
    returned grasp lies at least half on a searched segment, no searched segment is table-sized, and the
    top grasp's centre lies on (within 3 px of) an object of the scene."""
    import cv2

    from course_lib.datasets.synthetic import render_scene

    s = render_scene(seed, size="cornell", tilt_deg=35.0, camera_height_m=1.0)
    segs = detector.segments(s)
    used = detector.searched(segs)
    objects = np.logical_or.reduce([o["mask"] for o in s["objects"]])
    assert objects.mean() < 0.1  # far: the objects are a few % of the frame
    p = detector.predict(s, "closed_loop", segments=segs)
    if not used:  # segmentation found nothing to search: no grasp, never a guess off the objects
        assert p.shape == (0, 6)
        return
    assert all(np.mean(sg.mask) <= detector.search["max_segment_fraction"] for sg in used)
    union = np.logical_or.reduce([sg.mask for sg in used])
    assert len(p) and np.all(mask_fraction(p[:, :5], union) >= 0.5)
    near = cv2.dilate(objects.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    x, y = np.rint(p[0, :2]).astype(int)
    assert near[y, x]


def test_batched_and_unbatched_scoring_give_equal_scores(detector, tiny):
    """The searches share one scoring path: scoring rectangles in one call (the exhaustive window, in
    chunks) or a few at a time (the closed loop's rounds) gives the same probabilities, and the loop's
    recorded first-stage scores are the small network's scores of those rectangles in one batch."""
    s = a_scene(tiny)
    ch, ok = detector.channels(s)
    g = detector.candidates(detector.segments(s), ch.shape[:2])[:700]
    whole = detector.score(ch, ok, g, "large")
    parts = np.concatenate([detector.score(ch, ok, g[i:i + 37], "large") for i in range(0, len(g), 37)])
    alone = np.array([detector.score(ch, ok, g[i:i + 1], "large")[0] for i in range(0, len(g), 50)])
    assert np.allclose(whole, parts, rtol=1e-6, atol=1e-9)
    assert np.allclose(whole[::50], alone, rtol=1e-6, atol=1e-9)
    fs = detector.explain(s, "closed_loop").result.first_stage
    net = detector.search["closed_loop_net"]
    assert np.allclose(detector.score(ch, ok, fs[:, :5], net), fs[:, 5], rtol=1e-6, atol=1e-9)


# --------------------------------------------------------------------------
# checkpoints


def test_checkpoint_round_trip_gives_identical_predictions(detector, tiny, tmp_path):
    path = detector.save(tmp_path / "lenz.pt")
    state = torch.load(path, weights_only=True)  # plain values and tensors only
    assert state["format"] == "course_lib.lenz.LenzDetector" and state["kind"] == "lenz"
    again = LenzDetector.from_checkpoint(path)
    s = a_scene(tiny)
    for search in ("cascade", "closed_loop"):
        assert np.array_equal(detector.predict(s, search), again.predict(s, search))
    assert again.info["n_train_scenes"] == 6 and again.search == detector.search


def test_save_refuses_to_overwrite(detector, tmp_path):
    path = tmp_path / "mine.pt"
    path.write_bytes(b"my own file")
    with pytest.raises(FileExistsError, match="overwrite"):
        detector.save(path)
    assert path.read_bytes() == b"my own file"
    detector.save(path, overwrite=True)
    assert LenzDetector.from_checkpoint(path).size == 12


def test_from_checkpoint_says_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="no-such.pt"):
        LenzDetector.from_checkpoint(tmp_path / "no-such.pt")
    other = tmp_path / "other.pt"
    torch.save({"kind": "MaskCentreBaseline", "w": 1.0}, other)
    with pytest.raises(ValueError, match="other.pt"):
        LenzDetector.from_checkpoint(other)
    junk = tmp_path / "junk.pt"
    junk.write_text("not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        LenzDetector.from_checkpoint(junk)


def test_shipped_checkpoint_finds_a_grasp_on_an_object(tiny):
    """data/checkpoints/lenz.pt (trained on the small synthetic set) on a tiny scene it never saw."""
    det = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT)
    assert DEFAULT_CHECKPOINT.stat().st_size <= 5_000_000
    assert det.size == 24 and [l.n_hidden for l in det.large.layers] == [200, 200]
    s = a_scene(tiny)
    p = det.predict(s)
    assert len(p) > 0
    objects = np.logical_or.reduce([o["mask"] for o in s["objects"]])
    assert mask_fraction(p[:1, :5], objects)[0] >= 0.4


# --------------------------------------------------------------------------
# training


def test_tiny_training_records_what_it_did(detector):
    info = detector.info
    assert info["n_train_scenes"] == 6 and info["seed"] == 0
    assert info["n_positive"] > 0 and info["n_negative"] > info["n_positive"] / 4
    assert 0.0 <= info["val_accuracy"] <= 1.0
    assert [l.n_hidden for l in detector.small.layers] == [8, 8]
    assert any("training patches" in n for n in detector.notes)
    assert set(info["seconds"]) >= {"patches", "pretrain", "finetune", "total"}


def test_training_is_seeded(tiny):
    kw = dict(TINY_TRAIN, hard_negative_rounds=0, finetune_epochs=1)
    a = train_lenz(tiny[:2], seed=5, **kw)
    b = train_lenz(tiny[:2], seed=5, **kw)
    assert torch.equal(a.large.out.weight, b.large.out.weight)
    assert np.array_equal(a.whitening.feature_mean, b.whitening.feature_mean)


def test_without_pretraining_the_layers_keep_their_initial_weights(tiny):
    kw = dict(TINY_TRAIN, hard_negative_rounds=0, finetune_epochs=1)
    det = train_lenz(tiny[:2], seed=1, pretrain=False, structured=False, mask_scaling=False, **kw)
    assert det.info["pretrain"] is False and det.mask_scaling is False
    assert not det.small.layers[0].structured
    assert not hasattr(det.small.layers[0], "history")  # never pre-trained


def test_training_rectangles_are_labelled_by_the_metric(tiny):
    s = tiny[3]
    g, y, src = training_rectangles(s, n_random=60, rng=0)
    assert g.shape == (len(y), 5) and len(src) == len(y)
    pos = s["grasps"]
    assert np.array_equal(g[src == "positive"], pos)
    assert np.all(y[np.isin(src, ["positive", "jitter"])] == 1)
    assert np.all(y[np.isin(src, ["negative", "near_miss"])] == 0)
    rnd = src == "random"
    assert rnd.sum() > 10
    # a random negative matches no positive; a random positive matches one closely
    assert not grasp_correct(g[rnd & (y == 0)], pos).any()
    assert grasp_correct(g[rnd & (y == 1)], pos, iou_thr=0.5, angle_thr_deg=15).all()
    assert not grasp_correct(g[src == "near_miss"], pos).any()
    objects = np.logical_or.reduce([o["mask"] for o in s["objects"]])
    assert np.all(mask_fraction(g[rnd], objects) >= 0.5)
    u = unlabelled_rectangles(s, 20, rng=0)
    assert u.shape == (20, 5) and np.all(mask_fraction(u, objects) >= 0.1)
    g2, _, _ = training_rectangles(s, n_random=60, rng=0)
    assert np.array_equal(g, g2)


def test_split_is_object_wise_and_complete(tiny):
    parts = split_scenes(tiny, seed=0)
    allpos = np.concatenate([parts["train"], parts["val"], parts["test"]])
    assert sorted(allpos.tolist()) == list(range(len(tiny)))
    ids = synthetic_object_ids(tiny)
    seen = {o for i in parts["train"] for o in ids[i]}
    assert not seen & {o for i in parts["test"] for o in ids[i]}
    assert len(parts["val"]) > 0 and len(parts["test"]) > 0


# --------------------------------------------------------------------------
# the module layout (issue 9): old paths keep working


def test_moved_names_are_the_same_objects_at_their_old_paths():
    import importlib

    from course_lib import lenz

    moved = {
        "detector": {"train_lenz": "training", "split_scenes": "training", "synthetic_object_ids": "training",
                     "training_rectangles": "rectangles", "unlabelled_rectangles": "rectangles",
                     "evaluate_detector": "evaluation"},
        "search": {"closed_loop_search": "closed_loop", "angle_mean_std": "closed_loop",
                   "geometry_seeds": "closed_loop", "neighbourhood_vote": "vote"},
        "ssae": {"GraspScorer": "scorer", "fine_tune": "scorer", "scorer_state": "scorer",
                 "scorer_from_state": "scorer", "first_layer_filters": "filters", "filter_grid": "filters",
                 "modality_usage": "filters"},
    }
    for old, names in moved.items():
        old_mod = importlib.import_module(f"course_lib.lenz.{old}")
        for name, new in names.items():
            obj = getattr(importlib.import_module(f"course_lib.lenz.{new}"), name)
            assert getattr(old_mod, name) is obj and getattr(lenz, name) is obj, (old, name)
    with pytest.raises(AttributeError):
        importlib.import_module("course_lib.lenz.detector").no_such_name


# --------------------------------------------------------------------------
# the training stages


def test_pretraining_patches_are_notebook_05s_recipe(tiny):
    """What cell nb05-03 computed by hand: one rng over the samples in order, labelled then unlabelled."""
    from course_lib.lenz.patches import extract_patches, lenz_channels
    from course_lib.lenz.training import pretraining_patches

    samples = [tiny[i] for i in (0, 2, 5)]
    rng = np.random.default_rng(4)
    P, M = [], []
    for s in samples:
        rects = np.concatenate([training_rectangles(s, 8, rng)[0], unlabelled_rectangles(s, 16, rng)])
        channels, valid = lenz_channels(s["rgb"], s["depth"], s["K"])
        patches, masks = extract_patches(channels, rects, size=24, valid=valid)
        P.append(patches)
        M.append(masks)
    got_p, got_m = pretraining_patches(samples, seed=4)
    assert np.array_equal(got_p, np.concatenate(P)) and np.array_equal(got_m, np.concatenate(M))
    small_p, _ = pretraining_patches(samples[:1], size=12, n_labelled=2, n_unlabelled=3, seed=4)
    assert small_p.shape[1:] == (7, 12, 12) and len(small_p) < len(P[0])
    with pytest.raises(ValueError, match="samples"):
        pretraining_patches([])


def test_the_stages_called_in_order_are_train_lenz(tiny):
    """train_lenz is its stages: calling them by hand gives the same weights."""
    from course_lib.lenz import training as T
    from course_lib.lenz.scorer import GraspScorer
    from course_lib.lenz.whitening import whiten

    kw = dict(TINY_TRAIN, hard_negative_rounds=0, finetune_epochs=1)
    det = train_lenz(tiny[:2], seed=2, **kw)
    recipe = T.LenzRecipe(**{k: v for k, v in kw.items() if k in T.LenzRecipe.__dataclass_fields__}, seed=2)
    search = T.fit_size_grid(tiny[:2])
    patch_set = T.build_patch_sets(tiny[:2], recipe, search["widths_px"], search["heights_px"])
    stats, pool = T.fit_pretraining_whitening(patch_set, recipe)
    X, V = whiten(patch_set.patches, patch_set.masks, stats, mask_scaling=True)
    stacks = T.pretrain_networks(X[pool], V[pool], stats, recipe)
    nets = {k: GraspScorer(v) for k, v in stacks.items()}
    lab = patch_set.labels >= 0
    T.fine_tune_networks(nets, X[lab], patch_set.labels[lab], V[lab], recipe, epochs=1, seed_key=(4,))
    for net in ("small", "large"):
        for a, b in zip(getattr(det, net).state_dict().values(), nets[net].state_dict().values()):
            assert torch.equal(a, b)
    assert np.array_equal(det.whitening.feature_mean, stats.feature_mean)


# --------------------------------------------------------------------------
# damaged and mismatched checkpoints


def _saved_with(tmp_path, detector, name, change):
    state = detector.state()
    change(state)
    path = tmp_path / name
    torch.save(state, path)  # no content hash, as in older files: the checks below must still hold
    return path


def test_a_mismatched_checkpoint_names_the_file_and_the_part(detector, tmp_path):
    def wrong_shape(st):
        st["small"]["state_dict"]["layers.0.weight_param"] = torch.zeros(3, 3)

    def wrong_width(st):
        st["large"]["layers"][1]["n_hidden"] = 9

    def unknown_setting(st):
        st["small"]["layers"][0]["dropout"] = 0.5

    def short_mean(st):
        st["whitening"]["feature_mean"] = st["whitening"]["feature_mean"][:10]

    def bad_search(st):
        st["search"]["top_k"] = "all"

    def nan_weight(st):
        st["large"]["state_dict"]["out.weight"][0, 0] = float("nan")

    cases = [(wrong_shape, r"small: state_dict: tensor 'layers.0.weight_param' has shape \(3, 3\)"),
             (wrong_width, r"large: state_dict: tensor 'layers.1.weight_param' has shape"),
             (unknown_setting, r"small: layers\[0\]: bad layer config"),
             (short_mean, r"whitening: feature_mean"),
             (bad_search, r"search\['top_k'\]"),
             (nan_weight, r"tensor 'large.state_dict.out.weight' holds NaN")]
    for i, (change, what) in enumerate(cases):
        path = _saved_with(tmp_path, detector, f"case{i}.pt", change)
        with pytest.raises(ValueError, match=f"case{i}.pt: .*{what}") as err:
            LenzDetector.from_checkpoint(path)
        assert "size mismatch" not in str(err.value)


def test_the_shipped_checkpoint_with_64_flipped_bytes_does_not_load(tmp_path):
    """The issue's case: 64 flipped bytes in lenz.pt loaded and predicted with weights of 1.5e29."""
    raw = bytearray(DEFAULT_CHECKPOINT.read_bytes())
    rng = np.random.default_rng(0)
    for i in rng.choice(np.arange(len(raw) // 4, len(raw) // 2), 64, replace=False):  # inside the weights
        raw[int(i)] ^= 0xFF
    path = tmp_path / "flipped.pt"
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="flipped.pt: damaged"):
        LenzDetector.from_checkpoint(path)
