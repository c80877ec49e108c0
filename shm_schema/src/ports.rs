//! Thin typed wrappers over iceoryx2 (ipc) ports, shared by every process of the stack.
//!
//! Why a wrapper at all: every process must open a service with the *same* quality-of-service
//! settings (iceoryx2 refuses to open a service whose settings are weaker than requested), and
//! the real-time loop must publish and receive without allocating. Both are decided here, once:
//!
//! - [`Topic`] binds each message type to its service name and its [`Qos`], so the simulator,
//!   the executor, the recorder and the launcher cannot disagree.
//! - [`Publisher::publish`], [`Publisher::publish_in_place`], [`Subscriber::latest`],
//!   [`Subscriber::latest_into`], [`Notifier::notify`] and [`Listener::wait_timeout`] do not
//!   touch the heap in steady state (checked by `rt/tests/no_alloc.rs`); their error,
//!   [`PortError`], is `Copy` and carries the service name inline, so even a failing call does
//!   not allocate.
//!
//! Connection changes (a port of another process appearing or disappearing) are processed by
//! iceoryx2 lazily inside the next `publish`/`latest`/`notify` call, and that processing maps
//! shared memory and may allocate. It happens once per change, not per cycle.
//!
//! ```no_run
//! use shm_schema::ports::{open_node, Publisher, Subscriber};
//! use shm_schema::{JointState, ServiceNames, Zeroable};
//!
//! # fn main() -> Result<(), shm_schema::ports::PortError> {
//! let names = ServiceNames::new("bdg").expect("valid prefix");
//! let node = open_node("example")?;
//! let publisher = Publisher::<JointState>::for_topic(&node, &names)?;
//! let subscriber = Subscriber::<JointState>::for_topic(&node, &names)?;
//! publisher.publish_in_place(|state| state.header.seq = 1)?;
//! let mut copy = JointState::zeroed();
//! assert!(subscriber.latest_into(&mut copy)?);
//! # Ok(())
//! # }
//! ```

use core::cell::Cell;
use core::fmt;
use core::time::Duration;

use iceoryx2::node::{NodeCreationFailure, NodeState};
use iceoryx2::port::listener::ListenerCreateError;
pub use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::{ConnectionFailure, UpdateConnections};
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;

use crate::access::{self, AccessError};
use crate::hand_state::HandState;
use crate::messages::{
    ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, ObjectCloud, ObjectTruth,
    OperatorCommand, RgbdFrame, Zeroable,
};
use crate::services::ServiceNames;
use crate::sim_fault::SimFault;

/// The iceoryx2 service flavour every process uses: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

pub use iceoryx2::prelude::{Node, SignalHandlingMode};

/// The raw iceoryx2 listener, for attaching to a [`WaitSet`] outside the real-time loop.
pub type RawListener = iceoryx2::port::listener::Listener<Ipc>;

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Longest name kept in a [`Label`]; longer names are cut. Our service names are at most 90 bytes
/// (64-byte prefix + leaf), and a small [`PortError`] keeps `Result`s cheap to return.
pub const LABEL_CAPACITY: usize = 96;

/// A service or node name stored inline, so that building a [`PortError`] never allocates.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Label {
    bytes: [u8; LABEL_CAPACITY],
    len: u8,
}

impl Label {
    /// `name`, cut at a character boundary if it is longer than [`LABEL_CAPACITY`].
    pub fn new(name: &str) -> Self {
        let mut len = name.len().min(LABEL_CAPACITY);
        while !name.is_char_boundary(len) {
            len -= 1;
        }
        let mut bytes = [0u8; LABEL_CAPACITY];
        bytes[..len].copy_from_slice(&name.as_bytes()[..len]);
        Label {
            bytes,
            len: len as u8,
        }
    }

