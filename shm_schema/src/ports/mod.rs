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

use core::fmt;

use iceoryx2::node::{NodeCreationFailure, NodeState};
use iceoryx2::port::listener::ListenerCreateError;
pub use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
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

/// The event service of a topic or of a stand-alone event (publishers notify through it).
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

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

mod event;
mod pubsub;
#[cfg(test)]
mod tests;

pub use event::{Listener, Notifier};
pub use pubsub::{Latest, Publisher, Subscriber};
