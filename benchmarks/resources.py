"""Peak memory of a stage: this process and every process it started (Linux ``/proc``)."""

from __future__ import annotations

import os
import threading
from pathlib import Path


def _tree_rss_bytes(root_pid: int) -> int:
    """Resident memory of ``root_pid`` and its descendants (bytes); 0 where /proc is missing."""
    parent, rss = {}, {}
    page = os.sysconf("SC_PAGE_SIZE")
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
            statm = (p / "statm").read_text().split()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        parent[int(p.name)] = int(fields[1])
        rss[int(p.name)] = int(statm[1]) * page
    total, stack = 0, [root_pid]
    children: dict[int, list[int]] = {}
    for pid, pp in parent.items():
        children.setdefault(pp, []).append(pid)
    while stack:
        pid = stack.pop()
        total += rss.get(pid, 0)
        stack.extend(children.get(pid, []))
    return total


class PeakMemory:
    """``with PeakMemory() as m: ...`` then ``m.peak_mb``: the largest sum of resident memory
    of this process and its children, sampled every ``interval_s`` (local workers only; a
    Dask cluster's workers are not children)."""

    def __init__(self, interval_s: float = 0.25):
        self.interval_s = interval_s
        self.peak_bytes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        pid = os.getpid()
        while True:
            self.peak_bytes = max(self.peak_bytes, _tree_rss_bytes(pid))
            if self._stop.wait(self.interval_s):
                return

    def __enter__(self) -> PeakMemory:
        if Path("/proc/self/stat").exists():
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    @property
    def peak_mb(self) -> float:
        return self.peak_bytes / 1e6