    /// The (possibly cut) name.
    pub fn as_str(&self) -> &str {
        // Only ever filled from a `&str` cut at a char boundary.
        core::str::from_utf8(&self.bytes[..self.len as usize]).unwrap_or("?")
    }
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

/// What failed, on which node or service. `Copy` and heap-free so the real-time loop can keep
/// the last one and report it after the loop.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PortError {
    /// The node name is not a valid iceoryx2 node name.
    #[error("node name {name:?} is not valid (empty or longer than 128 bytes)")]
    BadNodeName {
        /// The name.
        name: Label,
    },
    /// iceoryx2 could not create the node.
    #[error("cannot create node {name:?}: {source:?}")]
    CreateNode {
        /// The node name.
        name: Label,
        /// iceoryx2's reason.
        source: NodeCreationFailure,
    },
    /// The service name is not a valid iceoryx2 service name.
    #[error("service name {service:?} is not valid: {source}")]
    BadServiceName {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: ServiceNameError,
    },
    /// The publish-subscribe service could not be opened or created (often: another process
    /// created it with different settings or a different payload type).
    #[error("cannot open or create publish-subscribe service {service:?}: {source:?}")]
    OpenService {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("cannot open or create event service {service:?}: {source:?}")]
    OpenEvent {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: EventOpenOrCreateError,
    },
    /// No publisher port could be created on the service.
    #[error("cannot create a publisher on {service:?}: {source:?}")]
    CreatePublisher {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: PublisherCreateError,
    },
    /// No subscriber port could be created on the service.
    #[error("cannot create a subscriber on {service:?}: {source:?}")]
    CreateSubscriber {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: SubscriberCreateError,
    },
    /// No notifier port could be created on the event service.
    #[error("cannot create a notifier on {service:?}: {source:?}")]
    CreateNotifier {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: NotifierCreateError,
    },
    /// No listener port could be created on the event service.
    #[error("cannot create a listener on {service:?}: {source:?}")]
    CreateListener {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: ListenerCreateError,
    },
    /// No shared-memory sample could be loaned (all are held by slow subscribers or loaned).
    #[error("cannot loan a sample on {service:?}: {source:?}")]
    Loan {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: LoanError,
    },
    /// A loaned sample could not be delivered.
    #[error("cannot send on {service:?}: {source:?}")]
    Send {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: SendError,
    },
    /// Receiving failed (e.g. more samples borrowed than the service allows).
    #[error("cannot receive on {service:?}: {source:?}")]
    Receive {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: ReceiveError,
    },
    /// Notifying the listeners failed.
    #[error("cannot notify on {service:?}: {source:?}")]
    Notify {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: NotifierNotifyError,
    },
    /// Connecting to the ports of other processes failed (mapping their shared memory).
    #[error("cannot connect the ports of {service:?}: {source:?}")]
    Connect {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: ConnectionFailure,
    },
    /// The stack's shared-memory files could not be made owner-only, or one belongs to someone
    /// else (see [`crate::access`]).
    #[error("shared memory not private: {0}")]
    Access(#[from] AccessError),
    /// Waiting for an event failed (a signal interrupts it: see [`PortError::is_interrupt`]).
    #[error("cannot wait on {service:?}: {source:?}")]
    Wait {
        /// The service name.
        service: Label,
        /// iceoryx2's reason.
        source: ListenerWaitError,
    },
}

impl PortError {
    /// True when a wait ended because a signal arrived (SIGINT/SIGTERM): the caller should check
    /// its stop flag rather than treat it as a failure.
    pub fn is_interrupt(&self) -> bool {
        matches!(
            self,
            PortError::Wait {
                source: ListenerWaitError::InterruptSignal,
                ..
            }
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Quality of service
// ---------------------------------------------------------------------------------------------

/// Every quality-of-service choice of a publish-subscribe service, named. When a process opens an
/// existing service, iceoryx2 checks the existing settings are at least these, so all processes
/// take them from the one place, [`Topic::QOS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a late-joining subscriber receives on connect. 0 everywhere: an old goal or state
    /// replayed to a restarted executor would be acted on as if it were new.
    pub history_size: usize,
    /// Samples queued per subscriber. Sized so a subscriber that needs every sample (the
    /// recorder) survives a VM stall of 130 ms at 50 Hz (7 samples) without loss.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once. 2: [`Subscriber::latest`] holds the newest while it
    /// receives the next one.
    pub subscriber_max_borrowed_samples: usize,
    /// Samples a publisher may have loaned at once (one per publish, plus one spare).
    pub publisher_max_loaned_samples: usize,
    /// Publishers of the service (the producer, plus a test or replay stand-in).
    pub max_publishers: usize,
    /// Subscribers of the service (sim, rt, recorder, launcher, tests, bench...).
    pub max_subscribers: usize,
    /// Processes (nodes) that may open the service at once.
    pub max_nodes: usize,
    /// Newest wins: a full subscriber buffer drops its oldest sample instead of blocking or
    /// failing the publisher. Must be on for anything the real-time loop publishes.
    pub enable_safe_overflow: bool,
}

impl Qos {
    /// 50 Hz streams of small messages (JointState, HandSense, JointCommand, ExecutorStatus).
    pub const STREAM: Qos = Qos {
        history_size: 0,
        subscriber_max_buffer_size: 8,
        subscriber_max_borrowed_samples: 2,
        publisher_max_loaned_samples: 2,
        max_publishers: 2,
        max_subscribers: 8,
        max_nodes: 16,
        enable_safe_overflow: true,
    };

    /// Ground truth, judged sample by sample (a dip between two polls must not go unseen): a
    /// buffer of 64 samples, 1.3 s at 50 Hz, and more than a second of lock-step at 4× real
    /// time.
    pub const TRUTH: Qos = Qos {
        subscriber_max_buffer_size: 64,
        ..Qos::STREAM
    };

    /// Goals and commands that several tools may send (GraspSet, OperatorCommand).
    pub const GOAL: Qos = Qos {
        max_publishers: 4,
        ..Qos::STREAM
    };

    /// Object clouds (≈50 KB, at camera rate).
    pub const CLOUD: Qos = Qos {
        subscriber_max_buffer_size: 4,
        max_subscribers: 6,
        ..Qos::STREAM
    };

    /// RGB-D frames (≈1.5 MB each): a short buffer (200 ms at 15 Hz) and few subscribers, since
    /// every publisher preallocates `max_subscribers × (buffer + borrowed) + loaned` frames
    /// (22 frames ≈ 34 MB of shared memory here).
    pub const FRAME: Qos = Qos {
        subscriber_max_buffer_size: 3,
        max_subscribers: 4,
        ..Qos::STREAM
    };

    /// Frames of shared memory one publisher of this service preallocates.
    pub const fn samples_per_publisher(&self) -> usize {
        self.max_subscribers
            * (self.subscriber_max_buffer_size + self.subscriber_max_borrowed_samples)
            + self.history_size
            + self.publisher_max_loaned_samples
    }
}

impl Default for Qos {
    fn default() -> Self {
        Qos::STREAM
    }
}

/// Every quality-of-service choice of an event service (the lock-step hand-shake).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    /// Notifiers of the service.
    pub max_notifiers: usize,
    /// Listeners of the service.
    pub max_listeners: usize,
    /// Processes that may open the service at once.
    pub max_nodes: usize,
    /// Largest event id; small because the listener keeps one counter per id.
    pub event_id_max_value: usize,
}

impl EventQos {
    /// The lock-step events (`robot_state_event`, `command_event`). Notifier created / dropped /
    /// dead events stay disabled so a process joining never wakes a lock-step partner.
    pub const LOCK_STEP: EventQos = EventQos {
        max_notifiers: 8,
        max_listeners: 8,
        max_nodes: 16,
        event_id_max_value: 15,
    };
}

impl Default for EventQos {
    fn default() -> Self {
        EventQos::LOCK_STEP
    }
}

/// The event id our notifiers send.
pub const EVENT_ID: EventId = EventId::new(1);

/// A message type bound to its service: the name under a prefix and the QoS every process uses.
pub trait Topic: fmt::Debug + Copy + ZeroCopySend + Zeroable + 'static {
    /// Settings every process opens this service with.
    const QOS: Qos;
    /// The service name under `names`' prefix.
    fn service_name(names: &ServiceNames) -> String;
}

macro_rules! topic {
    ($ty:ty, $qos:expr, $name:ident) => {
        impl Topic for $ty {
            const QOS: Qos = $qos;
            fn service_name(names: &ServiceNames) -> String {
                names.$name()
            }
        }
    };
}

topic!(JointState, Qos::STREAM, joint_state);
topic!(HandSense, Qos::STREAM, hand_sense);
topic!(HandState, Qos::STREAM, hand_state);
topic!(JointCommand, Qos::STREAM, joint_command);
topic!(ExecutorStatus, Qos::STREAM, executor_status);
topic!(ObjectTruth, Qos::TRUTH, object_truth);
topic!(GraspSet, Qos::GOAL, grasp_set);
topic!(OperatorCommand, Qos::GOAL, operator_command);
topic!(SimFault, Qos::GOAL, sim_fault);
topic!(ObjectCloud, Qos::CLOUD, object_cloud);
topic!(RgbdFrame, Qos::FRAME, rgbd_frame);

// ---------------------------------------------------------------------------------------------
// Node
// ---------------------------------------------------------------------------------------------

/// Open an ipc node named `name`, after removing the stale resources of dead nodes (a crashed or
/// killed process), so a restarted process re-attaches to its services. iceoryx2's own signal
/// handling stays on (it only matters for `Node::wait` and `WaitSet`); see [`open_node_with`].
pub fn open_node(name: &str) -> Result<Node<Ipc>, PortError> {
    open_node_with(name, SignalHandlingMode::HandleTerminationRequests)
}

/// [`open_node`] with an explicit signal mode: a process that installs its own SIGINT/SIGTERM
/// handler (the real-time executor) passes [`SignalHandlingMode::Disabled`].
///
/// Every node of the stack is made here, with [`access::ipc_config`]: its files live in a
/// private directory and its segments are owner-only (see [`crate::access`] for how, and for
/// what iceoryx2 leaves open).
pub fn open_node_with(name: &str, signals: SignalHandlingMode) -> Result<Node<Ipc>, PortError> {
    let label = Label::new(name);
    let node_name = NodeName::new(name).map_err(|_| PortError::BadNodeName { name: label })?;
    access::prepare_private_dir(access::ipc_root_dir())?;
    remove_dead_nodes();
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(access::ipc_config())
        .signal_handling_mode(signals)
        .create::<Ipc>()
        .map_err(|source| PortError::CreateNode {
            name: label,
            source,
        })?;
    // The global management segment is created world-writable by iceoryx2; narrow it (and
    // anything else of ours) now that it exists.
    access::restrict_shared_memory(
        std::path::Path::new(access::SHM_DIR),
        access::shared_memory_prefix(),
    )?;
    Ok(node)
}

/// Remove the resources of every dead node; returns how many were removed. A process is seen
/// dead only once it is gone (reaped): a launcher must `wait` for its children.
pub fn remove_dead_nodes() -> usize {
    let mut removed = 0;
    // Failures here (no permission, another process cleaning) are not fatal: opening the
    // services afterwards reports what is really wrong.
    let _ = Node::<Ipc>::list(access::ipc_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    });
    removed
}

