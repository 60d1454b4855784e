"""Keep freed heap memory in the process (glibc's malloc), for the MAML-TRPO outer step.

The outer step allocates and frees hundreds of MB of 1-5 MB activation and gradient tensors per
Fisher-vector product. With glibc's defaults those blocks come from fresh `mmap`s (or the heap
top is trimmed back to the OS), so every product page-faults its memory in again: on ReacherPos
110 000-160 000 page faults per meta-iteration, against about 1 700 with the blocks kept, and
the outer step takes about a fifth more CPU time. PyTorch's CPU allocator is plain `malloc`, and
the usual fix (preloading jemalloc or tcmalloc) needs a library this project does not ship, so
the same effect comes from `mallopt`: serve blocks up to 32 MB from the heap and trim it only
past 1 GB. Numbers do not change (only where memory comes from); the process keeps up to its
peak use (a few hundred MB here) instead of giving it back.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

# glibc's <malloc.h> parameter numbers
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
MMAP_THRESHOLD = 32 * 1024 * 1024  # glibc's upper limit for this parameter on 64-bit
TRIM_THRESHOLD = 1024 * 1024 * 1024
TOP_PAD = 64 * 1024 * 1024

_done = False


def keep_freed_memory() -> bool:
    """Apply the malloc settings above once per process; False where malloc is not glibc's."""
    global _done
    if _done:
        return True
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _done = all(mallopt(param, value) == 1 for param, value in (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
        (_M_TOP_PAD, TOP_PAD)))
    return _done
