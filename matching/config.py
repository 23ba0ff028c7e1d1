"""The matching stage's configuration (one frozen record, every field with its unit)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

DETECTORS = ("sift", "orb", "akaze")


@dataclass(frozen=True)
class MatchConfig:
    detector: str = "sift"  # sift | orb | akaze
    max_features: int = 4000  # features kept per image after grid bucketing
    grid: int = 8  # bucketing grid: grid x grid cells, max_features / grid^2 strongest per cell
    ground_height_m: float = 0.0  # plane the footprints are predicted on (m, frame w)
    min_overlap: float = 0.08  # pair if the predicted footprints overlap by this fraction of the smaller
    neighbours: int = 8  # pairs kept per image within its strip (largest overlap first)
    cross_neighbours: int = 6  # pairs kept per image with other strips
    ratio: float = 0.8  # Lowe's ratio test
    ransac_px: float = 1.0  # RANSAC threshold on the essential matrix (px)
    min_inliers: int = 15  # a pair needs this many verified matches
    depth_band: float = 2.0  # keep matches within this factor of the pair's median triangulated depth (0: off)
    min_track: int = 2  # observations per track
    cap_per_image: int = 0  # 0: no cap; else at most this many observations per image, evenly spread
    cap_grid: int = 5  # the cap's spreading grid (cap_grid x cap_grid cells)
    outlier_px: float = 3.0  # a true error above this is a true outlier (px)

    def __post_init__(self):
        if self.detector not in DETECTORS:
            raise ValueError(f"detector: expected one of {', '.join(DETECTORS)}, got {self.detector!r}")
        for name in ("max_features", "grid", "neighbours", "min_inliers", "min_track", "cap_grid"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected a positive integer, got {getattr(self, name)!r}")
        if self.cap_per_image < 0:
            raise ValueError(f"cap_per_image: expected 0 (no cap) or a positive integer, got {self.cap_per_image}")
        if self.min_track < 2:
            raise ValueError(f"min_track: expected at least 2, got {self.min_track}")
        if not 0 < self.ratio < 1:
            raise ValueError(f"ratio: expected a value in (0, 1), got {self.ratio}")
        if not 0 <= self.min_overlap < 1:
            raise ValueError(f"min_overlap: expected a value in [0, 1), got {self.min_overlap}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def feature_key(self) -> dict:
        """The fields the cached features depend on."""
        return {"detector": self.detector, "max_features": self.max_features, "grid": self.grid}