fn service_name(name: &str) -> Result<ServiceName, PortError> {
    ServiceName::new(name).map_err(|source| PortError::BadServiceName {
        service: Label::new(name),
        source,
    })
}

// ---------------------------------------------------------------------------------------------
// Publish-subscribe
// ---------------------------------------------------------------------------------------------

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
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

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

// ---------------------------------------------------------------------------------------------
// Events
// ---------------------------------------------------------------------------------------------

fn open_event(node: &Node<Ipc>, service: &str, qos: &EventQos) -> Result<EventFactory, PortError> {
    node.service_builder(&service_name(service)?)
        .event()
        .max_notifiers(qos.max_notifiers)
        .max_listeners(qos.max_listeners)
        .max_nodes(qos.max_nodes)
        .event_id_max_value(qos.event_id_max_value)
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
        .disable_deadline()
        .open_or_create()
        .map_err(|source| PortError::OpenEvent {
            service: Label::new(service),
            source,
        })
}

/// Sends wake-ups on an event service.
pub struct Notifier {
    port: iceoryx2::port::notifier::Notifier<Ipc>,
    factory: EventFactory,
    service: Label,
}

impl fmt::Debug for Notifier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Notifier")
            .field("service", &self.service)
            .finish()
    }
}

impl Notifier {
    /// Open (or create) the event service and add a notifier to it.
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &EventQos) -> Result<Self, PortError> {
        let factory = open_event(node, service_name, qos)?;
        let port = factory
            .notifier_builder()
            .default_event_id(EVENT_ID)
            .create()
            .map_err(|source| PortError::CreateNotifier {
                service: Label::new(service_name),
                source,
            })?;
        Ok(Notifier {
            port,
            factory,
            service: Label::new(service_name),
        })
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Listeners of the service now (any process): in lock-step, whether the partner is up.
    pub fn listener_count(&self) -> usize {
        self.factory.dynamic_config().number_of_listeners()
    }

    /// Wake every listener; returns how many were notified.
    pub fn notify(&self) -> Result<usize, PortError> {
        self.port.notify().map_err(|source| PortError::Notify {
            service: self.service,
            source,
        })
    }

    /// Connect to listeners that appeared since the last call (`notify` does it lazily, and
    /// connecting allocates; see [`Publisher::update_connections`]).
    pub fn update_connections(&self) -> Result<(), PortError> {
        self.port
            .update_connections()
            .map_err(|source| PortError::Connect {
                service: self.service,
                source,
            })
    }

    /// The raw iceoryx2 notifier.
    pub fn raw(&self) -> &iceoryx2::port::notifier::Notifier<Ipc> {
        &self.port
    }
}

