"""The source papers' published numbers (../shared/SPEC.md, typos corrected), for side-by-side tables."""

from __future__ import annotations

#: Paper A, Tables 4 and 6-9: RMSE before (GPS/IMU, direct georeferencing) and after AT.
#: EO in m and deg, ground points (GP) in m.
PAPER_A = {
    "paper-a-200m-1x800": {
        "table": 6,
        "before": {"X": 2.222, "Y": 2.177, "Z": 2.284, "omega": 1.792, "phi": 1.917, "kappa": 2.104,
                   "GP_X": 4.736, "GP_Y": 5.583, "GP_Z": 35.577},
        "after": {"X": 0.431, "Y": 0.510, "Z": 0.308, "omega": 0.207, "phi": 0.193, "kappa": 0.072,
                  "GP_X": 0.565, "GP_Y": 0.492, "GP_Z": 0.647},
        "images": 144, "ground_points": 160, "image_points": 2505, "iterations": 11,
    },
    "paper-a-200m-2x500": {
        "table": 7,
        "before": {"X": 2.405, "Y": 2.192, "Z": 2.219, "omega": 1.920, "phi": 1.714, "kappa": 2.123,
                   "GP_X": 6.000, "GP_Y": 3.867, "GP_Z": 38.288},
        "after": {"X": 0.544, "Y": 0.542, "Z": 0.445, "omega": 0.217, "phi": 0.246, "kappa": 0.040,
                  "GP_X": 0.493, "GP_Y": 0.420, "GP_Z": 0.553},
        "images": 168, "ground_points": 140, "image_points": 2713, "iterations": 13,
    },
    "paper-a-400m-1x800": {
        "table": 8,
        "before": {"X": 2.329, "Y": 2.541, "Z": 2.226, "omega": 2.080, "phi": 2.076, "kappa": 2.142,
                   "GP_X": 12.696, "GP_Y": 10.349, "GP_Z": 88.534},
        "after": {"X": 0.982, "Y": 1.006, "Z": 0.230, "omega": 0.149, "phi": 0.146, "kappa": 0.066,
                  "GP_X": 0.227, "GP_Y": 0.307, "GP_Z": 0.594},
        "images": 124, "ground_points": 60, "image_points": 1926, "iterations": 12,
    },
    "paper-a-400m-2x500": {
        "table": 9,
        "before": {"X": 2.313, "Y": 2.332, "Z": 2.401, "omega": 2.201, "phi": 1.966, "kappa": 2.099,
                   "GP_X": 20.642, "GP_Y": 15.087, "GP_Z": 119.846},
        "after": {"X": 0.959, "Y": 0.912, "Z": 0.206, "omega": 0.183, "phi": 0.145, "kappa": 0.064,
                  "GP_X": 0.772, "GP_Y": 1.070, "GP_Z": 1.701},
        "images": 128, "ground_points": 72, "image_points": 2081, "iterations": 12,
    },
}  # fmt: skip

#: Paper B, Table 3: mean and variance of the navigation error (N, E, D in m; roll, pitch, yaw in deg).
PAPER_B = {
    "ins_only": {"mean": [-561.1, 848.1, -1108.3, 0.18, 0.06, -0.54],
                 "variance": [632.4, 578.9, 806.2, 0.66, 0.65, 52.3]},
    "with_dop": {"mean": [0.68, 0.53, 0.63, 0.40, -0.52, -0.02], "variance": [21.81, 18.94, 3.06, 0.44, 0.34, 6.92]},
    "without_dop": {"mean": [0.74, 0.10, 1.22, 0.36, -0.47, 0.12], "variance": [17.38, 29.35, 7.73, 0.70, 0.59, 9.06]},
}  # fmt: skip


def paper_a_key(scenario_name: str, scenario_extends: str | None = None) -> str | None:
    """The paper-A configuration a scenario reproduces, if any."""
    for k in (scenario_name, scenario_extends):
        if k in PAPER_A:
            return k
    return None
