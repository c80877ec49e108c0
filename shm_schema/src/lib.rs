//! Every message that crosses a process boundary in the bimanual grasp stack.
//!
//! All payloads are `#[repr(C)]`, fixed size and [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend),
//! so they live in iceoryx2 shared memory and are never serialised. They sit in this one crate
//! because iceoryx2 compares type names and layouts when a port opens a service: two crates
//! defining "the same" struct would get `IncompatibleTypes`.
//!
//! Receivers validate every value with [`validate`] before acting on it.

pub mod access;
pub mod hand_state;
pub mod layout;
pub mod messages;
pub mod ports;
pub mod reason;
pub mod services;
pub mod sim_fault;
pub mod tactile;
pub mod validate;

pub use hand_state::{HandLinkFailure, HandReading, HandState};
pub use layout::*;
pub use messages::*;
pub use reason::{Reason, ReasonCode};
pub use services::ServiceNames;
pub use sim_fault::*;
pub use tactile::*;
pub use validate::*;

/// Nanoseconds on CLOCK_MONOTONIC, the one clock every process stamps with.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, exclusively borrowed timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64)
        .wrapping_mul(1_000_000_000)
        .wrapping_add(ts.tv_nsec as u64)
}