/// Waits for wake-ups on an event service.
pub struct Listener {
    port: RawListener,
    factory: EventFactory,
    service: Label,
}

impl fmt::Debug for Listener {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Listener")
            .field("service", &self.service)
            .finish()
    }
}

impl Listener {
    /// Open (or create) the event service and add a listener to it.
    pub fn create(node: &Node<Ipc>, service_name: &str, qos: &EventQos) -> Result<Self, PortError> {
        let factory = open_event(node, service_name, qos)?;
        let port =
            factory
                .listener_builder()
                .create()
                .map_err(|source| PortError::CreateListener {
                    service: Label::new(service_name),
                    source,
                })?;
        Ok(Listener {
            port,
            factory,
            service: Label::new(service_name),
        })
    }

    /// The service name.
    pub fn service(&self) -> &Label {
        &self.service
    }

    /// Notifiers of the service now (any process).
    pub fn notifier_count(&self) -> usize {
        self.factory.dynamic_config().number_of_notifiers()
    }

    /// Block until at least one event arrives or `timeout` passes (a socket receive with a
    /// timeout: no polling, no allocation); returns the number of notifications drained, 0 on
    /// timeout. A signal ends the wait with an error for which [`PortError::is_interrupt`] holds.
    pub fn wait_timeout(&self, timeout: Duration) -> Result<u64, PortError> {
        let mut notifications = 0u64;
        self.port
            .timed_wait(|event| notifications += event.count, timeout)
            .map_err(|source| PortError::Wait {
                service: self.service,
                source,
            })?;
        Ok(notifications)
    }

