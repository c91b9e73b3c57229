//! The allocator setting that the `shimmer` command and the Python module make at start
//! ([`return_large_blocks`]), so that the streaming pipeline's freed planes leave the peak.

/// The block size from which glibc's malloc serves every allocation by `mmap`
/// ([`return_large_blocks`]): 8 MiB, a complex `f32` plane of about 1 Mpx. At 1 MiB the
/// 1080p peak was 3.25 GiB (against 3.29 at 8 MiB), but the many smaller blocks then
/// mapped and unmapped cost time (512² × 100 frames took 6 % longer); at 8 MiB no cost was
/// measured (40.4 and 41.4 s against 40.9 and 45.6 s; `bench/README.md`, "1080p").
pub const MMAP_THRESHOLD: usize = 8 << 20;

/// The free memory at the top of each of glibc's heaps that it keeps for reuse rather than
/// returning ([`return_large_blocks`]): 64 MiB, so planes below [`MMAP_THRESHOLD`] are reused
/// without page faults. It is per heap (glibc gives threads arenas of their own), and free
/// memory below a heap's top is kept whatever this is; measured on the default pipeline at
/// 512² × 100 frames: +1.4 % peak (`bench/README.md`, "Real time").
pub const TRIM_THRESHOLD: usize = 64 << 20;

/// Makes glibc's malloc serve blocks of [`MMAP_THRESHOLD`] bytes and more by `mmap`, always,
/// so that a freed plane goes back to the system at once. By default glibc raises its mmap
/// threshold to the size of each large block that is freed (up to 32 MiB), so that after the
/// first window the pipeline's planes (a 1080p complex `f32` plane is 16 MiB) come from the
/// heap, where freed ones are kept for reuse rather than returned, and the peak RSS carries
/// them: at 1080p with the default windows (W = 16) the peak was 3.75 GiB (4.03 GB) with
/// glibc's default and 3.29 GiB (3.53 GB) with this, in the same time, with the same tracks
/// and detections (`bench/README.md`, "1080p").
///
/// It is a setting of the whole process, not of this library's allocations: the `shimmer`
/// command calls it first in `main`, and the Python module when it is imported (where it
/// applies to the interpreter's other allocations too; `crates/shimmer-py/README.md`). It also
/// keeps up to [`TRIM_THRESHOLD`] of freed memory for reuse (see there). glibc's own settings
/// decide when given: a `MALLOC_MMAP_THRESHOLD_` or `MALLOC_TRIM_THRESHOLD_` in the
/// environment, or a `GLIBC_TUNABLES` that sets `glibc.malloc.mmap_threshold` or
/// `trim_threshold` (read when the process starts); set one to opt out. Elsewhere (other C libraries, other systems) this does
/// nothing. Returns whether the threshold was set.
pub fn return_large_blocks() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let tuned = std::env::var_os("GLIBC_TUNABLES").is_some_and(|t| {
            let t = t.to_string_lossy();
            t.contains("mmap_threshold") || t.contains("trim_threshold")
        });
        let set = |v: &str| std::env::var_os(v).is_some();
        if !set("MALLOC_MMAP_THRESHOLD_") && !set("MALLOC_TRIM_THRESHOLD_") && !tuned {
            // SAFETY: `mallopt` sets one parameter of the allocator and touches no memory of
            // ours. glibc documents it as MT-Unsafe: it takes the main arena's lock, but a
            // `free` in another thread may at the same time raise the threshold by glibc's
            // dynamic rule, storing a word-sized value without that lock. The command calls
            // this before any other thread exists; in Python, a thread allocating during the
            // import could leave glibc's own value in force, which is correct, only larger
            // (no memory is touched either way). A refused value (result 0) leaves the
            // default too.
            let ok = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD as libc::c_int) };
            // Setting the mmap threshold also stops glibc's dynamic rule from raising the trim
            // threshold, which then stays at 128 KiB: every plane freed at the top of the heap
            // went back to the system and the next one faulted its pages in again (a quarter
            // of the real-time preset's time at 512², `bench/README.md`, "Real time"). Freed
            // memory up to TRIM_THRESHOLD stays for reuse instead.
            // SAFETY: as above.
            let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD as libc::c_int) };
            return ok == 1 && trim == 1;
        }
    }
    false
}
