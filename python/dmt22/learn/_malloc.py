"""Freed tensor memory handed back to the system at once (glibc), so training's peak is its own.

glibc serves an allocation below its mmap threshold from the heap and keeps it there once
freed; the threshold rises to the largest block freed so far (up to 32 MiB), so the chunks of
frames of an LRCN-TBR training step (docs/design.md, Classifiers, training, evaluation) would
stay resident beside the batch's big tensors. Fixing the threshold at 1 MiB maps every larger
block on its own and unmaps it when freed. Other C libraries are left as they are.
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: glibc's mallopt parameter number for the mmap threshold (malloc.h, M_MMAP_THRESHOLD).
_M_MMAP_THRESHOLD = -3

#: Blocks of at least this many bytes are mapped on their own and unmapped when freed.
MMAP_THRESHOLD = 1 << 20


def release_freed_blocks() -> bool:
    """Fix glibc's mmap threshold at :data:`MMAP_THRESHOLD`; False where there is no glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):  # not glibc: no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
