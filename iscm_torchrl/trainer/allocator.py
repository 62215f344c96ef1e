"""The C allocator's settings for training: freed memory is kept for reuse, not given back.

An update of batch 128 allocates and frees tensors of up to 33 MB (the stacked frames as floats,
the encoder's first activations). glibc's ``malloc`` maps such blocks with ``mmap`` and unmaps them
on ``free``; its dynamic threshold moves blocks up to 32 MiB onto the heap after their first free,
but then trims the heap's free top back to the kernel. Either way the next update faults the pages
in again and the kernel zeroes them: 36,000-42,000 page faults an update, a third of a fine-tuning
update's time on the 2-core machines at one thread (``benchmarks/allocator.py``,
docs/performance.md). :func:`keep_freed_memory` makes ``malloc`` take every block from its heap and
never trim the heap, so once the heap has settled (within the first updates: no page faults after
them in the benchmark) the same pages are reused. This holds for the main thread's arena, where the
trainer at ``threads=1`` allocates; other threads' arenas still map blocks of 64 MiB or more and
unmap heaps that fall free. What is computed does not change (the same kernels on the same values),
only where the memory comes from; a process's heap stays at its peak (about 530 MiB for a study run)."""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["keep_freed_memory"]

# mallopt(3)'s parameters (malloc.h) and the largest threshold it takes (an int, in bytes)
M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
INT_MAX = 2**31 - 1


def keep_freed_memory() -> bool:
    """Where the C library is glibc: no ``mmap`` for large blocks and no heap trimming below 2 GiB
    of free heap, for the rest of this process. Returns whether both settings were made (False where
    the C library has no ``mallopt`` or refuses one; a replacement allocator preloaded with
    ``LD_PRELOAD`` ignores them, and the result is True all the same)."""
    try:  # elsewhere: no C library found by that name (OSError), or one without mallopt (AttributeError)
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt(M_MMAP_MAX, 0) == 1 and mallopt(M_TRIM_THRESHOLD, INT_MAX) == 1