    /// Drain pending events without blocking; returns how many notifications were pending.
    pub fn try_drain(&self) -> Result<u64, PortError> {
        let mut notifications = 0u64;
        self.port
            .try_wait(|event| notifications += event.count)
            .map_err(|source| PortError::Wait {
                service: self.service,
                source,
            })?;
        Ok(notifications)
    }

    /// The raw iceoryx2 listener, e.g. to attach to a [`WaitSet`]. Note a `WaitSet` allocates a
    /// small vector on every wake-up, so the real-time loop uses [`Listener::wait_timeout`].
    pub fn raw(&self) -> &RawListener {
        &self.port
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{source, Header};
    use std::sync::atomic::{AtomicU32, Ordering};

    /// A prefix no other test (or test run) uses, so parallel tests never share a service.
    fn unique_names() -> ServiceNames {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let prefix = format!(
            "test-ports-{}-{}-{n}",
            std::process::id(),
            crate::monotonic_now_ns() % 1_000_000_000
        );
        ServiceNames::new(&prefix).expect("valid prefix")
    }

    fn state(seq: u64) -> JointState {
        let mut state = JointState::zeroed();
        state.header = Header::now(seq, source::SIMULATOR);
        state.position_rad[0] = seq as f64 * 0.01;
        state
    }

    #[test]
    fn latest_returns_the_newest_and_counts_the_skipped() {
        let names = unique_names();
        let node = open_node("ports-test-latest").expect("node");
        let publisher = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
        let subscriber = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");

        assert!(subscriber.latest().expect("receive").is_none());
        assert_eq!(publisher.subscriber_count(), 1);
        assert_eq!(subscriber.publisher_count(), 1);
        for seq in 1..=5 {
            publisher.publish(&state(seq)).expect("publish");
        }
        let latest = subscriber.latest().expect("receive").expect("a sample");
        assert_eq!(latest.header.seq, 5);
        assert_eq!(latest.position_rad[0], 0.05);
        assert_eq!(latest.skipped, 4);
        drop(latest);
        assert!(subscriber.latest().expect("receive").is_none());
        assert_eq!(subscriber.received_total(), 5);
        assert_eq!(subscriber.skipped_total(), 4);
    }

    #[test]
    fn a_full_buffer_keeps_the_newest_samples() {
        let names = unique_names();
        let node = open_node("ports-test-overflow").expect("node");
        let publisher = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
        let subscriber = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");
        // Three times the buffer: newest-wins must neither block nor fail the publisher.
        let n = 3 * Qos::STREAM.subscriber_max_buffer_size as u64;
        for seq in 1..=n {
            publisher
                .publish(&state(seq))
                .expect("publish never fails on overflow");
        }
        let mut copy = JointState::zeroed();
        assert!(subscriber.latest_into(&mut copy).expect("receive"));
        assert_eq!(copy.header.seq, n);
        assert_eq!(
            subscriber.received_total(),
            Qos::STREAM.subscriber_max_buffer_size as u64
        );
        assert!(!subscriber.latest_into(&mut copy).expect("receive"));
        assert_eq!(copy.header.seq, n, "untouched when nothing new");
    }

    #[test]
    fn every_truth_sample_is_visited_in_order() {
        let names = unique_names();
        let node = open_node("ports-test-each").expect("node");
        let publisher = Publisher::<ObjectTruth>::for_topic(&node, &names).expect("publisher");
        let subscriber = Subscriber::<ObjectTruth>::for_topic(&node, &names).expect("subscriber");
        let mut truth = ObjectTruth::zeroed();
        for seq in 1..=40 {
            truth.header.seq = seq;
            publisher.publish(&truth).expect("publish");
        }
        let mut seen = Vec::new();
        let visited = subscriber
            .for_each_new(|sample| seen.push(sample.header.seq))
            .expect("receive");
        assert_eq!(visited, 40);
        assert_eq!(seen, (1..=40).collect::<Vec<u64>>());
        assert_eq!(subscriber.for_each_new(|_| ()).expect("receive"), 0);
        assert_eq!(subscriber.received_total(), 40);
    }

    #[test]
    fn publish_in_place_builds_a_frame_in_shared_memory() {
        let names = unique_names();
        let node = open_node("ports-test-frame").expect("node");
        let publisher = Publisher::<RgbdFrame>::for_topic(&node, &names).expect("publisher");
        let subscriber = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
        publisher
            .publish_in_place(|frame| {
                frame.header.seq = 7;
                frame.width = crate::IMAGE_WIDTH as u32;
                frame.depth_mm[crate::IMAGE_PIXELS - 1] = 1234;
            })
            .expect("publish");
        let frame = subscriber.latest().expect("receive").expect("a frame");
        assert_eq!(frame.header.seq, 7);
        assert_eq!(frame.depth_mm[crate::IMAGE_PIXELS - 1], 1234);
        assert_eq!(frame.depth_mm[0], 0, "zeroed before fill");
        assert_eq!(frame.rgb[100], 0);
    }

    #[test]
    fn an_event_wakes_a_listener_and_a_quiet_one_times_out() {
        let names = unique_names();
        let node = open_node("ports-test-event").expect("node");
        let listener =
            Listener::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP).expect("l");
        let notifier =
            Notifier::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP).expect("n");

