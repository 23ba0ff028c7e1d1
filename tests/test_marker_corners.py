"""benchmarks.studies.marker_corners: a marker's error split into shift, radial and turn, the
corners' own bias across frames, and the tone curve's part in ArUco's corners."""

import json

import cv2
import numpy as np
import pytest

from benchmarks.studies import marker_corners as mc
from scenegen.colour import srgb_from_linear
from scenegen.errors import DatasetError
from scenegen.world.markers import aruco_dictionary

CENTRES = [(300.0, 200.0), (700.0, 450.0), (150.0, 600.0)]
HALF = 20.0  # px


def _square(cx, cy):
    """ArUco order: top-left, top-right, bottom-right, bottom-left (image y down)."""
    return np.array([[cx - HALF, cy - HALF], [cx + HALF, cy - HALF], [cx + HALF, cy + HALF], [cx - HALF, cy + HALF]])


def _write_run(root, err_of_frame, frames=10):
    """A run folder whose markers 0-2 are seen in every frame with ``err_of_frame(k, true)``."""
    (root / "matching").mkdir(parents=True)
    det = ["image,marker,corner,u_px,v_px,x_mm,y_mm"]
    tru = ["image,marker,corner,err_u_px,err_v_px"]
    for k in range(frames):
        for m, (cx, cy) in enumerate(CENTRES):
            true = _square(cx, cy)
            e = err_of_frame(k, true)
            for c in range(4):
                u, v = (float(x) for x in true[c] + e[c])
                det.append(f"{k:06d}.jpg,{m},{c},{u!r},{v!r},0,0")
                tru.append(f"{k:06d}.jpg,{m},{c},{float(e[c, 0])!r},{float(e[c, 1])!r}")
    (root / "matching" / "landmarks.csv").write_text("\n".join(det) + "\n")
    (root / "matching" / "landmarks_truth.csv").write_text("\n".join(tru) + "\n")
    return root


SHIFT = np.array([0.3, -0.1])


def _fixed(k, true):
    """Every frame the same error: a shift (one per marker: SHIFT times 1, 2, 3), a marker
    0.5 px too small at each corner, a turn of 0.2 px at each corner."""
    r = true - true.mean(axis=0)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    t = np.column_stack([-r[:, 1], r[:, 0]])
    m = [tuple(c) for c in CENTRES].index(tuple(true.mean(axis=0)))
    return (m + 1) * SHIFT - 0.5 * r + 0.2 * t


def test_a_fixed_error_is_split_into_its_shift_scale_and_turn_and_stays_with_the_corner(tmp_path):
    s = mc.summary(_write_run(tmp_path / "fixed", _fixed))
    assert s["markers"] == 30
    shift_rms = np.hypot(*SHIFT) * np.sqrt(np.mean(np.square([1, 2, 3])))
    assert s["shift_rms_px"] == pytest.approx(shift_rms, abs=1e-9)
    # the diagonals of a square scaled and turned about its centre meet there: the centre errs by the shift
    assert s["centre_error_rms_px"] == pytest.approx(shift_rms, abs=1e-9)
    for lag, (n, ru, rv) in s["centre_lag"].items():
        assert n == 3 * (10 - lag) and ru == pytest.approx(1.0) and rv == pytest.approx(1.0)
    assert s["radial_mean_px"] == pytest.approx(-0.5, abs=1e-9)
    assert s["turn_rms_px"] == pytest.approx(0.2, abs=1e-9)
    assert s["corner_bias_rms_px"] == pytest.approx(s["error_rms_px"], abs=1e-9)
    for lag, (n, ru, rv) in s["lag"].items():
        assert n == 4 * 3 * (10 - lag)
        assert ru == pytest.approx(1.0) and rv == pytest.approx(1.0)


def test_an_error_new_in_every_frame_is_no_corner_bias(tmp_path):
    # the same sizes, the sign flipping from frame to frame: the mean over 10 frames is zero
    s = mc.summary(_write_run(tmp_path / "flip", lambda k, true: (-1) ** k * _fixed(k, true)))
    assert s["corner_bias_rms_px"] == pytest.approx(0.0, abs=1e-9)
    assert s["error_rms_px"] > 0.5
    assert s["lag"][1][1] == pytest.approx(-1.0) and s["lag"][5][2] == pytest.approx(-1.0)


def test_a_truth_file_out_of_step_is_named_with_its_line(tmp_path):
    root = _write_run(tmp_path / "r", _fixed)
    p = root / "matching" / "landmarks_truth.csv"
    lines = p.read_text().splitlines()
    lines[3], lines[4] = lines[4], lines[3]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"landmarks_truth.csv:4: not the detection of landmarks.csv's line 4"):
        mc.read_corners(root)
    lines[3], lines[4] = lines[4], lines[3]
    lines[6] = lines[6].rsplit(",", 1)[0] + ",x"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"landmarks_truth.csv:7: column 'err_v_px': 'x' is not a number"):
        mc.read_corners(root)
    assert mc.main([str(tmp_path / "missing")]) == 1


