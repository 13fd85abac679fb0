//! An opt-in, process-wide allocator setting for neural-network training on glibc.
//!
//! The backend allocates and frees tensors of a few hundred KiB on every gradient step (a 256×256
//! weight matrix is 256 KiB). With glibc's defaults, blocks that large are served by `mmap` and
//! given back on free, so every step faults fresh pages in: measured on the development machine,
//! a DQN run on CartPole-v1 with the zoo preset took 24.3 s, and 19.8 s with freed memory kept in
//! the process (`GLIBC_TUNABLES=glibc.malloc.mmap_threshold=67108864:glibc.malloc.trim_threshold=134217728`
//! gives the same). Raising only the mmap threshold made it slower (29.3 s: the heap top is then
//! trimmed after each free instead), so both limits are raised.
//!
//! The library never calls this itself; programs (the `mimic` binary, the examples) opt in once at
//! start-up.

/// Keep freed memory in the process: raise glibc's mmap threshold to 64 MiB and its trim threshold
/// to 128 MiB (`mallopt(M_MMAP_THRESHOLD)`, `mallopt(M_TRIM_THRESHOLD)`). Returns whether the
/// settings were applied: `false` on platforms other than Linux with glibc, where it does nothing.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        // <malloc.h>: M_TRIM_THRESHOLD = -1, M_MMAP_THRESHOLD = -3.
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: mallopt only changes allocator parameters; glibc accepts these values (both
        // are below its maxima) and returns 1 on success.
        unsafe { mallopt(M_MMAP_THRESHOLD, 64 << 20) == 1 && mallopt(M_TRIM_THRESHOLD, 128 << 20) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
