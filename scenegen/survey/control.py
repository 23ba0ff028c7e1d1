"""Ground control and checkpoints: which surveyed markers a pipeline is given (GCPs) and which
are kept to score it (checkpoints), and where a marker's centre is, on the ground and in an image.

- ``checkpoints = "alternate"`` (the default): the markers in id order, every second one a
  checkpoint (ids are placed along the block, so GCPs and checkpoints interleave in space);
  ``"none"``: every marker a GCP; ``"all"``: every marker a checkpoint (a GCP-free block).
- A marker's centre on the ground: the mean of its four surveyed corners (a planar square).
- Its centre in an image: where the diagonals of its four *detected* corners meet, after
  undistortion (:func:`scenegen.geometry.planar.diagonal_intersection`: a projective map keeps
  it), what a person clicking the target's centre would give, with the detector's error.
"""

from __future__ import annotations

import numpy as np

RULES = ("alternate", "none", "all")
GCP, CHECKPOINT = "gcp", "checkpoint"


def roles(ids, rule: str) -> dict[int, str]:
    """Marker id -> :data:`GCP` or :data:`CHECKPOINT` by ``rule`` (one of :data:`RULES`)."""
    if rule not in RULES:
        raise ValueError(f"checkpoints: expected one of {', '.join(RULES)}, got {rule!r}")
    order = sorted(int(i) for i in ids)
    if rule == "none":
        return {i: GCP for i in order}
    if rule == "all":
        return {i: CHECKPOINT for i in order}
    return {i: (GCP if n % 2 == 0 else CHECKPOINT) for n, i in enumerate(order)}


def ground_centres(corners_w) -> np.ndarray:
    """Centres ``(k, 3)`` of markers given by their corners ``(k, 4, 3)``."""
    return np.asarray(corners_w, float).mean(axis=1)
