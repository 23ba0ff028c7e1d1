"""The matching stage end to end on the small rendered dataset, checked against the truth
and against an independent triangulation."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from matching.block import MatchingError, load_block
from matching.config import MatchConfig
from matching.features import Features, extract, read_checked, to_bytes
from matching.match import _pose_model, _putative_bf, _refine, _two_nearest, putative, relative_pose, verify
from matching.pipeline import match_dataset
from scenegen.geometry.rotations import angle_between


@pytest.fixture(scope="module")
def matched(matched_tiny):
    return matched_tiny


def _csv(path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), [ln.split(",") for ln in lines[1:]]


def test_relative_pose_from_two_rendered_frames(tiny_dataset):
    b = load_block(tiny_dataset)
    cfg = MatchConfig()
    fa = extract(cv2.cvtColor(tiny_dataset.image(0), cv2.COLOR_RGB2GRAY), cfg)
    fb = extract(cv2.cvtColor(tiny_dataset.image(2), cv2.COLOR_RGB2GRAY), cfg)
    m = putative(fa, fb, cfg)
    inl, E = verify(b.camera, fa.xy[m[:, 0]], fb.xy[m[:, 1]], cfg)
    assert inl.sum() > 200 and inl.mean() > 0.9
    R, t = relative_pose(b.camera, fa.xy[m[inl, 0]], fb.xy[m[inl, 1]], E)
    R_true = b.C_wc_true[2].T @ b.C_wc_true[0]
    t_true = b.C_wc_true[2].T @ (b.pos_true[0] - b.pos_true[2])
    t_true /= np.linalg.norm(t_true)
    assert np.degrees(angle_between(R, R_true)) < 0.05
    assert np.degrees(np.arccos(np.clip(t @ t_true, -1, 1))) < 1.0


def _two_view(rng, n=300):
    """Normalised correspondences of ``n`` random points seen from two poses, and the pose
    (``x_b = R x_a + t``, |t| = 1) built from Rodrigues' formula, not from the code under test."""
    X = np.column_stack([rng.uniform(-40, 40, n), rng.uniform(-30, 30, n), rng.uniform(180, 220, n)])
    w = rng.normal(0, 0.05, 3)
    th = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / th
    R = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
    t = np.array([-25.0, 3.0, 1.5])
    Xb = X @ R.T + t
    return X[:, :2] / X[:, 2:], Xb[:, :2] / Xb[:, 2:], R, t / np.linalg.norm(t)


@pytest.mark.parametrize("p_scale", [0.0, 1e-7, 0.2])
def test_relative_pose_jacobian_is_the_finite_difference_of_the_sampson_distances(rng, p_scale):
    """The analytic Jacobian of the refinement (rotation vector away from zero included, where
    the SO(3) left Jacobian matters) against central differences of its residuals."""
    na, nb, R, t = _two_view(rng)
    R0 = R @ Rotation.from_rotvec([0.002, -0.004, 0.01]).as_matrix()  # a start off the truth
    t0 = t + np.array([0.0, 0.05, -0.03])
    residuals, jacobian, _, _ = _pose_model(R0, t0, na + rng.normal(0, 2e-5, na.shape), nb, 3000.0)
    p = rng.normal(0, 1, 5) * p_scale
    J = jacobian(p)
    h = 1e-6
    Jfd = np.column_stack([(residuals(p + h * e) - residuals(p - h * e)) / (2 * h) for e in np.eye(5)])
    assert np.abs(J - Jfd).max() < 1e-5 * np.abs(Jfd).max()


def test_relative_pose_refinement_reaches_the_true_pose_from_a_perturbed_start(rng):
    na, nb, R, t = _two_view(rng)
    R0 = R @ Rotation.from_rotvec([0.0, 0.001, 0.002]).as_matrix()
    R_est, t_est, cost = _refine(R0, t + np.array([0.0, 0.02, -0.01]), na, nb, 3000.0)
    assert np.abs(R_est - R).max() < 1e-9 and np.linalg.norm(t_est - t) < 1e-8 and cost < 1e-12


