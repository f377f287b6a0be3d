"""The shared training loop: minibatches, progress bars, checkpoints and exact resume.

Every learned model in course_lib (the Lenz autoencoders and grasp scorer, later
the RPN and RetinaGrasp) trains through :func:`fit`, so the habits are the same
everywhere:

* ``loss_fn(model, batch)`` is the only model-specific part.  It returns a
  scalar tensor, or a dict of scalar tensors with the total under ``'loss'``
  (the other entries are logged per epoch in ``History.terms``).
* ``data`` is a tensor, a tuple of tensors with the same first dimension
  (shuffled into minibatches of ``batch_size``), or a callable
  ``data(epoch, rng) -> iterable of batches`` for anything else.
* Shuffling is drawn from ``numpy.random.default_rng([seed, epoch])``: epoch
  ``e`` sees the same order whether the run started at epoch 0 or resumed.
  Randomness inside the model (dropout, ...) uses torch's global generator
  inside a ``torch.random.fork_rng`` block seeded from ``seed``, so the
  caller's generator is left as it was.
* With ``checkpoint=path`` a checkpoint is written at the end of every epoch
  (model and optimiser state, epoch, history, the torch RNG state, the run's
  settings and a user ``extra`` dict).  It holds only tensors, numbers,
  strings, lists and dicts, so ``torch.load(path, weights_only=True)`` reads
  it.  ``resume=True`` continues from it and gives the same weights as an
  uninterrupted run.
* An existing checkpoint file is never replaced unless ``overwrite=True`` (or
  ``resume=True``, which continues it).

>>> import torch
>>> model = torch.nn.Linear(2, 1)
>>> x = torch.randn(64, 2, generator=torch.Generator().manual_seed(0))
>>> y = x @ torch.tensor([[1.0], [-2.0]])
>>> mse = lambda m, batch: ((m(batch[0]) - batch[1]) ** 2).mean()
>>> hist = fit(model, mse, (x, y), epochs=30, lr=0.1, batch_size=16, progress=False)
>>> len(hist.loss), hist.loss[-1] < 0.01 * hist.loss[0]
(30, True)
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import torch

__all__ = ["History", "fit", "load_checkpoint", "CHECKPOINT_FORMAT", "read_state", "write_state"]

CHECKPOINT_FORMAT = "course_lib.train/1"

_OPTIMIZERS = ("adam", "adamw", "sgd", "lbfgs")


@dataclass
class History:
    """What :func:`fit` recorded, one entry per completed epoch.

    loss: mean training loss of each epoch (weighted by batch size).
    terms: per-epoch means of the named parts of the loss, when ``loss_fn``
        returns a dict (``{'recon': [...], 'sparsity': [...]}``).
    val: per-epoch validation figures: ``'loss'`` (mean ``loss_fn`` over
        ``val_data``) and whatever ``metric_fn`` returned.
    step_loss: the mean loss over each run of ``log_every`` optimiser steps.
    seconds: wall time of each epoch (the only entry that differs between
        identical runs).
    """

    loss: list[float] = field(default_factory=list)
    terms: dict[str, list[float]] = field(default_factory=dict)
    val: dict[str, list[float]] = field(default_factory=dict)
    step_loss: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)

    @property
    def epochs(self) -> int:
        """Number of completed epochs."""
        return len(self.loss)

    def to_dict(self) -> dict:
        """Plain lists and dicts of floats (what a checkpoint stores)."""
        return {
            "loss": [float(v) for v in self.loss],
            "terms": {k: [float(v) for v in vs] for k, vs in self.terms.items()},
            "val": {k: [float(v) for v in vs] for k, vs in self.val.items()},
            "step_loss": [float(v) for v in self.step_loss],
            "seconds": [float(v) for v in self.seconds],
        }

    @classmethod
    def from_dict(cls, d: dict) -> "History":
        """Inverse of :meth:`to_dict`."""
        return cls(
            loss=list(d.get("loss", [])),
            terms={k: list(v) for k, v in d.get("terms", {}).items()},
            val={k: list(v) for k, v in d.get("val", {}).items()},
            step_loss=list(d.get("step_loss", [])),
            seconds=list(d.get("seconds", [])),
        )


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------


def _as_tensors(data, name: str) -> tuple[torch.Tensor, ...] | None:
    """A tuple of tensors sharing their first dimension, or None for a callable."""
    if callable(data) and not isinstance(data, torch.Tensor):
        return None
    if isinstance(data, (torch.Tensor, np.ndarray)):
        data = (data,)
    if not isinstance(data, (tuple, list)) or not data:
        raise ValueError(
            f"{name}: expected a tensor, a tuple of tensors or a callable (epoch, rng) -> batches, "
            f"got {type(data).__name__}"
        )
    out = []
    for i, t in enumerate(data):
        if isinstance(t, np.ndarray):
            t = torch.from_numpy(t)
        if not isinstance(t, torch.Tensor) or t.ndim == 0:
            raise ValueError(f"{name}[{i}]: expected a tensor with a first (example) dimension, got {type(t).__name__}")
        out.append(t)
    n = out[0].shape[0]
    for i, t in enumerate(out):
        if t.shape[0] != n:
            raise ValueError(f"{name}[{i}]: has {t.shape[0]} examples, {name}[0] has {n}")
    if n == 0:
        raise ValueError(f"{name}: has no examples")
    return tuple(out)


def _tensor_batches(tensors, batch_size: int | None, order: np.ndarray | None) -> Iterable[tuple]:
    n = tensors[0].shape[0]
    bs = n if batch_size is None else batch_size
    for start in range(0, n, bs):
        if order is None:
            yield tuple(t[start:start + bs] for t in tensors)
        else:
            idx = torch.from_numpy(order[start:start + bs])
            yield tuple(t[idx] for t in tensors)


def _n_batches(tensors, batch_size: int | None) -> int | None:
    if tensors is None:
        return None
    n = tensors[0].shape[0]
    return 1 if batch_size is None else -(-n // batch_size)


def _to_device(batch, device):
    if isinstance(batch, torch.Tensor):
        return batch.to(device)
    if isinstance(batch, (tuple, list)):
        return type(batch)(_to_device(b, device) for b in batch)
    if isinstance(batch, dict):
        return {k: _to_device(v, device) for k, v in batch.items()}
    return batch


def _batch_len(batch) -> int:
    first = batch[0] if isinstance(batch, (tuple, list)) and batch else batch
    return int(first.shape[0]) if isinstance(first, torch.Tensor) and first.ndim else 1


def _split_loss(out, epoch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
    """The total loss tensor and the named parts as floats."""
    if isinstance(out, dict):
        if "loss" not in out:
            raise ValueError(f"loss_fn: returned a dict without a 'loss' entry (keys {sorted(out)})")
        total = out["loss"]
        parts = {k: float(v.detach()) if isinstance(v, torch.Tensor) else float(v) for k, v in out.items() if k != "loss"}
    else:
        total, parts = out, {}
    if not isinstance(total, torch.Tensor) or total.numel() != 1:
        raise ValueError(f"loss_fn: must return a scalar tensor (or a dict with one under 'loss'), got {type(total).__name__}")
    if not torch.isfinite(total.detach()):
        raise ValueError(f"loss_fn: the loss is {float(total.detach())} at epoch {epoch}, step {step} (diverged?)")
    return total.reshape(()), parts


# --------------------------------------------------------------------------
# optimiser and checkpoints
# --------------------------------------------------------------------------


def _make_optimizer(optimizer, params, lr: float, optimizer_kwargs: dict | None):
    kwargs = dict(optimizer_kwargs or {})
    if isinstance(optimizer, torch.optim.Optimizer):
        return optimizer
    if callable(optimizer):
        return optimizer(params)
    if optimizer == "adam":
        return torch.optim.Adam(params, lr=lr, **kwargs)
    if optimizer == "adamw":
        return torch.optim.AdamW(params, lr=lr, **kwargs)
    if optimizer == "sgd":
        kwargs.setdefault("momentum", 0.9)
        return torch.optim.SGD(params, lr=lr, **kwargs)
    if optimizer == "lbfgs":
        kwargs.setdefault("max_iter", 20)
        kwargs.setdefault("line_search_fn", "strong_wolfe")
        return torch.optim.LBFGS(params, lr=lr, **kwargs)
    raise ValueError(f"optimizer: expected one of {_OPTIMIZERS}, an Optimizer or a callable params -> Optimizer, got {optimizer!r}")


def read_state(path, hint: str = "") -> Any:
    """Read a checkpoint file with ``torch.load(weights_only=True)`` on the CPU.

    Every course checkpoint (the training loop's, the detectors') is read
    here.  FileNotFoundError (with ``hint`` appended, e.g. how to make one)
    or ValueError naming the path when it is missing or unreadable.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint{hint}")
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # unpickling errors come in many types
        raise ValueError(f"{path}: not a readable checkpoint ({type(err).__name__}: {err})") from err


