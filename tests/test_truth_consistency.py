"""benchmarks.studies.truth_consistency: a frame's depth truth seen from another frame."""

import shutil

from conftest import remanifest

from benchmarks.studies import truth_consistency as tc
from scenegen.io.dataset import read_depth_exr, write_depth_exr


def test_true_depth_agrees_between_frames_and_a_wrong_depth_does_not(tiny_dataset, tmp_path):
    root = tiny_dataset.root
    n, med, p90 = tc.consistency(root, 0, 2, n=50_000)
    assert n > 30_000  # most of frame 0 is in frame 2 (5 m apart at 60 m)
    assert med < 2.5 and p90 < 8.0  # the images' 1 DN of noise, the interpolation and the blur
    # the same pixels with frame 0's depth 3 % too far (1.8 m at 60 m): points off the ground by
    # up to 0.15 m across the 5 m base, a few pixels off the texture's rows
    far = tmp_path / "far"
    shutil.copytree(root, far)
    p = far / "depth" / "000000.exr"
    write_depth_exr(p, read_depth_exr(p) * 1.03)
    remanifest(far, "depth/000000.exr")  # the copy records the changed file: a dataset of its own
    n_far, med_far, _ = tc.consistency(root, 0, 2, depth_of=far, n=50_000)
    assert n_far > 0.9 * n and med_far > 2.0 * med
    # the raised-pixel filter keeps only the pixels nearer than in the other dataset: none here
    # against the far copy's depth ...
    assert tc.consistency(far, 0, 2, raised_over=root, n=50_000)[0] == 0
    # ... and all of them the other way round
    assert tc.consistency(root, 0, 2, raised_over=far, n=50_000)[0] == n
    assert tc.main([str(root), "--frames", "0,2"]) == 0
