import numpy as np

from scenegen.geometry import earth


def test_normal_gravity_known_values():
    assert np.isclose(earth.normal_gravity(0.0, 0.0), 9.7803253359, atol=1e-9)
    assert np.isclose(earth.normal_gravity(np.pi / 2, 0.0), 9.8321849378, atol=1e-7)
    # free-air gradient about -3.086e-6 s^-2
    d = (earth.normal_gravity(0.7, 100.0) - earth.normal_gravity(0.7, 0.0)) / 100
    assert np.isclose(d, -3.086e-6, rtol=5e-3)


def test_ecef_round_trip_and_known_points():
    assert np.allclose(earth.ecef_from_lla([0, 0, 0]), [earth.A, 0, 0])
    assert np.allclose(earth.ecef_from_lla([np.pi / 2, 0, 0]), [0, 0, earth.B], atol=1e-6)
    rng = np.random.default_rng(0)
    lla = np.column_stack([rng.uniform(-1.4, 1.4, 50), rng.uniform(-3, 3, 50), rng.uniform(-100, 5000, 50)])
    back = earth.lla_from_ecef(earth.ecef_from_lla(lla))
    assert np.allclose(back[:, :2], lla[:, :2], atol=1e-12)
    assert np.allclose(back[:, 2], lla[:, 2], atol=1e-6)


def test_local_frames():
    C = earth.C_en(0.0, 0.0)  # at lat 0, lon 0: north = +z_e, east = +y_e, down = -x_e
    assert np.allclose(C, [[0, 0, -1], [0, 1, 0], [1, 0, 0]])
    a = earth.Anchor(0.6, 2.2, 30.0)
    # the anchor's ENU up is the ellipsoid normal: moving up changes only h
    lla = a.lla_from_w([0, 0, 100.0])
    assert np.allclose(lla, [0.6, 2.2, 130.0], atol=1e-9)
    # 1 km north moves latitude by 1000 / R_N
    rn, _ = earth.radii(0.6)
    assert np.isclose(a.lla_from_w([0, 1000.0, 0])[0] - 0.6, 1000 / rn, rtol=1e-4)
    assert np.allclose(a.w_from_ecef(a.ecef_from_w([[1.0, 2, 3]])), [[1, 2, 3]])
