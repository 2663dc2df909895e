//! The heap policy of `foftsim serve`: freed memory stays in the process for the next run.
//!
//! A run returns its trajectory as freshly allocated columns (2.4 MB for the paper's 20 000 steps). With glibc's
//! default policy that memory goes back to the kernel when the run's result has been stored (blocks above the
//! dynamic mmap threshold are unmapped, and a free top of the heap above the trim threshold is trimmed), so the next
//! run writes into fresh pages, and every page costs a fault and the kernel's zeroing: about 600 faults and 2 ms on
//! a 12 ms run on the CI machine (measured by `cargo bench -p foftsim-sim --bench core`, which reports both
//! policies). Here blocks below 32 MiB come from the heap and up to 64 MiB of free heap is kept per arena, so a
//! worker's next run reuses the pages of the previous one. Peak memory is unchanged; what stays resident after a run
//! is at most what that run used.

/// Largest block taken from the heap rather than from its own mapping, in bytes.
pub const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory at the top of a heap kept for reuse rather than returned to the kernel, in bytes.
pub const TRIM_THRESHOLD: i32 = 64 << 20;

/// Applies the policy (glibc only; elsewhere the platform allocator's own policy stays). Returns whether it applied.
pub fn keep_freed_heap() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's parameters; it is called before any worker thread exists.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
