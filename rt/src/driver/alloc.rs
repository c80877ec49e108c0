//! A global allocator that keeps the real-time thread out of `malloc`.
//!
//! Why it exists: iceoryx2 0.10 allocates one small reference-counted block per loaned sample
//! (`Rc<ChunkMutInnerSharedState>`, 48 bytes, in `Publisher::loan_uninit`) and frees it when the
//! sample is sent. No public iceoryx2 API avoids it, so every publish would enter the system
//! allocator. [`RtAllocator`] serves such small blocks, on threads that opted in with
//! [`use_pool_on_this_thread`], from a static pool through a lock-free free list: constant time,
//! no locks, no system calls, no page faults (the pool is in `.bss`, locked by mlockall). All
//! other allocations go to the backing allocator unchanged; a pool block may be freed from any
//! thread.
//!
//! Install it in a binary with
//! `#[global_allocator] static ALLOCATOR: RtAllocator = RtAllocator::new(std::alloc::System);`.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::{Cell, UnsafeCell};
use core::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::alloc::System;

/// Largest block the pool serves, bytes.
pub const POOL_BLOCK_BYTES: usize = 128;
/// Largest alignment the pool serves.
pub const POOL_BLOCK_ALIGN: usize = 64;
/// Blocks in the pool (64 KiB). A cycle holds at most a few at once; the rest is headroom.
pub const POOL_BLOCKS: usize = 512;

const NIL: u32 = u32::MAX;

#[repr(C, align(64))]
struct Block([u8; POOL_BLOCK_BYTES]);

struct PoolMemory(UnsafeCell<[Block; POOL_BLOCKS]>);

// SAFETY: a block is handed to exactly one owner at a time by the lock-free free list below; the
// pool itself never reads or writes block contents.
unsafe impl Sync for PoolMemory {}

static POOL: PoolMemory = PoolMemory(UnsafeCell::new(
    [const { Block([0; POOL_BLOCK_BYTES]) }; POOL_BLOCKS],
));

/// `NEXT[i]`: the block after block `i` in the free list (NIL at the end).
static NEXT: [AtomicU32; POOL_BLOCKS] = initial_links();

/// Free-list head: `(tag << 32) | index`; the tag changes on every update so a stale
/// compare-and-swap fails (no ABA).
static HEAD: AtomicU64 = AtomicU64::new(0);

static SERVED: AtomicU64 = AtomicU64::new(0);
static EXHAUSTED: AtomicU64 = AtomicU64::new(0);
static IN_USE: AtomicU64 = AtomicU64::new(0);
static PEAK_IN_USE: AtomicU64 = AtomicU64::new(0);

const fn initial_links() -> [AtomicU32; POOL_BLOCKS] {
    let mut links = [const { AtomicU32::new(NIL) }; POOL_BLOCKS];
    let mut i = 0;
    while i + 1 < POOL_BLOCKS {
        links[i] = AtomicU32::new((i + 1) as u32);
        i += 1;
    }
    links
}

thread_local! {
    // Const-initialised and without drop glue: reading it never allocates or registers a
    // destructor, so it is safe inside the allocator.
    static POOL_ENABLED: Cell<bool> = const { Cell::new(false) };
    static SERVED_HERE: Cell<u64> = const { Cell::new(0) };
}

/// Serve this thread's small allocations from the pool (call before the real-time loop).
pub fn use_pool_on_this_thread(enabled: bool) {
    POOL_ENABLED.with(|flag| flag.set(enabled));
}

/// Blocks the pool served to this thread since it started.
pub fn pool_served_on_this_thread() -> u64 {
    SERVED_HERE.with(Cell::get)
}

fn count_served_here() {
    let _ = SERVED_HERE.try_with(|served| served.set(served.get() + 1));
}

fn pool_enabled() -> bool {
    POOL_ENABLED.try_with(Cell::get).unwrap_or(false)
}

fn base() -> usize {
    POOL.0.get() as usize
}

fn pool_index(ptr: *mut u8) -> Option<usize> {
    let offset = (ptr as usize).wrapping_sub(base());
    (offset < POOL_BLOCKS * POOL_BLOCK_BYTES).then_some(offset / POOL_BLOCK_BYTES)
}

