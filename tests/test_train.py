"""Tests for course_lib.train: the shared loop, its checkpoints and exact resume."""

import numpy as np
import pytest
import torch

from course_lib.train import CHECKPOINT_FORMAT, FitConfig, History, fit, load_checkpoint


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make_model(seed=0):
    """A small MLP with dropout, so that resuming must also restore the RNG state."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.Tanh(), torch.nn.Dropout(0.3), torch.nn.Linear(8, 1))


def make_data(n=50, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 5, generator=g)
    y = x @ torch.randn(5, 1, generator=g) + 0.1 * torch.randn(n, 1, generator=g)
    return x, y


def mse(model, batch):
    x, y = batch
    return ((model(x) - y) ** 2).mean()


def params(model):
    return [p.detach().clone() for p in model.parameters()]


@pytest.mark.parametrize("optimizer,batch_size", [("adam", 16), ("sgd", 16), ("lbfgs", None)])
def test_resume_equals_straight_training(tmp_path, optimizer, batch_size):
    """4 epochs straight == 2 epochs, a fresh model resumed from the checkpoint, 2 more: bit for bit."""
    data = make_data()
    kw = dict(optimizer=optimizer, lr=0.05 if optimizer != "lbfgs" else 0.5, batch_size=batch_size, seed=3, progress=False)
    straight = make_model()
    h_straight = fit(straight, mse, data, FitConfig(epochs=4, **kw))

    ckpt = tmp_path / "run.pt"
    first = make_model()
    fit(first, mse, data, FitConfig(epochs=2, **kw), checkpoint=ckpt)
    assert load_checkpoint(ckpt)["epoch"] == 2
    resumed = make_model(seed=99)  # different initial weights: all must come from the checkpoint
    h_resumed = fit(resumed, mse, data, FitConfig(epochs=4, **kw), checkpoint=ckpt, resume=True)

    for a, b in zip(params(straight), params(resumed)):
        assert torch.equal(a, b)
    assert h_resumed.loss == h_straight.loss
    assert h_resumed.step_loss == h_straight.step_loss
    assert load_checkpoint(ckpt)["epoch"] == 4


def test_resume_with_a_finished_checkpoint_trains_no_more(tmp_path):
    data, ckpt = make_data(), tmp_path / "done.pt"
    m = make_model()
    fit(m, mse, data, FitConfig(epochs=2, progress=False), checkpoint=ckpt)
    before = params(m)
    h = fit(m, mse, data, FitConfig(epochs=2, progress=False), checkpoint=ckpt, resume=True)
    assert h.epochs == 2 and all(torch.equal(a, b) for a, b in zip(before, params(m)))


def test_resume_without_a_checkpoint_file_starts_fresh(tmp_path):
    data = make_data()
    a, b = make_model(), make_model()
    fit(a, mse, data, FitConfig(epochs=2, seed=1, progress=False))
    fit(b, mse, data, FitConfig(epochs=2, seed=1, progress=False), checkpoint=tmp_path / "new.pt", resume=True)
    assert all(torch.equal(p, q) for p, q in zip(params(a), params(b)))


def test_resume_refuses_other_settings(tmp_path):
    data, ckpt = make_data(), tmp_path / "c.pt"
    fit(make_model(), mse, data, FitConfig(epochs=1, seed=0, progress=False), checkpoint=ckpt)
    with pytest.raises(ValueError, match="seed"):
        fit(make_model(), mse, data, FitConfig(epochs=2, seed=1, progress=False), checkpoint=ckpt, resume=True)
    with pytest.raises(ValueError, match="batch_size"):
        fit(make_model(), mse, data, FitConfig(epochs=2, batch_size=7, progress=False), checkpoint=ckpt, resume=True)
    with pytest.raises(ValueError, match="resume"):
        fit(make_model(), mse, data, FitConfig(epochs=1, progress=False), resume=True)


def test_refuses_to_overwrite_a_checkpoint(tmp_path):
    data, ckpt = make_data(), tmp_path / "keep.pt"
    ckpt.write_bytes(b"the user's file")
    with pytest.raises(FileExistsError, match="keep.pt"):
        fit(make_model(), mse, data, FitConfig(epochs=1, progress=False), checkpoint=ckpt)
    assert ckpt.read_bytes() == b"the user's file"
    fit(make_model(), mse, data, FitConfig(epochs=1, progress=False), checkpoint=ckpt, overwrite=True)
    assert load_checkpoint(ckpt)["epoch"] == 1


def test_checkpoint_loads_with_weights_only(tmp_path):
    data, ckpt = make_data(), tmp_path / "c.pt"
    m = make_model()
    fit(m, mse, data, FitConfig(epochs=2, progress=False), checkpoint=ckpt,
        extra={"arch": {"hidden": 8}, "names": ["a", "b"]})
    state = torch.load(ckpt, weights_only=True)
    assert state["format"] == CHECKPOINT_FORMAT and state["epoch"] == 2
    assert state["extra"] == {"arch": {"hidden": 8}, "names": ["a", "b"]}
    assert isinstance(state["rng"]["torch"], torch.Tensor)
    assert len(state["history"]["loss"]) == 2 and all(isinstance(v, float) for v in state["history"]["loss"])
    fresh = make_model(seed=5)
    fresh.load_state_dict(state["model"])
    assert all(torch.equal(a, b) for a, b in zip(params(fresh), params(m)))
    assert not list(tmp_path.glob("*.tmp"))


def test_load_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match="other.pt"):
        load_checkpoint(other)


def test_progress_false_is_silent_and_true_is_not(capsys):
    data = make_data()
    fit(make_model(), mse, data, FitConfig(epochs=2, progress=False))
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    fit(make_model(), mse, data, FitConfig(epochs=2, progress=True, desc="demo"))
    assert "demo" in capsys.readouterr().err


def test_history_lengths_and_terms():
    """50 examples in batches of 16 -> 4 steps per epoch, 12 over 3 epochs, so 6 entries of log_every=2."""
    data = make_data()

    def loss_with_parts(model, batch):
        err = mse(model, batch)
        return {"loss": err + 0.0, "mse": err}

    calls = []
    h = fit(make_model(), loss_with_parts, data, FitConfig(epochs=3, batch_size=16, log_every=2, progress=False),
            val_data=make_data(20, seed=1), metric_fn=lambda m, vd: {"mae": float((m(vd[0]) - vd[1]).abs().mean())},
            callbacks=[lambda e, hist, m: calls.append((e, hist.epochs))])
    assert isinstance(h, History) and h.epochs == 3
    assert len(h.loss) == len(h.seconds) == 3
    assert len(h.step_loss) == 6
    assert h.terms["mse"] == pytest.approx(h.loss)
    assert len(h.val["loss"]) == len(h.val["mae"]) == 3
    assert calls == [(0, 1), (1, 2), (2, 3)]
    assert History.from_dict(h.to_dict()) == h


def test_training_reduces_the_loss_and_leaves_global_rng_alone():
    data = make_data()
    before = torch.get_rng_state()
    m = make_model()
    m.eval()
    h = fit(m, mse, data, FitConfig(epochs=20, lr=0.02, batch_size=10, progress=False))
    assert torch.equal(torch.get_rng_state(), before)
    assert h.loss[-1] < 0.5 * h.loss[0]
    assert not m.training  # the caller's mode is restored


def test_seed_controls_the_shuffling():
    data = make_data()
    a, b, c = make_model(), make_model(), make_model()
    fit(a, mse, data, FitConfig(epochs=2, batch_size=8, seed=0, progress=False))
    fit(b, mse, data, FitConfig(epochs=2, batch_size=8, seed=0, progress=False))
    fit(c, mse, data, FitConfig(epochs=2, batch_size=8, seed=1, progress=False))
    assert all(torch.equal(p, q) for p, q in zip(params(a), params(b)))
    assert not all(torch.equal(p, q) for p, q in zip(params(a), params(c)))


def test_callable_data_gets_the_epoch_and_a_seeded_rng():
    x, y = make_data()
    seen = []

    def batches(epoch, rng):
        order = rng.permutation(len(x))
        seen.append((epoch, order[:3].tolist()))
        return [(x[order[i:i + 25]], y[order[i:i + 25]]) for i in range(0, len(x), 25)]

    h = fit(make_model(), mse, batches, FitConfig(epochs=2, seed=4, progress=False))
    assert h.epochs == 2
    assert seen == [(e, np.random.default_rng([4, e]).permutation(len(x))[:3].tolist()) for e in range(2)]


def test_callback_can_stop_training(tmp_path):
    ckpt = tmp_path / "stop.pt"
    h = fit(make_model(), mse, make_data(), FitConfig(epochs=10, progress=False), checkpoint=ckpt,
            callbacks=[lambda e, hist, m: e == 2])
    assert h.epochs == 3 and load_checkpoint(ckpt)["epoch"] == 3


def test_bad_arguments():
    data = make_data()
    with pytest.raises(ValueError, match="loss_fn: the loss is nan"):
        fit(make_model(), lambda m, b: mse(m, b) * float("nan"), data, FitConfig(epochs=1, progress=False))
    with pytest.raises(ValueError, match="optimizer"):
        fit(make_model(), mse, data, FitConfig(epochs=1, optimizer="rprop2", progress=False))
    with pytest.raises(ValueError, match=r"data\[1\]: has 49 examples"):
        fit(make_model(), mse, (data[0], data[1][:49]), FitConfig(epochs=1, progress=False))
    with pytest.raises(ValueError, match="batch_size"):
        fit(make_model(), mse, data, FitConfig(epochs=1, batch_size=0, progress=False))
    with pytest.raises(ValueError, match="epochs"):
        fit(make_model(), mse, data, FitConfig(epochs=-1, progress=False))
    with pytest.raises(ValueError, match="metric_fn"):
        fit(make_model(), mse, data, FitConfig(epochs=1, progress=False), metric_fn=lambda m, v: 0.0)
    with pytest.raises(ValueError, match="loss_fn: must return a scalar"):
        fit(make_model(), lambda m, b: m(b[0]), data, FitConfig(epochs=1, progress=False))


def test_state_files_refuse_to_overwrite_and_name_the_path(tmp_path):
    from course_lib.train import read_state, write_state

    path = tmp_path / "sub" / "state.pt"
    assert write_state(path, {"a": torch.ones(2)}) == path  # makes the folder
    assert torch.equal(read_state(path)["a"], torch.ones(2))
    with pytest.raises(FileExistsError, match="overwrite"):
        write_state(path, {"a": torch.zeros(2)})
    assert torch.equal(read_state(path)["a"], torch.ones(2))
    write_state(path, {"a": torch.zeros(2)}, overwrite=True)
    assert torch.equal(read_state(path)["a"], torch.zeros(2))
    assert not list(path.parent.glob("*.tmp"))
    with pytest.raises(FileNotFoundError, match="none.pt: no such checkpoint, try this"):
        read_state(tmp_path / "none.pt", ", try this")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt: not a checkpoint"):
        read_state(bad)


# --------------------------------------------------------------------------
# FitConfig and the older keyword call


def test_the_keyword_call_trains_exactly_as_the_config():
    data = make_data()
    a, b = make_model(), make_model()
    ha = fit(a, mse, data, FitConfig(epochs=3, lr=0.05, batch_size=8, seed=2, progress=False))
    hb = fit(b, mse, data, 3, lr=0.05, batch_size=8, seed=2, progress=False)
    assert all(torch.equal(p, q) for p, q in zip(params(a), params(b)))
    assert ha.loss == hb.loss


def test_fit_config_names_its_bad_fields():
    for kw, name in [(dict(epochs=-1), "epochs"), (dict(epochs=1.5), "epochs"), (dict(epochs=1, lr=0), "lr"),
                     (dict(epochs=1, lr=float("nan")), "lr"), (dict(epochs=1, batch_size=0), "batch_size"),
                     (dict(epochs=1, log_every=0), "log_every"), (dict(epochs=1, grad_clip=-1.0), "grad_clip"),
                     (dict(epochs=1, seed="a"), "seed"), (dict(epochs=True), "epochs")]:
        with pytest.raises(ValueError, match=f"^{name}:"):
            FitConfig(**kw)
    data = make_data()
    with pytest.raises(ValueError, match="not both"):
        fit(make_model(), mse, data, FitConfig(epochs=1), lr=0.1)
    with pytest.raises(ValueError, match="config"):
        fit(make_model(), mse, data, "ten")
    with pytest.raises(TypeError, match="unexpected"):
        fit(make_model(), mse, data, 1, learning_rate=0.1)


def test_grad_clip_bounds_the_step():
    """SGD without momentum, lr 1, one full batch: the step is the clipped gradient, norm <= 0.01."""
    data = make_data()
    m = make_model()
    before = torch.cat([p.detach().reshape(-1).clone() for p in m.parameters()])
    fit(m, mse, data, FitConfig(epochs=1, optimizer="sgd", lr=1.0, batch_size=None, grad_clip=0.01, shuffle=False,
                                optimizer_kwargs={"momentum": 0.0}, progress=False))
    after = torch.cat([p.detach().reshape(-1) for p in m.parameters()])
    assert 0 < float((after - before).norm()) <= 0.01 + 1e-6


# --------------------------------------------------------------------------
# checkpoint files: malicious, damaged, non-finite, mismatched


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned",))


def test_read_state_refuses_a_malicious_pickle_without_torchs_advice(tmp_path):
    from course_lib.train import read_state

    evil = tmp_path / "evil.pt"
    torch.save({"weights": torch.zeros(2), "payload": _Evil()}, evil)
    with pytest.raises(ValueError, match="evil.pt: .*refused") as err:
        read_state(evil)
    assert "weights_only=False" not in str(err.value) and "weights_only` set to `False" not in str(err.value)
    assert "posix.system" in str(err.value) or "system" in str(err.value)


def test_read_state_checks_the_archive_the_hash_and_finiteness(tmp_path):
    from course_lib.train import DIGEST_KEY, read_state, state_digest, write_state

    path = write_state(tmp_path / "w.pt", {"w": torch.full((64, 64), 0.5), "n": 3})
    st = read_state(path)
    assert DIGEST_KEY not in st and st["n"] == 3
    raw = bytearray(path.read_bytes())
    # flip a byte in the middle of the tensor's bytes: the entry's CRC no longer matches
    i = raw.index(bytes(np.full(4, 0.5, np.float32).tobytes()) * 16) + 100
    raw[i] ^= 0xFF
    (tmp_path / "flipped.pt").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="flipped.pt: damaged"):
        read_state(tmp_path / "flipped.pt")
    (tmp_path / "cut.pt").write_bytes(bytes(raw[: len(raw) // 2]))
    with pytest.raises(ValueError, match="cut.pt: not a checkpoint"):
        read_state(tmp_path / "cut.pt")
    # a consistent archive whose hash does not match its content (edited and re-saved)
    torch.save({"w": torch.zeros(2), DIGEST_KEY: state_digest({"w": torch.ones(2)})}, tmp_path / "edited.pt")
    with pytest.raises(ValueError, match="edited.pt: damaged checkpoint: its content does not match"):
        read_state(tmp_path / "edited.pt")
    # a file without a hash (older checkpoints): loads, if finite
    torch.save({"w": torch.ones(2)}, tmp_path / "old.pt")
    assert torch.equal(read_state(tmp_path / "old.pt")["w"], torch.ones(2))
    torch.save({"net": {"w": torch.tensor([1.0, 1.5e29 * 1e10])}}, tmp_path / "inf.pt")
    with pytest.raises(ValueError, match="inf.pt: tensor 'net.w' holds NaN or inf"):
        read_state(tmp_path / "inf.pt")


def test_a_mismatched_model_state_names_the_file_and_the_tensor(tmp_path):
    data, ckpt = make_data(), tmp_path / "c.pt"
    fit(make_model(), mse, data, FitConfig(epochs=1, progress=False), checkpoint=ckpt)
    wide = torch.nn.Sequential(torch.nn.Linear(5, 9), torch.nn.Tanh(), torch.nn.Dropout(0.3), torch.nn.Linear(9, 1))
    with pytest.raises(ValueError, match=r"c.pt: model: tensor '0.weight' has shape \(8, 5\), the model needs \(9, 5\)"):
        fit(wide, mse, data, FitConfig(epochs=2, progress=False), checkpoint=ckpt, resume=True)