def test_two_nearest_equal_a_sort_of_the_whole_distance_matrix(rng):
    """The compiled scan against the full float64 distance matrix sorted both ways, with
    descriptors of 0-2 (ties everywhere) and chunks of 7 rows."""
    A = rng.integers(0, 3, (60, 16)).astype(np.float32)
    B = rng.integers(0, 3, (45, 16)).astype(np.float32)
    B[3] = B[4] = A[2]  # a row with two equal nearest columns
    D = ((A[:, None, :].astype(float) - B[None, :, :]) ** 2).sum(axis=2)
    (ra, r1, r2), (cb, c1, c2) = _two_nearest(A, B, chunk=7)
    Dr, Dc = np.sort(D, axis=1), np.sort(D, axis=0)
    np.testing.assert_array_equal(ra, np.argmin(D, axis=1))  # the first of equals
    np.testing.assert_array_equal(cb, np.argmin(D, axis=0))
    np.testing.assert_array_equal(np.column_stack([r1, r2]), Dr[:, :2])
    np.testing.assert_array_equal(np.column_stack([c1, c2]), Dc[:2].T)
    assert r1[2] == r2[2] == 0 and ra[2] == 3


def test_sift_matches_from_one_matrix_product_equal_opencvs_brute_force(tiny_dataset, rng):
    cfg = MatchConfig()
    fa = extract(cv2.cvtColor(tiny_dataset.image(0), cv2.COLOR_RGB2GRAY), cfg)
    fb = extract(cv2.cvtColor(tiny_dataset.image(1), cv2.COLOR_RGB2GRAY), cfg)
    ref = _putative_bf(fa, fb, cfg)
    assert len(ref) > 200
    np.testing.assert_array_equal(putative(fa, fb, cfg), ref)
    # integer descriptors crowded together (many near ties of the ratio test), more rows
    # than one chunk of the product, and equal nearest distances (the ratio test refuses both)
    base = rng.integers(0, 120, (3000, 128)).astype(np.float32)
    a = base[rng.permutation(3000)[:2500]] + rng.integers(0, 9, (2500, 128))
    b = base[rng.integers(0, 3000, 1800)] + rng.integers(0, 9, (1800, 128))  # some bases twice
    b[7] = b[8] = a[5]
    a[1500] = a[100]  # in two chunks of the product
    z = np.zeros(len(a), np.float32)
    fa2 = Features(np.zeros((len(a), 2), np.float32), z, z, z, a.astype(np.float32))
    zb = np.zeros(len(b), np.float32)
    fb2 = Features(np.zeros((len(b), 2), np.float32), zb, zb, zb, b.astype(np.float32))
    for ratio in (0.8, 0.95):
        c = MatchConfig(ratio=ratio)
        ref = _putative_bf(fa2, fb2, c)
        assert len(ref) > 50
        np.testing.assert_array_equal(putative(fa2, fb2, c), ref)
    # descriptors the product would round go to OpenCV's matcher
    fa3 = Features(fa2.xy, z, z, z, a.astype(np.float32) + 0.25)
    np.testing.assert_array_equal(putative(fa3, fb2, cfg), _putative_bf(fa3, fb2, cfg))


