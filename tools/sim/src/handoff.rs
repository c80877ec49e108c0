//! A one-slot hand-off from one producer thread to one consumer thread, for a real-time loop
//! that must never wait on its consumer: [`Producer::try_hand_over`] fills the slot and passes
//! it on only when the consumer has released the previous value, and otherwise returns at once
//! (the caller counts a skip). No lock, no allocation: one atomic flag says who owns the slot,
//! and a parked consumer is woken with `Thread::unpark` (a futex wake, which never blocks).
//!
//! The value is filled in place, so a slot holding a preallocated buffer is reused forever.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::{self, Thread};

/// The shared slot. `full` decides who may touch `value`: the producer while it is false, the
/// consumer while it is true. Each side only flips it to hand the slot to the other.
struct Slot<T> {
    full: AtomicBool,
    producer_gone: AtomicBool,
    consumer_gone: AtomicBool,
    /// Registered by each side the first time it waits, so the other can wake it.
    producer_thread: OnceLock<Thread>,
    consumer_thread: OnceLock<Thread>,
    value: UnsafeCell<T>,
}

// SAFETY: `value` is only reached through a `Producer` (while `full` is false) or the one
// `Consumer` (while `full` is true); the Release store that hands it over and the Acquire load
// that takes it order every access of one side before every access of the other, so it is never
// touched by two threads at once. `T: Send` because the value moves between threads that way.
unsafe impl<T: Send> Sync for Slot<T> {}

/// The filling side (the real-time loop).
pub struct Producer<T> {
    slot: Arc<Slot<T>>,
}

/// The draining side (the worker thread).
pub struct Consumer<T> {
    slot: Arc<Slot<T>>,
}

/// A hand-off whose slot starts as `initial`, owned by the producer.
pub fn handoff<T: Send>(initial: T) -> (Producer<T>, Consumer<T>) {
    let slot = Arc::new(Slot {
        full: AtomicBool::new(false),
        producer_gone: AtomicBool::new(false),
        consumer_gone: AtomicBool::new(false),
        producer_thread: OnceLock::new(),
        consumer_thread: OnceLock::new(),
        value: UnsafeCell::new(initial),
    });
    (Producer { slot: slot.clone() }, Consumer { slot })
}

impl<T: Send> Producer<T> {
    /// When the consumer has released the slot: lets `fill` write it, hands it over, wakes the
    /// consumer and returns true. When the consumer still holds it (busy), or is gone: changes
    /// nothing and returns false. Never blocks, never allocates.
    pub fn try_hand_over(&mut self, fill: impl FnOnce(&mut T)) -> bool {
        if !self.is_free() {
            return false;
        }
        // SAFETY: `full` is false (Acquire above), so the consumer has finished with the value
        // and will not touch it until the Release store below; `&mut self` makes this the only
        // producer access.
        fill(unsafe { &mut *self.slot.value.get() });
        self.slot.full.store(true, Ordering::Release);
        if let Some(consumer) = self.slot.consumer_thread.get() {
            consumer.unpark();
        }
        true
    }

    /// Whether the slot is the producer's (the consumer released the last value) and the
    /// consumer is still there.
    pub fn is_free(&self) -> bool {
        !self.slot.full.load(Ordering::Acquire) && !self.consumer_gone()
    }

    /// Whether the consumer is gone (dropped, or its thread ended or panicked).
    pub fn consumer_gone(&self) -> bool {
        self.slot.consumer_gone.load(Ordering::Acquire)
    }

    /// Blocks until the consumer released the last value (true) or is gone (false). For callers
    /// that may wait (lock-step), never for a real-time loop.
    pub fn wait_free(&self) -> bool {
        let me = self.slot.producer_thread.get_or_init(thread::current);
        debug_assert_eq!(me.id(), thread::current().id(), "one producer thread");
        loop {
            if self.consumer_gone() {
                return false;
            }
            if !self.slot.full.load(Ordering::Acquire) {
                return true;
            }
            thread::park();
        }
    }
}

impl<T> Drop for Producer<T> {
    fn drop(&mut self) {
        self.slot.producer_gone.store(true, Ordering::Release);
        if let Some(consumer) = self.slot.consumer_thread.get() {
            consumer.unpark();
        }
    }
}

