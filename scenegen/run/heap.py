"""A render worker keeps the memory of one frame's arrays for the next frame.

A full-size frame allocates and frees a few GB of arrays: the pinhole view, its depth, the
crops' relief, the smear's displacement fields, the linear image, the photons, the noise. Each
is larger than glibc's largest threshold for mapping a block on its own (32 MB on 64-bit), so by
default each is a fresh ``mmap`` that the kernel faults in and zeroes page by page, and a
``munmap`` when it is freed. On this machine that was 2.5-4.6 s of system time in a 12 MP
survey frame of 9-11 s (docs/throughput.md, "Memory the frames reuse").

:func:`keep_freed_memory` sets ``M_MMAP_MAX`` to 0 (every block from the heap) and
``M_TRIM_THRESHOLD`` to its largest value (the heap is not handed back to the kernel), so a
frame's freed arrays are reused by the next one without page faults. The process's resident
memory then stays at its high-water mark, which a render worker reaches on its first frames
anyway. Only the allocator changes: every array holds what it held, so a frame's bytes are
the same. Elsewhere than on glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc's malloc.h
M_MMAP_MAX = -4
_INT_MAX = 2**31 - 1

_done: bool | None = None


def keep_freed_memory() -> bool:
    """Make this process's malloc reuse freed blocks instead of returning them to the kernel
    (module docstring); True when the C library took the setting. Idempotent."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _done = mallopt(M_MMAP_MAX, 0) == 1 and mallopt(M_TRIM_THRESHOLD, _INT_MAX) == 1
    return _done