def write_state(path, state: dict, overwrite: bool = False) -> Path:
    """Write a checkpoint dict atomically (a temporary file, then a rename), making the folder.

    FileExistsError if ``path`` exists and not ``overwrite``.  Returns the path.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists; pass overwrite=True (--overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # atomic: a crash mid-write never leaves half a checkpoint
    return path


def load_checkpoint(path) -> dict:
    """Read a checkpoint written by :func:`fit` (``torch.load(weights_only=True)``).

    Returns the dict: ``format``, ``epoch`` (completed epochs), ``model`` and
    ``optimizer`` state dicts, ``history`` (``History.to_dict()``), ``rng``
    (``{'torch': ByteTensor}``), ``config`` (seed, batch_size, optimizer) and
    ``extra`` (the caller's dict).  Raises FileNotFoundError or ValueError
    naming the path.
    """
    path = Path(path)
    state = read_state(path)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a course_lib.train checkpoint (format {CHECKPOINT_FORMAT!r} expected)")
    return state


def _save_checkpoint(path: Path, state: dict) -> None:
    write_state(path, state, overwrite=True)  # fit itself refuses a foreign file before it starts


# --------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------


def fit(
    model: torch.nn.Module,
    loss_fn: Callable[[torch.nn.Module, Any], Any],
    data,
    epochs: int,
    *,
    optimizer="adam",
    lr: float = 1e-3,
    batch_size: int | None = 64,
    seed: int = 0,
    shuffle: bool = True,
    optimizer_kwargs: dict | None = None,
    lr_schedule: Callable[[int], float] | None = None,
    grad_clip: float | None = None,
    checkpoint=None,
    resume: bool = False,
    overwrite: bool = False,
    extra: dict | None = None,
    progress: bool = True,
    desc: str = "train",
    log_every: int = 10,
    val_data=None,
    metric_fn: Callable[[torch.nn.Module, Any], Any] | None = None,
    callbacks: Iterable[Callable[[int, History, torch.nn.Module], Any]] | None = None,
) -> History:
    """Train ``model`` in place for ``epochs`` epochs and return the :class:`History`.

    model: any ``nn.Module``; its trainable parameters are optimised and its
        train/eval mode is restored at the end.
    loss_fn: ``loss_fn(model, batch) -> scalar tensor`` or a dict of scalar
        tensors with the total under ``'loss'``.  ``batch`` is a tuple of
        tensors (tensor data) or whatever the ``data`` callable yields, moved to
        the model's device.
    data: a tensor, a tuple/list of tensors (numpy arrays are accepted) with
        the same first dimension, or a callable ``data(epoch, rng)`` returning
        an iterable of batches (``rng`` a ``numpy.random.Generator`` seeded from
        ``(seed, epoch)``).
    epochs: the total number of epochs; with ``resume=True`` training continues
        from the checkpoint's epoch up to this number.
    optimizer: ``'adam'`` (default), ``'adamw'``, ``'sgd'`` (momentum 0.9),
        ``'lbfgs'`` (strong-Wolfe line search, ``max_iter=20`` per batch: use
        it full-batch, ``batch_size=None``), an ``Optimizer``, or a callable
        ``params -> Optimizer``.  ``optimizer_kwargs`` go to the constructor.
    lr: learning rate; ``lr_schedule(epoch) -> factor`` multiplies it at the
        start of each epoch (a pure function of the epoch, so resume is exact).
    batch_size: examples per minibatch for tensor data; None = full batch.
    seed: the shuffling order of epoch e comes from
        ``np.random.default_rng([seed, e])``; torch's global generator is forked
        and seeded from ``seed`` for the duration (the caller's is untouched).
    shuffle: False keeps the data order.
    grad_clip: clip the gradient's global norm to this value.
    checkpoint: a path; the state is saved there at the end of every epoch.
    resume: continue from ``checkpoint`` if it exists (else start afresh).  The
        checkpoint must come from a run with the same seed and batch size.
    overwrite: allow starting afresh over an existing checkpoint file.
    extra: a dict of plain values (numbers, strings, lists, dicts, tensors)
        saved in the checkpoint, e.g. the architecture numbers.
    progress: tqdm progress bars (epochs, and batches within an epoch).
    log_every: optimiser steps per ``History.step_loss`` entry and per
        progress-bar update.
    val_data: evaluated after every epoch (eval mode, no grad) with ``loss_fn``
        into ``History.val['loss']``.
    metric_fn: ``metric_fn(model, val_data) -> float or dict[str, float]``,
        after every epoch, into ``History.val`` (needs ``val_data``).
    callbacks: ``cb(epoch, history, model)`` after every epoch (after the
        checkpoint); a callback returning True stops training.

    Raises ValueError naming the argument for bad input or a non-finite loss,
    FileExistsError when ``checkpoint`` exists and neither ``resume`` nor
    ``overwrite`` is set.

    >>> import torch
    >>> m = torch.nn.Linear(1, 1)
    >>> h = fit(m, lambda m, b: (m(b[0]) ** 2).mean(), torch.ones(8, 1), epochs=2, progress=False)
    >>> h.epochs, len(h.loss)
    (2, 2)
    """
    from tqdm.auto import tqdm

    if not isinstance(model, torch.nn.Module):
        raise ValueError(f"model: expected a torch.nn.Module, got {type(model).__name__}")
    if not callable(loss_fn):
        raise ValueError("loss_fn: must be callable as loss_fn(model, batch)")
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 0:
        raise ValueError(f"epochs: expected an int >= 0, got {epochs!r}")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1):
        raise ValueError(f"batch_size: expected an int >= 1 or None, got {batch_size!r}")
    if not isinstance(log_every, (int, np.integer)) or log_every < 1:
        raise ValueError(f"log_every: expected an int >= 1, got {log_every!r}")
    if not (isinstance(lr, (int, float)) and lr > 0 and math.isfinite(lr)):
        raise ValueError(f"lr: expected a positive number, got {lr!r}")
    if metric_fn is not None and val_data is None:
        raise ValueError("metric_fn: needs val_data")
    tensors = _as_tensors(data, "data")
    val_tensors = None if val_data is None else _as_tensors(val_data, "val_data")
    callbacks = list(callbacks or [])
    epochs, seed = int(epochs), int(seed)

    ckpt_path = None if checkpoint is None else Path(checkpoint)
    resume_state = None
    if ckpt_path is not None and ckpt_path.exists():
        if resume:
            resume_state = load_checkpoint(ckpt_path)
        elif not overwrite:
            raise FileExistsError(f"{ckpt_path}: checkpoint exists; pass resume=True to continue it or overwrite=True to replace it")
    elif resume and ckpt_path is None:
        raise ValueError("resume: needs a checkpoint path")

    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise ValueError("model: has no trainable parameters")
    opt = _make_optimizer(optimizer, params, float(lr), optimizer_kwargs)
    is_lbfgs = isinstance(opt, torch.optim.LBFGS)
    base_lrs = [g["lr"] for g in opt.param_groups]
    device = params[0].device
    opt_name = optimizer if isinstance(optimizer, str) else type(opt).__name__.lower()
    config = {"seed": seed, "batch_size": -1 if batch_size is None else int(batch_size), "optimizer": opt_name}

    history = History()
    start_epoch = 0
    if resume_state is not None:
        for key in ("seed", "batch_size"):
            if resume_state["config"].get(key) != config[key]:
                raise ValueError(
                    f"{key}: the checkpoint {ckpt_path} was made with {key}={resume_state['config'].get(key)}, "
                    f"this run has {config[key]} (a resumed run must repeat the settings)"
                )
        model.load_state_dict(resume_state["model"])
        opt.load_state_dict(resume_state["optimizer"])
        history = History.from_dict(resume_state["history"])
        start_epoch = int(resume_state["epoch"])

    was_training = model.training
    step = 0
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        if resume_state is not None:
            torch.set_rng_state(resume_state["rng"]["torch"])
        epoch_bar = tqdm(range(start_epoch, epochs), desc=desc, unit="epoch", disable=not progress,
                         initial=start_epoch, total=epochs)
        try:
            for epoch in epoch_bar:
                t0 = time.perf_counter()
                if lr_schedule is not None:
                    factor = float(lr_schedule(epoch))
                    for g, base in zip(opt.param_groups, base_lrs):
                        g["lr"] = base * factor
                rng = np.random.default_rng([seed, epoch])
                if tensors is not None:
                    order = rng.permutation(tensors[0].shape[0]) if shuffle else None
                    batches = _tensor_batches(tensors, batch_size, order)
                else:
                    batches = data(epoch, rng)
                model.train()
                total, weight = 0.0, 0
                part_sums: dict[str, float] = {}
                recent: list[float] = []
                batch_bar = tqdm(batches, desc=f"epoch {epoch + 1}/{epochs}", unit="batch", leave=False,
                                 disable=not progress, total=_n_batches(tensors, batch_size))
                for batch in batch_bar:
                    batch = _to_device(batch, device)
                    holder: dict = {}

                    def closure():
                        opt.zero_grad(set_to_none=True)
                        loss, parts = _split_loss(loss_fn(model, batch), epoch, step)
                        loss.backward()
                        if grad_clip is not None:
                            torch.nn.utils.clip_grad_norm_(params, grad_clip)
                        if "loss" not in holder:  # the value at the point the step started from
                            holder["loss"], holder["parts"] = float(loss.detach()), parts
                        return loss

                    opt.step(closure)
                    n = _batch_len(batch)
                    total += holder["loss"] * n
                    weight += n
                    for k, v in holder["parts"].items():
                        part_sums[k] = part_sums.get(k, 0.0) + v * n
                    recent.append(holder["loss"])
                    step += 1
                    if len(recent) == log_every:
                        history.step_loss.append(float(np.mean(recent)))
                        recent = []
                        batch_bar.set_postfix(loss=f"{history.step_loss[-1]:.4g}")
                batch_bar.close()
                if weight == 0:
                    raise ValueError(f"data: epoch {epoch} produced no batches")
                history.loss.append(total / weight)
                for k, v in part_sums.items():
                    history.terms.setdefault(k, []).append(v / weight)
                if val_data is not None:
                    for k, v in _validate(model, loss_fn, val_data, val_tensors, batch_size, metric_fn, device).items():
                        history.val.setdefault(k, []).append(v)
                history.seconds.append(time.perf_counter() - t0)
                post = {"loss": f"{history.loss[-1]:.4g}"}
                if "loss" in history.val:
                    post["val"] = f"{history.val['loss'][-1]:.4g}"
                epoch_bar.set_postfix(post)
                if ckpt_path is not None:
                    _save_checkpoint(ckpt_path, {
                        "format": CHECKPOINT_FORMAT,
                        "epoch": epoch + 1,
                        "model": model.state_dict(),
                        "optimizer": opt.state_dict(),
                        "history": history.to_dict(),
                        "rng": {"torch": torch.get_rng_state()},
                        "config": config,
                        "extra": dict(extra or {}),
                    })
                stops = [cb(epoch, history, model) is True for cb in callbacks]  # every callback runs
                if any(stops):
                    break
        finally:
            epoch_bar.close()
            model.train(was_training)
    return history


def _validate(model, loss_fn, val_data, val_tensors, batch_size, metric_fn, device) -> dict[str, float]:
    """Mean loss over ``val_data`` and the metric_fn figures, in eval mode without grad."""
    model.eval()
    out: dict[str, float] = {}
    with torch.no_grad():
        batches = (_tensor_batches(val_tensors, batch_size, None) if val_tensors is not None
                   else val_data(0, np.random.default_rng(0)))
        total, weight = 0.0, 0
        for batch in batches:
            batch = _to_device(batch, device)
            loss, _ = _split_loss(loss_fn(model, batch), -1, -1)
            n = _batch_len(batch)
            total += float(loss) * n
            weight += n
        if weight:
            out["loss"] = total / weight
        if metric_fn is not None:
            m = metric_fn(model, val_data)
            if isinstance(m, dict):
                out.update({str(k): float(v) for k, v in m.items()})
            else:
                out["metric"] = float(m)
    model.train()
    return out
