//! Publish-subscribe ports: a typed publisher and a subscriber that keeps only the newest sample.

use core::cell::Cell;
use core::fmt;

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::{service_name, Ipc, Label, PortError, Qos, Topic};
use crate::services::ServiceNames;

fn open_pubsub<T: Topic>(
    node: &Node<Ipc>,
    service: &str,
    qos: &Qos,
) -> Result<PubSubFactory<T>, PortError> {
    node.service_builder(&service_name(service)?)
        .publish_subscribe::<T>()
        .history_size(qos.history_size)
        .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed_samples)
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .enable_safe_overflow(qos.enable_safe_overflow)
        .open_or_create()
        .map_err(|source| PortError::OpenService {
            service: Label::new(service),
            source,
        })
}

type PubSubFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>;

/// Typed publisher of one service.
pub struct Publisher<T: Topic> {
    port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    factory: PubSubFactory<T>,
    service: Label,
}

impl<T: Topic> fmt::Debug for Publisher<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Publisher")
            .field("service", &self.service)
            .finish()
    }
}

impl<T: Topic> Publisher<T> {
    /// Open (or create) `service_name` with `qos` and add a publisher to it.
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &Qos) -> Result<Self, PortError> {
        let service = open_pubsub::<T>(node, service_name, qos)?;
        let port = service
            .publisher_builder()
            .max_loaned_samples(qos.publisher_max_loaned_samples)
            .create()
            .map_err(|source| PortError::CreatePublisher {
                service: Label::new(service_name),
                source,
            })?;
        Ok(Publisher {
            port,
            factory: service,
            service: Label::new(service_name),
        })
    }

    /// [`Publisher::create`] with `T`'s own service name and QoS.
    pub fn for_topic(node: &Node<Ipc>, names: &ServiceNames) -> Result<Self, PortError> {
        Self::create(node, &T::service_name(names), &T::QOS)
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Subscribers of the service now (any process), e.g. to wait for a peer before starting.
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Copy `value` into a loaned shared-memory sample and send it.
    pub fn publish(&self, value: &T) -> Result<(), PortError> {
        let mut sample = self.port.loan_uninit().map_err(|source| PortError::Loan {
            service: self.service,
            source,
        })?;
        // SAFETY: `T: Copy` (no drop glue, any bit copy is a valid value) and the loaned slot is
        // shared memory owned by this sample, so it cannot overlap `value`. Copying through the
        // pointer avoids a stack temporary of the 1.5 MB frame.
        let sample = unsafe {
            core::ptr::copy_nonoverlapping(value as *const T, sample.payload_mut().as_mut_ptr(), 1);
            sample.assume_init()
        };
        sample.send().map_err(|source| PortError::Send {
            service: self.service,
            source,
        })?;
        Ok(())
    }

    /// Loan a sample, zero it in place, let `fill` write it, send it: a large message is built
    /// directly in shared memory, never on the stack.
    pub fn publish_in_place(&self, fill: impl FnOnce(&mut T)) -> Result<(), PortError> {
        let mut sample = self.port.loan_uninit().map_err(|source| PortError::Loan {
            service: self.service,
            source,
        })?;
        fill(T::zero_in_place(sample.payload_mut()));
        // SAFETY: zero_in_place initialised the payload (all-zero is valid for `Zeroable`).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|source| PortError::Send {
            service: self.service,
            source,
        })?;
        Ok(())
    }

    /// Connect to subscribers that appeared since the last call. `publish` does this lazily,
    /// and connecting maps shared memory and allocates; call this before a real-time loop (and
    /// whenever its peers are known to have changed) so the loop's first publish does not.
    pub fn update_connections(&self) -> Result<(), PortError> {
        self.port
            .update_connections()
            .map_err(|source| PortError::Connect {
                service: self.service,
                source,
            })
    }

    /// The raw iceoryx2 publisher.
    pub fn raw(&self) -> &iceoryx2::port::publisher::Publisher<Ipc, T, ()> {
        &self.port
    }
}

/// The newest sample received by [`Subscriber::latest`], still in shared memory.
pub struct Latest<T: Topic> {
    sample: Sample<Ipc, T, ()>,
    /// Older samples that were waiting and were dropped unread.
    pub skipped: usize,
}

impl<T: Topic> core::ops::Deref for Latest<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Topic> fmt::Debug for Latest<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Latest")
            .field("skipped", &self.skipped)
            .finish_non_exhaustive()
    }
}

