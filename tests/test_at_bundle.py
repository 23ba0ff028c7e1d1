"""The bundle adjustment: Schur vs full solve, exact solutions, gross errors, degenerate blocks,
posterior consistency; and ``uavbench at`` on the rendered tiny dataset."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import AT_C_M as C_M
from conftest import AT_PIX as PIX
from conftest import AT_SIG as SIG
from conftest import strip_eo, synthetic_block

from estimators.at import normal
from estimators.at.bundle import Problem, adjust, initial_points
from estimators.at.problem import ATConfig, ATError, Block


def _rmse(a):
    return np.sqrt(np.nanmean(np.asarray(a) ** 2, axis=0))


def _normal_at_the_prior(block):
    """The least-squares normal equations at the GPS/IMU EO and the points intersected from it."""
    cfg = ATConfig(robust="none")
    X0, ok, _ = initial_points(block, block.eo_prior, np.ones(len(block.image), bool), cfg)
    pb = Problem(block, ok[block.point])
    return pb, pb.normal(block.eo_prior, X0[pb.points], PIX, cfg)[0]


def test_schur_reduced_solve_equals_the_full_normal_solve(rng):
    eo_true = strip_eo(strips=2, n=10)
    block, X_true = synthetic_block(rng, eo_true)
    pb, ne = _normal_at_the_prior(block)
    N, b = normal.full_matrix(ne)
    full = np.linalg.solve(N, b)
    red = normal.reduce(ne)
    solver, order, band, _ = normal.choose_solver("auto", red.N_red, block.images)
    for name in ("dense", "band", "sparse"):
        dx = normal.solve_reduced(name, red.N_red, red.b_red, order, band)
        dX = normal.back_substitute(ne, red, dx)
        np.testing.assert_allclose(dx, full[: 6 * block.images], rtol=1e-7, atol=1e-9 * np.abs(full).max())
        np.testing.assert_allclose(dX.ravel(), full[6 * block.images :], rtol=1e-7, atol=1e-9 * np.abs(full).max())


def test_side_by_side_strips_are_ordered_along_the_block_when_that_narrows_the_band(rng):
    eo_true = strip_eo(strips=6, n=14, gap=30.0)
    block, _ = synthetic_block(rng, eo_true)
    pb, ne = _normal_at_the_prior(block)
    red = normal.reduce(ne, pb.pattern)
    g = normal.image_graph(red.N_red, block.images)
    _, o_rcm, b_rcm, _ = normal.choose_solver("band", red.N_red, block.images)
    _, order, band, how = normal.choose_solver("band", red.N_red, block.images, block.eo_prior[:, :2])
    assert how == "along-track" and band < b_rcm and band == normal.bandwidth(g, order)
    assert sorted(order) == list(range(block.images))
    dense = np.linalg.solve(red.N_red.toarray(), red.b_red)
    for o, b in ((order, band), (o_rcm, b_rcm)):
        dx = normal.solve_reduced("band", red.N_red, red.b_red, o, b)
        np.testing.assert_allclose(dx, dense, rtol=1e-7, atol=1e-9 * np.abs(dense).max())


def test_the_band_written_from_the_blocks_is_the_sparse_matrix_s_band(rng):
    """The band solver reads the reduced system's blocks straight into LAPACK's band storage;
    the sparse matrix (scaled, permuted, its lower triangle scattered) is the independent
    construction: the same numbers, the same image graph, the same step."""
    eo_true = strip_eo(strips=3, n=12, gap=30.0)
    block, _ = synthetic_block(rng, eo_true)
    pb, ne = _normal_at_the_prior(block)
    red = normal.reduce(normal.damped(ne, 1e-3), pb.pattern)
    sparse = red.N_red.copy()
    assert (normal.image_graph(red, block.images) != normal.image_graph(sparse, block.images)).nnz == 0
    for xy in (None, block.eo_prior[:, :2]):
        _, order, band, _ = normal.choose_solver("band", sparse, block.images, xy)
        ab, s, perm = normal.band_storage(red, order, band)
        ab2, s2, perm2 = normal.band_storage(sparse, order, band)
        assert np.array_equal(ab, ab2) and np.array_equal(s, s2) and np.array_equal(perm, perm2)
        assert np.array_equal(
            normal.solve_reduced("band", red, red.b_red, order, band),
            normal.solve_reduced("band", sparse, red.b_red, order, band),
        )
        with pytest.raises(ValueError, match="outside the band"):
            normal.band_storage(red, order, band - 1)


def test_a_point_observed_twice_in_one_image_is_refused(rng):
    block, _ = synthetic_block(rng, strip_eo(strips=1, n=6))
    image = block.image.copy()
    k = int(np.flatnonzero(block.point == block.point[0])[1])  # the first point's second observation
    image[k] = image[0]
    with pytest.raises(ATError, match=r"point \d+ is observed twice in image 0000 \(observations 0 and \d+\)"):
        replace(block, image=image)


def test_noise_free_block_returns_the_truth(rng):
    eo_true = strip_eo(strips=2, n=10)
    # exact image points; the GPS/IMU positions carry a common shift and the attitudes are
    # wrong by up to 2 deg with (almost) no weight: the exact solution is the truth shifted
    t = np.array([1.5, -0.7, 0.9])
    prior = eo_true.copy()
    prior[:, :3] += t
    prior[:, 3:] += rng.uniform(-0.035, 0.035, (len(prior), 3))
    block, X_true = synthetic_block(rng, eo_true, prior, sigma_px=0.0)
    block = replace(block, eo_sigma=np.tile([0.01, 0.01, 0.01, 1e3, 1e3, 1e3], (block.images, 1)))
    res = adjust(block, ATConfig(estimate_image_sigma=False, reject_k=0.0))
    np.testing.assert_allclose(res.eo[:, :3], eo_true[:, :3] + t, atol=1e-6)
    np.testing.assert_allclose(res.eo[:, 3:], eo_true[:, 3:], atol=1e-9)
    np.testing.assert_allclose(res.X_w, X_true + t, atol=1e-6)
    assert np.nanmax(np.abs(res.residual_m)) < 1e-12
    # and with exact GPS/IMU as well, the truth itself
    block2 = replace(block, eo_prior=eo_true.copy(), eo_sigma=np.tile(SIG, (block.images, 1)))
    res2 = adjust(block2, ATConfig(estimate_image_sigma=False, reject_k=0.0))
    np.testing.assert_allclose(res2.eo, eo_true, atol=1e-9)
    np.testing.assert_allclose(res2.X_w, X_true, atol=1e-8)


def test_gross_errors_are_found_and_the_solution_stays_close(rng):
    eo_true = strip_eo(strips=2, n=14)
    pix = 3.45e-6  # the full-size GD155000C
    clean, X_true = synthetic_block(rng, eo_true, pix=pix, size=(2456, 2058))
    bad = rng.random(len(clean.image)) < 0.05
    ang = rng.uniform(0, 2 * np.pi, bad.sum())
    xy = clean.xy_m.copy()
    xy[bad] += 25 * pix * np.column_stack([np.cos(ang), np.sin(ang)])
    dirty = replace(clean, xy_m=xy)
    r_clean = adjust(clean)
    r_dirty = adjust(dirty)
    found = (r_dirty.rejected | ~r_dirty.used) & bad  # rejected, or its point left the adjustment
    assert found.sum() >= 0.85 * bad.sum()
    assert (r_dirty.rejected & ~bad).sum() <= 0.01 * (~bad).sum()
    # what was missed is absorbed: small residual, on a short track
    length = np.bincount(clean.point, minlength=clean.n_points)
    assert np.all(length[clean.point[bad & ~found]] <= 5)
    for sl in (slice(0, 3), slice(3, 6)):
        a = _rmse((r_clean.eo - eo_true)[:, sl]).mean()
        b = _rmse((r_dirty.eo - eo_true)[:, sl]).mean()
        assert abs(b - a) <= 0.2 * a, (sl, a, b)
    a, b = _rmse(r_clean.X_w - X_true).mean(), _rmse(r_dirty.X_w - X_true).mean()
    assert abs(b - a) <= 0.2 * a
    # without the rejection and reweighting, the same errors do matter
    r_l2 = adjust(dirty, ATConfig(robust="none", reject_k=0.0))
    assert abs(_rmse(r_l2.X_w - X_true).mean() - a) > abs(b - a)


def test_the_adjusted_points_are_at_their_optimum_under_huber(rng):
    """With Huber's weights active (gross errors kept in: no rejection) the points our AT returns
    are where the cost is least with its EO held: further Gauss-Newton steps of each point move
    none by more than 1e-6 m (before the points were refined to convergence they stopped up to
    0.9 mm short on ci-at, found by GTSAM and Theia given the same cost)."""
    eo_true = strip_eo(strips=2, n=10)
    clean, _ = synthetic_block(rng, eo_true, sigma_px=0.3)
    bad = rng.random(len(clean.image)) < 0.05
    xy = clean.xy_m.copy()
    xy[bad] += rng.uniform(2, 6, (bad.sum(), 1)) * PIX * rng.choice([-1, 1], (bad.sum(), 2))
    block = replace(clean, xy_m=xy)
    cfg = ATConfig(sigma_image_px=0.3, reject_k=0.0, estimate_image_sigma=False, max_rounds=2)
    res = adjust(block, cfg)
    assert res.rounds == 2  # the last round was Huber's
    pb = Problem(block, res.used & ~res.rejected)
    X = res.X_w[pb.points]
    more = pb.refine_points(res.eo, X, res.sigma_image_px * PIX, cfg, iterations=5)
    assert np.abs(more - X).max() < 1e-6


def test_posterior_sigmas_match_the_errors_over_seeds():
    eo_true = strip_eo(strips=2, n=12)
    emp, post = [], []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        block, X_true = synthetic_block(rng, eo_true)
        res = adjust(block)
        e = res.eo - eo_true
        emp.append(np.mean(e**2, axis=0))
        post.append(np.mean(np.diagonal(res.eo_cov, axis1=1, axis2=2), axis=0))
    ratio = np.sqrt(np.mean(emp, axis=0) / np.mean(post, axis=0))
    assert 0.6 <= np.sqrt(np.mean(ratio[:3] ** 2)) <= 1.5, ratio
    assert 0.6 <= np.sqrt(np.mean(ratio[3:] ** 2)) <= 1.5, ratio


def test_degenerate_blocks_are_reported_or_refused(rng):
    eo_true = strip_eo(strips=1, n=10)
    block, _ = synthetic_block(rng, eo_true)
    # an image without observations keeps its GPS/IMU EO and is named
    keep = block.image != 4
    b1 = replace(block, image=block.image[keep], point=block.point[keep], xy_m=block.xy_m[keep])
    r1 = adjust(b1)
    assert r1.dropped["images_without_observations"] == ["0004"]
    np.testing.assert_allclose(r1.eo[4], block.eo_prior[4], atol=1e-9)
    # two unconnected parts are adjusted, and reported
    far = strip_eo(strips=1, n=10, offset=5000.0)
    bf, _ = synthetic_block(rng, far)
    both = Block(
        block.names + tuple(f"f{n}" for n in bf.names),
        np.r_[block.strip, bf.strip + 1],
        C_M,
        PIX,
        np.r_[block.eo_prior, bf.eo_prior],
        np.r_[block.eo_sigma, bf.eo_sigma],
        np.r_[block.image, bf.image + block.images],
        np.r_[block.point, bf.point + block.n_points],
        np.r_[block.xy_m, bf.xy_m],
        block.n_points + bf.n_points,
    )
    assert adjust(both).components == 2
    # too few tie points: refused with the reason
    few = block.point < 2
    b3 = replace(block, image=block.image[few], point=block.point[few], xy_m=block.xy_m[few], n_points=2)
    with pytest.raises(ATError, match="too few tie points"):
        adjust(b3)
    with pytest.raises(ValueError, match="at.robust"):
        ATConfig(robust="cauchy")
    with pytest.raises(ValueError, match="block.eo_prior"):
        replace(block, eo_prior=block.eo_prior[:3])


def test_uavbench_at_on_the_rendered_tiny_dataset(matched_tiny):
    from benchmarks.at import run_at

    root, _ = matched_tiny
    s = run_at(root, ("a", "b"), seeds=2)
    for mode in ("a", "b"):
        r = s["modes"][mode]["seed0"]
        assert r["after"]["GP_Z"]["rmse"] < r["before"]["GP_Z"]["rmse"]
        assert r["after"]["X"]["rmse"] < r["before"]["X"]["rmse"]
        assert s["modes"][mode]["monte_carlo"]["seeds"] == 2
    a = s["modes"]["a"]["seed0"]
    assert a["sigma_image_estimated_px"] < 0.5  # rendered tie points are far better than 1 px
    for f in ("summary.json", "report.md", "eo_adjusted.csv", "points.csv", "residuals.csv", "eo_adjusted_b.csv"):
        assert (root / "at" / f).is_file()
    assert "mode a" in (root / "at" / "report.md").read_text()


def test_a_point_that_leaves_every_time_it_is_readmitted_does_not_hold_the_stop_off(rng, monkeypatch):
    """A point that diverges whenever it is in the adjustment (seen on paper-a-200m-2x500: one
    point left and came back in rounds 7-10): readmitted once, then kept out, and the rounds are
    those of the block without it; readmitted every round, the adjustment would run to
    ``max_rounds``."""
    from estimators.at import bundle

    block, _ = synthetic_block(rng, strip_eo(strips=2, n=10))
    base = adjust(block)
    cursed = int(np.argmax(np.bincount(block.point)))  # the longest track
    real = bundle._iterate

    def iterate(pb, *a, **k):
        r = real(pb, *a, **k)
        return replace(r, bad=r.bad | (pb.points == cursed))

    monkeypatch.setattr(bundle, "_iterate", iterate)
    res = adjust(block)
    assert not res.point_used[cursed]
    assert res.dropped["points_diverged"] == 2 and res.dropped["points_readmitted"] >= 1
    assert res.rounds < ATConfig().max_rounds and res.rounds <= base.rounds + 2, (res.rounds, base.rounds)


def test_the_at_says_why_it_gave_no_covariance(rng):
    block, _ = synthetic_block(rng, strip_eo())
    res = adjust(block, ATConfig(covariance="no"))
    assert res.eo_cov is None and "covariance = 'no'" in res.covariance_skipped
    res = adjust(block, ATConfig())
    assert res.eo_cov is not None and res.covariance_skipped == ""


def test_a_track_whose_truth_only_its_best_observation_sees_is_not_scored(matched_tiny, tmp_path):
    """A ground point is scored only where its true point reprojects within 3 px into two or more
    and half or more of its observations (a notch between two crowns' silhouettes tracks the crowns' rim while
    the depth under its keypoint is the ground): the rule, then on a matched dataset."""
    import shutil

    from benchmarks.at import mode_a_block, true_point_seen
    from scenegen.io.dataset import Dataset

    obs = [0, 0, 1, 1, 1, 2, 2, 3, 4, 4, 4, 4, 4, 5, 5, 5, 5]
    out = [0, 1, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 1, 1]
    seen = true_point_seen(obs, out, np.arange(6))
    assert seen.tolist() == [False, True, False, False, False, True]  # two and half, or not scored
    root = tmp_path / "ds"
    shutil.copytree(matched_tiny[0], root)
    cfg = ATConfig()
    _, block, _, X_true, _ = mode_a_block(Dataset(root), cfg)
    assert np.isfinite(X_true[:, 0]).mean() > 0.9  # the tiny world has no moving thing
    p = root / "matching" / "tiepoints_truth.csv"
    lines = p.read_text().splitlines()
    rows = [ln.split(",") for ln in lines[1:]]
    pick = [int(t) for t in block.point_ids[np.isfinite(X_true[:, 0])][:3]]
    first = {}
    for r in rows:  # every observation of the picked tracks but the first becomes a true outlier
        t = int(r[1])
        if t in pick and first.setdefault(t, r) is not r:
            r[4] = "1"
    p.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    _, block2, _, X2, _ = mode_a_block(Dataset(root), cfg)
    gone = np.isin(block2.point_ids, pick)
    assert gone.sum() == 3 and np.all(np.isnan(X2[gone]))
    np.testing.assert_array_equal(X2[~gone], X_true[~gone])


def test_gcps_enter_the_block_from_the_control_file(matched_tiny):
    """``at.gcps``: the GCP markers of markers/control.csv (never a checkpoint) become control
    points observed at their detected centres; the adjusted block holds them at their survey."""
    from benchmarks.at import mode_a_block, with_control
    from benchmarks.survey import read_control
    from scenegen.io.dataset import Dataset

    d = Dataset(matched_tiny[0])
    _, block, _, X_true, tt = mode_a_block(d, ATConfig())
    blk, X2, t2 = with_control(d, block, X_true, tt, -1)
    ctl = read_control(d)
    g = blk.control
    assert len(g) >= 2 and np.all(np.isnan(X2[g])) and len(t2) == len(blk.image)
    ids = -1 - blk.point_ids[g]
    gcp = {int(i): ctl.X_w[k] for k, i in enumerate(ctl.ids) if not ctl.checkpoint[k]}
    assert set(ids.tolist()) <= set(gcp) and np.allclose(blk.point_prior[g], [gcp[int(i)] for i in ids])
    two, _, _ = with_control(d, block, X_true, tt, 2)
    assert len(two.control) == 2
    res = adjust(blk, ATConfig(thin_per_cell=0))
    assert np.abs(res.X_w[g] - blk.point_prior[g]).max() < 0.05
    free = adjust(block, ATConfig(thin_per_cell=0))
    err = lambda r: np.sqrt(np.nanmean((r.X_w[: block.n_points] - X_true) ** 2))  # noqa: E731
    assert err(res) < 0.5 * err(free)  # control beats the GPS's metres


def test_uavbench_at_calibrates_the_rig_on_request(matched_tiny, tmp_path):
    """``ATConfig.calibrate`` through ``run_at``: each unknown's estimate, sigma, truth and error in
    the summary, the table in report.md, the metrics; the tiny dataset's rig has no error, so
    the focal correction is zero within 3 sigma, and its one strip of five images under metre
    GPS priors cannot determine it: the report says so."""
    import shutil

    from benchmarks.at import run_at
    from benchmarks.report import at_metrics

    root = tmp_path / "ds"
    shutil.copytree(matched_tiny[0], root)
    s = run_at(root, ("a",), seeds=1, cfg=ATConfig(calibrate=("focal",)))
    u = s["modes"]["a"]["seed0"]["calibration"]["unknowns"]["dc"]
    assert u["truth"] == 0.0 and u["unit"] == "um" and abs(u["error"]) < 3 * u["sigma"]
    warn = s["modes"]["a"]["seed0"]["calibration"]["warnings"]
    assert any(w.startswith("dc:") and "does not determine" in w for w in warn)
    text = (root / "at" / "report.md").read_text()
    assert "The rig calibrated" in text and "warning: dc:" in text
    m = at_metrics(s)
    assert m["at.a.calibration.dc"]["unit"] == "um" and "at.a.after.GP_dome_m" in m
