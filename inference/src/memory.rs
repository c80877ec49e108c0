//! The allocator setting every process that runs the network starts with.
//!
//! candle allocates each intermediate tensor afresh. With glibc's defaults a tensor over the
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
