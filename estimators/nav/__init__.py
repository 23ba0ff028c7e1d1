"""INS/vision integrated navigation (paper B).

Modules, one concept each:

- :mod:`.strapdown` — NED strapdown mechanisation at the IMU rate (WGS-84 gravity, Earth
  rate, transport rate; attitude by rotation-vector exponentials with coning correction).
- :mod:`.errormodel` — the 15-state error model: F (eqs. 16-18), its noise, discretisation.
- :mod:`.vision` — landmark resection (eq. 1), the observation matrix H (eqs. 7-11) and
  DOP, PDOP, ADOP (eqs. 12-15).
- :mod:`.kalman` — pure Kalman primitives.
- :mod:`.filter` — INS-only and INS/vision (error-state filter with feedback, eqs. 19-22).
- :mod:`.inputs` — IMU, initialisation and landmark detections from a dataset.

Error states (named slices in :mod:`.errormodel`): ``dr`` position error in NED (m):
``(dlat (R_M + h), dlon (R_N + h) cos lat, -dh)``; ``dv`` velocity error in NED (m/s);
``psi`` attitude error (rad), defined by ``C_nb_ins = (I - [psi x]) C_nb_true``;
``ba`` accelerometer bias (m/s^2, body); ``bg`` gyro bias (rad/s, body). Corrections
feed back into the INS and the error state is reset to zero.
"""