fn fits(layout: &Layout) -> bool {
    layout.size() <= POOL_BLOCK_BYTES && layout.align() <= POOL_BLOCK_ALIGN
}

fn pop() -> Option<*mut u8> {
    let mut head = HEAD.load(Ordering::Acquire);
    loop {
        let index = head as u32;
        if index == NIL {
            return None;
        }
        let next = NEXT[index as usize].load(Ordering::Relaxed);
        let tag = (head >> 32).wrapping_add(1);
        match HEAD.compare_exchange_weak(
            head,
            (tag << 32) | u64::from(next),
            Ordering::AcqRel,
            Ordering::Acquire,
        ) {
            Ok(_) => {
                let in_use = IN_USE.fetch_add(1, Ordering::Relaxed) + 1;
                PEAK_IN_USE.fetch_max(in_use, Ordering::Relaxed);
                SERVED.fetch_add(1, Ordering::Relaxed);
                return Some((base() + index as usize * POOL_BLOCK_BYTES) as *mut u8);
            }
            Err(current) => head = current,
        }
    }
}

fn push(index: usize) {
    let mut head = HEAD.load(Ordering::Relaxed);
    loop {
        NEXT[index].store(head as u32, Ordering::Relaxed);
        let tag = (head >> 32).wrapping_add(1);
        match HEAD.compare_exchange_weak(
            head,
            (tag << 32) | index as u64,
            Ordering::Release,
            Ordering::Relaxed,
        ) {
            Ok(_) => {
                IN_USE.fetch_sub(1, Ordering::Relaxed);
                return;
            }
            Err(current) => head = current,
        }
    }
}

/// Use of the pool since the process started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolStats {
    /// Blocks handed out.
    pub served: u64,
    /// Eligible requests that found the pool empty and went to the backing allocator.
    pub exhausted: u64,
    /// Blocks out now.
    pub in_use: u64,
    /// Most blocks out at once.
    pub peak_in_use: u64,
}

/// Current pool statistics.
pub fn pool_stats() -> PoolStats {
    PoolStats {
        served: SERVED.load(Ordering::Relaxed),
        exhausted: EXHAUSTED.load(Ordering::Relaxed),
        in_use: IN_USE.load(Ordering::Relaxed),
        peak_in_use: PEAK_IN_USE.load(Ordering::Relaxed),
    }
}

/// Global allocator: small blocks from the static pool on opted-in threads, everything else
/// from `A`.
#[derive(Debug, Default)]
pub struct RtAllocator<A = System> {
    backing: A,
}

impl<A> RtAllocator<A> {
    /// Wrap `backing`.
    pub const fn new(backing: A) -> Self {
        RtAllocator { backing }
    }
}

// SAFETY: pool blocks are 128 bytes aligned to 64, handed to one owner at a time and returned
// exactly once (by address); everything else is forwarded to `A` with its original layout.
unsafe impl<A: GlobalAlloc> GlobalAlloc for RtAllocator<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if fits(&layout) && pool_enabled() {
            if let Some(block) = pop() {
                count_served_here();
                return block;
            }
            EXHAUSTED.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { self.backing.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if fits(&layout) && pool_enabled() {
            if let Some(block) = pop() {
                count_served_here();
                // SAFETY: the block is ours and at least `layout.size()` bytes long.
                unsafe { core::ptr::write_bytes(block, 0, layout.size()) };
                return block;
            }
            EXHAUSTED.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { self.backing.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        match pool_index(ptr) {
            Some(index) => push(index),
            None => unsafe { self.backing.dealloc(ptr, layout) },
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        match pool_index(ptr) {
            Some(index) => {
                if new_size <= POOL_BLOCK_BYTES {
                    return ptr;
                }
                // SAFETY: same alignment as the caller's, non-zero size.
                let new_layout =
                    unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
                let new_ptr = unsafe { self.alloc(new_layout) };
                if !new_ptr.is_null() {
                    // SAFETY: both valid for `layout.size()` bytes and distinct.
                    unsafe { core::ptr::copy_nonoverlapping(ptr, new_ptr, layout.size()) };
                    push(index);
                }
                new_ptr
            }
            None => unsafe { self.backing.realloc(ptr, layout, new_size) },
        }
    }
}