impl<T: Send> Consumer<T> {
    /// Waits for a value, lets `use_value` work on it, then releases the slot to the producer
    /// and returns true; returns false once the producer is gone and no value waits.
    pub fn take(&mut self, use_value: impl FnOnce(&mut T)) -> bool {
        let me = self.slot.consumer_thread.get_or_init(thread::current);
        debug_assert_eq!(me.id(), thread::current().id(), "one consumer thread");
        loop {
            // `full` before `producer_gone`: a value handed over just before the producer went
            // is still used.
            if self.slot.full.load(Ordering::Acquire) {
                // SAFETY: `full` is true (Acquire), so the producer has finished writing and
                // will not touch the value until the Release store below.
                use_value(unsafe { &mut *self.slot.value.get() });
                self.slot.full.store(false, Ordering::Release);
                if let Some(producer) = self.slot.producer_thread.get() {
                    producer.unpark();
                }
                return true;
            }
            if self.slot.producer_gone.load(Ordering::Acquire) {
                return false;
            }
            thread::park();
        }
    }
}

impl<T> Drop for Consumer<T> {
    /// Also on a panic of the consumer's thread: a producer waiting in
    /// [`Producer::wait_free`] returns instead of waiting forever.
    fn drop(&mut self) {
        self.slot.consumer_gone.store(true, Ordering::Release);
        if let Some(producer) = self.slot.producer_thread.get() {
            producer.unpark();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;
    use std::time::Duration;

    #[test]
    fn a_busy_consumer_makes_the_producer_skip_without_waiting() {
        let (mut producer, mut consumer) = handoff(0u64);
        let release = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(AtomicU64::new(0));
        let worker = {
            let (release, seen) = (release.clone(), seen.clone());
            thread::spawn(move || {
                while consumer.take(|value| {
                    seen.store(*value, Ordering::SeqCst);
                    // Hold the slot until the test lets go: the consumer is "busy".
                    while !release.load(Ordering::SeqCst) {
                        thread::sleep(Duration::from_millis(1));
                    }
                }) {}
            })
        };
        assert!(producer.try_hand_over(|v| *v = 1));
        // While the consumer holds value 1, every offer is refused and changes nothing.
        let mut skipped = 0;
        for k in 2..1000 {
            if !producer.try_hand_over(|v| *v = k) {
                skipped += 1;
            }
        }
        assert_eq!(skipped, 998, "the held slot was handed over again");
        release.store(true, Ordering::SeqCst);
        assert!(producer.wait_free());
        assert_eq!(
            seen.load(Ordering::SeqCst),
            1,
            "value 1 was overwritten while held"
        );
        assert!(producer.try_hand_over(|v| *v = 7));
        assert!(producer.wait_free());
        assert_eq!(seen.load(Ordering::SeqCst), 7);
        drop(producer);
        worker
            .join()
            .expect("the consumer ends when the producer goes");
    }

    #[test]
    fn every_value_handed_over_is_taken_once_in_order() {
        let (mut producer, mut consumer) = handoff(Vec::<u64>::with_capacity(4));
        let worker = thread::spawn(move || {
            let mut taken = Vec::new();
            while consumer.take(|v| taken.push(v[0])) {}
            taken
        });
        let mut handed = Vec::new();
        for k in 0..10_000u64 {
            if producer.try_hand_over(|v| {
                v.clear();
                v.push(k);
            }) {
                handed.push(k);
            }
            if k % 100 == 0 {
                producer.wait_free();
            }
        }
        drop(producer);
        let taken = worker.join().expect("consumer");
        assert!(handed.len() >= 100, "{}", handed.len());
        assert_eq!(taken, handed, "a value lost, repeated or torn");
    }

    #[test]
    fn a_waiting_producer_returns_when_the_consumer_dies() {
        let (mut producer, mut consumer) = handoff(0u8);
        let worker = thread::spawn(move || {
            consumer.take(|_| panic!("render failed"));
        });
        assert!(producer.try_hand_over(|v| *v = 1));
        assert!(!producer.wait_free(), "the consumer is gone");
        assert!(worker.join().is_err());
        assert!(producer.consumer_gone());
        assert!(!producer.try_hand_over(|v| *v = 2));
    }
}
