"""Inflate 2D ResNet weights into the 3D visual stream (P1 III.A.1).

P1's rule: a 2D ``N x N`` filter becomes ``kt x N x N`` by repeating it ``kt`` times along
time and dividing by ``kt``, so that on a clip of identical frames the 3D filter's response
equals the 2D filter's on one frame (wherever the temporal window lies inside the clip).
Everything else (the 2D stem, BN parameters and statistics, the dense layer) is copied.
The source is any state dict with ``edge.nets.resnet3d.ResNet(ndim=2)``'s parameter names
and shapes, e.g. ImageNet weights converted to it. For the fusion network:
``load_inflated(model.visual, state_2d, keep_target=("fc.",))``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import torch
from torch import nn

from edge.errors import NetError

__all__ = ["inflate_state_dict", "inflate_weight", "load_inflated"]

_SHOWN = 8  # problems listed in an error message; the rest are counted


def _listed(keys: set[str]) -> str:
    names = sorted(keys)
    more = f" and {len(names) - _SHOWN} more" if len(names) > _SHOWN else ""
    return f"{names[:_SHOWN]}{more}"


def inflate_weight(weight_2d: torch.Tensor, temporal_kernel: int) -> torch.Tensor:
    """``[O, I, kh, kw]`` -> ``[O, I, kt, kh, kw]``: repeated ``kt`` times, divided by ``kt``."""
    if weight_2d.ndim != 4:
        raise NetError(
            f"expected a 2D conv weight [O, I, kh, kw], got shape {list(weight_2d.shape)}"
        )
    return weight_2d.unsqueeze(2).repeat(1, 1, temporal_kernel, 1, 1) / temporal_kernel


def inflate_state_dict(
    state_2d: Mapping[str, torch.Tensor],
    target: nn.Module,
    *,
    keep_target: Iterable[str] = (),
) -> dict[str, torch.Tensor]:
    """A state dict for ``target`` (a 3D ``ResNet``) from the 2D ``state_2d``.

    Tensors of equal shape are copied; 2D conv weights whose 3D counterpart has a temporal
    axis are inflated. Keys starting with a prefix in ``keep_target`` keep the target's own
    values (e.g. ``"fc."`` when the 2D weights have another number of classes). Raises
    ``NetError`` naming every missing, unexpected or mismatched key.
    """
    keep = tuple(keep_target)
    target_state = target.state_dict()
    wanted = {k for k in target_state if not k.startswith(keep)}
    given = {k for k in state_2d if not k.startswith(keep)}
    problems: list[str] = []
    if wanted - given:
        problems.append(f"missing {_listed(wanted - given)}")
    if given - wanted:
        problems.append(f"unexpected {_listed(given - wanted)}")
    out: dict[str, torch.Tensor] = {}
    for key, dst in target_state.items():
        if key not in wanted or key not in state_2d:
            out[key] = dst
            continue
        src = state_2d[key]
        if src.shape == dst.shape:
            out[key] = src.detach().clone().to(dst.dtype)
        elif src.ndim == 4 and dst.ndim == 5 and src.shape == dst.shape[:2] + dst.shape[3:]:
            out[key] = inflate_weight(src.detach(), dst.shape[2]).to(dst.dtype)
        else:
            problems.append(f"{key}: got {list(src.shape)}, expected {list(dst.shape)}")
    if problems:
        shown = problems[:_SHOWN]
        more = f"; and {len(problems) - _SHOWN} more" if len(problems) > _SHOWN else ""
        raise NetError("cannot inflate the 2D weights: " + "; ".join(shown) + more)
    return out


def load_inflated(
    target: nn.Module, state_2d: Mapping[str, torch.Tensor], *, keep_target: Iterable[str] = ()
) -> None:
    """Load ``inflate_state_dict(state_2d, target)`` into ``target`` in place."""
    target.load_state_dict(inflate_state_dict(state_2d, target, keep_target=keep_target))
