"""Tracks from pairwise matches: connected components (union-find), conflicts, minimum
length, per-image cap."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def build_tracks(n_features: list[int], matches: dict[tuple[int, int], np.ndarray], min_track: int = 2):
    """Tracks as arrays (k, 2) of (image, feature) rows, sorted by image.

    ``matches[(i, j)]`` holds (m, 2) feature indices of images i and j. A connected set
    that holds two features of one image is a conflict and is dropped whole; so are sets
    with fewer than ``min_track`` observations. Returns (tracks, dropped conflicts).
    """
    offset = np.concatenate([[0], np.cumsum(n_features)]).astype(np.int64)
    n = int(offset[-1])
    edges = (
        [offset[i] + m[:, 0] for (i, j), m in matches.items() if len(m)],
        [offset[j] + m[:, 1] for (i, j), m in matches.items() if len(m)],
    )
    if not edges[0]:
        return [], 0
    a, b = np.concatenate(edges[0]), np.concatenate(edges[1])
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)  # union-find over all observations
    used = np.zeros(n, bool)
    used[a] = used[b] = True
    nodes = np.nonzero(used)[0]
    roots = label[nodes]
    image = np.searchsorted(offset, nodes, side="right") - 1
    feat = nodes - offset[image]
    order = np.lexsort((image, roots))
    roots, image, feat = roots[order], image[order], feat[order]
    splits = np.nonzero(np.diff(roots))[0] + 1
    tracks, conflicts = [], 0
    for im, ft in zip(np.split(image, splits), np.split(feat, splits)):
        if len(np.unique(im)) != len(im):
            conflicts += 1
            continue
        if len(im) >= min_track:
            tracks.append(np.column_stack([im, ft]))
    return tracks, conflicts


def cap_per_image(tracks, xy_of_image, width: int, height: int, cap: int, grid: int, min_track: int):
    """Keep at most ``cap`` observations per image, spread over a ``grid x grid`` partition
    (in each cell the longest tracks first); tracks left shorter than ``min_track`` go."""
    if cap <= 0:
        return tracks
    length = np.array([len(t) for t in tracks])
    obs = [(ti, im, ft) for ti, t in enumerate(tracks) for im, ft in t]
    by_image: dict[int, list] = {}
    for ti, im, ft in obs:
        by_image.setdefault(int(im), []).append((ti, int(ft)))
    keep = set()
    quota = max(1, cap // (grid * grid))
    for im, lst in by_image.items():
        xy = xy_of_image(im)[[ft for _, ft in lst]]
        cx = np.minimum((xy[:, 0] / width * grid).astype(int), grid - 1)
        cy = np.minimum((xy[:, 1] / height * grid).astype(int), grid - 1)
        cell = cy * grid + cx
        ti = np.array([t for t, _ in lst])
        order = np.lexsort((ti, -length[ti], cell))
        count = np.zeros(grid * grid, int)
        for o in order:
            if count[cell[o]] < quota:
                count[cell[o]] += 1
                keep.add((int(ti[o]), im))
    out = []
    for t_idx, t in enumerate(tracks):
        rows = np.array([r for r in t if (t_idx, int(r[0])) in keep]).reshape(-1, 2)
        if len(rows) >= min_track:
            out.append(rows)
    return out
