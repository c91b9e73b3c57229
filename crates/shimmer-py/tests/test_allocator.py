"""Importing `shimmer` sets glibc's mmap threshold to 8 MiB (`shimmer::pipeline::return_large_blocks`,
as the command does), so that a freed block of 8 MiB or more goes back to the system at once.

The behaviour is observed, not the flag only: in a fresh interpreter, after a 16 MiB block has been
freed (by glibc's default that raises the threshold to 16 MiB), a 12 MiB block is allocated and
touched, a small block is allocated after it (so that a heap block is not at the heap's top, where
glibc would trim it), the 12 MiB block is freed, and the resident set is read before and after. With glibc's default the 12 MiB block
comes from the heap and stays resident when freed; with shimmer's threshold it is mapped and
unmapped, so the resident set falls back.
"""

import os
import platform
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(
    sys.platform != "linux" or platform.libc_ver()[0] != "glibc" or sys.maxsize <= 2**32,
    reason="the mmap threshold is a setting of glibc's malloc (the sizes below are those of 64-bit glibc)",
)

SCRIPT = textwrap.dedent("""
    import ctypes, sys
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
    if sys.argv[1] == "import":
        import shimmer
        flag = shimmer.LARGE_BLOCKS_RETURNED
    else:
        flag = None

    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS"):
                return int(line.split()[1]) * 1024

    MiB = 1 << 20
    big = libc.malloc(16 * MiB)          # glibc's default: mapped; freeing it raises the threshold
    libc.memset(big, 1, 16 * MiB)
    libc.free(big)
    before = rss()
    block = libc.malloc(12 * MiB)
    libc.memset(block, 1, 12 * MiB)
    pin = libc.malloc(MiB)               # above it (larger than any free chunk: from the top), so
                                         # that a heap block is not trimmed as the heap's top
    libc.free(block)
    print(flag, (rss() - before) / MiB)
""")


def kept_after_free(mode, env=None):
    # Without what would change the allocator or its settings in the child.
    full = {k: v for k, v in os.environ.items() if k not in ("MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES", "LD_PRELOAD")}
    full.update(env or {})
    out = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True,
                         env=full, check=True).stdout.split()
    return out[0], float(out[1])


def test_freed_large_blocks_leave_the_resident_set_once_shimmer_is_imported():
    # Without the module, glibc keeps the 12 MiB in its heap: the resident set stays about 12 MiB
    # higher. More than 8 MiB: the touched block is 12 MiB, and what else the interpreter frees
    # in between is far smaller.
    flag, kept = kept_after_free("plain")
    assert kept > 8, f"glibc's default kept {kept:.1f} MiB (expected about 12)"
    # With the module imported, the block is unmapped when freed: under 2 MiB remains (pages the
    # interpreter itself touched meanwhile; the 12 MiB block is gone).
    flag, kept = kept_after_free("import")
    assert flag == "True"
    assert kept < 2, f"{kept:.1f} MiB stayed resident after the free"


def test_the_environment_variable_opts_out():
    # glibc's own tunable decides: at 32 MiB (the most glibc accepts on 64-bit systems) the 12 MiB
    # block comes from the heap and stays, and the module reports that it set nothing.
    flag, kept = kept_after_free("import", {"MALLOC_MMAP_THRESHOLD_": str(32 << 20)})
    assert flag == "False"
    assert kept > 8, f"{kept:.1f} MiB stayed resident (expected about 12)"


def test_glibc_tunables_opt_out_too():
    flag, kept = kept_after_free("import", {"GLIBC_TUNABLES": f"glibc.malloc.mmap_threshold={32 << 20}"})
    assert flag == "False"
    assert kept > 8, f"{kept:.1f} MiB stayed resident (expected about 12)"