@pytest.mark.parametrize("detector", ["sift", "akaze"])
def test_features_of_blobs_sit_on_their_centres(detector, rng):
    """Gaussian blobs at known sub-pixel centres (OpenCV's convention: pixel centres at
    integers) on a grey ground: every detector's keypoints lie on them without a bias.
    OpenCV's SIFT with its default upscale puts them 0.25 px right and below in both axes."""
    h, w = 480, 640
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    img = np.full((h, w), 110.0)
    centres = []
    for cy in range(30, h - 30, 45):
        for cx in range(30, w - 30, 45):
            c = np.array([cx, cy]) + rng.uniform(-0.5, 0.5, 2)
            s = rng.uniform(1.2, 4.0)  # SIFT's first two octaves
            img += 110 * np.exp(-((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / (2 * s * s))
            centres.append(c)
    centres = np.array(centres)
    f = extract(np.clip(np.rint(img), 0, 255).astype(np.uint8), MatchConfig(detector=detector, grid=1))
    d = f.xy[:, None, :] - centres[None]
    err = d[np.arange(len(f.xy)), np.argmin(np.hypot(d[..., 0], d[..., 1]), axis=1)]
    on = np.hypot(err[:, 0], err[:, 1]) < 1.0
    assert on.sum() > 0.8 * len(centres)
    assert np.all(np.abs(err[on].mean(axis=0)) < 0.02), err[on].mean(axis=0)
    assert np.all(err[on].std(axis=0) < 0.05)


def test_orb_keypoints_sit_on_their_blobs_at_every_pyramid_level(rng):
    """ORB has no sub-pixel refinement (each keypoint is a pixel of its level: a spread of half
    a level pixel), but no bias either once its levels' resize offsets are removed: the mean
    error at each of the 8 levels within 0.15 px (without :func:`orb_place`, -0.1 to -0.7 px
    from level 1 up on this 1600 px image, in both axes)."""
    h = w = 1600
    img = np.full((h, w), 100.0)
    centres = []
    for cy in range(40, h - 40, 50):
        for cx in range(40, w - 40, 50):
            c = np.array([cx, cy]) + rng.uniform(-0.5, 0.5, 2)
            s = np.exp(rng.uniform(np.log(1.2), np.log(8.0)))  # blobs for every level
            x0, y0 = int(c[0]) - 24, int(c[1]) - 24
            yy, xx = np.mgrid[y0 : y0 + 49, x0 : x0 + 49].astype(float)
            img[y0 : y0 + 49, x0 : x0 + 49] += 120 * np.exp(-((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / (2 * s * s))
            centres.append(c)
    centres = np.array(centres)
    f = extract(np.clip(np.rint(img), 0, 255).astype(np.uint8), MatchConfig(detector="orb", grid=1))
    level = np.rint(np.log(f.size / 31.0) / np.log(1.2)).astype(int)  # ORB's size: 31 px x 1.2^level
    n = len(range(40, w - 40, 50))
    cell = np.clip(np.rint((f.xy - 40) / 50), 0, n - 1).astype(int)
    err = f.xy - centres[cell[:, 1] * n + cell[:, 0]]
    for lv in range(8):
        on = (level == lv) & (np.hypot(err[:, 0], err[:, 1]) < 0.75 * 1.2**lv + 0.5)
        assert on.sum() > 200, lv
        assert np.all(np.abs(err[on].mean(axis=0)) < 0.15), (lv, err[on].mean(axis=0))


def test_summary_meets_the_error_targets(matched):
    _, s = matched
    assert s["tracks"] > 300 and s["pairs_verified"] >= 0.9 * s["pairs"]
    assert s["true_error_px"]["median"] <= 0.3
    assert s["true_outlier_fraction"] <= 0.01
    assert s["track_length"]["max"] >= 4


def test_truth_agrees_with_an_independent_triangulation(matched, tiny_dataset):
    root, _ = matched
    b = load_block(tiny_dataset)
    cam = b.camera
    _, obs = _csv(root / "matching" / "tiepoints.csv")
    _, tr = _csv(root / "matching" / "tracks_truth.csv")
    X_truth = np.array([[float(v) for v in r[1:4]] for r in tr])
    by_track = {}
    for r in obs:
        by_track.setdefault(int(r[1]), []).append((int(r[0].split(".")[0]), float(r[2]), float(r[3])))
    long = [t for t, o in by_track.items() if len(o) >= 4][:200]
    errs = []
    for t in long:  # linear triangulation (DLT) from the true poses, written here
        A = []
        for k, u, v in by_track[t]:
            P = cam.K @ np.hstack([b.C_wc_true[k].T, -b.C_wc_true[k].T @ b.pos_true[k][:, None]])
            A += [u * P[2] - P[0], v * P[2] - P[1]]
        X = np.linalg.svd(np.array(A))[2][-1]
        errs.append(np.linalg.norm(X[:3] / X[3] - X_truth[t]))
    assert len(errs) > 50
    assert np.median(errs) < 0.02


def test_every_marker_inside_a_frame_is_detected_with_sub_half_pixel_error(matched, tiny_dataset):
    root, _ = matched
    b = load_block(tiny_dataset)
    cam = b.camera
    _, rows = _csv(root / "matching" / "landmarks.csv")
    found = {(r[0], int(r[1])) for r in rows}
    _, truth = _csv(root / "matching" / "landmarks_truth.csv")
    err = np.array([[float(r[3]), float(r[4])] for r in truth])
    assert np.linalg.norm(err, axis=1).max() < 0.5
    inside_total = 0
    for k, name in enumerate(b.names):
        for mid, corners in b.survey.items():
            Xc = (corners - b.pos_true[k]) @ b.C_wc_true[k]
            uv = Xc[:, :2] / Xc[:, 2:] * cam.f_px + [cam.cx_px, cam.cy_px]
            if (uv > 3).all() and (uv[:, 0] < cam.width_px - 4).all() and (uv[:, 1] < cam.height_px - 4).all():
                inside_total += 1
                assert (name, mid) in found, f"{name}: marker {mid} not detected"
    assert inside_total >= 5


def test_features_are_cached_and_outputs_consistent(matched):
    root, s = matched
    f = root / "matching" / "features" / "000000.npz"
    before = f.stat().st_mtime_ns
    s2 = match_dataset(root, MatchConfig(), workers=2)
    assert f.stat().st_mtime_ns == before and s2["tracks"] == s["tracks"]
    # the COLMAP export refers to existing keypoints
    counts = {}
    for p in (root / "matching" / "colmap" / "features").glob("*.txt"):
        counts[p.name[:-4]] = int(p.read_text().split()[0])
    blocks = (root / "matching" / "colmap" / "matches.txt").read_text().strip().split("\n\n")
    for blk in blocks:
        lines = blk.splitlines()
        a, c = lines[0].split()
        idx = np.array([[int(x) for x in ln.split()] for ln in lines[1:]])
        assert idx[:, 0].max() < counts[a] and idx[:, 1].max() < counts[c]


def test_a_features_archive_damaged_after_its_check_is_one_line_naming_it(tmp_path, rng):
    f = Features(
        rng.uniform(0, 100, (5, 2)), np.ones(5), np.zeros(5), np.ones(5), rng.uniform(0, 1, (5, 128)).astype(np.float32)
    )
    path = tmp_path / "000000.npz"
    path.write_bytes(to_bytes(f, "k"))
    assert np.array_equal(read_checked(path).xy, f.xy)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(MatchingError, match=r"000000\.npz: the features archive changed after it was checked"):
        read_checked(path)
    with pytest.raises(MatchingError, match=r"missing\.npz: cannot read"):
        read_checked(tmp_path / "missing.npz")


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="detector: expected one of sift, orb, akaze"):
        MatchConfig(detector="surf")


def test_depth_check_rejects_a_match_sliding_along_its_epipolar_line():
    from matching.match import depth_consistent
    from scenegen.geometry.camera import preset, project_c

    cam = preset("gd155000c-17mm", 4)
    rng = np.random.default_rng(7)
    X = np.column_stack([rng.uniform(-40, 40, 200), rng.uniform(-30, 30, 200), rng.uniform(185, 215, 200)])
    R = np.eye(3)
    t = np.array([-60.0, 0.0, 0.0])  # camera b 60 m to the right (cross-strip)
    xa = project_c(cam, X)
    xb = project_c(cam, X @ R.T + t)
    # a wrong match: feature 0 of image a paired with where a point 4x farther would appear
    xb_bad = xb.copy()
    xb_bad[0] = project_c(cam, (X[:1] * 4.0) @ R.T + t)[0]  # same ray from a, 4x the depth
    ok = depth_consistent(cam, xa, xb_bad, R, t / np.linalg.norm(t), band=2.0)
    assert not ok[0] and ok[1:].all()
    assert depth_consistent(cam, xa, xb, R, t / 60, band=1.2).all()


@pytest.mark.parametrize("detector", ["orb", "akaze"])
def test_binary_detectors_match_and_verify(tiny_dataset, detector):
    b = load_block(tiny_dataset)
    cfg = MatchConfig(detector=detector, max_features=2000)
    fa = extract(cv2.cvtColor(tiny_dataset.image(0), cv2.COLOR_RGB2GRAY), cfg)
    fb = extract(cv2.cvtColor(tiny_dataset.image(1), cv2.COLOR_RGB2GRAY), cfg)
    assert fa.desc.dtype == np.uint8 and 500 < len(fa) <= 2000
    m = putative(fa, fb, cfg)
    inl, E = verify(b.camera, fa.xy[m[:, 0]], fb.xy[m[:, 1]], cfg)
    assert inl.sum() > 100
    # verified matches agree with the truth: transfer through the rendered depth
    from matching.truth import backproject, depth_at, project_w

    xa, xb = fa.xy[m[inl, 0]].astype(float), fb.xy[m[inl, 1]].astype(float)
    X = backproject(b.camera, b.C_wc_true[0], b.pos_true[0], xa, depth_at(tiny_dataset.depth(0), xa))
    err = np.linalg.norm(project_w(b.camera, b.C_wc_true[1], b.pos_true[1], X) - xb, axis=1)
    assert np.median(err) < 0.5


def test_a_failing_five_point_solver_costs_the_pair_not_the_stage(monkeypatch):
    """OpenCV's findEssentialMat can assert in solvePoly on a degenerate minimal sample (seen on
    a 1,143-image block after an hour of matching): verify draws again, and gives the pair up
    only after every seeded attempt failed; relative_pose falls back to the RANSAC start."""
    from scenegen.geometry.camera import preset, project_c

    cam = preset("gd155000c-17mm", 4)
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-40, 40, 150), rng.uniform(-30, 30, 150), rng.uniform(185, 215, 150)])
    t = np.array([-20.0, 0.0, 0.0])
    xa, xb = project_c(cam, X), project_c(cam, X + t)
    cfg = MatchConfig()
    real = cv2.findEssentialMat
    calls = []

    def flaky(*a, fail=1, **k):
        calls.append(k.get("method", a[3] if len(a) > 3 else None))
        if len(calls) <= fail:
            raise cv2.error("solvePoly: (-215:Assertion failed) std::abs(coeffs[n].re) + ...")
        return real(*a, **k)

    monkeypatch.setattr(cv2, "findEssentialMat", flaky)
    inl, E = verify(cam, xa, xb, cfg, rng_seed=5)
    assert E is not None and inl.mean() > 0.95 and len(calls) == 2  # the second seeded draw
    monkeypatch.setattr(cv2, "findEssentialMat", lambda *a, **k: flaky(*a, fail=10**6, **k))
    inl, E_none = verify(cam, xa, xb, cfg, rng_seed=5)
    assert E_none is None and not inl.any()  # every attempt failed: the pair is not verified
    R, tt = relative_pose(cam, xa, xb, E)  # its LMEDS start fails too: the RANSAC start alone
    assert angle_between(R, np.eye(3)) < 1e-3 and abs(abs(tt[0]) - 1) < 1e-3


