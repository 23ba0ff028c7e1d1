"""Exports, imports and scoring of other pipelines' results; COLMAP (pycolmap) as a peer."""

import json
import os

import numpy as np
import pytest

from benchmarks.peers.colmap_model import read_model
from benchmarks.peers.export import export
from benchmarks.peers.opk import read_opk, write_opk
from benchmarks.peers.score import (
    Poses,
    poses_from_colmap,
    score_against,
    score_file,
    score_points,
    score_poses,
    similarity,
)
from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.geometry.rotations import q_wxyz_from_matrix, rotvec_exp
from scenegen.io import dataset as ds
from scenegen.io.interchange import colmap_cameras_text, colmap_from_cv


def copy_without_feature_cache(src, dst) -> None:
    """A copy of a matched dataset without its feature cache (matching/features/), with the COLMAP
    import (matching/colmap/features/) that the matching summary lists."""
    import shutil
    from pathlib import Path

    shutil.copytree(src, dst, ignore=lambda d, names: ["features"] if Path(d).name == "matching" else [])

def _rot(rng):
    return rotvec_exp(rng.normal(0, 1.0, 3))


def test_similarity_recovers_a_known_transform(rng):
    src = rng.normal(0, 50, (40, 3))
    C, s, t = _rot(rng), 1.7, np.array([10.0, -4.0, 300.0])
    sim = similarity(src, s * src @ C.T + t)
    assert sim.scale == pytest.approx(s, rel=1e-12)
    np.testing.assert_allclose(sim.C, C, atol=1e-12)
    np.testing.assert_allclose(sim.t, t, atol=1e-9)
    with pytest.raises(ValueError, match="collinear"):
        similarity(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [1, 2, 3]))


