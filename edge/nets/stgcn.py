"""P1's skeleton stream: nine ST-GCN units on the NTU graph with an element-wise maximum over
persons after the sixth (P1 III.A.2; DESIGN.md section 7).

Layout: input ``[B, C, T, V, M]`` (xyz channels, frames, 25 joints, persons). Units 1-6 run
per person on ``[B * M, C, T, V]`` (person-major inside each sample), then ``person_max``
gives ``[B, C, T, V]`` for units 7-9. The graph convolution is a 1x1 conv followed by one
batched MatMul against the partitioned adjacency (no Einsum: it is slow in onnxruntime).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from edge.errors import NetError
from edge.nets.graph import ntu_partitioned_adjacency
from shared.skeleton import NUM_JOINTS

__all__ = ["PERSON_UNITS", "GraphConv", "SkeletonStream", "StgcnUnit"]

#: P1: "six ST-GCN layers ... split into M groups ... extra three ST-GCN layers".
PERSON_UNITS = 6
UNITS = 9


class GraphConv(nn.Module):
    """Spatial graph convolution of eq. (1) with the eq. (3) partition and learnable edge
    importance ``M``: ``out = sum_k W_k (x aggregated over joints by A_k * M_k) + b``.

    Eq. (1)'s order: each subset's normalised adjacency aggregates the joints first (one
    MatMul for all subsets), then one 1x1 conv over the ``K * C_in`` aggregated channels
    applies the subset weights ``w(l_st)``. The following BN then folds into that conv.
    ``adjacency`` is [K, V, V] with rows as roots (``edge.nets.graph``'s convention).
    """

    def __init__(
        self, in_channels: int, out_channels: int, adjacency: np.ndarray, edge_importance: bool
    ) -> None:
        super().__init__()
        subsets, v, _ = adjacency.shape
        self.subsets = subsets
        self.register_buffer("adjacency", torch.from_numpy(adjacency).float())
        # importance[k, i, j] scales adjacency[k, i, j] (same indexing, rows are roots).
        self.importance = nn.Parameter(torch.ones(subsets, v, v)) if edge_importance else None
        # Input channel k * C_in + c is channel c aggregated by subset k.
        self.conv = nn.Conv2d(subsets * in_channels, out_channels, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c, t, v = x.shape[1], x.shape[2], x.shape[3]
        a = self.adjacency if self.importance is None else self.adjacency * self.importance
        # Joints are x's last axis, so x @ A_k^T sums each root's row. [N, 1, C*T, V] @
        # [K, V, V] broadcasts to [N, K, C*T, V]: one MatMul, no Einsum (slow in onnxruntime).
        y = torch.matmul(x.reshape(-1, 1, c * t, v), a.transpose(1, 2))
        return self.conv(y.reshape(-1, self.subsets * c, t, v))


class StgcnUnit(nn.Module):
    """Graph conv, BN, ReLU, temporal conv (kernel x 1), BN, dropout, residual, ReLU."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        adjacency: np.ndarray,
        *,
        stride: int,
        temporal_kernel: int,
        dropout: float,
        residual: bool,
        edge_importance: bool,
    ) -> None:
        super().__init__()
        pad = (temporal_kernel - 1) // 2
        self.gcn = GraphConv(in_channels, out_channels, adjacency, edge_importance)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, (temporal_kernel, 1), (stride, 1), (pad, 0)),
            nn.BatchNorm2d(out_channels),
            nn.Dropout(dropout),
        )
        self.residual: nn.Module | None
        if not residual:
            self.residual = None
        elif in_channels == out_channels and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, 1, (stride, 1)),
                nn.BatchNorm2d(out_channels),
            )
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.tcn(self.gcn(x))
        if self.residual is not None:
            y = y + self.residual(x)
        return self.relu(y)


class SkeletonStream(nn.Module):
    """Data BN, six per-person units, max over persons, three units, pooling, linear head.

    The stages are separate methods so that the fusion network can put its intermediate
    attention after unit 6 (on the person groups) and after unit 9; ``forward`` is the
    stream on its own.
    """

    def __init__(
        self,
        *,
        in_channels: int,
        persons: int,
        widths: Sequence[int],
        strides: Sequence[int],
        temporal_kernel: int,
        dropout: float,
        num_classes: int,
        edge_importance: bool = True,
    ) -> None:
        super().__init__()
        if len(widths) != UNITS or len(strides) != UNITS:
            raise NetError(
                f"ST-GCN needs {UNITS} widths and strides, got {len(widths)} and {len(strides)}"
            )
        self.in_channels = in_channels
        self.persons = persons
        adjacency = ntu_partitioned_adjacency()
        # Data BN over joints and channels (V * C features), shared by the persons.
        self.data_bn = nn.BatchNorm1d(in_channels * NUM_JOINTS)
        units = []
        c_in = in_channels
        for i, (c_out, stride) in enumerate(zip(widths, strides, strict=True)):
            units.append(
                StgcnUnit(
                    c_in,
                    c_out,
                    adjacency,
                    stride=stride,
                    temporal_kernel=temporal_kernel,
                    dropout=dropout,
                    residual=i > 0,  # the first unit maps xyz to features: no shortcut
                    edge_importance=edge_importance,
                )
            )
            c_in = c_out
        self.person_units = nn.ModuleList(units[:PERSON_UNITS])
        self.shared_units = nn.ModuleList(units[PERSON_UNITS:])
        self.fc = nn.Linear(widths[-1], num_classes)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, C, T, V, M]`` -> data BN -> ``[B * M, C, T, V]``."""
        t = x.shape[2]
        c, v = self.in_channels, NUM_JOINTS
        x = x.permute(0, 4, 3, 1, 2).reshape(-1, v * c, t)  # [B*M, V*C, T]
        x = self.data_bn(x)
        return x.reshape(-1, v, c, t).permute(0, 2, 3, 1)  # [B*M, C, T, V]

    def per_person(self, x: torch.Tensor) -> torch.Tensor:
        for unit in self.person_units:
            x = unit(x)
        return x

    def person_max(self, x: torch.Tensor) -> torch.Tensor:
        """``[B * M, C, T, V]`` -> element-wise maximum over the M person groups."""
        c, t, v = x.shape[1], x.shape[2], x.shape[3]
        return x.reshape(-1, self.persons, c, t, v).amax(dim=1)

    def shared(self, x: torch.Tensor) -> torch.Tensor:
        for unit in self.shared_units:
            x = unit(x)
        return x

    def classify(self, x: torch.Tensor) -> torch.Tensor:
        """Global average pooling over frames and joints, then the linear head."""
        return self.fc(x.mean(dim=(2, 3)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classify(self.shared(self.person_max(self.per_person(self.embed(x)))))
