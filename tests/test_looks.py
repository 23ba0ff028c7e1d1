"""``python -m benchmarks.looks``: the same ground in each preset, side by side."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import TINY

from benchmarks import looks
from scenegen.io import storage


def _tiny_file(tmp_path):
    lines = [f"extends = {json.dumps(TINY['extends'])}", f"name = {json.dumps(TINY['name'])}"]
    for table in ("flight", "markers"):
        lines.append(f"[{table}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in TINY[table].items()]
    f = tmp_path / "tiny.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


def test_the_clean_look_is_the_rendered_frame_and_the_crops_keep_their_place(tiny_dataset, tmp_path, monkeypatch):
    k = 2
    encoded = []
    real = storage.encode

    def encode(rgb, fmt="png", q=95):
        encoded.append((fmt, q))
        return real(rgb, fmt, q)

    monkeypatch.setattr(storage, "encode", encode)
    clean, survey = looks.render_looks(str(_tiny_file(tmp_path)), k, ["clean", "survey"])
    np.testing.assert_array_equal(clean, tiny_dataset.image(k))  # the frame uavbench render stored
    assert survey.shape == clean.shape and np.mean(np.abs(survey.astype(int) - clean)) > 2.0
    # each crop went through its preset's storage: survey's is what its JPEG 95 file decodes to
    assert encoded == [("png", 95), ("jpeg", 95)]
    box = (37, 21, 120, 90)
    canvas = looks.side_by_side([clean, survey], ["clean", "survey"], box)
    x, y, w, h = box
    assert canvas.shape == (looks.LABEL_PX + h, 2 * w + looks.GAP_PX, 3)
    np.testing.assert_array_equal(canvas[looks.LABEL_PX :, :w], clean[y : y + h, x : x + w])
    np.testing.assert_array_equal(canvas[looks.LABEL_PX :, w + looks.GAP_PX :], survey[y : y + h, x : x + w])
    with pytest.raises(ValueError, match="leaves the"):
        looks.side_by_side([clean], ["clean"], (clean.shape[1] - 10, 0, 20, 20))
    with pytest.raises(ValueError, match="frames 0-"):
        looks.render_looks(str(_tiny_file(tmp_path)), 10_000, ["clean"])


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "-1,0,10,10", "0,0,0,5"])
def test_a_bad_crop_is_refused_naming_the_option(text):
    with pytest.raises(ValueError, match="--crop"):
        looks.crop_box(text)