        let start = std::time::Instant::now();
        assert_eq!(
            listener
                .wait_timeout(Duration::from_millis(30))
                .expect("wait"),
            0
        );
        assert!(start.elapsed() >= Duration::from_millis(25), "it blocked");

        assert_eq!(notifier.listener_count(), 1);
        assert_eq!(listener.notifier_count(), 1);
        assert_eq!(notifier.notify().expect("notify"), 1);
        let woken = listener.wait_timeout(Duration::from_secs(5)).expect("wait");
        assert!(woken >= 1);
        assert_eq!(listener.try_drain().expect("drain"), 0);
    }

    #[test]
    fn an_event_from_another_thread_wakes_a_blocked_listener() {
        let names = unique_names();
        let service = names.command_event();
        let node = open_node("ports-test-event-thread").expect("node");
        let listener = Listener::create(&node, &service, &EventQos::LOCK_STEP).expect("listener");
        let notifier_thread = std::thread::spawn(move || {
            let node = open_node("ports-test-event-notifier").expect("node");
            let notifier = Notifier::create(&node, &service, &EventQos::LOCK_STEP).expect("n");
            std::thread::sleep(Duration::from_millis(50));
            notifier.notify().expect("notify")
        });
        let start = std::time::Instant::now();
        let woken = listener.wait_timeout(Duration::from_secs(5)).expect("wait");
        assert!(woken >= 1);
        assert!(
            start.elapsed() < Duration::from_secs(4),
            "woken, not timed out"
        );
        assert_eq!(notifier_thread.join().expect("thread"), 1);
    }

    #[test]
    fn mismatched_settings_name_the_service() {
        let names = unique_names();
        let node = open_node("ports-test-mismatch").expect("node");
        let _first = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
        let greedy = Qos {
            max_subscribers: 1000,
            ..Qos::STREAM
        };
        let err = Subscriber::<JointState>::create(&node, &names.joint_state(), &greedy)
            .expect_err("more subscribers than the service supports");
        let text = err.to_string();
        assert!(text.contains(&names.joint_state()), "{text}");
        // A different payload type on the same name is refused too.
        let err = Subscriber::<HandSense>::create(&node, &names.joint_state(), &Qos::STREAM)
            .expect_err("different payload type");
        assert!(matches!(err, PortError::OpenService { .. }), "{err}");
    }

    #[test]
    fn labels_are_cut_at_a_char_boundary() {
        let long = "é".repeat(100);
        let label = Label::new(&long);
        assert!(label.as_str().len() <= LABEL_CAPACITY);
        assert!(long.starts_with(label.as_str()));
        assert_eq!(Label::new("bdg/robot").to_string(), "bdg/robot");
    }

    #[test]
    fn frame_qos_keeps_shared_memory_bounded() {
        let bytes = Qos::FRAME.samples_per_publisher() * core::mem::size_of::<RgbdFrame>();
        assert!(bytes < 40_000_000, "{bytes}");
    }
}
