import numpy as np

from matching.tracks import build_tracks, cap_per_image


def test_tracks_on_a_crafted_case():
    # images 0, 1, 2 with 10 features each
    matches = {
        (0, 1): np.array([[0, 0], [2, 4], [7, 7]]),
        (1, 2): np.array([[0, 5], [4, 1]]),
        (0, 2): np.array([[3, 5]]),  # joins feature 3 of image 0 to the track of feature 0: conflict
    }
    tracks, conflicts = build_tracks([10, 10, 10], matches, min_track=2)
    as_sets = sorted(sorted(map(tuple, t.tolist())) for t in tracks)
    assert conflicts == 1
    assert as_sets == [[(0, 2), (1, 4), (2, 1)], [(0, 7), (1, 7)]]
    longer, _ = build_tracks([10, 10, 10], matches, min_track=3)
    assert [sorted(map(tuple, t.tolist())) for t in longer] == [[(0, 2), (1, 4), (2, 1)]]


def test_cap_spreads_and_prefers_long_tracks():
    rng = np.random.default_rng(0)
    xy = {0: rng.uniform(0, 100, (200, 2)), 1: rng.uniform(0, 100, (200, 2)), 2: rng.uniform(0, 100, (200, 2))}
    tracks = [np.array([[0, k], [1, k]] + ([[2, k]] if k % 2 else [])) for k in range(200)]
    capped = cap_per_image(tracks, lambda im: xy[im], 100, 100, cap=50, grid=5, min_track=2)
    per_image = np.bincount(np.concatenate([t[:, 0] for t in capped]), minlength=3)
    assert per_image.max() <= 50
    # in image 0 the kept ones spread over the 5 x 5 cells (2 per cell)
    kept0 = np.array([t[t[:, 0] == 0, 1][0] for t in capped if (t[:, 0] == 0).any()])
    cells = (np.minimum(xy[0][kept0] // 20, 4) @ [5, 1]).astype(int)
    assert np.bincount(cells, minlength=25).max() <= 2
    assert np.mean([len(t) == 3 for t in capped]) > 0.5  # longer tracks first
