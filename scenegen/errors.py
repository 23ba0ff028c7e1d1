"""The project's exception base and the boundary validators."""

from __future__ import annotations

from typing import Any

import numpy as np


class UavBenchError(Exception):
    """A domain failure (bad scenario, corrupt dataset, degenerate geometry).

    The command line prints its message on one line and exits with code 1.
    """


class ScenarioError(UavBenchError, ValueError):
    """A scenario file or override that does not validate."""


class DatasetError(UavBenchError):
    """A dataset folder that is missing, incomplete or corrupt."""


class RenderError(UavBenchError):
    """Off-screen rendering is unavailable or failed."""


def check_shape(name: str, array: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``array`` as float64, raising ``ValueError`` unless its shape fits.

    ``None`` in ``shape`` accepts any length on that axis.
    """
    a = np.asarray(array, dtype=float)
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values, got NaN or inf")
    return a


def check_positive(name: str, value: float) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name}: expected a positive number, got {value!r}")
    return v