def _block(rng, n=30):
    """True EO of two strips at 200 m with wobble: names, (n, 6) m and rad."""
    x = np.tile(np.linspace(-300, 300, n // 2), 2)
    y = np.repeat([0.0, 80.0], n // 2)
    eo = np.column_stack([x, y, 200 + rng.normal(0, 1, n), rng.normal(0, 0.02, (n, 2)), rng.normal(0, 0.02, n)])
    return [f"{k:06d}.png" for k in range(n)], eo


def test_sim3_score_is_invariant_to_a_similarity_of_the_estimate(rng):
    names, truth = _block(rng)
    est = truth + np.column_stack([rng.normal(0, 0.3, (30, 3)), rng.normal(0, 0.003, (30, 3))])
    p = Poses(names, C_wc_from_opk(est[:, 3:]), est[:, :3])
    C, s, t = _rot(rng), 0.3, np.array([5.0, 6.0, -7.0])
    q = Poses(names, np.einsum("ij,njk->nik", C, p.C_wc), s * p.pos_w @ C.T + t)
    a, _ = score_against(names, truth, p, "sim3")
    b, sim = score_against(names, truth, q, "sim3")
    for k in a["eo"]:
        assert a["eo"][k]["rmse"] == pytest.approx(b["eo"][k]["rmse"], rel=1e-7, abs=1e-9)
    assert "similarity" in a["alignment"] and b["similarity"]["scale"] == pytest.approx(1 / s, rel=0.01)
    c, _ = score_against(names, truth, q, "none")  # absolute: the transform shows
    assert c["eo"]["X"]["rmse"] > 10 * a["eo"]["X"]["rmse"]
    # the truth moved by a similarity scores zero after alignment, not before
    m = Poses(names, C_wc_from_opk(truth[:, 3:]), truth[:, :3] * 1.01 + 3.0)
    assert score_against(names, truth, m, "none")[0]["eo"]["Z"]["rmse"] > 1.0
    assert max(v["rmse"] for v in score_against(names, truth, m, "sim3")[0]["eo"].values()) < 1e-9
    with pytest.raises(KeyError):
        score_against(names[:-1], truth[:-1], p)


def read_opk_of(d, rel):
    _, names, v = d.csv(rel)
    eo = np.column_stack([v[:, 1:4], np.radians(v[:, 4:7])])
    return names, eo, np.column_stack([v[:, 8:11], np.radians(v[:, 11:14])]) if v.shape[1] >= 14 else None


def test_opk_round_trip_and_errors(tmp_path, rng):
    names = [f"{k:06d}.png" for k in range(5)]
    eo = np.column_stack([rng.normal(0, 100, (5, 3)), rng.uniform(-3, 3, (5, 3))])
    sig = np.abs(rng.normal(1, 0.1, (5, 6)))
    write_opk(tmp_path / "a.opk", names, eo, sig)
    n2, eo2, sig2 = read_opk(tmp_path / "a.opk")
    assert n2 == names
    np.testing.assert_allclose(eo2, eo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sig2, sig, rtol=0, atol=1e-12)
    (tmp_path / "b.opk").write_text("000000.png,1,2,3,4,5\n")
    with pytest.raises(DatasetError, match=r"b.opk:1: expected 7 or 13 fields"):
        read_opk(tmp_path / "b.opk")
    text = (tmp_path / "a.opk").read_text()
    (tmp_path / "c.opk").write_text(text + text)  # every image twice: not 10 of 5 images
    first = 1 + text.count("\n")
    with pytest.raises(DatasetError, match=rf"c.opk:{first + 1}: image 000000.png again \(first at line \d+\)"):
        read_opk(tmp_path / "c.opk")


@pytest.mark.parametrize(
    "line,match",
    [
        ("1\n", r"cameras.txt:2: expected CAMERA_ID MODEL WIDTH HEIGHT"),
        ("1 PINHOLE 640 480 500 500 320\n", r"cameras.txt:2: expected CAMERA_ID MODEL"),
        ("1 PINHOLE 640 x 500 500 320 240\n", r"cameras.txt:2: not a number"),
        ("1 PINHOLE 640 480 500 500 320 240\n1 PINHOLE 640 480 500 500 320 240\n", r"cameras.txt:3: camera 1 again"),
    ],
)
def test_a_colmap_model_with_a_bad_camera_line_is_one_line(tmp_path, line, match):
    from benchmarks.peers.colmap_model import read_model
    from scenegen.io.interchange import read_colmap_camera

    (tmp_path / "cameras.txt").write_text("# Camera list\n" + line)
    for n in ("images", "points3D"):
        (tmp_path / f"{n}.txt").write_text("# empty\n")
    with pytest.raises(DatasetError, match=match):
        read_model(tmp_path)
    if "again" not in match:
        with pytest.raises(DatasetError, match=r"cameras.txt:2: "):
            read_colmap_camera(tmp_path / "cameras.txt")


def test_exports_import_back_to_the_same_poses(matched_tiny, tmp_path):
    root = matched_tiny[0]
    d = ds.Dataset(root, verify=False)
    names, eo, sig = read_opk_of(d, "eo/measured.csv")
    # OPK: the GPS/IMU EO scores exactly like the AT's "before" (the same errors, another path)
    export(root, "opk", tmp_path / "opk")
    s_gps = score_file(root, "opk", tmp_path / "opk" / "eo_gps_imu.opk")
    e = eo - read_opk_of(d, "eo/true.csv")[1]
    assert s_gps["eo"]["X"]["rmse"] == pytest.approx(np.sqrt(np.mean(e[:, 0] ** 2)), rel=1e-9)
    s_true = score_file(root, "opk", tmp_path / "opk" / "eo_true.opk")
    assert max(s_true["eo"][k]["rmse"] for k in s_true["eo"]) < 1e-9
    # TUM: the GPS/IMU cameras as a TUM trajectory score as the OPK file does
    export(root, "tum", tmp_path / "tum")
    s_tum = score_file(root, "tum", tmp_path / "tum" / "gps_imu_cameras.txt")
    for k in s_gps["eo"]:
        assert s_tum["eo"][k]["rmse"] == pytest.approx(s_gps["eo"][k]["rmse"], rel=1e-9, abs=1e-12)
    # COLMAP: the prior model reads back as the GPS/IMU poses, the priors as the positions
    made = export(root, "colmap", tmp_path / "colmap")
    assert {"features", "matches.txt", "pose_priors.txt"} <= set(made)
    m = read_model(tmp_path / "colmap" / "sparse_prior")
    np.testing.assert_allclose(m.pos_w, eo[:, :3], atol=1e-9)
    np.testing.assert_allclose(m.C_wc, C_wc_from_opk(eo[:, 3:]), atol=1e-12)
    pri = [ln.split() for ln in (tmp_path / "colmap" / "pose_priors.txt").read_text().splitlines()[1:]]
    assert [r[0] for r in pri] == names
    np.testing.assert_allclose(np.array([r[1:4] for r in pri], float), eo[:, :3], atol=1e-9)
    np.testing.assert_allclose(np.array([r[4:] for r in pri], float)[:, 0], sig[:, 0] ** 2)
    assert os.path.realpath(tmp_path / "colmap" / "images") == os.path.realpath(root / "images")
    # EuRoC: one camera row and one linked image per exposure, the IMU as it is, the truth at the IMU rate
    export(root, "euroc", tmp_path / "euroc")
    mav = tmp_path / "euroc" / "mav0"
    rows = (mav / "cam0" / "data.csv").read_text().splitlines()[1:]
    assert len(rows) == len(names) and all((mav / "cam0" / "data" / r.split(",")[1]).is_file() for r in rows)
    assert (mav / "imu0" / "data.csv").read_bytes() == d.path("imu/data.csv").read_bytes()
    n_truth = len(d.path("truth/trajectory.csv").read_text().splitlines()) - 1
    assert len((mav / "state_groundtruth_estimate0" / "data.csv").read_text().splitlines()) - 1 == n_truth


def _model_with_points(d, folder, n_points=40):
    """A COLMAP text model of the true cameras with true tie points and their observations."""
    from scenegen.geometry.camera import camera_from_dict

    cam = camera_from_dict(d.json("camera.json")["model"])
    names, eo, _ = read_opk_of(d, "eo/true.csv")
    _, tn, tt = ds.read_csv(d.root / "matching" / "tracks_truth.csv")
    _, im, tp = ds.read_csv(d.root / "matching" / "tiepoints.csv")  # track, u, v
    tracks = np.array([int(float(x)) for x in tn])
    keep = tracks[:: max(1, len(tracks) // n_points)][:n_points]
    obs = {k: [] for k in range(len(names))}
    at = {n: k for k, n in enumerate(names)}
    pts = []
    for j, tr in enumerate(keep):
        sel = np.nonzero(tp[:, 0] == tr)[0]
        track = []
        for r in sel:
            k = at[im[r]]
            track.append((k + 1, len(obs[k])))
            obs[k].append((float(tp[r, 1]) + 0.5, float(tp[r, 2]) + 0.5, j + 1))
        pts.append((j + 1, [float(v) for v in tt[np.nonzero(tracks == tr)[0][0], :3]], track))
    C_cw, t_c = colmap_from_cv(C_wc_from_opk(eo[:, 3:]), eo[:, :3])
    q = q_wxyz_from_matrix(C_cw)
    lines = []
    for k, n in enumerate(names):
        lines.append(" ".join(map(repr, [k + 1, *map(float, q[k]), *map(float, t_c[k]), 1])) + f" {n}")
        lines.append(" ".join(f"{x!r} {y!r} {p}" for x, y, p in obs[k]))
    folder.mkdir(parents=True)
    (folder / "cameras.txt").write_text(colmap_cameras_text(cam))
    (folder / "images.txt").write_text("\n".join(lines) + "\n")
    (folder / "points3D.txt").write_text(
        "\n".join(f"{i} {X[0]!r} {X[1]!r} {X[2]!r} 128 128 128 0.5 " + " ".join(f"{a} {b}" for a, b in tr)
                  for i, X, tr in pts) + "\n"
    )  # fmt: skip
    return len(pts)


def test_truth_model_scores_zero_and_binary_reads_like_text(matched_tiny, tmp_path):
    import pycolmap  # a dev dependency: the test must run, not skip

    root = matched_tiny[0]
    d = ds.Dataset(root, verify=False)
    n = _model_with_points(d, tmp_path / "txt")
    s = score_file(root, "colmap", tmp_path / "txt")
    assert s["images_registered"] == d.frames and s["points_with_truth"] == n
    assert max(s["eo"][k]["rmse"] for k in s["eo"]) < 1e-9
    assert max(s["gp"][k]["rmse"] for k in s["gp"]) < 0.02  # depth interpolation at the best observation
    # pycolmap (COLMAP's own writer) converts the text model to binary; ours reads both alike
    rec = pycolmap.Reconstruction(str(tmp_path / "txt"))
    # COLMAP's own projection of the true points through our exported poses lands on the
    # tie points (their true error is ~0.05 px): an independent check of the pose convention
    err = []
    for pt in rec.points3D.values():
        for el in pt.track.elements:
            im = rec.images[el.image_id]
            err.append(np.linalg.norm(im.project_point(pt.xyz) - im.points2D[el.point2D_idx].xy))
    assert len(err) > 2 * n and np.median(err) < 0.2
    (tmp_path / "bin").mkdir()
    rec.write_binary(str(tmp_path / "bin"))
    a, b = read_model(tmp_path / "txt"), read_model(tmp_path / "bin")
    assert a.names == b.names and list(a.image_ids) == list(b.image_ids)
    np.testing.assert_allclose(b.C_wc, a.C_wc, atol=1e-12)
    np.testing.assert_allclose(b.pos_w, a.pos_w, atol=1e-9)
    o = np.argsort(b.point_ids)
    np.testing.assert_allclose(b.X_w[o], a.X_w[np.argsort(a.point_ids)], atol=1e-12)
    ta = {int(i): t.tolist() for i, t in zip(a.point_ids, a.tracks)}
    assert all(sorted(map(tuple, t.tolist())) == sorted(map(tuple, ta[int(i)])) for i, t in zip(b.point_ids, b.tracks))
    for k in range(len(a.names)):
        np.testing.assert_allclose(b.xy_px[k], a.xy_px[k], atol=1e-12)
    p = poses_from_colmap(b)
    assert max(v["rmse"] for v in score_poses(d, p)[0]["eo"].values()) < 1e-9
    assert score_points(d, b)["points_with_truth"] == n


def test_read_model_rejects_bad_input(tmp_path):
    with pytest.raises(DatasetError, match="not a COLMAP model"):
        read_model(tmp_path)
    for n in ("cameras", "images", "points3D"):
        (tmp_path / f"{n}.bin").write_bytes(b"\x05\x00")
    with pytest.raises(DatasetError, match="truncated"):
        read_model(tmp_path)


def test_peer_colmap_on_the_tiny_dataset(matched_tiny, tmp_path):

    from benchmarks.peers.colmap_run import ColmapConfig, run_colmap

    root = tmp_path / "ds"
    copy_without_feature_cache(matched_tiny[0], root)
    s = run_colmap(root, ColmapConfig(max_num_features=2048, neighbours=10))
    a = s["scores"]["none"]
    assert a["images_registered"] >= 0.8 * a["images_total"]
    # absolute: COLMAP's model sits in the GPS datum, within a few GPS sigmas (2.25 m)
    assert max(a["eo"][k]["rmse"] for k in ("X", "Y", "Z")) < 5.0
    assert a["points_with_truth"] > 100
    assert json.loads((root / "peers" / "colmap" / "summary.json").read_text())["scores"]["none"] == a
    assert "COLMAP (absolute)" in (root / "peers" / "colmap" / "report.md").read_text()
    # the global mapper with the IMU's gravity, on the same database: in w within the GPS and IMU errors
    g = run_colmap(root, ColmapConfig(max_num_features=2048, neighbours=10), gravity=True)
    b = g["scores"]["none"]
    assert b["images_registered"] >= 0.8 * b["images_total"]
    assert max(b["eo"][k]["rmse"] for k in ("X", "Y", "Z")) < 5.0
    # gravity holds the tilt (the 2 deg attitude priors' mean); the heading rests on GPS centres 10 m apart
    assert max(b["eo"][k]["rmse"] for k in ("omega", "phi")) < 2.0
    assert g["wall_s"]["features"] == s["wall_s"]["features"]  # the features and matches were not made again
    assert "gravity" in (root / "peers" / "colmap-gravity" / "report.md").read_text()


def test_gravity_similarity_recovers_a_known_transform_even_from_one_straight_strip(rng):
    """An analytic construction: cameras in w along a line (a similarity to points would be
    undetermined), carried into a model frame by a known similarity; their measured down in the
    camera is w's down seen by the true camera."""
    from scipy.spatial.transform import Rotation

    from benchmarks.peers.colmap_run import gravity_similarity

    def C_from_rotvec(v):
        return Rotation.from_rotvec(v).as_matrix()

    n = 30
    pos_w = np.column_stack([np.linspace(0, 400, n), 0.3 * np.linspace(0, 400, n), np.full(n, 200.0)])
    C_wc = np.array([C_from_rotvec(np.r_[np.pi, 0, 0] + rng.normal(0, 0.05, 3)) for _ in range(n)])
    down_c = np.einsum("nji,j->ni", C_wc, [0.0, 0.0, -1.0])
    for _ in range(5):
        s, C, t = float(rng.uniform(0.05, 20)), C_from_rotvec(rng.normal(0, 2, 3)), rng.normal(0, 100, 3)
        # the model frame: x_w = s C x_m + t, so x_m = C^T (x_w - t) / s and C_mc = C^T C_wc
        pos_m = (pos_w - t) @ C / s
        C_mc = np.einsum("ji,njk->nik", C, C_wc)
        sim = gravity_similarity(C_mc, pos_m, down_c, pos_w)
        assert sim.scale == pytest.approx(s, rel=1e-9)
        np.testing.assert_allclose(sim.C, C, atol=1e-9)
        np.testing.assert_allclose(sim.t, t, atol=1e-6)
    # a gravity tilted by 1 degree about the strip's line (the roll positions cannot see) tilts the model so
    line = np.array([1.0, 0.3, 0.0]) / np.hypot(1.0, 0.3)
    tilt = C_from_rotvec(np.radians(1.0) * line)
    sim = gravity_similarity(C_wc, pos_w, np.einsum("nji,j->ni", C_wc, tilt @ [0.0, 0.0, -1.0]), pos_w)
    np.testing.assert_allclose(sim.C, tilt.T, atol=1e-9)


def test_tum_body_trajectories_score_like_our_navigation(tiny_nav_dataset, tmp_path):
    import shutil

    from benchmarks.nav import run_nav

    root = tmp_path / "ds"
    shutil.copytree(tiny_nav_dataset[0].root, root)
    # the generator's TUM truth (from the body quaternions in w) scores zero against the
    # truth table (geodetic positions and Z-Y-X angles): two constructions of one trajectory
    z = score_file(root, "tum-body", root / "truth" / "trajectory_tum.txt")
    assert z["epochs"] == z["epochs_total"] > 100
    assert max(abs(v[s]) for v in z["navigation"].values() for s in ("mean", "rmse")) < 1e-6
    # our own navigation output, exported as TUM and imported, scores exactly as we scored it
    s = run_nav(root, 1)
    for mode in ("with_dop", "ins_only"):
        got = score_file(root, "tum-body", root / "nav" / f"{mode}_tum.txt")["navigation"]
        ref = s["modes"][mode]["seed0"]["stats"]
        for a, v in ref.items():
            assert got[a]["mean"] == pytest.approx(v["mean"], rel=1e-6, abs=1e-8), (mode, a)
            assert got[a]["variance"] == pytest.approx(v["variance"], rel=1e-6, abs=1e-10), (mode, a)
    with pytest.raises(ValueError, match="absolute only"):
        score_file(root, "tum-body", root / "truth" / "trajectory_tum.txt", align="sim3")


def test_gtsam_projects_our_eo_as_our_collinearity_does(rng):
    """GTSAM's pinhole camera at the pose we hand it (OPK -> C_wc, photo coordinates -> OpenCV
    pixels) projects ground points where our collinearity equation does: an independent
    construction of the geometry the peer and our AT share only through scenegen.geometry.axes."""
    import gtsam

    from estimators.at.collinearity import project
    from scenegen.geometry.axes import C_wc_from_opk

    c, pix = 0.017, 3.45e-6
    eo = np.array([[10.0, -20.0, 210.0, 0.03, -0.02, 1.2], [60.0, 5.0, 190.0, -0.04, 0.05, -2.9]])
    K = gtsam.Cal3_S2(c / pix, c / pix, 0.0, 0.0, 0.0)
    for e in eo:
        X = np.column_stack([rng.uniform(-60, 60, (20, 2)) + e[:2], rng.uniform(-5, 5, 20)])
        xy = project(np.tile(e, (20, 1)), X, c)
        cam = gtsam.PinholeCameraCal3_S2(gtsam.Pose3(gtsam.Rot3(C_wc_from_opk(e[None, 3:])[0]), e[:3]), K)
        uv = np.array([cam.project(x) for x in X])
        np.testing.assert_allclose(uv, np.column_stack([xy[:, 0], -xy[:, 1]]) / pix, atol=1e-6)


def test_peer_gtsam_at_minimises_the_cost_our_last_round_minimised(matched_tiny, tmp_path):

    from benchmarks.peers.gtsam_at import run_gtsam_at

    root = tmp_path / "ds"
    copy_without_feature_cache(matched_tiny[0], root)
    s = run_gtsam_at(root)
    m = s["same_cost"]["started_at_ours"]
    # our AT stops when its corrections fall below 1 mm and 1e-5 rad: started at our solution,
    # GTSAM (its own projection, Jacobians and solver) stays within that and finds no lower cost
    assert m["eo_position_m"] < 1e-3 and np.radians(m["eo_angle_deg"]) < 1e-5 and m["ground_m"] < 1e-2, m
    assert m["error_after"] >= m["error_at_ours"] * (1 - 1e-5), m
    # from the same start it finds no lower cost than ours either (it may stop short on this
    # single five-image strip)
    assert s["same_cost"]["error"] >= m["error_at_ours"] * (1 - 1e-5)
    # the peer on its own (no rejection, the a-priori sigma) is scored like ours and lands in the GPS datum
    assert max(s["peer"]["eo"][k]["rmse"] for k in ("X", "Y", "Z")) < 5.0
    assert s["peer"]["iterations"] > 0 and s["peer"]["solve_s"] > 0
    assert "same cost as our last round" in (root / "peers" / "gtsam-at" / "report.md").read_text().lower()
    # our solver alone on the peer's same-cost problem (for the solve-time comparison) reaches
    # our AT's optimum to within its own stopping tolerance, with no rejection and no covariance
    o = s["ours_same_problem"]
    d = o["largest_difference_to_ours"]
    assert d["eo_position_m"] < 1e-3 and np.radians(d["eo_angle_deg"]) < 1e-5 and d["ground_m"] < 1e-2, d
    assert o["rejected"] == 0 and o["observations"] == s["same_cost"]["observations"] and o["solve_s"] > 0
    assert "ours, the same problem" in (root / "peers" / "gtsam-at" / "report.md").read_text()


def test_evo_recomputes_our_trajectory_and_eo_scores(matched_tiny, tiny_nav_dataset, tmp_path):
    """evo (its own TUM reader, association and statistics) gets the RMSEs we print: AT's EO
    positions, the navigation's body positions; the rotation angle is another metric than our
    per-axis root-sum-square, close for these small errors."""
    import shutil

    from benchmarks.at import run_at
    from benchmarks.nav import run_nav
    from benchmarks.peers.evo_score import run_evo

    at_root, nav_root = tmp_path / "at", tmp_path / "nav"
    copy_without_feature_cache(matched_tiny[0], at_root)
    shutil.copytree(tiny_nav_dataset[0].root, nav_root)
    run_at(at_root, seeds=1)
    run_nav(nav_root, 1)
    rows = {r["estimate"]: r for root in (at_root, nav_root) for r in run_evo(root)["rows"]}
    assert set(rows) == {"at mode a", "nav ins_only", "nav with_dop", "nav without_dop"}
    for name, r in rows.items():
        assert r["evo"]["poses"] == r["evo"]["of"] > 3, name  # every estimate associated with its truth
        # AT: the same numbers in the same frame; navigation: ours from the ECEF difference, the
        # Euclidean distance evo measures in w (latitude and longitude differences on the local
        # radii, first order, were 4e-6 off on the tens of metres of the INS-only drift)
        assert abs(r["translation_relative_difference"]) < 1e-9, (name, r)
        assert r["evo"]["rotation_deg"]["rmse"] == pytest.approx(r["ours"]["rotation_rmse_deg"], rel=0.05), name
    assert (at_root / "peers" / "evo" / "report.md").is_file()


def _two_strip_block(rng, outliers: float = 0.0):
    """A synthetic two-strip block (10 + 10 images at 100 m, GD155000C scaled 1/4), 0.5 px
    image noise, a fraction ``outliers`` of the observations off by 3-6 px."""
    from dataclasses import replace

    from estimators.at.synthetic import injected_block

    c, pix = 0.017, 13.8e-6
    eo = np.array([[k * 5.0 if s == 0 else (9 - k) * 5.0, s * 35.0, 100.0, 0.01 * np.sin(k), -0.01 * np.cos(k),
                    (0.0 if s == 0 else np.pi) + 0.005 * k] for s in range(2) for k in range(10)])  # fmt: skip
    sig = np.tile([0.05, 0.05, 0.1, *np.radians([0.05, 0.05, 0.1])], (len(eo), 1))
    prior = eo + rng.standard_normal(eo.shape) * sig
    names = [f"{i:04d}" for i in range(len(eo))]
    strip = np.repeat([0, 1], 10)
    height = lambda x, y: 3.0 * np.sin(x / 17.0) * np.cos(y / 23.0)  # noqa: E731
    block, _ = injected_block(names, strip, eo, prior, sig, c, pix, (614, 514), height, rng, 0.5)
    bad = rng.random(len(block.image)) < outliers
    xy = block.xy_m.copy()
    xy[bad] += rng.uniform(3, 6, (bad.sum(), 1)) * pix * rng.choice([-1, 1], (bad.sum(), 2))
    return replace(block, xy_m=xy)


def _peer_at_our_cost(solve, block, cfg):
    """Our AT on ``block`` with ``cfg``, then the peer's ``solve`` on our final observations
    and sigma from the common start: ``(ours, observations, peer solution)``."""
    from estimators.at.bundle import adjust, initial_points

    ours = adjust(block, cfg)
    obs = ours.used & ~ours.rejected
    X0, _, _ = initial_points(block, block.eo_prior, obs, cfg)
    sol = solve(block, obs, ours.point_used, X0, cfg.sigma_image_px, cfg.huber_k, robust=cfg.robust == "huber")
    return ours, obs, sol


def test_colmap_projects_our_eo_as_our_collinearity_does(rng):
    """pycolmap's camera at the pose the peer hands it (OPK -> cam_from_world, photo
    coordinates -> pixels about the principal point, y down) projects ground points where our
    collinearity equation does: the geometry both share only through scenegen.geometry.axes."""
    import pycolmap

    from estimators.at.collinearity import project

    c, pix = 0.017, 3.45e-6
    cam = pycolmap.Camera(camera_id=1, model="PINHOLE", width=2456, height=2058,
                          params=[c / pix, c / pix, 1228.0, 1029.0])  # fmt: skip
    for e in np.array([[10.0, -20.0, 210.0, 0.03, -0.02, 1.2], [60.0, 5.0, 190.0, -0.04, 0.05, -2.9]]):
        X = np.column_stack([rng.uniform(-60, 60, (20, 2)) + e[:2], rng.uniform(-5, 5, 20)])
        xy = project(np.tile(e, (20, 1)), X, c)
        R = C_wc_from_opk(e[None, 3:])[0].T
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(R), -R @ e[:3])
        uv = np.array([cam.img_from_cam(pose * x) for x in X])
        np.testing.assert_allclose(uv, np.column_stack([xy[:, 0], -xy[:, 1]]) / pix + [1228.0, 1029.0], atol=1e-6)


def test_colmap_ba_reaches_the_optimum_of_our_positions_only_cost(rng):
    """COLMAP's pose-prior bundle adjuster (Ceres) and our AT minimise the same cost when our
    attitude priors weigh nothing and COLMAP's position covariance is ours / sigma^2: least
    squares to 1e-6 m, Huber (k = 3) with 4 % gross errors to our stop tolerance, COLMAP's
    cost no higher than ours."""
    from benchmarks.peers.at_peers import largest_difference, our_cost
    from benchmarks.peers.colmap_ba import positions_only, solve
    from estimators.at.problem import ATConfig

    clean = positions_only(_two_strip_block(rng))
    ls = ATConfig(sigma_image_px=0.5, robust="none", reject_k=0.0, estimate_image_sigma=False, max_rounds=1,
                  tol_position_m=1e-7, tol_angle_rad=1e-10)  # fmt: skip
    ours, obs, sol = _peer_at_our_cost(solve, clean, ls)
    d = largest_difference(sol, ours.eo, ours.X_w, ours.point_used)
    assert d["eo_position_m"] < 1e-6 and np.radians(d["eo_angle_deg"]) < 1e-8 and d["ground_m"] < 1e-5, d
    assert sol["termination"] == "CONVERGENCE"

    dirty = positions_only(_two_strip_block(rng, outliers=0.04))
    hub = ATConfig(sigma_image_px=0.5, reject_k=0.0, estimate_image_sigma=False, max_rounds=2)  # round 2: Huber
    ours, obs, sol = _peer_at_our_cost(solve, dirty, hub)
    assert ours.rounds == 2
    d = largest_difference(sol, ours.eo, ours.X_w, ours.point_used)
    # our IRLS stops when the EO corrections fall below 1 mm and 1e-5 rad
    assert d["eo_position_m"] < 2e-3 and np.radians(d["eo_angle_deg"]) < 2e-5, d
    assert sol["error"] <= our_cost(dirty, obs, ours.eo, ours.X_w, 0.5, hub.huber_k) * (1 + 1e-9)
    # and the cost is ours: at our solution without Huber it is half our least-squares vTPv
    assert our_cost(dirty, obs, ours.eo, ours.X_w, 0.5, None) > sol["error"]


def test_peer_colmap_ba_on_the_tiny_dataset(matched_tiny, tmp_path):
    """On a single strip COLMAP (no attitude prior) has nothing to hold the roll about the strip
    axis: the report says so, and that our AT without attitudes is singular there."""

    from benchmarks.peers.colmap_ba import run_colmap_ba

    root = tmp_path / "ds"
    copy_without_feature_cache(matched_tiny[0], root)
    s = run_colmap_ba(root)
    assert s["peer"]["observations"] > 0 and s["peer"]["solve_s"] > 0
    assert set(s["peer"]["eo"]) >= {"X", "Y", "Z", "omega", "phi", "kappa"}
    assert s["same_cost"] is None and "singular" in s["ours_positions_only"]["failed"]
    assert s["same_cost_defaults"] is None and s["ours_same_problem"] is None
    text = (root / "peers" / "colmap-ba" / "report.md").read_text()
    assert "no attitude prior" in text.lower() and "no same-cost comparison" in text.lower()
    assert (
        json.loads((root / "peers" / "colmap-ba" / "summary.json").read_text())["format"] == "uavbench-peer-colmap-ba"
    )
    # the table of every peer run on the dataset: ours and COLMAP's run (no same-cost row here)
    from benchmarks.peers.table import write_table

    t = write_table(root)
    assert [r["solver"] for r in t["at"]] == ["ours", "COLMAP bundle adjuster, a-priori sigma"] and not t["navigation"]
    assert t["at"][1]["eo_rmse"]["X"] == s["peer"]["eo"]["X"]["rmse"]
    assert "| ours |" in (root / "peers" / "report.md").read_text()


def test_theia_projects_our_eo_as_our_collinearity_does(rng):
    """pytheia's camera at the pose the peer hands it (OPK -> world-to-camera rotation, the
    centre) projects ground points where our collinearity equation does."""
    import pytheia as pt

    from estimators.at.collinearity import project

    c, pix = 0.017, 3.45e-6
    r = pt.sfm.Reconstruction()
    cam = r.MutableView(r.AddView("a", 0.0)).MutableCamera()
    cam.SetImageSize(2456, 2058)
    cam.SetFocalLength(c / pix)
    cam.SetPrincipalPoint(1228.0, 1029.0)
    for e in np.array([[10.0, -20.0, 210.0, 0.03, -0.02, 1.2], [60.0, 5.0, 190.0, -0.04, 0.05, -2.9]]):
        X = np.column_stack([rng.uniform(-60, 60, (20, 2)) + e[:2], rng.uniform(-5, 5, 20)])
        xy = project(np.tile(e, (20, 1)), X, c)
        cam.SetPosition(e[:3])
        cam.SetOrientationFromRotationMatrix(C_wc_from_opk(e[None, 3:])[0].T)
        uv = np.array([cam.ProjectPoint(np.append(x, 1.0))[1] for x in X])
        np.testing.assert_allclose(uv, np.column_stack([xy[:, 0], -xy[:, 1]]) / pix + [1228.0, 1029.0], atol=1e-6)


def test_theia_orientation_prior_is_our_attitude_prior_to_first_order(rng):
    """The square-root information handed to Theia maps its rotation-vector error to our
    whitened omega-phi-kappa residual (checked against the exact OPK difference)."""
    from benchmarks.peers.at_peers import wrap
    from benchmarks.peers.theia_at import opk_by_rotation_vector
    from scenegen.geometry.axes import opk_from_C_wc
    from scenegen.geometry.rotations import rotvec_exp

    opk0 = np.array([0.02, -0.03, 2.5])
    R0 = C_wc_from_opk(opk0[None])[0].T
    J = opk_by_rotation_vector(R0)
    for _ in range(5):
        theta = rng.normal(0, 1e-4, 3)
        exact = wrap(opk_from_C_wc((rotvec_exp(theta) @ R0).T[None])[0] - opk0)
        # first order: what is left is of the order of the angle squared
        np.testing.assert_allclose(J @ theta, exact, atol=np.dot(theta, theta))
        assert np.abs(J @ theta - exact).max() < 1e-3 * np.abs(exact).max()


def test_theia_at_reaches_the_optimum_of_our_cost(rng):
    """Theia (positions and attitudes as priors) and our AT minimise the same cost: least
    squares to 1e-4 m (measured 8e-6 m: Theia's rotation-vector prior equals ours to first
    order), Huber with 4 % gross errors to our stop tolerance at no higher cost."""
    from benchmarks.peers.at_peers import largest_difference, our_cost
    from benchmarks.peers.theia_at import solve
    from estimators.at.problem import ATConfig

    clean = _two_strip_block(rng)
    ls = ATConfig(sigma_image_px=0.5, robust="none", reject_k=0.0, estimate_image_sigma=False, max_rounds=1,
                  tol_position_m=1e-7, tol_angle_rad=1e-10)  # fmt: skip
    ours, obs, sol = _peer_at_our_cost(solve, clean, ls)
    d = largest_difference(sol, ours.eo, ours.X_w, ours.point_used)
    assert d["eo_position_m"] < 1e-4 and d["eo_angle_deg"] < 1e-4 and d["ground_m"] < 1e-3, d
    assert sol["success"]
    assert sol["error"] == pytest.approx(our_cost(clean, obs, ours.eo, ours.X_w, 0.5, None), rel=1e-8)
    # Theia's own cost is ours times sigma^2 (pixels of unit weight)
    assert sol["theia_final_cost"] == pytest.approx(sol["error"] * 0.25, rel=1e-6)

    dirty = _two_strip_block(rng, outliers=0.04)
    hub = ATConfig(sigma_image_px=0.5, reject_k=0.0, estimate_image_sigma=False, max_rounds=2)
    ours, obs, sol = _peer_at_our_cost(solve, dirty, hub)
    d = largest_difference(sol, ours.eo, ours.X_w, ours.point_used)
    assert d["eo_position_m"] < 2e-3 and np.radians(d["eo_angle_deg"]) < 2e-5, d
    assert sol["error"] <= our_cost(dirty, obs, ours.eo, ours.X_w, 0.5, hub.huber_k) * (1 + 1e-8)


def test_peer_theia_at_on_the_tiny_dataset(matched_tiny, tmp_path):

    from benchmarks.peers.theia_at import run_theia_at

    root = tmp_path / "ds"
    copy_without_feature_cache(matched_tiny[0], root)
    from estimators.at.problem import ATConfig

    s = run_theia_at(root, ATConfig(thin_per_cell=3))  # fewer tracks per cell: the test's time
    # the attitude priors (2 deg here) hold the single strip, loosely: Theia finds no lower cost
    # than ours but by the little our stop criterion leaves in its flat roll valley (measured
    # 3e-6), where the positions move by a centimetre at no cost (measured 11 mm)
    same = s["same_cost"]
    assert same["error_at_ours"] * (1 - 1e-5) <= same["error"] <= same["error_at_ours"] * (1 + 1e-6)
    assert same["largest_difference_to_ours"]["eo_position_m"] < 0.05
    assert max(s["peer"]["eo"][k]["rmse"] for k in ("X", "Y", "Z")) < 5.0
    assert "same cost as our last round" in (root / "peers" / "theia-at" / "report.md").read_text().lower()
    # our solver alone on the same problem lands as near Theia's optimum as our AT does (the same
    # flat roll valley: centimetres in position); Theia with its defaults is placed against it too
    # (measured: it stops 0.57 m short in that valley)
    assert s["ours_same_problem"]["largest_difference_to_optimum"]["eo_position_m"] < 0.05
    assert np.isfinite(s["same_cost_defaults"]["largest_difference_to_optimum"]["eo_position_m"])
    assert "Theia with its default settings" in (root / "peers" / "theia-at" / "report.md").read_text()
    from benchmarks.peers.table import write_table

    rows = {r["solver"]: r for r in write_table(root)["at"]}
    assert rows["ours, TheiaSfM's same-cost problem"]["solve_s"] == s["ours_same_problem"]["solve_s"]
    assert "TheiaSfM, the same, its default settings" in rows


def test_pyins_conventions_are_ours(rng):
    """pyins's roll-pitch-heading matrix is our C_nb (Z-Y-X, NED to FRD), and the attitude
    Jacobian the vision-fix measurement uses maps pyins's own attitude correction to the
    change of its Euler angles (checked through pyins's correct_pva, not the formula)."""
    import pandas as pd
    from pyins import error_model, transform, util

    from scenegen.geometry.rotations import C_nb_from_rpy

    em = error_model.InsErrorModel()
    for _ in range(4):
        rpy = np.radians([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-180, 180)])
        np.testing.assert_allclose(transform.mat_from_rph(np.degrees(rpy)), C_nb_from_rpy(rpy), atol=1e-12)
        pva = pd.Series(np.r_[45.0, 7.0, 300.0, rng.normal(0, 10, 3), np.degrees(rpy)],
                        index=util.LLA_COLS + util.VEL_COLS + util.RPH_COLS)  # fmt: skip
        x = np.zeros(em.n_states)
        x[em.PHI] = rng.normal(0, 1e-4, 3)
        x[em.DR] = rng.normal(0, 0.5, 3)
        true = em.correct_pva(pva, x)  # pva is wrong by x: correcting it gives the truth
        dz = util.to_180_range(pva[util.RPH_COLS].to_numpy() - true[util.RPH_COLS].to_numpy())
        # first order (phi ~ 1e-4 rad = 0.006 deg; the rest is of the order of phi squared)
        np.testing.assert_allclose(dz, error_model._phi_to_delta_rph(pva[util.RPH_COLS].to_numpy()) @ x[em.PHI],
                                   atol=1e-5)  # fmt: skip
        dr = transform.compute_lla_difference(pva[util.LLA_COLS], true[util.LLA_COLS])
        np.testing.assert_allclose(dr, em.position_error_jacobian(pva) @ x, atol=1e-6)


def test_peer_pyins_on_the_tiny_flight(tiny_nav_dataset, tmp_path):
    """pyins's mechanisation of our IMU follows ours (INS only, to a centimetre over the
    flight), and its filter with our fixes lands where ours does."""
    import shutil

    from benchmarks.peers.pyins_nav import run_pyins

    root = tmp_path / "ds"
    shutil.copytree(tiny_nav_dataset[0].root, root)
    s = run_pyins(root, time_step_s=0.5)  # a coarser covariance step than ours: the test's time
    g = s["ins_only_difference_max"]
    assert g["horizontal_m"] < 0.01 and g["down_m"] < 0.01 and g["attitude_deg"] < 1e-3, g
    r = s["rows"]
    assert s["fixes"] > 10
    assert r["ours_ins_only"]["position_rmse_m"] > 10 * r["ours_with_dop"]["position_rmse_m"]
    assert r["pyins_with_our_fixes"]["position_rmse_m"] < 1.5 * r["ours_with_dop"]["position_rmse_m"] + 0.05
    assert (root / "peers" / "pyins" / "report.md").is_file()
    from benchmarks.peers.table import write_table

    nav = write_table(root)["navigation"]
    assert [x["solver"] for x in nav] == ["ours, with DOP", "ours, INS only", "pyins (our fixes)", "pyins INS only"]


def test_gtsam_nav_carries_the_fix_covariance_into_gtsams_tangent_space(rng):
    """GTSAM's own Euler angles (Rot3.Ypr) give our C_nb, and the Jacobian the peer uses maps a
    change of roll, pitch, yaw to GTSAM's own local coordinates of the rotation."""
    import gtsam

    from benchmarks.peers.gtsam_nav import body_rotation_by_rpy
    from scenegen.geometry.rotations import C_nb_from_rpy

    for _ in range(4):
        rpy = np.radians([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-180, 180)])
        R = gtsam.Rot3.Ypr(rpy[2], rpy[1], rpy[0])
        np.testing.assert_allclose(R.matrix(), C_nb_from_rpy(rpy), atol=1e-12)
        d = rng.normal(0, 1e-5, 3)
        local = R.localCoordinates(gtsam.Rot3.Ypr(*(rpy + d)[::-1]))
        np.testing.assert_allclose(body_rotation_by_rpy(rpy) @ d, local, atol=1e-9)


def test_peer_gtsam_nav_on_the_tiny_flight(tiny_nav_dataset, tmp_path):
    """GTSAM's causal iSAM2 on our IMU and fixes lands near our filter; its smoother, with the
    future fixes too, does better; its flat-frame INS stays within a metre of ours over the
    flight (what the flat frame costs)."""
    import shutil

    from benchmarks.peers.gtsam_nav import run_gtsam_nav

    root = tmp_path / "ds"
    shutil.copytree(tiny_nav_dataset[0].root, root)
    s = run_gtsam_nav(root)
    r = s["rows"]
    ours = r["ours_with_dop"]["position_rmse_m"]
    assert s["fixes"] > 10
    assert r["gtsam_causal"]["position_rmse_m"] < 1.5 * ours + 0.05
    assert r["gtsam_smoother"]["position_rmse_m"] < r["gtsam_causal"]["position_rmse_m"]
    g = s["ins_only_difference_max"]
    assert max(g["north_m"], g["east_m"], g["down_m"]) < 1.0 and g["attitude_deg"] < 0.01, g
    assert r["ours_ins_only"]["position_rmse_m"] > 10 * ours
    assert "not a filter" in (root / "peers" / "gtsam-nav" / "report.md").read_text()


@pytest.mark.parametrize(
    "module, loader, package, extra",
    [
        ("benchmarks.peers.colmap_run", "_pycolmap", "pycolmap", "colmap"),
        ("benchmarks.peers.colmap_ba", "_pycolmap", "pycolmap", "colmap"),
        ("benchmarks.peers.gtsam_at", "_gtsam", "gtsam", "gtsam"),
        ("benchmarks.peers.gtsam_nav", "_gtsam", "gtsam", "gtsam"),
        ("benchmarks.peers.theia_at", "_theia", "pytheia", "theia"),
        ("benchmarks.peers.pyins_nav", "_pyins", "pyins", "pyins"),
        ("benchmarks.peers.evo_score", "_evo", "evo", "evo"),
    ],
)
def test_a_missing_peer_package_is_one_line_naming_its_extra(monkeypatch, module, loader, package, extra):
    import importlib
    import sys

    from scenegen.errors import UavBenchError

    for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, package, None)  # import raises ImportError
    with pytest.raises(UavBenchError) as e:
        getattr(importlib.import_module(module), loader)()
    msg = str(e.value)
    assert "\n" not in msg and f"uavbench[{extra}]" in msg, msg


def test_a_colmap_point_whose_truth_most_of_its_observations_miss_is_not_scored(matched_tiny, tmp_path):
    """The AT's scoring rule on a peer's own points: move every observation of one point but its
    first by 10 px and the point has no true position any more; the others keep theirs."""
    from benchmarks.peers.score import true_points

    d = ds.Dataset(matched_tiny[0], verify=False)
    _model_with_points(d, tmp_path / "txt")
    m = read_model(tmp_path / "txt")
    before = true_points(d, m)
    assert np.isfinite(before[:, 0]).all()
    p = next(i for i, t in enumerate(m.tracks) if len(t) >= 3)
    row = {int(i): k for k, i in enumerate(m.image_ids)}
    for img_id, k2 in m.tracks[p][1:]:
        m.xy_px[row[int(img_id)]][k2] += 10.0
    after = true_points(d, m)
    assert np.isnan(after[p]).all()
    keep = np.arange(len(after)) != p
    np.testing.assert_array_equal(after[keep], before[keep])


def test_peer_colmap_from_the_images_alone(matched_tiny, tmp_path):
    """COLMAP given only the image folder: its camera's focal length and its WGS-84 priors come
    from the EXIF; the model is put in w by COLMAP's own aligner onto those priors."""
    from benchmarks.peers.colmap_images import run_colmap_images
    from benchmarks.peers.colmap_run import ColmapConfig

    root = tmp_path / "ds"
    copy_without_feature_cache(matched_tiny[0], root)
    s = run_colmap_images(root, ColmapConfig(max_num_features=2048, neighbours=10), hold_camera=True)
    r = s["read_from_exif"]
    f_true = ds.Dataset(root).camera().f_px
    assert r["cameras"][0]["params"][0] == pytest.approx(f_true, rel=1e-3)
    assert r["pose_priors"] == s["scores"]["none"]["images_total"] and r["coordinate_systems"] == ["WGS84"]
    assert r["with_covariance"] == 0  # COLMAP reads no GPS accuracy from the EXIF
    a = s["scores"]["none"]
    assert a["images_registered"] >= 0.8 * a["images_total"]
    assert max(a["eo"][k]["rmse"] for k in ("X", "Y", "Z")) < 5.0  # in the GPS datum, a few sigmas
    assert s["cameras_refined"][0]["params"][0] == pytest.approx(f_true, rel=1e-3)  # held
    assert "from the images alone" in (root / "peers" / "colmap-images-held" / "report.md").read_text()