def test_the_stretches_without_a_fix_and_the_error_inside_and_outside(tmp_path):
    t = np.round(np.arange(0, 10.0, 0.1), 1)
    gap = (t >= 3.0) & (t <= 5.5)  # 2.5 s: listed
    short = (t >= 7.0) & (t <= 7.5)  # 0.5 s: not
    err = np.where(gap, 1.0, 0.1)
    err[(t >= 4.0) & (t < 4.1)] = 2.0  # the largest, inside
    (tmp_path / "nav").mkdir()
    sig = "sigma_N_m,sigma_E_m,sigma_D_m,sigma_psiN_deg,sigma_psiE_deg,sigma_psiD_deg"
    rows = [f"t_s,updated,err_N_m,err_E_m,err_D_m,err_roll_deg,err_pitch_deg,err_yaw_deg,{sig}"]
    rows += [f"{a},{int(not (g or s))},0,{e},0,0.2,0,0,1,0.5,1,0.1,1,1" for a, g, s, e in zip(t, gap, short, err)]
    (tmp_path / "nav" / "with_dop_epochs.csv").write_text("\n".join(rows) + "\n")
    stretches, rms_in, rms_out = mc.no_fix_stretches(tmp_path)
    assert stretches == [(3.0, 5.5, 2.0)]
    assert rms_in == pytest.approx(np.sqrt((25 * 1.0 + 4.0) / 26))
    assert rms_out == pytest.approx(0.1)
    z = mc.normalised_errors(tmp_path)
    assert z["E"] == pytest.approx(np.mean((err / 0.5) ** 2)) and z["roll"] == pytest.approx(4.0)
    assert z["N"] == z["D"] == z["pitch"] == z["yaw"] == 0.0


def test_a_far_point_the_lens_model_folds_into_the_image_is_out_of_view():
    from scenegen.geometry.camera import camera_from_dict, project_c

    model = {"name": "paper-b-vision", "width_px": 4000, "height_px": 3000, "cx_px": 1999.5, "cy_px": 1499.5}
    lens = {"focal_m": 0.025, "pixel_pitch_m": 8e-6, "k1": -0.0156, "k2": 0.0, "p1": 0.0, "p2": 0.0}
    cam = camera_from_dict({**model, **lens})
    X = np.array([[-84.4, -873.0, 110.3], [0.0, 0.0, 300.0], [150.0, 110.0, 300.0], [-1.0, 0.0, -300.0]])
    uv = project_c(cam, X)
    assert 0 < uv[0, 0] < 4000 and 0 < uv[0, 1] < 3000  # 7.9 times the height off axis, drawn inside
    assert mc.in_field_of_view(cam, X).tolist() == [False, True, True, False]


def test_coverage_counts_every_view_of_a_marker_and_names_one_never_found(tiny_nav_dataset, tmp_path):
    import shutil

    d, _ = tiny_nav_dataset
    views, found = mc.coverage(d.root)
    assert sum(views.values()) > 20
    assert all(found[m] == v for m, v in views.items())  # the clean look finds every marker wholly in view
    # the same dataset with one marker's detections taken out of landmarks.csv
    root = tmp_path / "ds"
    shutil.copytree(d.root, root)
    gone = max(views, key=views.get)
    p = root / "matching" / "landmarks.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join([lines[0]] + [x for x in lines[1:] if x.split(",")[1] != str(gone)]) + "\n")
    views2, found2 = mc.coverage(root)
    assert views2 == views and found2[gone] == 0
    assert all(found2[m] == found[m] for m in views if m != gone)


def test_aruco_corners_of_an_edge_blurred_in_linear_light_shrink_less_once_decoded(tmp_path):
    """An independent image: a 4x4 marker of 120 px in a white quiet zone over darker ground,
    blurred by 1 px in linear light and sRGB-encoded. On the encoded edge the detector's corners
    lie inside the marker (its mid-grey is a linear value near the dark side); decoded to linear
    light they lie much nearer the edge."""
    lin = np.full((400, 400), 0.2, np.float32)
    lin[100:300, 100:300] = 0.9
    code = cv2.aruco.generateImageMarker(aruco_dictionary("DICT_4X4_250"), 7, 120)
    lin[140:260, 140:260] = np.where(code > 0, 0.9, 0.03)
    img = srgb_from_linear(cv2.GaussianBlur(lin, (0, 0), 1.0))
    root = tmp_path / "run"
    (root / "images").mkdir(parents=True)
    (root / "markers").mkdir()
    cv2.imwrite(str(root / "images" / "000000.png"), img)
    (root / "markers" / "survey.json").write_text(json.dumps({"dictionary": "DICT_4X4_250"}))
    true = np.array([[139.5, 139.5], [259.5, 139.5], [259.5, 259.5], [139.5, 259.5]])  # pixel centres at integers
    (root / "matching").mkdir()
    (root / "matching" / "landmarks.csv").write_text(
        "image,marker,corner,u_px,v_px,x_mm,y_mm\n"
        + "".join(f"000000.png,7,{c},{u},{v},0,0\n" for c, (u, v) in enumerate(true))
    )
    (root / "matching" / "landmarks_truth.csv").write_text(
        "image,marker,corner,err_u_px,err_v_px\n" + "".join(f"000000.png,7,{c},0.0,0.0\n" for c in range(4))
    )
    got = mc.redetect(root, 1)
    n, stored, _ = got["as stored"]
    n_lin, linear, _ = got["linearised"]
    assert n == n_lin == 1
    assert stored < -0.6  # 0.86 px inside
    assert -0.35 < linear < 0  # 0.25 px: what is left is the corner refinement's own
    assert abs(linear) < abs(stored) / 2
