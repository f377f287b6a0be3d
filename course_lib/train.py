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

Every course checkpoint file is read and written here too (:func:`read_state`,
:func:`write_state`: integrity, finiteness, clear errors), so the module is
longer than 500 lines: the loop's resume and the detectors' files are one
contract, and splitting them would put the checks in two places.

>>> import torch
>>> model = torch.nn.Linear(2, 1)
>>> x = torch.randn(64, 2, generator=torch.Generator().manual_seed(0))
>>> y = x @ torch.tensor([[1.0], [-2.0]])
>>> mse = lambda m, batch: ((m(batch[0]) - batch[1]) ** 2).mean()
>>> hist = fit(model, mse, (x, y), FitConfig(epochs=30, lr=0.1, batch_size=16, progress=False))
>>> len(hist.loss), hist.loss[-1] < 0.01 * hist.loss[0]
(30, True)
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import re
import time
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import torch

__all__ = ["History", "FitConfig", "fit", "load_checkpoint", "CHECKPOINT_FORMAT", "DIGEST_KEY", "read_state",
           "write_state", "state_digest", "first_non_finite", "load_model_state"]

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


# --------------------------------------------------------------------------
# checkpoint files: integrity, finiteness, clear errors
# --------------------------------------------------------------------------

#: The key under which :func:`write_state` stores the content hash (:func:`state_digest`) of what it wrote.
DIGEST_KEY = "content_sha256"


