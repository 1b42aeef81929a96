"""The NTU skeleton graph and P1's spatial partition (eq. 1-4), in numpy (torch-free).

Convention: ``a[k, i, j]`` is the weight with which neighbour joint ``j`` enters the output
of root joint ``i`` in subset ``k`` (rows are roots), so one subset aggregates as
``out_i = sum_j a[k, i, j] x_j``.

Subsets of eq. (3), D = 1 (a root's neighbours are itself and the joints one bone away):

- ``ROOT`` (0): neighbours as far from the centre as the root, i.e. the root itself; on a
  tree two adjacent joints never have the same distance to the centre,
- ``CLOSER`` (1): neighbours closer to the centre than the root,
- ``FARTHER`` (2): neighbours farther from the centre than the root.

Distances are true hop counts over the whole graph (DESIGN.md section 7), not capped.
Normalisation (eq. 1): ``N = L^-1/2 (A + I) L^-1/2`` with ``L_ii = sum_j (A + I)_ij`` over
the whole D = 1 neighbourhood; the partition then splits N's entries, ``a[k] = N * mask_k``,
so ``sum_k a[k] = N`` exactly (docs/fusion-network.md says why).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from edge.errors import NetError
from shared.skeleton import CENTRE_JOINT, NTU_EDGES, NUM_JOINTS

__all__ = [
    "CLOSER",
    "FARTHER",
    "NUM_SUBSETS",
    "ROOT",
    "adjacency",
    "hop_distances",
    "normalised_adjacency",
    "ntu_partitioned_adjacency",
    "partition_masks",
    "partitioned_adjacency",
]

ROOT, CLOSER, FARTHER = 0, 1, 2
NUM_SUBSETS = 3


def adjacency(
    num_joints: int = NUM_JOINTS, edges: Sequence[tuple[int, int]] = NTU_EDGES
) -> np.ndarray:
    """Symmetric 0/1 adjacency ``A`` [V, V] of the bones, without self loops."""
    a = np.zeros((num_joints, num_joints), dtype=np.int64)
    for i, j in edges:
        if not (0 <= i < num_joints and 0 <= j < num_joints) or i == j:
            raise NetError(f"edge ({i}, {j}) is not a bone between two of {num_joints} joints")
        a[i, j] = a[j, i] = 1
    return a


def hop_distances(adj: np.ndarray) -> np.ndarray:
    """All-pairs shortest-path lengths in hops [V, V] (float, ``inf`` where unreachable)."""
    v = adj.shape[0]
    reach = np.eye(v, dtype=bool)
    dist = np.where(reach, 0.0, np.inf)
    step = adj.astype(bool)
    for hops in range(1, v):
        # Joints reachable in <= hops steps: one more bone from those reachable in hops - 1.
        grown = reach | ((reach.astype(np.int64) @ step.astype(np.int64)) > 0)
        dist[grown & ~reach] = hops
        if (grown == reach).all():
            break
        reach = grown
    return dist


def partition_masks(adj: np.ndarray, centre: int = CENTRE_JOINT) -> np.ndarray:
    """0/1 masks [3, V, V] of eq. (3): ``mask[k, i, j]`` = j is i's neighbour in subset k."""
    dist = hop_distances(adj)
    to_centre = dist[:, centre]
    if np.isinf(to_centre).any():
        cut = np.flatnonzero(np.isinf(to_centre)).tolist()
        raise NetError(f"joints {cut} are not connected to the centre joint {centre}")
    neighbour = dist <= 1  # eq. (2) with D = 1
    root_d = to_centre[:, None]  # d(v_ti, v_c), one per row (root)
    nbr_d = to_centre[None, :]  # d(v_tj, v_c), one per column (neighbour)
    masks = np.zeros((NUM_SUBSETS, *adj.shape), dtype=np.int64)
    masks[ROOT] = neighbour & (nbr_d == root_d)
    masks[CLOSER] = neighbour & (nbr_d < root_d)
    masks[FARTHER] = neighbour & (nbr_d > root_d)
    return masks


def normalised_adjacency(adj: np.ndarray) -> np.ndarray:
    """Eq. (1): ``L^-1/2 (A + I) L^-1/2`` with ``L_ii = sum_j (A + I)_ij`` [V, V]."""
    a_hat = adj + np.eye(adj.shape[0], dtype=adj.dtype)
    inv_sqrt = 1.0 / np.sqrt(a_hat.sum(axis=1))
    return inv_sqrt[:, None] * a_hat * inv_sqrt[None, :]


def partitioned_adjacency(adj: np.ndarray, centre: int = CENTRE_JOINT) -> np.ndarray:
    """The three normalised subset matrices [3, V, V] float32 that the graph conv uses."""
    return (partition_masks(adj, centre) * normalised_adjacency(adj)[None]).astype(np.float32)


def ntu_partitioned_adjacency() -> np.ndarray:
    """``partitioned_adjacency`` of the NTU 25-joint graph around SpineShoulder (index 20)."""
    return partitioned_adjacency(adjacency(), int(CENTRE_JOINT))
