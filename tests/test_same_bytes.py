"""benchmarks.studies.same_bytes: the check behind "the same bytes" claims."""

from __future__ import annotations

import json

import numpy as np

from benchmarks.studies import same_bytes
from scenegen.io import storage
from scenegen.survey.embed import with_metadata


def test_metadata_only_images_pixel_edits_and_metrics_are_told_apart(tmp_path):
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (16, 24, 3), dtype=np.uint8)
    old, new = tmp_path / "old", tmp_path / "new"
    for root in (old, new):
        (root / "images").mkdir(parents=True)
        (root / "eo.csv").write_text("image,X\na,1\n")
    png = storage.encode(img, "png")
    (old / "images" / "a.png").write_bytes(png)
    (new / "images" / "a.png").write_bytes(with_metadata(png, b"Exif\0\0MM\0*\0\0\0\x08\0\0", b"<x/>"))
    edited = img.copy()
    edited[3, 4, 1] ^= 1
    (old / "images" / "b.png").write_bytes(png)
    (new / "images" / "b.png").write_bytes(storage.encode(edited, "png"))
    (new / "extra.txt").write_text("x")
    for root, v in ((old, 1.0), (new, 1.5)):
        m = {"at.x": {"value": v, "unit": "m"}, "at.y": {"value": 2.0, "unit": "m"}}
        (root / "report.json").write_text(json.dumps({"metrics": m}))
    got = same_bytes.compare(old, new)
    assert got["identical"] == ["eo.csv"]
    assert got["pixels"] == ["images/a.png"]
    assert got["changed"] == ["images/b.png", "report.json"]
    assert got["only_new"] == ["extra.txt"] and got["only_old"] == []
    assert same_bytes.metrics_differing(old, new) == (2, ["at.x"])
    assert same_bytes.main([str(old), str(new)]) == 1