def test_colmap_feature_rows_are_the_joined_decimal_text():
    """The COLMAP export's vectorised rows against the plain join they replace."""
    from scenegen.io.colmap_import import _rows_text

    rng = np.random.default_rng(8)
    vals = rng.integers(0, 256, (50, 128)).astype(np.uint8)
    vals[0] = 0
    vals[1] = 255
    head = [f"{x:.3f} {y:.3f} 1.500 {a:.5f}".encode() for x, y, a in rng.uniform(-1, 3000, (50, 3))]
    want = b"".join(h + b" " + " ".join(map(str, row.tolist())).encode() + b"\n" for h, row in zip(head, vals))
    assert _rows_text(head, vals) == want
    assert _rows_text([], vals[:0]) == b""


def test_colmap_export_writes_what_the_plain_loops_write(tmp_path):
    """`write_colmap_import` (vectorised) against the per-feature, per-pair loops it replaced."""
    from types import SimpleNamespace

    from scenegen.io.colmap_import import write_colmap_import

    rng = np.random.default_rng(21)
    n_img, n_feat = 6, 300
    feats = [SimpleNamespace(xy=rng.uniform(0, 2000, (n_feat, 2)).astype(np.float32),
                             desc=rng.uniform(0, 255, (n_feat, 128)).astype(np.float32),
                             size=rng.uniform(1, 20, n_feat).astype(np.float32),
                             angle=rng.uniform(0, 360, n_feat).astype(np.float32)) for _ in range(n_img)]  # fmt: skip
    tracks = []
    for _ in range(400):
        ims = rng.choice(n_img, size=int(rng.integers(2, 6)), replace=False)
        tracks.append(np.column_stack([ims, rng.integers(0, n_feat, len(ims))]))
    b = SimpleNamespace(names=[f"{k:06d}.png" for k in range(n_img)])
    (tmp_path / "new" / "features").mkdir(parents=True)
    write_colmap_import(tmp_path / "new", b.names, feats, tracks)

    used: dict = {}
    for t in tracks:
        for im, ft in t:
            used.setdefault(int(im), {})[int(ft)] = 0
    for im, m in used.items():
        order = sorted(m)
        for new, old in enumerate(order):
            m[old] = new
        f = feats[im]
        desc = np.clip(np.rint(f.desc[order]), 0, 255).astype(np.uint8)
        lines = [f"{len(order)} 128"]
        for r, old in enumerate(order):
            x, y = f.xy[old] + 0.5
            lines.append(f"{x:.3f} {y:.3f} {f.size[old] / 2:.3f} {np.radians(f.angle[old]):.5f} "
                         + " ".join(map(str, desc[r])))  # fmt: skip
        assert (tmp_path / "new" / "features" / f"{b.names[im]}.txt").read_text() == "\n".join(lines) + "\n"
    pairs: dict = {}
    for t in tracks:
        for a in range(len(t)):
            for c in range(a + 1, len(t)):
                i, j = int(t[a, 0]), int(t[c, 0])
                pairs.setdefault((i, j), []).append((used[i][int(t[a, 1])], used[j][int(t[c, 1])]))
    out = []
    for (i, j), lst in sorted(pairs.items()):
        out += [f"{b.names[i]} {b.names[j]}"] + [f"{p} {q}" for p, q in lst] + [""]
    assert (tmp_path / "new" / "matches.txt").read_text() == "\n".join(out) + "\n"