def _feed(h, obj) -> None:
    """Feed a canonical encoding of a checkpoint value (tensors, plain values, lists, dicts) to hash h."""
    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        h.update(b"T" + str(t.dtype).encode() + repr(tuple(t.shape)).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    elif isinstance(obj, dict):
        h.update(b"D%d" % len(obj))
        for k, v in obj.items():
            _feed(h, k)
            _feed(h, v)
    elif isinstance(obj, (list, tuple)):
        h.update(b"L%d" % len(obj))
        for v in obj:
            _feed(h, v)
    elif isinstance(obj, bool) or obj is None:
        h.update(b"B" + repr(obj).encode())
    elif isinstance(obj, int):
        h.update(b"I" + str(obj).encode())
    elif isinstance(obj, float):
        h.update(b"F" + obj.hex().encode())
    elif isinstance(obj, str):
        b = obj.encode("utf-8", "surrogatepass")
        h.update(b"S%d:" % len(b) + b)
    else:  # torch.Size, dtypes and the like: by their repr
        h.update(b"R" + repr(obj).encode())


def state_digest(state) -> str:
    """SHA-256 (hex) of a checkpoint's content: every tensor's dtype, shape and bytes and every plain value.

    Two states with the same digest hold the same values; one flipped bit anywhere changes it.

    >>> state_digest({"w": torch.zeros(2)}) == state_digest({"w": torch.zeros(2)}) != state_digest({"w": torch.ones(2)})
    True
    """
    h = hashlib.sha256()
    _feed(h, state)
    return h.hexdigest()


def first_non_finite(obj, where: str = "", floats: bool = False) -> str | None:
    """The key path of the first floating tensor (with ``floats``, also Python float) holding NaN or inf.

    Returns e.g. ``'small.state_dict.layers.0.weight_param'``, or None when every value is finite.

    >>> first_non_finite({"a": {"w": torch.tensor([1.0, float("inf")])}})
    'a.w'
    """
    if isinstance(obj, torch.Tensor):
        if (obj.is_floating_point() or obj.is_complex()) and not bool(torch.isfinite(obj).all()):
            return where or "(the state)"
    elif isinstance(obj, dict):
        for k, v in obj.items():
            bad = first_non_finite(v, f"{where}.{k}" if where else str(k), floats)
            if bad is not None:
                return bad
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad = first_non_finite(v, f"{where}[{i}]", floats)
            if bad is not None:
                return bad
    elif floats and isinstance(obj, float) and not math.isfinite(obj):
        return where or "(the state)"
    return None


def _torch_error(err: Exception) -> str:
    """torch.load's error, without its advice to retry with ``weights_only=False`` (never do that here)."""
    text = str(err)
    found = re.search(r"GLOBAL\s+([\w.]+)", text)
    if isinstance(err, pickle.UnpicklingError) or "Weights only load failed" in text:
        what = f"the Python global {found.group(1)}" if found else "an object that is not a tensor or a plain value"
        return (f"refused: it holds {what}; a course checkpoint holds only tensors, numbers, strings, "
                "lists and dicts (torch.load(weights_only=True))")
    lines = [l.strip() for l in text.splitlines() if l.strip() and "weights_only" not in l
             and "documentation of torch.load" not in l]
    return f"{type(err).__name__}: {' '.join(lines)[:300] or 'unreadable'}"


def _check_archive(path: Path) -> None:
    """ValueError naming the file unless it is a whole torch zip archive whose entries match their CRC-32."""
    try:
        whole = zipfile.is_zipfile(path)
        bad = None
        if whole:
            with zipfile.ZipFile(path) as z:
                bad = z.testzip()
    except Exception as err:  # BadZipFile, zlib.error, EOFError, UnicodeDecodeError in a damaged name, ...
        raise ValueError(f"{path}: damaged checkpoint archive ({type(err).__name__}: {err})") from None
    if not whole:
        raise ValueError(f"{path}: not a checkpoint (not a torch zip archive; truncated or another kind of file)")
    if bad is not None:
        raise ValueError(f"{path}: damaged checkpoint: entry {bad!r} does not match its CRC-32 (corrupt or truncated)")


def read_state(path, hint: str = "") -> Any:
    """Read a checkpoint file safely: ``torch.load(weights_only=True)`` on the CPU, after checking it.

    Every course checkpoint (the training loop's, the detectors', the
    baselines') is read here.  In order:

    1. FileNotFoundError (with ``hint`` appended, e.g. how to make one) when
       the file is missing;
    2. ValueError when it is not a whole zip archive or an entry does not
       match its CRC-32 (a flipped byte, a truncated copy);
    3. ``torch.load(weights_only=True)``: a pickle that asks for any other
       Python object (code) is refused with a ValueError; torch's advice to
       retry with ``weights_only=False`` is not passed on;
    4. a file written by :func:`write_state` carries a content hash
       (:data:`DIGEST_KEY`) that must match (files without one, such as
       older checkpoints, skip this step);
    5. every floating tensor must be finite.

    Every ValueError names the file.  Returns the state, without the hash.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint{hint}")
    _check_archive(path)
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # unpickling errors come in many types
        raise ValueError(f"{path}: not a readable checkpoint ({_torch_error(err)})") from None
    if isinstance(state, dict) and DIGEST_KEY in state:
        state = dict(state)
        stored = state.pop(DIGEST_KEY)
        if stored != state_digest(state):
            raise ValueError(f"{path}: damaged checkpoint: its content does not match the hash stored in it")
    bad = first_non_finite(state)
    if bad is not None:
        raise ValueError(f"{path}: tensor {bad!r} holds NaN or inf (a damaged or diverged checkpoint)")
    return state


def write_state(path, state: dict, overwrite: bool = False) -> Path:
    """Write a checkpoint dict atomically (a temporary file, then a rename), making the folder.

    The file holds ``state`` plus its content hash under :data:`DIGEST_KEY`,
    which :func:`read_state` checks and removes.  FileExistsError if ``path``
    exists and not ``overwrite``; ValueError if ``state`` is not a dict.
    Returns the path.
    """
    path = Path(path)
    if not isinstance(state, dict):
        raise ValueError(f"state: expected a dict, got {type(state).__name__}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists; pass overwrite=True (--overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {k: v for k, v in state.items() if k != DIGEST_KEY}
    tmp = path.with_name(path.name + ".tmp")
    torch.save({**body, DIGEST_KEY: state_digest(body)}, tmp)
    os.replace(tmp, path)  # atomic: a crash mid-write never leaves half a checkpoint
    return path


def load_checkpoint(path) -> dict:
    """Read a checkpoint written by :func:`fit` (through :func:`read_state`).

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
    for key, kind in (("epoch", int), ("model", dict), ("optimizer", dict), ("history", dict), ("rng", dict),
                      ("config", dict)):
        if not isinstance(state.get(key), kind) or isinstance(state.get(key), bool):
            raise ValueError(f"{path}: {key!r} is missing or not a {kind.__name__}")
    return state


def load_model_state(model: torch.nn.Module, state_dict, where: str) -> None:
    """``model.load_state_dict(state_dict)`` with ValueErrors that name ``where`` and the tensor.

    Every key must be there, none extra, and each tensor must have the
    model's shape and a floating dtype where the model's is floating (no
    bare ``RuntimeError: size mismatch``).
    """
    if not isinstance(state_dict, dict):
        raise ValueError(f"{where}: expected a dict of tensors, got {type(state_dict).__name__}")
    own = model.state_dict()
    missing = [k for k in own if k not in state_dict]
    extra = [k for k in state_dict if k not in own]
    if missing or extra:
        raise ValueError(f"{where}: tensors do not match the model's: missing {missing}, unexpected {extra}")
    for k, mine in own.items():
        t = state_dict[k]
        if not isinstance(t, torch.Tensor):
            raise ValueError(f"{where}: {k!r} is a {type(t).__name__}, not a tensor")
        if tuple(t.shape) != tuple(mine.shape):
            raise ValueError(f"{where}: tensor {k!r} has shape {tuple(t.shape)}, the model needs {tuple(mine.shape)}")
        if mine.is_floating_point() and not t.is_floating_point():
            raise ValueError(f"{where}: tensor {k!r} has dtype {t.dtype}, the model needs {mine.dtype}")
    model.load_state_dict(state_dict)


# --------------------------------------------------------------------------
# the settings of a run
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class FitConfig:
    """How :func:`fit` trains: the settings a run can be repeated (and resumed) with.

    epochs: the total number of epochs (with ``resume``, training continues
        from the checkpoint's epoch up to this number).
    optimizer: ``'adam'`` (default), ``'adamw'``, ``'sgd'`` (momentum 0.9),
        ``'lbfgs'`` (strong-Wolfe line search, ``max_iter=20`` per batch: use
        it full-batch, ``batch_size=None``), an ``Optimizer``, or a callable
        ``params -> Optimizer``.  optimizer_kwargs go to the constructor.
    lr: learning rate; ``lr_schedule(epoch) -> factor`` multiplies it at the
        start of each epoch (a pure function of the epoch, so resume is exact).
    batch_size: examples per minibatch for tensor data; None = full batch.
    seed: the shuffling order of epoch e comes from
        ``np.random.default_rng([seed, e])``; torch's global generator is
        forked and seeded from ``seed`` for the duration (the caller's is
        untouched).
    shuffle: False keeps the data order.
    grad_clip: clip the gradient's global norm to this value (None: no clipping).
    log_every: optimiser steps per ``History.step_loss`` entry and per
        progress-bar update.
    progress: tqdm progress bars (epochs, and batches within an epoch); desc: their label.

    Raises ValueError naming the field for a bad value.

    >>> FitConfig(epochs=3, lr=0.01).batch_size
    64
    """

    epochs: int
    optimizer: Any = "adam"
    lr: float = 1e-3
    batch_size: int | None = 64
    seed: int = 0
    shuffle: bool = True
    optimizer_kwargs: dict | None = None
    lr_schedule: Callable[[int], float] | None = None
    grad_clip: float | None = None
    log_every: int = 10
    progress: bool = True
    desc: str = "train"

    def __post_init__(self):
        def whole(v):
            return not isinstance(v, bool) and isinstance(v, (int, np.integer))

        if not whole(self.epochs) or self.epochs < 0:
            raise ValueError(f"epochs: expected an int >= 0, got {self.epochs!r}")
        if self.batch_size is not None and (not whole(self.batch_size) or self.batch_size < 1):
            raise ValueError(f"batch_size: expected an int >= 1 or None, got {self.batch_size!r}")
        if not whole(self.log_every) or self.log_every < 1:
            raise ValueError(f"log_every: expected an int >= 1, got {self.log_every!r}")
        if isinstance(self.lr, bool) or not (isinstance(self.lr, (int, float)) and self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr: expected a positive number, got {self.lr!r}")
        if not whole(self.seed):
            raise ValueError(f"seed: expected an int, got {self.seed!r}")
        if self.grad_clip is not None and not (isinstance(self.grad_clip, (int, float)) and self.grad_clip > 0):
            raise ValueError(f"grad_clip: expected a positive number or None, got {self.grad_clip!r}")
        if self.lr_schedule is not None and not callable(self.lr_schedule):
            raise ValueError("lr_schedule: expected a callable epoch -> factor or None")


_CONFIG_FIELDS = tuple(f.name for f in fields(FitConfig))


def _as_config(config, legacy: dict) -> FitConfig:
    """A FitConfig from ``config``, or from the old call ``fit(model, loss_fn, data, epochs, lr=..., ...)``."""
    unknown = sorted(set(legacy) - set(_CONFIG_FIELDS))
    if unknown:
        raise TypeError(f"fit() got unexpected keyword arguments {unknown}")
    if isinstance(config, FitConfig):
        if legacy:
            raise ValueError(f"config: pass the settings in the FitConfig or as keywords, not both ({sorted(legacy)})")
        return config
    if config is None and "epochs" in legacy:
        return FitConfig(**legacy)
    if isinstance(config, bool) or not isinstance(config, (int, np.integer)):
        raise ValueError(f"config: expected a FitConfig (or a number of epochs), got {type(config).__name__}")
    return FitConfig(epochs=config, **legacy)


# --------------------------------------------------------------------------
# the loop, step by step
# --------------------------------------------------------------------------


def _resume_state(checkpoint, resume: bool, overwrite: bool) -> tuple[Path | None, dict | None]:
    """The checkpoint path and, with ``resume`` and an existing file, its state; refuses a foreign file."""
    ckpt_path = None if checkpoint is None else Path(checkpoint)
    if ckpt_path is not None and ckpt_path.exists():
        if resume:
            return ckpt_path, load_checkpoint(ckpt_path)
        if not overwrite:
            raise FileExistsError(f"{ckpt_path}: checkpoint exists; pass resume=True to continue it or "
                                  "overwrite=True to replace it")
    elif resume and ckpt_path is None:
        raise ValueError("resume: needs a checkpoint path")
    return ckpt_path, None


def _restore(model, opt, resume_state: dict, run: dict, ckpt_path: Path) -> tuple[History, int]:
    """Load a resumed run's model, optimiser and history; ValueError when its settings differ."""
    for key in ("seed", "batch_size"):
        if resume_state["config"].get(key) != run[key]:
            raise ValueError(
                f"{key}: the checkpoint {ckpt_path} was made with {key}={resume_state['config'].get(key)}, "
                f"this run has {run[key]} (a resumed run must repeat the settings)"
            )
    load_model_state(model, resume_state["model"], f"{ckpt_path}: model")
    try:
        opt.load_state_dict(resume_state["optimizer"])
    except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as err:
        raise ValueError(f"{ckpt_path}: optimizer: does not fit this run's optimiser ({err})") from None
    return History.from_dict(resume_state["history"]), int(resume_state["epoch"])


def _epoch_batches(data, tensors, cfg: FitConfig, epoch: int):
    """Epoch ``epoch``'s batches: seeded minibatches of the tensors, or what the data callable yields."""
    rng = np.random.default_rng([cfg.seed, epoch])
    if tensors is not None:
        order = rng.permutation(tensors[0].shape[0]) if cfg.shuffle else None
        return _tensor_batches(tensors, cfg.batch_size, order)
    return data(epoch, rng)


def _train_step(model, opt, params, loss_fn, batch, cfg: FitConfig, epoch: int, step: int) -> tuple[float, dict]:
    """One optimiser step on a batch; the loss (and its named parts) where the step started."""
    holder: dict = {}

    def closure():
        opt.zero_grad(set_to_none=True)
        loss, parts = _split_loss(loss_fn(model, batch), epoch, step)
        loss.backward()
        if cfg.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
        if "loss" not in holder:  # the value at the point the step started from
            holder["loss"], holder["parts"] = float(loss.detach()), parts
        return loss

    opt.step(closure)
    return holder["loss"], holder["parts"]


def _train_epoch(model, opt, params, loss_fn, batches, cfg: FitConfig, history: History, epoch: int, step: int,
                 n_batches, device) -> int:
    """One pass over the batches: its mean loss and parts into ``history``.  Returns the step count."""
    from tqdm.auto import tqdm

    model.train()
    total, weight = 0.0, 0
    part_sums: dict[str, float] = {}
    recent: list[float] = []
    batch_bar = tqdm(batches, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", leave=False,
                     disable=not cfg.progress, total=n_batches)
    for batch in batch_bar:
        batch = _to_device(batch, device)
        loss, parts = _train_step(model, opt, params, loss_fn, batch, cfg, epoch, step)
        n = _batch_len(batch)
        total += loss * n
        weight += n
        for k, v in parts.items():
            part_sums[k] = part_sums.get(k, 0.0) + v * n
        recent.append(loss)
        step += 1
        if len(recent) == cfg.log_every:
            history.step_loss.append(float(np.mean(recent)))
            recent = []
            batch_bar.set_postfix(loss=f"{history.step_loss[-1]:.4g}")
    batch_bar.close()
    if weight == 0:
        raise ValueError(f"data: epoch {epoch} produced no batches")
    history.loss.append(total / weight)
    for k, v in part_sums.items():
        history.terms.setdefault(k, []).append(v / weight)
    return step


def _checkpoint_state(model, opt, history: History, epoch: int, run: dict, extra: dict | None) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "epoch": epoch + 1,
        "model": model.state_dict(),
        "optimizer": opt.state_dict(),
        "history": history.to_dict(),
        "rng": {"torch": torch.get_rng_state()},
        "config": run,
        "extra": dict(extra or {}),
    }


def fit(
    model: torch.nn.Module,
    loss_fn: Callable[[torch.nn.Module, Any], Any],
    data,
    config: FitConfig | int | None = None,
    *,
    checkpoint=None,
    resume: bool = False,
    overwrite: bool = False,
    extra: dict | None = None,
    val_data=None,
    metric_fn: Callable[[torch.nn.Module, Any], Any] | None = None,
    callbacks: Iterable[Callable[[int, History, torch.nn.Module], Any]] | None = None,
    **settings,
) -> History:
    """Train ``model`` in place as ``config`` says and return the :class:`History`.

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
    config: a :class:`FitConfig` (epochs, optimiser, learning rate, batch
        size, seed, ...).  The older call ``fit(model, loss_fn, data, epochs,
        lr=..., batch_size=...)`` with the FitConfig fields as keywords
        (``settings``) still works.
    checkpoint: a path; the state is saved there at the end of every epoch.
    resume: continue from ``checkpoint`` if it exists (else start afresh).  The
        checkpoint must come from a run with the same seed and batch size.
    overwrite: allow starting afresh over an existing checkpoint file.
    extra: a dict of plain values (numbers, strings, lists, dicts, tensors)
        saved in the checkpoint, e.g. the architecture numbers.
    val_data: evaluated after every epoch (eval mode, no grad) with ``loss_fn``
        into ``History.val['loss']``.
    metric_fn: ``metric_fn(model, val_data) -> float or dict[str, float]``,
        after every epoch, into ``History.val`` (needs ``val_data``).
    callbacks: ``cb(epoch, history, model)`` after every epoch (after the
        checkpoint); a callback returning True stops training.

    Each epoch: its batches (:func:`_epoch_batches`), one optimiser step per
    batch (:func:`_train_step`), the epoch's means into the history
    (:func:`_train_epoch`), validation, the checkpoint, the callbacks.

    Raises ValueError naming the argument for bad input or a non-finite loss,
    FileExistsError when ``checkpoint`` exists and neither ``resume`` nor
    ``overwrite`` is set.

    >>> import torch
    >>> m = torch.nn.Linear(1, 1)
    >>> h = fit(m, lambda m, b: (m(b[0]) ** 2).mean(), torch.ones(8, 1), FitConfig(epochs=2, progress=False))
    >>> h.epochs, len(h.loss)
    (2, 2)
    """
    from tqdm.auto import tqdm

    cfg = _as_config(config, settings)
    if not isinstance(model, torch.nn.Module):
        raise ValueError(f"model: expected a torch.nn.Module, got {type(model).__name__}")
    if not callable(loss_fn):
        raise ValueError("loss_fn: must be callable as loss_fn(model, batch)")
    if metric_fn is not None and val_data is None:
        raise ValueError("metric_fn: needs val_data")
    tensors = _as_tensors(data, "data")
    val_tensors = None if val_data is None else _as_tensors(val_data, "val_data")
    callbacks = list(callbacks or [])
    ckpt_path, resume_state = _resume_state(checkpoint, resume, overwrite)

    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise ValueError("model: has no trainable parameters")
    opt = _make_optimizer(cfg.optimizer, params, float(cfg.lr), cfg.optimizer_kwargs)
    base_lrs = [g["lr"] for g in opt.param_groups]
    device = params[0].device
    opt_name = cfg.optimizer if isinstance(cfg.optimizer, str) else type(opt).__name__.lower()
    run = {"seed": int(cfg.seed), "batch_size": -1 if cfg.batch_size is None else int(cfg.batch_size),
           "optimizer": opt_name}
    history, start_epoch = History(), 0
    if resume_state is not None:
        history, start_epoch = _restore(model, opt, resume_state, run, ckpt_path)

    was_training = model.training
    step = 0
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(cfg.seed))
        if resume_state is not None:
            torch.set_rng_state(resume_state["rng"]["torch"])
        epoch_bar = tqdm(range(start_epoch, cfg.epochs), desc=cfg.desc, unit="epoch", disable=not cfg.progress,
                         initial=start_epoch, total=cfg.epochs)
        try:
            for epoch in epoch_bar:
                t0 = time.perf_counter()
                if cfg.lr_schedule is not None:
                    factor = float(cfg.lr_schedule(epoch))
                    for g, base in zip(opt.param_groups, base_lrs):
                        g["lr"] = base * factor
                batches = _epoch_batches(data, tensors, cfg, epoch)
                step = _train_epoch(model, opt, params, loss_fn, batches, cfg, history, epoch, step,
                                    _n_batches(tensors, cfg.batch_size), device)
                if val_data is not None:
                    for k, v in _validate(model, loss_fn, val_data, val_tensors, cfg.batch_size, metric_fn,
                                          device).items():
                        history.val.setdefault(k, []).append(v)
                history.seconds.append(time.perf_counter() - t0)
                post = {"loss": f"{history.loss[-1]:.4g}"}
                if "loss" in history.val:
                    post["val"] = f"{history.val['loss'][-1]:.4g}"
                epoch_bar.set_postfix(post)
                if ckpt_path is not None:  # fit itself refused a foreign file before it started
                    write_state(ckpt_path, _checkpoint_state(model, opt, history, epoch, run, extra), overwrite=True)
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
