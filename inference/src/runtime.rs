//! How a process that runs the network sets up its allocator and its compute threads, once,
//! at the start of `main`.
//!
//! Allocator: candle allocates each intermediate tensor afresh. With glibc's defaults a tensor over the
//! mmap threshold (the paper network's training activations are up to 134 MB) is a fresh
//! mapping every time, and freed memory goes back to the kernel: measured on this 2-core VM,
//! page faults were half of the encoder's time and two thirds of a training step's
//! (`cargo bench -p bdg_benches --bench synthesis`, README). Serving every allocation from the
//! heap and keeping what is freed makes a repeated forward pass reuse its own pages.

/// Serve every allocation from the heap and keep freed memory for reuse. Call once at the
/// start of `main`, before any thread starts; the heap then stays at its high-water mark.
pub fn keep_freed_memory() {
    // SAFETY: mallopt only sets allocator parameters, before any other thread allocates.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}

/// Run candle's CPU kernels on `threads` threads. Call at the start of `main`, before any
/// tensor exists (candle reads it once). Its workers wait for each other by spinning: two on
/// one pinned core, or beside other busy processes, mostly spin — measured here, `bdg train`
/// on 2 threads beside two builds took 61 s for what 1 thread did in 37 s.
pub fn set_compute_threads(threads: usize) {
    std::env::set_var("RAYON_NUM_THREADS", threads.max(1).to_string());
}
