"""The parts of ``hrc eval`` that need the torch checkpoints: P1's stream ablation and the
real-data sanity check of the source-domain skeleton model.

- ``stream_ablation``: the trained fusion network's accuracy with both streams (its late
  fusion), the RGB stream's logits alone and the skeleton stream's alone, on the same
  samples (``FusionNet.features`` / ``stream_logits``; eval mode, fp32). The streams were
  trained together (with attention between them), so this measures what each contributes
  inside the fused network, not a separately trained single-stream model.
- ``real_sanity``: the source model (``hrc study transfer``'s ``source.pt``, daily-action
  heads) on real Kinect v2 skeletons: the NTU RGB+D clip (A001 drink water) and the Kinect
  CSV wave of ``../shared/data``, each as the edge would sample it at the clip's last
  frame (Algorithm 1 over the clip, NTU normalisation), through the skeleton stream alone
  (those recordings have no frames the twin's crop would match): its top-3 labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from edge.datasets.cache import Shard
from edge.nets.checkpoint import load_checkpoint
from edge.nets.registry import net_spec
from edge.preprocess.skeleton import choose_bodies, skeleton_tensor
from edge.sampler import select_indices
from edge.sources.kinect_csv import read_kinect_csv
from edge.sources.ntu import read_ntu_skeleton
from edge.train.transfer import load_source

__all__ = ["ablation_hook", "real_sanity", "stream_ablation"]


@torch.no_grad()
def stream_ablation(net, shards: Sequence[Shard], labels: list[str], batch: int = 16) -> dict:
    lookup = {label: i for i, label in enumerate(labels)}
    rows = [
        (s, r, lookup[m["action"]])
        for s, shard in enumerate(shards)
        for r, m in enumerate(shard.meta)
        if m.get("action") in lookup
    ]
    hits = {"fusion": 0, "rgb": 0, "skeleton": 0}
    net.eval()
    for start in range(0, len(rows), batch):
        chunk = rows[start : start + batch]
        rgb = torch.from_numpy(np.stack([shards[s].arrays["rgb"][r] for s, r, _ in chunk]))
        sk = torch.from_numpy(np.stack([shards[s].arrays["skeleton"][r] for s, r, _ in chunk]))
        y = torch.tensor([label for _, _, label in chunk])
        lv, ls = net.stream_logits(*net.features(rgb, sk))
        for name, logits in (("fusion", lv + ls), ("rgb", lv), ("skeleton", ls)):
            hits[name] += int((logits.argmax(dim=1) == y).sum())
    n = len(rows)
    return {**{k: v / n if n else float("nan") for k, v in hits.items()}, "n": n}


def ablation_hook(checkpoint: Path, variant: str):
    """An ``evaluate_directory`` hook adding ``ablation`` to the fusion results."""
    spec = net_spec("fusion", variant)
    net = spec.build()
    load_checkpoint(checkpoint, net, spec)

    def hook(name: str, shards: Sequence[Shard], labels: list[str]) -> dict[str, Any]:
        return {"ablation": stream_ablation(net, shards, labels)} if name == "fusion" else {}

    return hook


@dataclass(frozen=True)
class _Body:
    id: str
    joints: np.ndarray
    tracked: np.ndarray


def _clip(frames: list[list[_Body]], n: int, persons: int) -> torch.Tensor:
    picks = [frames[i] for i in select_indices(len(frames), n)]
    ids = choose_bodies(picks, persons)
    x = skeleton_tensor(picks, max_bodies=persons, bodies=ids, camera_axes="kinect_v2")
    return torch.from_numpy(x)[None]


@torch.no_grad()
def real_sanity(source: Path, variant: str, data_root: Path) -> list[dict[str, Any]]:
    """The source model's top-3 labels on the NTU clip and the Kinect wave (module doc)."""
    net, labels = load_source(source, variant)
    net.eval()
    config = net_spec("fusion", variant).config
    n, persons = config.skeleton_frames, config.persons
    ntu = read_ntu_skeleton(data_root / "ntu" / "S001C001P001R001A001.skeleton")
    ntu_frames = [[_Body(b.body_id, b.joints, b.tracking) for b in frame] for frame in ntu]
    _, joints, tracked = read_kinect_csv(data_root / "kinect" / "Ges01_wavehand.csv")
    wave_frames = [
        [_Body("0", j.astype(np.float32), s)] for j, s in zip(joints, tracked, strict=True)
    ]
    out = []
    for name, truth, frames in (
        ("ntu/S001C001P001R001A001 (NTU RGB+D, Kinect v2)", "drink water (A001)", ntu_frames),
        ("kinect/Ges01_wavehand.csv (Kinect v2)", "wave", wave_frames),
    ):
        probs = torch.softmax(net.skeleton(_clip(frames, n, persons)), dim=1)[0].numpy()
        top = np.argsort(-probs)[:3]
        out.append(
            {"recording": name, "truth": truth, "top3": [(labels[i], float(probs[i])) for i in top]}
        )
    return out
