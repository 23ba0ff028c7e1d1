"""benchmarks.studies.marker_corners: a marker's error split into shift, radial and turn, the
corners' own bias across frames, and the tone curve's part in ArUco's corners."""

import json

import cv2
import numpy as np
import pytest

from benchmarks.studies import marker_corners as mc
from scenegen.colour import srgb_from_linear
from scenegen.markers import aruco_dictionary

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
    """Every frame the same error: a shift, a marker 0.5 px too small at each corner, a turn of
    0.2 px at each corner."""
    r = true - true.mean(axis=0)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    t = np.column_stack([-r[:, 1], r[:, 0]])
    return SHIFT - 0.5 * r + 0.2 * t


def test_a_fixed_error_is_split_into_its_shift_scale_and_turn_and_stays_with_the_corner(tmp_path):
    s = mc.summary(_write_run(tmp_path / "fixed", _fixed))
    assert s["markers"] == 30
    assert s["shift_rms_px"] == pytest.approx(np.hypot(*SHIFT), abs=1e-9)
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
    with pytest.raises(ValueError, match=r"landmarks_truth.csv:7: err_v_px: expected a number, got 'x'"):
        mc.read_corners(root)
    assert mc.main([str(tmp_path / "missing")]) == 1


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