/// Typed subscriber of one service, read newest-first.
pub struct Subscriber<T: Topic> {
    port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    factory: PubSubFactory<T>,
    service: Label,
    skipped_total: Cell<u64>,
    received_total: Cell<u64>,
}

impl<T: Topic> fmt::Debug for Subscriber<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Subscriber")
            .field("service", &self.service)
            .field("received_total", &self.received_total.get())
            .field("skipped_total", &self.skipped_total.get())
            .finish()
    }
}

impl<T: Topic> Subscriber<T> {
    /// Open (or create) `service_name` with `qos` and add a subscriber to it (buffer size =
    /// `qos.subscriber_max_buffer_size`).
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &Qos) -> Result<Self, PortError> {
        let service = open_pubsub::<T>(node, service_name, qos)?;
        let port = service
            .subscriber_builder()
            .buffer_size(qos.subscriber_max_buffer_size)
            .create()
            .map_err(|source| PortError::CreateSubscriber {
                service: Label::new(service_name),
                source,
            })?;
        Ok(Subscriber {
            port,
            factory: service,
            service: Label::new(service_name),
            skipped_total: Cell::new(0),
            received_total: Cell::new(0),
        })
    }

    /// [`Subscriber::create`] with `T`'s own service name and QoS.
    pub fn for_topic(node: &Node<Ipc>, names: &ServiceNames) -> Result<Self, PortError> {
        Self::create(node, &T::service_name(names), &T::QOS)
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Publishers of the service now (any process).
    pub fn publisher_count(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    /// Drain the buffer and return only the newest sample (None when nothing new arrived).
    /// Drop the returned [`Latest`] before the next call: the service lets a subscriber hold
    /// two samples, and this call needs both while it drains.
    pub fn latest(&self) -> Result<Option<Latest<T>>, PortError> {
        let mut newest = None;
        let mut received = 0usize;
        loop {
            match self.port.receive() {
                // Replacing drops the older sample only after the newer one is held.
                Ok(Some(sample)) => {
                    received += 1;
                    newest = Some(sample);
                }
                Ok(None) => break,
                Err(source) => {
                    return Err(PortError::Receive {
                        service: self.service,
                        source,
                    })
                }
            }
        }
        let skipped = received.saturating_sub(1);
        self.received_total
            .set(self.received_total.get() + received as u64);
        self.skipped_total
            .set(self.skipped_total.get() + skipped as u64);
        Ok(newest.map(|sample| Latest { sample, skipped }))
    }

    /// Visit every sample that arrived since the last call, oldest first (for a receiver that
    /// must see each one: the judge, the recorder). Returns how many were visited.
    pub fn for_each_new(&self, mut visit: impl FnMut(&T)) -> Result<usize, PortError> {
        let mut received = 0usize;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    received += 1;
                    visit(sample.payload());
                }
                Ok(None) => break,
                Err(source) => {
                    self.received_total
                        .set(self.received_total.get() + received as u64);
                    return Err(PortError::Receive {
                        service: self.service,
                        source,
                    });
                }
            }
        }
        self.received_total
            .set(self.received_total.get() + received as u64);
        Ok(received)
    }

    /// Copy the newest sample into `out`; true if there was one (else `out` is untouched).
    pub fn latest_into(&self, out: &mut T) -> Result<bool, PortError> {
        match self.latest()? {
            Some(latest) => {
                // SAFETY: `T: Copy`; source is shared memory held by `latest`, destination is the
                // caller's exclusive borrow, so they cannot overlap. No stack temporary.
                unsafe {
                    core::ptr::copy_nonoverlapping(latest.sample.payload() as *const T, out, 1)
                };
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Samples received since creation (including skipped ones).
    pub fn received_total(&self) -> u64 {
        self.received_total.get()
    }

    /// Samples dropped unread by [`Subscriber::latest`] since creation (not counting those the
    /// publisher overwrote in a full buffer).
    pub fn skipped_total(&self) -> u64 {
        self.skipped_total.get()
    }

    /// Connect to publishers that appeared since the last call (see
    /// [`Publisher::update_connections`]).
    pub fn update_connections(&self) -> Result<(), PortError> {
        self.port
            .update_connections()
            .map_err(|source| PortError::Connect {
                service: self.service,
                source,
            })
    }

    /// The raw iceoryx2 subscriber.
    pub fn raw(&self) -> &iceoryx2::port::subscriber::Subscriber<Ipc, T, ()> {
        &self.port
    }
}
