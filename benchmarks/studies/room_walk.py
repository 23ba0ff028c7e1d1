"""The walk of one scenario through the generator's rooms (issue 43's "done when").

    python -m benchmarks.studies.room_walk [SCENARIO] [--frames 0:2]

Renders ``--frames`` of ``SCENARIO`` into a temporary folder, in this process (one worker
thread), and traces every call made from the generator's orchestration, ``scenegen.generate``,
into another module of ``scenegen``. The calls are taken in order. A "visit" to a room (a
sub-package: ``geometry``, ``io``, ``world``, ``flight``, ``camera``, ``run``, ``survey``, or a
top-level module) is a run of consecutive calls into it. Each call site (the orchestration's
function and the function it calls) counts once, at its first call: the loops over the frames
repeat the same calls by design. The script prints the visits per room and the sequence of rooms.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

ORCHESTRATION = "scenegen.generate"


def room_of(module: str) -> str | None:
    """``scenegen.world.water`` -> ``world``; ``scenegen.plan`` -> ``plan``; None outside scenegen."""
    parts = module.split(".")
    if parts[0] != "scenegen" or len(parts) < 2:
        return None
    return parts[1]


def walk(scenario_name: str, frames: str) -> list[str]:
    """The rooms the orchestration calls into, in order (one entry per call site, at its first call)."""
    from scenegen import scenario
    from scenegen.generate import render_dataset

    seq: list[str] = []
    seen: set[tuple[str, str, str]] = set()

    def prof(frame, event, arg):
        if event != "call":
            return
        caller = frame.f_back
        if caller is None or caller.f_globals.get("__name__") != ORCHESTRATION:
            return
        mod = frame.f_globals.get("__name__", "")
        room = room_of(mod)
        site = (caller.f_code.co_name, mod, frame.f_code.co_name)
        if room is not None and mod != ORCHESTRATION and site not in seen:
            seen.add(site)
            seq.append(room)

    s = scenario.load(scenario_name)
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(1) as ex:
        threading.setprofile(prof)
        sys.setprofile(prof)
        try:
            render_dataset(s, os.path.join(tmp, "d"), frames=frames, executor=ex, progress_stream=open(os.devnull, "w"))
        finally:
            sys.setprofile(None)
            threading.setprofile(None)
    return seq


def visits(seq: list[str]) -> tuple[Counter, list[str]]:
    runs = [r for i, r in enumerate(seq) if i == 0 or seq[i - 1] != r]
    return Counter(runs), runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="ci-at")
    ap.add_argument("--frames", default="0:2")
    a = ap.parse_args(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    count, runs = visits(walk(a.scenario, a.frames))
    print(f"{a.scenario}, frames {a.frames}: calls from {ORCHESTRATION} into each room, as visits")
    for room, n in count.most_common():
        print(f"  {room:12s} {n}")
    print("sequence: " + " -> ".join(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
