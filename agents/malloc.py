"""Opt-in glibc ``malloc`` tuning for training processes (call it from an entry point).

A DrQ update at batch 216 allocates and frees activations of ~100 MB each, several times per
update. glibc serves blocks that large with ``mmap`` and returns them with ``munmap`` on free, so
every update page-faults all of that memory in again, zero-filled by the kernel. Measured on a
2-core CPU, a script timing 6 EF and 6 SB3 updates at batch 216 took 3.6 M minor page faults and
spent 5.8 s of its 30.5 s in the kernel; raising the mmap and trim thresholds, which keeps freed
blocks in the heap for reuse, cut that to 0.4 M faults and 0.9 s, and the EF update went from
2.49 s to 1.82 s (1.37x).

This changes the whole process's allocator, so library code never calls it on import; the
``agents.train`` and benchmark command lines do, and so can a user's own training script. The
cost is that the process keeps its peak heap instead of handing freed memory back to the OS.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["tune_malloc"]

# mallopt() parameter numbers, from glibc's <malloc.h>.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_malloc(mmap_threshold_bytes: int = 1 << 30, trim_threshold_bytes: int = 1 << 30) -> bool:
    """Keep freed large blocks in the heap; ``True`` if glibc accepted both settings.

    Args:
        mmap_threshold_bytes: blocks at least this large still get their own ``mmap``.
        trim_threshold_bytes: free memory at the heap top above this is returned to the OS.

    Returns ``False`` (and changes nothing) where the C library is not glibc, e.g. on macOS.
    """
    for name, value in (
        ("mmap_threshold_bytes", mmap_threshold_bytes),
        ("trim_threshold_bytes", trim_threshold_bytes),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 < value < 1 << 62:
            raise ValueError(f"{name} must be an int in [1, 2**62), got {value!r}")
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt takes an int: clamp to its range (2 GiB - 1 is plenty for both).
    limit = (1 << 31) - 1
    ok = mallopt(_M_MMAP_THRESHOLD, min(mmap_threshold_bytes, limit))
    ok &= mallopt(_M_TRIM_THRESHOLD, min(trim_threshold_bytes, limit))
    return bool(ok)
