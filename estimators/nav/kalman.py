"""Pure Kalman-filter primitives (no state kept here)."""

from __future__ import annotations

import numpy as np


def predict(P: np.ndarray, Phi: np.ndarray, Qd: np.ndarray) -> np.ndarray:
    """Covariance time update ``Phi P Phi^T + Q_d`` (the error state itself stays zero with feedback)."""
    P = Phi @ P @ Phi.T + Qd
    return 0.5 * (P + P.T)


def update(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray):
    """Measurement update in Joseph form.

    Returns ``(x, P, innovation, S)``: the updated state and covariance, the innovation
    ``z - H x`` and its covariance ``S = H P H^T + R``.
    """
    nu = z - H @ x
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    x = x + K @ nu
    IKH = np.eye(len(x)) - K @ H
    P = IKH @ P @ IKH.T + K @ R @ K.T
    return x, 0.5 * (P + P.T), nu, S
