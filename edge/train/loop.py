"""The plain training loop (the torchvision reference's shape): ``train_one_epoch``,
``evaluate``, and the precision switch.

Every network is trained on its logits (``LogitsView``: fusion's first output, the CNNs'
``logits``), so DDP wraps one ``forward`` whatever the network. bf16 autocast on the CPU
(``torch.autocast("cpu", dtype=torch.bfloat16)``) would pay: measured on the
2-core Sapphire Rapids box (DESIGN.md section 12) fusion ``edge`` 32 -> 40 clips/s and
safety ``edge`` 9 -> 30 clips/s (AMX); the contact CNN takes 8 ms per batch in fp32 and
stays fp32. ``auto`` is fp32 for every network; bf16 is opt-in (``--precision bf16``): on
this box's AMX Xeon (torch 2.13's oneDNN) bf16 backward passes gave NaN gradients: safety's
first Conv3d at the first step, a tiny fusion pre-training at step 151, a tiny fusion
fine-tune at step 0 (tests/edge/train found the first and the last), while the shipped
fusion ``edge`` trained 7 epochs under bf16 without one. A diverging run stops with
``ConfigError`` at the first non-finite loss either way.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from edge.errors import ConfigError
from edge.train.distributed import World

__all__ = [
    "EpochStats",
    "LogitsView",
    "Predictions",
    "autocast",
    "evaluate",
    "pick_precision",
    "train_one_epoch",
]

PRECISIONS = ("auto", "fp32", "bf16")


class LogitsView(nn.Module):
    """``forward(*inputs) -> logits [B, C]`` for any of our networks (see module doc)."""

    def __init__(self, net: nn.Module, name: str) -> None:
        super().__init__()
        self.net = net
        self.name = name

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.name == "fusion":
            return self.net(*inputs)[0]
        return self.net.logits(*inputs)


def pick_precision(requested: str, model: str) -> str:
    """``fp32`` or ``bf16`` for ``model`` (module doc for ``auto``)."""
    if requested not in PRECISIONS:
        raise ConfigError(f"precision {requested!r}: expected one of {PRECISIONS}")
    if requested != "auto":
        return requested
    return "fp32"  # bf16 only when asked for (module doc)


def autocast(precision: str) -> contextlib.AbstractContextManager:
    if precision == "bf16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


@dataclass(frozen=True)
class EpochStats:
    loss: float
    accuracy: float
    samples: int
    seconds: float

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else 0.0


def train_one_epoch(
    view: nn.Module,
    loader: DataLoader,
    optimizer: torch.optim.Optimizer,
    loss_fn: nn.Module,
    *,
    precision: str,
    world: World,
    extra_loss: Callable[[], torch.Tensor] | None = None,
    on_step: Callable[[int, float], None] = lambda n, loss: None,
    max_steps: int | None = None,
) -> EpochStats:
    """One pass over ``loader``; loss and accuracy are summed over every rank.
    ``extra_loss`` (e.g. an MMD term) is added to each step's loss; ``max_steps`` caps the
    steps (tests, smoke runs)."""
    view.train()
    started = time.perf_counter()
    total_loss, correct, seen = 0.0, 0, 0
    for step, (inputs, labels) in enumerate(loader):
        if max_steps is not None and step >= max_steps:
            break
        with autocast(precision):
            logits = view(*inputs)
            loss = loss_fn(logits.float(), labels)
            if extra_loss is not None:
                loss = loss + extra_loss()
        if not torch.isfinite(loss):
            raise ConfigError(f"training diverged: loss {loss.item()} at step {step}")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        n = len(labels)
        total_loss += float(loss.detach()) * n
        correct += int((logits.argmax(dim=1) == labels).sum())
        seen += n
        on_step(n, float(loss.detach()))
    total_loss, correct, seen = world.sum([total_loss, float(correct), float(seen)])
    if not seen:
        raise ConfigError("the training split gave no batch")
    return EpochStats(total_loss / seen, correct / seen, int(seen), time.perf_counter() - started)


@dataclass(frozen=True)
class Predictions:
    """Class probabilities of every sample (dataset order) and the true labels."""

    probs: np.ndarray  # [n, C] float32
    labels: np.ndarray  # [n] int64
    loss: float

    @property
    def predicted(self) -> np.ndarray:
        return self.probs.argmax(axis=1)

    @property
    def accuracy(self) -> float:
        return float((self.predicted == self.labels).mean()) if len(self.labels) else math.nan


def _batches(loader: DataLoader) -> Iterator:
    yield from loader


@torch.no_grad()
def evaluate(view: nn.Module, loader: DataLoader, *, precision: str) -> Predictions:
    """Probabilities for every sample of ``loader`` (not shuffled) in eval mode; run on
    each rank over the whole split (validation sets are small), so every rank agrees."""
    view.eval()
    probs, labels, loss_sum = [], [], 0.0
    for inputs, y in _batches(loader):
        with autocast(precision):
            logits = view(*inputs).float()
        loss_sum += float(nn.functional.cross_entropy(logits, y, reduction="sum"))
        probs.append(torch.softmax(logits, dim=1).numpy())
        labels.append(y.numpy())
    if not labels:
        return Predictions(np.zeros((0, 0), np.float32), np.zeros(0, np.int64), math.nan)
    y_all = np.concatenate(labels)
    return Predictions(np.concatenate(probs), y_all, loss_sum / max(len(y_all), 1))
