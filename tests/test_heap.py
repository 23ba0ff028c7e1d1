"""scenegen.run.heap: a freed large array's memory serves the next one without page faults."""

from __future__ import annotations

import subprocess
import sys

import pytest

PROBE = """
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from scenegen.run import heap
    assert heap.keep_freed_memory() and heap.keep_freed_memory()
def touched(nbytes=256 * 2**20):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.ones(nbytes // 8)  # writes every page
    f1 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    del a
    return f1 - f0
first, again = touched(), touched()
print(first, again)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_a_freed_frame_sized_array_is_reused_without_page_faults():
    def faults(mode):
        r = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True)
        return [int(v) for v in r.stdout.split()]

    first, again = faults("default")
    assert first > 0 and again > 0.5 * first  # by default the second array is a fresh mapping
    first, again = faults("keep")
    assert first > 0 and again < 0.05 * first  # kept: the second array takes the first's pages
